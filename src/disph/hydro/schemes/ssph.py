"""Standard SPH with grad-h terms (Springel & Hernquist 2002; theory.md §2).

No sums beyond the engine's rho and n.  Force state: the single slot
f_i P_i / rho_i^2 with the grad-h factor f_i = [1 + H_i/(D rho_i) d rho_i/d H_i]^-1.
Pair coefficients of the engine's generic equations (see :mod:`disph.hydro.schemes`):
A_ij = f_i P_i / rho_i^2, B_ij = f_j P_j / rho_j^2.
"""

from typing import NamedTuple

import numba as nb

# The getters: an ideal gas of the scheme density.
from ..eos import entropy as entropy
from ..eos import pressure as pressure
from ..eos import soundspeed as soundspeed

NAME = "ssph"
CITATION = "Springel & Hernquist (2002), MNRAS 333, 649"
ACCUMULATORS = ()
STATE = ("grad_h_pressure",)


class Params(NamedTuple):
    """``grad_h_floor``: smallest grad-h denominator used; below it f_i = 1 (theory.md §3.3 guard)."""

    grad_h_floor: float = 1.0e-4


@nb.njit(inline="always", cache=True)
def density_init():
    return ()


@nb.njit(inline="always", cache=True)
def density_pair(acc, mass_j, u_j, w, dwh, params):
    return acc


@nb.njit(inline="always", cache=True)
def density_finish(acc, local, gamma, params):
    """Returns (pressure, scheme density, (f P / rho^2,)); densities in mass/length^D."""
    rho = local.rho
    p = pressure(rho, local.u, gamma, params)
    denominator = 1.0 + local.h / (local.dim * rho) * local.drho_dh
    f = 1.0 / denominator if denominator > params[0] else 1.0
    return p, rho, (f * p / (rho * rho),)


@nb.njit(inline="always", cache=True)
def force_pair(state_i, state_j, mass_i, mass_j, u_i, u_j, gamma, params):
    return state_i[0], state_j[0]


@nb.njit(inline="always", cache=True)
def predict_state(state, density, u, density_ratio, energy_ratio, gamma, params):
    """rho and u scaled by the given ratios: f P / rho^2 ~ u / rho."""
    return (state[0] * energy_ratio / density_ratio,), pressure(density, u, gamma, params), density

