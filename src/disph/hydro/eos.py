"""Ideal-gas equation of state (theory.md §0, §8.6): the thermodynamic getters that both
shipped schemes use (:mod:`disph.hydro.schemes`).

P = (gamma - 1) rho u,  c = sqrt(gamma (gamma - 1) u),  A = P / rho^gamma, with rho the
scheme's density.  Signature ``(density_scheme, u, gamma, params)`` of the scheme contract;
arithmetic and NumPy ufuncs only, so each serves one particle inside the loops and whole
arrays outside them.  Temperatures and the seed's entropy are computed outside the loops,
in :mod:`disph.thermo`.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(inline="always", cache=True)
def pressure(density_scheme, u, gamma, params):
    """P = (gamma - 1) rho u (density x specific energy)."""
    return (gamma - 1.0) * density_scheme * u


@nb.njit(inline="always", cache=True)
def soundspeed(density_scheme, u, gamma, params):
    """Adiabatic sound speed sqrt(gamma (gamma - 1) u) (same units as sqrt(u))."""
    return np.sqrt(gamma * (gamma - 1.0) * u)


@nb.njit(inline="always", cache=True)
def entropy(density_scheme, u, gamma, params):
    """Entropy function A = P / rho^gamma = (gamma - 1) u / rho^(gamma - 1)."""
    return (gamma - 1.0) * u / density_scheme ** (gamma - 1.0)
