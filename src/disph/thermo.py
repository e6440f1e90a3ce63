"""Gas thermodynamics shared by initial conditions, the run drivers and the analysis (theory.md §0, §8.6).

* ideal gas: P = (gamma - 1) rho u, c = sqrt(gamma (gamma - 1) u) (the numba sound speed
  used inside the hydro loops is :func:`disph.hydro.eos.soundspeed`);
* temperature T = (gamma - 1) mu m_p u / k_B and its inverse;
* the seed paper's entropy (its Eq. 7, the convention of Frenk et al. 1999),
  s = ln(T[K] / rho[Msun Mpc^-3]^(2/3)).

Units: with the default ``units=ASTRO_UNITS`` u is in (km/s)^2 and densities in
Msun/kpc^3.  ``units=None`` selects the reduced temperature of the dimensionless test
problems, T = (gamma - 1) mu u in units with k_B / m_p = 1 (theory.md §11.8).
"""

from __future__ import annotations

import numpy as np

from .constants import (
    BOLTZMANN_CGS,
    DEFAULT_GAMMA,
    DEFAULT_MEAN_MOLECULAR_WEIGHT,
    KPC3_PER_MPC3,
    PROTON_MASS_CGS,
)
from .units import ASTRO_UNITS, UnitSystem


def kelvin_per_specific_energy(mean_molecular_weight: float = DEFAULT_MEAN_MOLECULAR_WEIGHT,
                               gamma: float = DEFAULT_GAMMA, units: UnitSystem | None = ASTRO_UNITS) -> float:
    """Factor k with T = k u: (gamma - 1) mu m_p u_unit / k_B (47.65 K per (km/s)^2 for the default mu).

    ``units=None``: k_B / m_p = 1, so k = (gamma - 1) mu.
    """
    mu = float(mean_molecular_weight)
    if not (mu > 0.0):
        raise ValueError(f"mean_molecular_weight = {mean_molecular_weight!r} must be > 0")
    if units is None:
        return (gamma - 1.0) * mu
    return (gamma - 1.0) * mu * PROTON_MASS_CGS * units.specific_energy_cgs / BOLTZMANN_CGS


def temperature(internal_energy, mean_molecular_weight=DEFAULT_MEAN_MOLECULAR_WEIGHT,
                gamma: float = DEFAULT_GAMMA, units: UnitSystem | None = ASTRO_UNITS) -> np.ndarray:
    """T = (gamma - 1) mu m_p u / k_B in K; ``mean_molecular_weight`` is a scalar or one value per particle."""
    mu = np.asarray(mean_molecular_weight, dtype=np.float64)
    if np.any(~(mu > 0.0)):
        raise ValueError("mean_molecular_weight must be > 0 for every particle")
    return kelvin_per_specific_energy(1.0, gamma, units) * mu * np.asarray(internal_energy, dtype=np.float64)


def internal_energy(temperature_kelvin, mean_molecular_weight=DEFAULT_MEAN_MOLECULAR_WEIGHT,
                    gamma: float = DEFAULT_GAMMA, units: UnitSystem | None = ASTRO_UNITS) -> np.ndarray:
    """Specific internal energy u = k_B T / ((gamma - 1) mu m_p) in internal units (inverse of :func:`temperature`)."""
    mu = np.asarray(mean_molecular_weight, dtype=np.float64)
    if np.any(~(mu > 0.0)):
        raise ValueError("mean_molecular_weight must be > 0 for every particle")
    return np.asarray(temperature_kelvin, dtype=np.float64) / (kelvin_per_specific_energy(1.0, gamma, units) * mu)


def entropy(temperature_kelvin, density_msun_per_kpc3) -> np.ndarray:
    """Seed Eq. 7: s = ln(T[K] / rho[Msun Mpc^-3]^(2/3)), with rho given in Msun/kpc^3.

    Zero temperatures give -inf (reported, never silently clipped).
    """
    t = np.asarray(temperature_kelvin, dtype=np.float64)
    rho = np.asarray(density_msun_per_kpc3, dtype=np.float64) * KPC3_PER_MPC3
    with np.errstate(divide="ignore"):
        return np.log(t) - (2.0 / 3.0) * np.log(rho)


def entropy_from_internal_energy(internal_energy_kms2, density_msun_per_kpc3,
                                 mean_molecular_weight=DEFAULT_MEAN_MOLECULAR_WEIGHT,
                                 gamma: float = DEFAULT_GAMMA) -> np.ndarray:
    """Seed Eq. 7 entropy from u in (km/s)^2 and rho in Msun/kpc^3."""
    return entropy(temperature(internal_energy_kms2, mean_molecular_weight, gamma), density_msun_per_kpc3)


def internal_energy_from_entropy(entropy_s, density_msun_per_kpc3,
                                 mean_molecular_weight=DEFAULT_MEAN_MOLECULAR_WEIGHT,
                                 gamma: float = DEFAULT_GAMMA) -> np.ndarray:
    """Inverse of :func:`entropy_from_internal_energy`: u in (km/s)^2 for a given s and rho."""
    rho_mpc = np.asarray(density_msun_per_kpc3, dtype=np.float64) * KPC3_PER_MPC3
    return internal_energy(np.exp(np.asarray(entropy_s, dtype=np.float64)) * rho_mpc ** (2.0 / 3.0),
                           mean_molecular_weight, gamma)
