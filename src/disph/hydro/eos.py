"""Ideal-gas equation of state inside the hydro loops (theory.md §0, §8.6).

P = (gamma - 1) rho u,  c = sqrt(gamma (gamma - 1) u).  Temperatures and the seed's
entropy are computed outside the loops, in :mod:`disph.thermo`.
"""

from __future__ import annotations

import math

import numba as nb


@nb.njit(inline="always", cache=True)
def sound_speed(gamma, u):
    """Adiabatic sound speed sqrt(gamma (gamma-1) u) (same units as sqrt(u))."""
    return math.sqrt(gamma * (gamma - 1.0) * u)
