"""Density-independent SPH with grad-h terms (Saitoh & Makino 2013; Hopkins 2013
pressure–energy form, grad-h variant A of theory.md §3.3).

Accumulates the energy density q_i = sum_j m_j u_j W(r_ij, H_i) (paper Eq. 5) and its
H derivative beside the engine's rho and n; smoothed pressure P_i = (gamma - 1) q_i,
scheme density q_i / u_i.  Force state: q_i and F_i (theory.md §3.3) with
f_ij = 1 - F_i / (m_j u_j).  Pair coefficients of the engine's generic equations:
A_ij = (gamma-1) u_i u_j f_ij / q_i,  B_ij = (gamma-1) u_i u_j f_ji / q_j.
"""

from typing import NamedTuple

import numba as nb

# The getters: an ideal gas of the scheme density.
from ..eos import entropy as entropy
from ..eos import pressure as pressure
from ..eos import soundspeed as soundspeed

NAME = "disph"
CITATION = "Saitoh & Makino (2013), ApJ 768, 44; Hopkins (2013), MNRAS 428, 2840"
ACCUMULATORS = ("energy_sum", "energy_sum_dh")
STATE = ("energy_density", "grad_h_term")


class Params(NamedTuple):
    """``grad_h_floor``: smallest grad-h denominator used; below it F_i = 0 (theory.md §3.3 guard)."""

    grad_h_floor: float = 1.0e-4


@nb.njit(inline="always", cache=True)
def density_init():
    return 0.0, 0.0


@nb.njit(inline="always", cache=True)
def density_pair(acc, mass_j, u_j, w, dwh, params):
    """sum m_j u_j w (-> q H^D) and sum m_j u_j [D w + q w'] (-> -dq/dH H^(D+1))."""
    energy_j = mass_j * u_j
    return acc[0] + energy_j * w, acc[1] + energy_j * dwh


@nb.njit(inline="always", cache=True)
def density_finish(acc, local, gamma, params):
    q = acc[0] * local.h_inv_d
    dq_dh = -acc[1] * local.h_inv_d1
    p = (gamma - 1.0) * q
    scale = local.h / (local.dim * local.number_density)
    denominator = 1.0 + scale * local.dn_dh
    big_f = scale * dq_dh / denominator if denominator > params[0] else 0.0
    return p, q / local.u, (q, big_f)


@nb.njit(inline="always", cache=True)
def force_pair(state_i, state_j, mass_i, mass_j, u_i, u_j, gamma, params):
    # (gamma-1) u_i u_j f_ij / q_i with f_ij = 1 - F_i/(m_j u_j), written with one division each
    a_ij = (gamma - 1.0) * u_i * (mass_j * u_j - state_i[1]) / (mass_j * state_i[0])
    b_ij = (gamma - 1.0) * u_j * (mass_i * u_i - state_j[1]) / (mass_i * state_j[0])
    return a_ij, b_ij


@nb.njit(inline="always", cache=True)
def predict_state(state, density, u, density_ratio, energy_ratio, gamma, params):
    """q and F scale like rho u."""
    scale = density_ratio * energy_ratio
    q = state[0] * scale
    return (q, state[1] * scale), (gamma - 1.0) * q, q / u

