"""Softened gravitational potentials for analysis (centre finding, unbinding), from :mod:`disph.gravity`.

Pair potential: the symmetrised Plummer form of theory.md §6.1,
phi_ij = -G m_j / sqrt(r_ij^2 + eps_i^2 + eps_j^2), with no self term.  The analysis takes the
per-particle squared softenings eps_i^2 (from the snapshot's Softenings, see
:func:`particle_softening_squared`); the simulation's own evaluators do the sums:

* :func:`direct_potential` — exact O(N_target N) sums (:func:`disph.gravity.direct_accelerations`);
* :func:`tree_potential` — the simulation's Barnes–Hut tree with quadrupoles
  (:func:`disph.gravity.tree_accelerations`), opening angle theta.

Units: kpc, Msun, km/s; potentials in (km/s)^2.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..gravity import build_gravity_tree, direct_accelerations, tree_accelerations
from ..units import ASTRO_UNITS

GRAVITATIONAL_CONSTANT = ASTRO_UNITS.gravitational_constant
DEFAULT_THETA = 0.5
TREE_POTENTIAL_TOLERANCE = 2.0e-3
"""Relative tree-potential error assumed when picking candidates for exact refinement (tested below 1e-3)."""


def _prepare(positions, masses, eps2):
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    masses = np.ascontiguousarray(masses, dtype=np.float64)
    eps2 = np.ascontiguousarray(np.broadcast_to(np.asarray(eps2, dtype=np.float64), masses.shape))
    if positions.ndim != 2 or positions.shape[1] != 3 or positions.shape[0] != masses.shape[0]:
        raise ValueError(f"positions {positions.shape} and masses {masses.shape} do not match")
    bad = np.flatnonzero(~(eps2 > 0.0))
    if bad.size:
        raise ValueError(f"softening^2 of particle {bad[0]} is {eps2[bad[0]]!r}; softenings must be > 0")
    return positions, masses, eps2


def _check_theta(theta: float) -> None:
    if not 0.0 < theta < 1.5:
        raise ValueError(f"theta = {theta} must lie in (0, 1.5)")


def species_softening_squared(snap, part, override: float | None = None) -> np.ndarray:
    """eps^2 (kpc^2) of one species: ``override`` if not None, else the snapshot's Softenings.

    A species with neither raises ValueError naming the file and the species.
    """
    if override is not None:
        if not (math.isfinite(override) and override > 0):
            raise ValueError(f"softening_{part.name} = {override!r} must be a positive length in kpc")
        return np.full(part.count, float(override) ** 2)
    if part.softening is None:
        raise ValueError(f"snapshot {snap.name}: {part.name} particles carry no Softenings; "
                         f"give the {part.name} softening explicitly (softening_{part.name}, kpc)")
    return part.softening**2


def particle_softening_squared(snap, softening_gas: float | None = None, softening_dm: float | None = None):
    """Per-particle eps^2 (kpc^2) in the order of ``snap.combined()`` (gas first, then dm); see
    :func:`species_softening_squared`."""
    overrides = {"gas": softening_gas, "dm": softening_dm}
    return np.concatenate([species_softening_squared(snap, part, overrides[part.name]) for part in snap.species()])


def tree_potential(positions, masses, eps2, theta: float = DEFAULT_THETA,
                   gravitational_constant: float = GRAVITATIONAL_CONSTANT, targets=None) -> np.ndarray:
    """Specific potential (km/s)^2 at every particle (or at ``targets``) from all the others, by the tree."""
    positions, masses, eps2 = _prepare(positions, masses, eps2)
    _check_theta(theta)
    if positions.shape[0] == 0:
        return np.zeros(0)
    softening = np.sqrt(eps2)
    tree, moments = build_gravity_tree(positions, masses, softening)
    _, phi = tree_accelerations(tree, moments, positions, masses, softening, active=targets, theta=float(theta),
                                G=gravitational_constant)
    return phi


def direct_potential(positions, masses, eps2, targets: np.ndarray | None = None,
                     gravitational_constant: float = GRAVITATIONAL_CONSTANT) -> np.ndarray:
    """Exact specific potential (km/s)^2 at source particles ``targets`` (all if None), self excluded."""
    positions, masses, eps2 = _prepare(positions, masses, eps2)
    if positions.shape[0] == 0:
        return np.zeros(0)
    _, phi = direct_accelerations(positions, masses, np.sqrt(eps2), G=gravitational_constant, targets=targets)
    return phi


def potential_from_sources(source_positions, source_masses, source_eps2, target_positions, target_eps2,
                           theta: float = DEFAULT_THETA,
                           gravitational_constant: float = GRAVITATIONAL_CONSTANT) -> np.ndarray:
    """Specific potential (km/s)^2 at ``target_positions`` of a separate set of sources (no self terms).

    The targets join the sources as massless particles, so one tree (or one direct sum, for few
    pairs) serves both and a target feels only the sources.
    """
    spos, smass, seps2 = _prepare(source_positions, source_masses, source_eps2)
    tpos = np.ascontiguousarray(target_positions, dtype=np.float64).reshape(-1, 3)
    teps2 = np.ascontiguousarray(np.broadcast_to(np.asarray(target_eps2, dtype=np.float64), tpos.shape[:1]))
    if spos.shape[0] == 0 or tpos.shape[0] == 0:
        return np.zeros(tpos.shape[0])
    positions = np.concatenate([spos, tpos])
    masses = np.concatenate([smass, np.zeros(tpos.shape[0])])
    eps2 = np.concatenate([seps2, teps2])
    targets = np.arange(spos.shape[0], positions.shape[0])
    if spos.shape[0] * tpos.shape[0] <= 4.0e6:
        return direct_potential(positions, masses, eps2, targets, gravitational_constant)
    return tree_potential(positions, masses, eps2, theta, gravitational_constant, targets=targets)


def lowest_energy_particle(positions, velocities, masses, eps2, theta: float = 0.7, max_refine: int = 512,
                           gravitational_constant: float = GRAVITATIONAL_CONSTANT):
    """Index of the particle with the lowest specific energy 1/2 |v|^2 + phi (theory.md §9.1).

    The tree potential (opening angle ``theta``) is evaluated at every particle; every particle
    whose energy lies within twice the tree's error bound (TREE_POTENTIAL_TOLERANCE times the
    deepest |phi|) of the lowest, at most ``max_refine`` of them, is recomputed by exact direct
    summation and the lowest exact energy wins.  Returns ``(index, energy, potential)`` in (km/s)^2.
    """
    positions, masses, eps2 = _prepare(positions, masses, eps2)
    velocities = np.ascontiguousarray(velocities, dtype=np.float64)
    if positions.shape[0] < 2:
        raise ValueError("the lowest-energy particle needs at least two particles")
    kinetic = 0.5 * np.einsum("ij,ij->i", velocities, velocities)
    phi = tree_potential(positions, masses, eps2, theta, gravitational_constant)
    tolerance = TREE_POTENTIAL_TOLERANCE * float(np.abs(phi).max())
    energy = kinetic + phi
    ranked = np.argsort(energy, kind="stable")
    n_close = int(np.searchsorted(energy[ranked], energy[ranked[0]] + 2.0 * tolerance, side="right"))
    best = ranked[: max(1, min(n_close, max_refine))]
    exact = direct_potential(positions, masses, eps2, best, gravitational_constant)
    refined = kinetic[best] + exact
    k = int(np.argmin(refined))
    return int(best[k]), float(refined[k]), float(exact[k])


# ----------------------------------------------------------------------------------------------
# Iterative unbinding (seed Appendix D; theory.md §9.4 step 3)
# ----------------------------------------------------------------------------------------------


@nb.njit(cache=True)
def _energies(vel, mass, phi, alive):
    vx = 0.0
    vy = 0.0
    vz = 0.0
    m = 0.0
    for i in range(mass.shape[0]):
        if alive[i]:
            m += mass[i]
            vx += mass[i] * vel[i, 0]
            vy += mass[i] * vel[i, 1]
            vz += mass[i] * vel[i, 2]
    vx /= m
    vy /= m
    vz /= m
    energy = np.full(mass.shape[0], -np.inf)
    for i in range(mass.shape[0]):
        if alive[i]:
            dx = vel[i, 0] - vx
            dy = vel[i, 1] - vy
            dz = vel[i, 2] - vz
            energy[i] = 0.5 * (dx * dx + dy * dy + dz * dz) + phi[i]
    return energy


@nb.njit(cache=True)
def _unbind_direct(pos, vel, mass, eps2, phi, g, max_fraction, min_count):
    """Bound mask after iterative removal, starting from the exact potentials ``phi`` (updated in place
    by subtracting each removed member's pair terms: O(N^2) in total)."""
    n = mass.shape[0]
    alive = np.ones(n, np.bool_)
    n_alive = n
    while n_alive >= min_count:
        energy = _energies(vel, mass, phi, alive)
        n_positive = 0
        for i in range(n):
            if energy[i] > 0.0:
                n_positive += 1
        if n_positive == 0:
            break
        n_remove = min(n_positive, max(1, int(max_fraction * n_alive)))
        removed = np.argsort(-energy)[:n_remove]
        for r in removed:
            alive[r] = False
        for i in range(n):
            if alive[i]:
                for r in removed:
                    rx = pos[r, 0] - pos[i, 0]
                    ry = pos[r, 1] - pos[i, 1]
                    rz = pos[r, 2] - pos[i, 2]
                    phi[i] += g * mass[r] / math.sqrt(rx * rx + ry * ry + rz * rz + eps2[i] + eps2[r])
        n_alive -= n_remove
    return alive


def unbind(positions, velocities, masses, eps2, max_fraction: float = 0.1, min_count: int = 64,
           theta: float = DEFAULT_THETA, direct_limit: int = 4000, initial_potential: np.ndarray | None = None,
           return_potential: bool = False, gravitational_constant: float = GRAVITATIONAL_CONSTANT):
    """Boolean mask of the self-bound members of a particle set (seed Appendix D).

    Each pass removes the mean (mass-weighted) velocity, computes
    E = 1/2 |v - <v>|^2 + phi_self with the members' own softened potential and
    drops the positive-energy members, at most ``max_fraction`` of the current
    members per pass (most unbound first), until none is unbound.  Stops early
    (returning the current mask) once fewer than ``min_count`` remain.  Sets of up
    to ``direct_limit`` members use exact sums; larger ones the tree potential, which
    after each pass is updated by subtracting the removed members' potential
    (:func:`potential_from_sources`) unless more than 5 % were removed, when it is recomputed.
    ``initial_potential`` (the members' self-potential, if known) saves the first
    evaluation.  With ``return_potential`` returns ``(mask, phi)``, phi the final
    self-potential of the members (NaN for removed ones).
    """
    positions, masses, eps2 = _prepare(positions, masses, eps2)
    velocities = np.ascontiguousarray(velocities, dtype=np.float64)
    n = masses.shape[0]
    g = gravitational_constant
    if n == 0:
        return (np.zeros(0, dtype=bool), np.zeros(0)) if return_potential else np.zeros(0, dtype=bool)
    if n <= direct_limit and initial_potential is None:
        phi = direct_potential(positions, masses, eps2, None, g) if n > 1 else np.zeros(n)
        alive = _unbind_direct(positions, velocities, masses, eps2, phi, g, max_fraction, min_count)
        if not return_potential:
            return alive
        phi = np.where(alive, phi, np.nan)
        return alive, phi
    alive = np.ones(n, dtype=bool)
    members = np.arange(n)
    if initial_potential is not None:
        phi = np.array(initial_potential, dtype=np.float64)
    else:
        phi = tree_potential(positions, masses, eps2, theta, g)
    while members.size >= min_count:
        energy = _energies(velocities[members], masses[members], phi[members], np.ones(members.size, dtype=np.bool_))
        positive = np.flatnonzero(energy > 0.0)
        if positive.size == 0:
            break
        n_remove = min(positive.size, max(1, int(max_fraction * members.size)))
        removed = members[positive[np.argsort(-energy[positive], kind="stable")[:n_remove]]]
        alive[removed] = False
        phi[removed] = np.nan
        members = np.flatnonzero(alive)
        if members.size < min_count:
            break
        if removed.size <= 0.05 * members.size:
            phi[members] -= potential_from_sources(positions[removed], masses[removed], eps2[removed],
                                                   positions[members], eps2[members], theta, g)
        else:
            phi[members] = tree_potential(positions[members], masses[members], eps2[members], theta, g)
    return (alive, phi) if return_potential else alive
