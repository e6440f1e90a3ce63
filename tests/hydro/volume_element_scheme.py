"""A test-only third scheme: SPH with a general volume element (Hopkins 2013, §2).

Particle i carries the weight x_i = m_i^k (``Params.mass_exponent`` k) and the smoothed
y_i = sum_j x_j W(r_ij, H_i); its volume is x_i / y_i, its density rho_i = m_i y_i / x_i and
P_i = (gamma - 1) rho_i u_i.  k = 1 is SSPH (with the number-density grad-h term of
theory.md §3.3 A), k = 0 the number-density formulation, x = m u would be DISPH.  With
f_ij = 1 - F_i / x_j and F_i = (H_i / (D n_i)) dy_i/dH_i / [1 + (H_i / (D n_i)) dn_i/dH_i],
dv_i/dt = -sum_j x_i x_j / m_i [P_i / y_i^2 f_ij grad W(H_i) + P_j / y_j^2 f_ji grad W(H_j)],
which in the engine's generic form is
A_ij = (gamma - 1) u_i m_i (x_j - F_i) / (m_j x_i rho_i),  B_ij = the same with i <-> j.

It joins the engine through the contract alone (:mod:`disph.hydro.schemes`): two
accumulators, a three-slot force state (x_i, rho_i, F_i), one parameter.
"""

from typing import NamedTuple

import numba as nb

from disph.hydro.eos import entropy as entropy
from disph.hydro.eos import pressure as pressure
from disph.hydro.eos import soundspeed as soundspeed
from disph.hydro.schemes.disph import density_init as density_init  # two zero sums, as DISPH's

NAME = "volume_element_sph"
CITATION = "Hopkins (2013), MNRAS 428, 2840"
ACCUMULATORS = ("weight_sum", "weight_sum_dh")
STATE = ("weight", "density", "grad_h_term")


class Params(NamedTuple):
    """``mass_exponent``: k in x_i = m_i^k; ``grad_h_floor``: the theory.md §3.3 guard."""

    mass_exponent: float = 0.0
    grad_h_floor: float = 1.0e-4


@nb.njit(inline="always", cache=True)
def density_pair(acc, mass_j, u_j, w, dwh, params):
    x_j = mass_j ** params[0]
    return acc[0] + x_j * w, acc[1] + x_j * dwh


@nb.njit(inline="always", cache=True)
def density_finish(acc, local, gamma, params):
    y = acc[0] * local.h_inv_d
    dy_dh = -acc[1] * local.h_inv_d1
    x_i = local.mass ** params[0]
    rho = local.mass * y / x_i
    scale = local.h / (local.dim * local.number_density)
    denominator = 1.0 + scale * local.dn_dh
    big_f = scale * dy_dh / denominator if denominator > params[1] else 0.0
    return pressure(rho, local.u, gamma, params), rho, (x_i, rho, big_f)


@nb.njit(inline="always", cache=True)
def force_pair(state_i, state_j, mass_i, mass_j, u_i, u_j, gamma, params):
    a_ij = (gamma - 1.0) * u_i * mass_i * (state_j[0] - state_i[2]) / (mass_j * state_i[0] * state_i[1])
    b_ij = (gamma - 1.0) * u_j * mass_j * (state_i[0] - state_j[2]) / (mass_i * state_j[0] * state_j[1])
    return a_ij, b_ij


@nb.njit(inline="always", cache=True)
def predict_state(state, density, u, density_ratio, energy_ratio, gamma, params):
    """x is fixed, rho follows the density ratio, F is invariant under homologous scaling."""
    rho = state[1] * density_ratio
    return (state[0], rho, state[2]), pressure(rho, u, gamma, params), rho
