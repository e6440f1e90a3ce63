"""Radial profiles, the entropy core (seed Appendix C) and radial entropy distributions.

Radii are distances R_d from a given centre (normally the density-weighted centre,
seed Eq. 6) in kpc; densities Msun/kpc^3; temperatures K; entropy s of seed Eq. 7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .halo import warn
from .sph import gas_density, gas_entropy, gas_temperature

DEFAULT_RADIAL_BINS = np.logspace(1.0, 4.0, 16)
"""15 logarithmic bins from 0.01 to 10 Mpc, in kpc (seed Appendix C footnote)."""

ENTROPY_WINDOW = 0.5
"""Half-width of the entropy band around the mean profile used by Eq. C1."""


def _bins(bins) -> np.ndarray:
    edges = DEFAULT_RADIAL_BINS if bins is None else np.asarray(bins, dtype=np.float64)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0) or edges[0] < 0:
        raise ValueError(f"bins must be increasing non-negative radii (kpc) with at least two edges, got {edges!r}")
    return edges


def _distances(positions: np.ndarray, centre) -> np.ndarray:
    centre = np.asarray(centre, dtype=np.float64)
    if centre.shape != (3,) or not np.all(np.isfinite(centre)):
        raise ValueError(f"centre must be three finite coordinates in kpc, got {centre!r}")
    return np.sqrt(((positions - centre) ** 2).sum(axis=1))


def _binned(index, n_bins, weights):
    return np.bincount(index, weights=weights, minlength=n_bins + 2)[1:-1]


@dataclass(frozen=True)
class Profiles:
    """Radial profiles in ``n`` bins (all arrays of length n; NaN where a bin is empty).

    bin_edges (n+1) and radius (geometric bin centres) in kpc;
    dm_density, gas_density: shell mass / shell volume, Msun/kpc^3;
    gas_density_mean: particle-averaged SSPH density;
    temperature_mass_weighted, temperature_mean: K;
    entropy_mean: particle-averaged s (the seed's profile), entropy_mass_weighted;
    entropy_shell: ln(T_mw / rho_shell^(2/3)) from the shell averages;
    n_gas, n_dm: particles per bin.
    """

    bin_edges: np.ndarray
    radius: np.ndarray
    dm_density: np.ndarray
    gas_density: np.ndarray
    gas_density_mean: np.ndarray
    temperature_mass_weighted: np.ndarray
    temperature_mean: np.ndarray
    entropy_mean: np.ndarray
    entropy_mass_weighted: np.ndarray
    entropy_shell: np.ndarray
    n_gas: np.ndarray
    n_dm: np.ndarray

    def as_dict(self) -> dict:
        """Plain lists, for JSON."""
        return {k: np.asarray(v).tolist() for k, v in self.__dict__.items()}


def radial_profiles(snap, centre, bins=None) -> Profiles:
    """DM and gas density, temperature and entropy profiles about ``centre`` (kpc).

    Default bins: 15 logarithmic bins from 10 to 10^4 kpc.  Empty bins and a snapshot
    without gas give NaN entries with a warning.
    """
    edges = _bins(bins)
    n = edges.size - 1
    volume = 4.0 / 3.0 * math.pi * np.diff(edges**3)
    radius = np.sqrt(edges[:-1] * edges[1:]) if edges[0] > 0 else 0.5 * (edges[:-1] + edges[1:])
    nan = np.full(n, np.nan)
    empty = []

    def per_bin(positions):
        index = np.digitize(_distances(positions, centre), edges)
        return index, np.bincount(index, minlength=n + 2)[1:-1]

    if snap.dm is not None:
        idx_dm, n_dm = per_bin(snap.dm.positions)
        dm_density = _binned(idx_dm, n, snap.dm.masses) / volume
        dm_density[n_dm == 0] = np.nan
        if np.any(n_dm == 0):
            empty.append(f"dm bins {np.flatnonzero(n_dm == 0).tolist()}")
    else:
        n_dm = np.zeros(n, dtype=np.int64)
        dm_density = nan.copy()
        warn("snapshot has no dark matter: the DM density profile is NaN")

    if snap.gas is not None:
        idx, n_gas = per_bin(snap.gas.positions)
        m = snap.gas.masses
        t = gas_temperature(snap)
        s = gas_entropy(snap)
        rho = gas_density(snap)
        mass = _binned(idx, n, m)
        with np.errstate(invalid="ignore", divide="ignore"):
            gas_density_shell = mass / volume
            gas_density_mean = _binned(idx, n, rho) / n_gas
            t_mw = _binned(idx, n, m * t) / mass
            t_mean = _binned(idx, n, t) / n_gas
            s_mean = _binned(idx, n, s) / n_gas
            s_mw = _binned(idx, n, m * s) / mass
            s_shell = np.log(t_mw) - (2.0 / 3.0) * np.log(gas_density_shell * 1.0e9)
        for arr in (gas_density_shell, gas_density_mean, t_mw, t_mean, s_mean, s_mw, s_shell):
            arr[n_gas == 0] = np.nan
        if np.any(n_gas == 0):
            empty.append(f"gas bins {np.flatnonzero(n_gas == 0).tolist()}")
    else:
        n_gas = np.zeros(n, dtype=np.int64)
        gas_density_shell = gas_density_mean = t_mw = t_mean = s_mean = s_mw = s_shell = nan
        warn("snapshot has no gas: gas density, temperature and entropy profiles are NaN")
    if empty:
        warn("empty radial bins (values set to NaN): " + "; ".join(empty))
    return Profiles(
        bin_edges=edges,
        radius=radius,
        dm_density=dm_density,
        gas_density=gas_density_shell,
        gas_density_mean=gas_density_mean,
        temperature_mass_weighted=t_mw,
        temperature_mean=t_mean,
        entropy_mean=s_mean,
        entropy_mass_weighted=s_mw,
        entropy_shell=s_shell,
        n_gas=n_gas,
        n_dm=n_dm,
    )


class EntropyCore(NamedTuple):
    """Entropy-core radius (kpc, seed Eq. C1) and mean entropy of the gas inside it."""

    core_radius: float
    core_entropy: float


def mean_entropy_profile(radii, entropies, bins=None):
    """Seed Appendix C: the arithmetic-mean entropy per bin and its interpolant s̄(R_d).

    Returns a function of radius: linear interpolation in log R between the
    geometric centres of the non-empty bins, constant beyond the first and last
    (so R_d < 10 kpc takes the value at 10 kpc, as in the seed).
    """
    edges = _bins(bins)
    n = edges.size - 1
    index = np.digitize(radii, edges)
    counts = np.bincount(index, minlength=n + 2)[1:-1]
    sums = np.bincount(index, weights=entropies, minlength=n + 2)[1:-1]
    filled = counts > 0
    if not np.any(filled):
        raise ValueError("no gas particle falls inside the radial bins of the entropy profile")
    centres = np.log(np.sqrt(np.maximum(edges[:-1], 1e-30) * edges[1:]))[filled]
    means = sums[filled] / counts[filled]

    def profile(r):
        return np.interp(np.log(np.maximum(np.asarray(r, dtype=np.float64), 1e-30)), centres, means)

    return profile


def entropy_core_from_arrays(radii: np.ndarray, entropies: np.ndarray, r200: float, bins=None,
                             window: float = ENTROPY_WINDOW) -> EntropyCore:
    """Seed Eq. C1 on plain arrays (radii kpc, entropies s); see :func:`entropy_core`."""
    radii = np.asarray(radii, dtype=np.float64)
    entropies = np.asarray(entropies, dtype=np.float64)
    if not np.isfinite(r200) or r200 <= 0:
        warn(f"R200 = {r200!r} is undefined: entropy core radius and core entropy are NaN")
        return EntropyCore(math.nan, math.nan)
    finite = np.isfinite(entropies)
    if not np.all(finite):
        warn(f"{np.count_nonzero(~finite)} gas particles have non-finite entropy (u = 0?) and are ignored")
        radii, entropies = radii[finite], entropies[finite]
    if radii.size == 0:
        warn("no gas particles: entropy core radius and core entropy are NaN")
        return EntropyCore(math.nan, math.nan)
    s_bar = mean_entropy_profile(radii, entropies, bins)
    selected = (np.abs(entropies - s_bar(radii)) <= window) & (radii < r200)
    if not np.any(selected):
        warn("no gas particle inside R200 lies within ±0.5 of the mean entropy profile: core radius is NaN")
        return EntropyCore(math.nan, math.nan)
    s_k = entropies[selected]
    # exp(-4 s) overflows for s ~ -200; shifting by the minimum cancels in the ratio
    weight = np.exp(-4.0 * (s_k - s_k.min()))
    core_radius = float(np.sum(weight * radii[selected]) / np.sum(weight))
    inside = radii < core_radius
    if not np.any(inside):
        warn(f"no gas particle lies inside the core radius {core_radius:.4g} kpc: core entropy is NaN")
        return EntropyCore(core_radius, math.nan)
    return EntropyCore(core_radius, float(np.mean(entropies[inside])))


def entropy_core(snap, centre, r200: float, bins=None) -> EntropyCore:
    """Entropy-core radius and mean core entropy (seed Appendix C, Eq. C1; theory.md §9.3).

    1. mean entropy profile s̄(R_d) in 15 log bins (10 kpc – 10 Mpc) about ``centre``;
    2. keep gas with |s - s̄(R_d)| <= 0.5 and R_d < R200 (rejects cold clumps);
    3. R_core = sum exp(-4 s_k) R_d,k / sum exp(-4 s_k);
    4. core entropy: mean s of all gas particles with R_d < R_core.
    """
    if snap.gas is None:
        warn("snapshot has no gas: entropy core radius and core entropy are NaN")
        return EntropyCore(math.nan, math.nan)
    radii = _distances(snap.gas.positions, centre)
    return entropy_core_from_arrays(radii, gas_entropy(snap), r200, bins)


@dataclass(frozen=True)
class EntropyDistribution:
    """2D histogram of gas particles in (log10 R_d, s), as a fraction of all counted particles.

    fraction: (n_r, n_s); radius_edges (kpc); entropy_edges.
    """

    fraction: np.ndarray
    radius_edges: np.ndarray
    entropy_edges: np.ndarray


def entropy_distribution(snap, centre, radius_edges=None, entropy_edges=None) -> EntropyDistribution:
    """Radial entropy distribution (seed Fig. 12): particle fraction per (R_d, s) cell."""
    r_edges = np.logspace(1.0, 4.0, 61) if radius_edges is None else np.asarray(radius_edges, dtype=np.float64)
    s_edges = np.linspace(-10.0, 0.0, 101) if entropy_edges is None else np.asarray(entropy_edges, dtype=np.float64)
    if snap.gas is None:
        warn("snapshot has no gas: the radial entropy distribution is NaN")
        return EntropyDistribution(np.full((r_edges.size - 1, s_edges.size - 1), np.nan), r_edges, s_edges)
    radii = _distances(snap.gas.positions, centre)
    s = gas_entropy(snap)
    counts, _, _ = np.histogram2d(radii, s, bins=(r_edges, s_edges))
    total = counts.sum()
    if total == 0:
        warn("no gas particle falls inside the (R_d, s) ranges of the entropy distribution")
        return EntropyDistribution(np.full(counts.shape, np.nan), r_edges, s_edges)
    return EntropyDistribution(counts / total, r_edges, s_edges)
