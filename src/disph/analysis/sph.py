"""Gather SPH estimates with a fixed neighbour number, for analysis only.

The seed paper's densities (Eq. 4) use the Wendland C4 kernel with 128 ± 8
neighbours (theory.md §1.4, §9.2).  Here the support radius of a point is put
half-way between its 128th and 129th nearest source (the point itself counts when
it is a source), so that exactly 128 sources lie inside: always within 128 ± 8
and deterministic.  Neighbours come from :class:`scipy.spatial.cKDTree`; the
kernel sums run in numba.

Units: positions kpc, masses Msun, densities Msun/kpc^3; temperatures K and the
seed's entropy s (Eq. 7) from :mod:`disph.thermo`.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from scipy.spatial import cKDTree

from .. import thermo
from ..kernels import WENDLAND_C4, kernel_w

DEFAULT_NEIGHBOURS = 128
_CHUNK = 32768


def query_workers() -> int:
    """Worker threads for cKDTree queries: the numba thread count (NUMBA_NUM_THREADS)."""
    return max(1, int(nb.get_num_threads()))


@nb.njit(parallel=True, cache=True, error_model="numpy")
def _kernel_gather(dist, idx, support, masses, values):
    """rho_i = sum_j m_j W(r_ij, H_i) and sum_j m_j v_j W(r_ij, H_i) for each value row v."""
    n_query, n_k = dist.shape
    n_values = values.shape[0]
    rho = np.zeros(n_query)
    sums = np.zeros((n_values, n_query))
    for i in nb.prange(n_query):
        h = support[i]
        inv_h3 = 1.0 / (h * h * h)
        acc = 0.0
        for kk in range(n_k):
            q = dist[i, kk] / h
            if q >= 1.0:
                break
            j = idx[i, kk]
            w = masses[j] * kernel_w(WENDLAND_C4, 3, q) * inv_h3
            acc += w
            for v in range(n_values):
                sums[v, i] += w * values[v, j]
        rho[i] = acc
    return rho, sums


def support_from_distances(dist: np.ndarray, n_neighbours: int) -> np.ndarray:
    """Support radius enclosing exactly ``n_neighbours`` sources, from sorted neighbour distances."""
    if dist.shape[1] > n_neighbours:
        support = 0.5 * (dist[:, n_neighbours - 1] + dist[:, n_neighbours])
    else:  # fewer sources than asked for: enclose them all
        support = dist[:, -1] * (1.0 + 1.0e-9)
    return np.maximum(support, 1.0e-8)


def gather_density(
    source_positions: np.ndarray,
    source_masses: np.ndarray,
    query_positions: np.ndarray,
    n_neighbours: int = DEFAULT_NEIGHBOURS,
    values: np.ndarray | None = None,
    tree: cKDTree | None = None,
    keep_nearest: int = 0,
):
    """Kernel-gather estimates at ``query_positions`` from the ``n_neighbours`` nearest sources.

    Returns ``(density, support, sums)``: density Msun/kpc^3, support radius H in kpc,
    and for each row of ``values`` (shape (n_values, N_sources)) the sum
    sum_j m_j v_j W(r_ij, H) (so sums / density is the kernel-weighted mean of v).
    With ``keep_nearest = k > 0`` also returns the distances and source indices of the
    k nearest sources of every query point, ``(density, support, sums, dist, idx)``.
    """
    source_positions = np.ascontiguousarray(source_positions, dtype=np.float64)
    query_positions = np.ascontiguousarray(query_positions, dtype=np.float64).reshape(-1, 3)
    masses = np.ascontiguousarray(source_masses, dtype=np.float64)
    n_source = source_positions.shape[0]
    if n_source == 0:
        raise ValueError("gather_density needs at least one source particle")
    if n_neighbours < 1:
        raise ValueError(f"n_neighbours = {n_neighbours} must be >= 1")
    if values is None:
        values = np.zeros((0, n_source))
    values = np.ascontiguousarray(np.atleast_2d(values), dtype=np.float64)
    if values.shape[1] != n_source:
        raise ValueError(f"values must have shape (n_values, {n_source}), got {values.shape}")
    if tree is None:
        tree = cKDTree(source_positions)
    k = min(n_neighbours + 1, n_source)
    n_query = query_positions.shape[0]
    density = np.empty(n_query)
    support = np.empty(n_query)
    sums = np.empty((values.shape[0], n_query))
    n_keep = min(keep_nearest, k)
    near_dist = np.empty((n_query, n_keep))
    near_idx = np.empty((n_query, n_keep), dtype=np.int64)
    for start in range(0, n_query, _CHUNK):
        stop = min(start + _CHUNK, n_query)
        dist, idx = tree.query(query_positions[start:stop], k=k, workers=query_workers())
        dist = np.ascontiguousarray(dist.reshape(stop - start, k))
        idx = np.ascontiguousarray(idx.reshape(stop - start, k)).astype(np.int64, copy=False)
        h = support_from_distances(dist, n_neighbours)
        rho, acc = _kernel_gather(dist, idx, h, masses, values)
        density[start:stop] = rho
        support[start:stop] = h
        sums[:, start:stop] = acc
        near_dist[start:stop] = dist[:, :n_keep]
        near_idx[start:stop] = idx[:, :n_keep]
    if keep_nearest > 0:
        return density, support, sums, near_dist, near_idx
    return density, support, sums


def species_tree(snap, species: str) -> cKDTree:
    """cKDTree over the positions of ``species`` ("gas" or "dm"), cached on the snapshot."""
    key = f"{species}_tree"
    if key not in snap.cache:
        part = snap.gas if species == "gas" else snap.dm
        snap.cache[key] = cKDTree(part.positions)
    return snap.cache[key]


def _compute_gas_density(snap, n_neighbours: int) -> None:
    gas = snap.gas
    tree = species_tree(snap, "gas")
    rho, support, _ = gather_density(gas.positions, gas.masses, gas.positions, n_neighbours, tree=tree)
    snap.cache["gas_density"] = rho
    snap.cache["gas_support"] = support


def gas_density(snap, n_neighbours: int = DEFAULT_NEIGHBOURS) -> np.ndarray:
    """SSPH density of every gas particle (Msun/kpc^3): the snapshot's, else computed (cached)."""
    if snap.gas is None:
        raise ValueError("the snapshot has no gas particles, so gas densities are undefined")
    if snap.gas.density is not None:
        return snap.gas.density
    if "gas_density" not in snap.cache:
        _compute_gas_density(snap, n_neighbours)
    return snap.cache["gas_density"]


def gas_support(snap, n_neighbours: int = DEFAULT_NEIGHBOURS) -> np.ndarray:
    """Support radius H (kpc) of every gas particle: the snapshot's, else from 128 neighbours (cached)."""
    if snap.gas is None:
        raise ValueError("the snapshot has no gas particles, so smoothing lengths are undefined")
    if snap.gas.smoothing_length is not None:
        return snap.gas.smoothing_length
    if "gas_support" not in snap.cache:
        _compute_gas_density(snap, n_neighbours)
    return snap.cache["gas_support"]


def gas_temperature(snap) -> np.ndarray:
    """Temperature in K of every gas particle of ``snap`` (theory.md §8.6)."""
    gas = snap.gas
    return thermo.temperature(gas.internal_energy, gas.mean_molecular_weight, snap.gamma)


def gas_entropy(snap) -> np.ndarray:
    """Seed-Eq.-7 entropy of every gas particle, with the SSPH density (computed if absent)."""
    if "gas_entropy" not in snap.cache:
        snap.cache["gas_entropy"] = thermo.entropy(gas_temperature(snap), gas_density(snap))
    return snap.cache["gas_entropy"]
