"""Cluster identification: lowest-energy centre, R200, M200, gas fraction, density centre.

Seed §3.3–3.4, theory.md §9.1–9.2.  Units: kpc, Msun, km/s.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..cosmology import background_density
from .potential import lowest_energy_particle, particle_softening_squared
from .sph import DEFAULT_NEIGHBOURS, gas_density


class AnalysisWarning(UserWarning):
    """A quantity could not be measured and was set to NaN (bad or degenerate input)."""


def warn(message: str) -> None:
    """Issue an :class:`AnalysisWarning` (shown once per message and call site)."""
    warnings.warn(message, AnalysisWarning, stacklevel=3)


@dataclass(frozen=True)
class ClusterInfo:
    """Cluster centre and size.

    centre_min_energy: (3,) kpc, position of the lowest-energy particle;
    density_weighted_centre: (3,) kpc, seed Eq. 6 (NaN without gas or R200);
    r200: kpc; m200: Msun; gas_fraction: M_gas(<R200) / M200;
    background_density: Msun/kpc^3 at the snapshot's redshift;
    centre_species / centre_index: which particle is the centre.
    """

    centre_min_energy: np.ndarray
    density_weighted_centre: np.ndarray
    r200: float
    m200: float
    gas_fraction: float
    background_density: float
    centre_species: str
    centre_index: int
    n_inside: int

    @property
    def profile_centre(self) -> np.ndarray:
        """The density-weighted centre when defined, else the lowest-energy centre."""
        if np.all(np.isfinite(self.density_weighted_centre)):
            return self.density_weighted_centre
        return self.centre_min_energy


def minimum_energy_centre(snap, softening_dm: float | None = None, softening_gas: float | None = None,
                          theta: float = 0.7):
    """(position, species, index) of the particle with the lowest 1/2 |v|^2 + phi.

    Uses the snapshot's potentials when every species carries them, otherwise the
    symmetrised-Plummer tree potential of :mod:`disph.analysis.potential` with the snapshot's
    softenings (or ``softening_dm`` / ``softening_gas`` in kpc where given).
    """
    parts = snap.species()
    combined = snap.combined()
    if all(p.potential is not None for p in parts):
        phi = np.concatenate([p.potential for p in parts])
        v = combined["velocities"]
        energy = 0.5 * np.einsum("ij,ij->i", v, v) + phi
        k = int(np.argmin(energy))
    else:
        eps2 = particle_softening_squared(snap, softening_gas, softening_dm)
        k, _, _ = lowest_energy_particle(combined["positions"], combined["velocities"], combined["masses"], eps2,
                                         theta=theta)
    species = "gas" if combined["is_gas"][k] else "dm"
    return combined["positions"][k].copy(), species, int(combined["index"][k])


def spherical_overdensity(distances, masses, threshold_density: float, min_particles: int = 32):
    """(R, M(<R), index order) where the mean enclosed density first drops below ``threshold_density``.

    Walks outwards through the particles sorted by distance (seed §3.3); starts the
    test at the ``min_particles``-th particle so that the first few (the centre
    itself at r = 0) do not decide.  Returns NaN for R and M, with a warning, if the
    density is already below the threshold there (the object never reaches it) or
    never falls below it (R beyond the outermost particle).
    """
    order = np.argsort(distances, kind="stable")
    r = distances[order]
    enclosed = np.cumsum(masses[order])
    n = r.size
    first = min(max(1, min_particles), n) - 1
    with np.errstate(divide="ignore"):
        mean_density = enclosed / (4.0 / 3.0 * math.pi * r**3)
    below = np.flatnonzero(mean_density[first:] < threshold_density)
    if below.size == 0:
        warn(f"the mean enclosed density stays above {threshold_density:.4g} Msun/kpc^3 out to the outermost "
             f"particle (r = {r[-1]:.4g} kpc): R200 is undefined (NaN)")
        return math.nan, math.nan, order
    k = first + int(below[0])
    if k == first:
        warn(f"the mean density inside the {first + 1} particles nearest the centre is already below "
             f"{threshold_density:.4g} Msun/kpc^3: the object never reaches the overdensity, R200 is undefined (NaN)")
        return math.nan, math.nan, order
    return float(r[k]), float(enclosed[k - 1]), order


def shrinking_sphere_centre(positions: np.ndarray, masses: np.ndarray, shrink: float = 0.9,
                            min_particles: int = 200) -> np.ndarray:
    """Centre of the densest region by shrinking spheres (Power et al. 2003), kpc: the centre of
    mass of all particles, then again and again of those within ``shrink`` times the last radius
    of the last centre (the first radius: the farthest particle), until fewer than
    ``min_particles`` remain.  Unlike the lowest-energy particle it is a mean over many
    particles, so it does not jump between the cores of two merging clumps."""
    x = np.asarray(positions, dtype=np.float64)
    m = np.asarray(masses, dtype=np.float64)
    centre = (m[:, None] * x).sum(axis=0) / m.sum()
    radius = float(np.sqrt(((x - centre) ** 2).sum(axis=1)).max())
    while True:
        radius *= shrink
        inside = ((x - centre) ** 2).sum(axis=1) < radius * radius
        if np.count_nonzero(inside) < min_particles:
            return centre
        centre = (m[inside, None] * x[inside]).sum(axis=0) / m[inside].sum()


def density_weighted_centre(positions: np.ndarray, densities: np.ndarray) -> np.ndarray:
    """Seed Eq. 6: x_c = sum rho_j x_j / sum rho_j (kpc)."""
    if positions.shape[0] == 0:
        return np.full(3, np.nan)
    w = np.asarray(densities, dtype=np.float64)
    return (w[:, None] * positions).sum(axis=0) / w.sum()


def find_cluster(snap, *, overdensity: float = 200.0, softening_dm: float | None = None,
                 softening_gas: float | None = None, theta: float = 0.7,
                 n_neighbours: int = DEFAULT_NEIGHBOURS, min_particles: int = 32) -> ClusterInfo:
    """Identify the cluster (seed §3.3): lowest-energy centre, R200, M200, gas fraction, Eq.-6 centre.

    R200 is where the mean density of all particles (dm + gas) about the lowest-energy
    particle first drops below ``overdensity`` times the background density at the
    snapshot's redshift; M200 is the mass inside it.  The density-weighted centre uses
    the SSPH densities (128 neighbours) of the gas inside R200.
    """
    centre, species, index = minimum_energy_centre(snap, softening_dm, softening_gas, theta)
    rho_bg = background_density(snap.redshift, snap.h, snap.omega_matter)
    combined = snap.combined()
    distances = np.sqrt(((combined["positions"] - centre) ** 2).sum(axis=1))
    r200, m200, _ = spherical_overdensity(distances, combined["masses"], overdensity * rho_bg, min_particles)
    gas_fraction = math.nan
    dw_centre = np.full(3, np.nan)
    n_inside = int(np.count_nonzero(distances < r200)) if np.isfinite(r200) else 0
    if snap.gas is None:
        warn(f"snapshot {snap.name} has no gas: gas fraction and density-weighted centre are NaN")
    elif np.isfinite(r200):
        gas_r = distances[combined["is_gas"]]
        inside = gas_r < r200
        gas_fraction = float(snap.gas.masses[inside].sum() / m200)
        if np.any(inside):
            rho = gas_density(snap, n_neighbours)
            dw_centre = density_weighted_centre(snap.gas.positions[inside], rho[inside])
        else:
            warn("no gas particle lies inside R200: the density-weighted centre is NaN")
    return ClusterInfo(
        centre_min_energy=centre,
        density_weighted_centre=dw_centre,
        r200=r200,
        m200=m200,
        gas_fraction=gas_fraction,
        background_density=rho_bg,
        centre_species=species,
        centre_index=index,
        n_inside=n_inside,
    )
