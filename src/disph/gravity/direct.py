"""Direct O(N * N_targets) summation with the symmetrised Plummer potential: the reference
against which the tree is tested (theory.md §6.1).

    phi_i = -G sum_{j != i} m_j / sqrt(r_ij^2 + eps_i^2 + eps_j^2)
    a_i   = -G sum_{j != i} m_j r_ij / (r_ij^2 + eps_i^2 + eps_j^2)^(3/2)

Units: any consistent set; G is a parameter.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ._checks import (
    active_indices,
    check_finite_output,
    check_masses,
    check_positions,
    check_scalar,
    check_softening,
)


@nb.njit(cache=True, fastmath=True, error_model="numpy")
def _direct_range(xi, yi, zi, e2i, j0, j1, x, y, z, m, e2):
    ax = 0.0
    ay = 0.0
    az = 0.0
    phi = 0.0
    for j in range(j0, j1):
        dx = xi - x[j]
        dy = yi - y[j]
        dz = zi - z[j]
        r2 = dx * dx + dy * dy + dz * dz + (e2i + e2[j])
        rinv = 1.0 / np.sqrt(r2)
        mr = m[j] * rinv
        mr3 = mr * rinv * rinv
        ax -= mr3 * dx
        ay -= mr3 * dy
        az -= mr3 * dz
        phi -= mr
    return ax, ay, az, phi


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _direct_sum(targets, x, y, z, m, e2, G, acc, pot):
    n = x.size
    for k in nb.prange(targets.size):
        i = targets[k]
        # Two ranges so that the self term j == i is skipped exactly and the loops stay branch-free.
        ax0, ay0, az0, p0 = _direct_range(x[i], y[i], z[i], e2[i], 0, i, x, y, z, m, e2)
        ax1, ay1, az1, p1 = _direct_range(x[i], y[i], z[i], e2[i], i + 1, n, x, y, z, m, e2)
        acc[k, 0] = G * (ax0 + ax1)
        acc[k, 1] = G * (ay0 + ay1)
        acc[k, 2] = G * (az0 + az1)
        pot[k] = G * (p0 + p1)


def direct_accelerations(positions, masses, softening, G: float = 1.0, targets=None):
    """Accelerations and potentials by direct summation over all particle pairs.

    Parameters
    ----------
    positions : (N, 3) array, length units.
    masses : (N,) array, mass units (>= 0).
    softening : scalar or (N,) array of Plummer softenings eps_i (> 0), length units; the pair
        softening is eps_i^2 + eps_j^2 (symmetrised Plummer, theory.md §6.1).
    G : gravitational constant in the same units.
    targets : None (all particles), an index array or an (N,) bool mask of the particles whose
        acceleration is wanted.

    Returns
    -------
    acc : (N_t, 3) accelerations [length / time^2], aligned with ``targets``.
    pot : (N_t,) potentials [length^2 / time^2], excluding the self term.
    """
    positions = check_positions(positions)
    n = positions.shape[0]
    masses = check_masses(masses, n)
    softening = check_softening(softening, n)
    G = check_scalar("G", G)
    idx = active_indices(targets, n)
    if idx is None:
        idx = np.arange(n, dtype=np.int64)
    x = np.ascontiguousarray(positions[:, 0])
    y = np.ascontiguousarray(positions[:, 1])
    z = np.ascontiguousarray(positions[:, 2])
    acc = np.empty((idx.size, 3))
    pot = np.empty(idx.size)
    _direct_sum(idx, x, y, z, masses, softening * softening, G, acc, pot)
    check_finite_output("acceleration", acc, idx)
    check_finite_output("potential", pot, idx)
    return acc, pot


def potential_energy(masses, potential) -> float:
    """Total potential energy E_pot = 1/2 sum_i m_i phi_i [mass length^2 / time^2] (theory.md §6.1),
    from per-particle potentials that exclude the self term."""
    masses = np.asarray(masses, dtype=np.float64)
    potential = np.asarray(potential, dtype=np.float64)
    if masses.shape != potential.shape:
        raise ValueError(f"masses {masses.shape} and potential {potential.shape} must have the same shape")
    return 0.5 * float(np.dot(masses, potential))
