"""Density-independent SPH with grad-h terms (Saitoh & Makino 2013; Hopkins 2013
pressure–energy form, grad-h variant A of theory.md §3.3).

Energy density q_i = sum_j m_j u_j W(r_ij, H_i) (paper Eq. 5), smoothed pressure
P_i = (gamma - 1) q_i.  Force state: s0 = q_i, s1 = F_i (theory.md §3.3) with
f_ij = 1 - F_i / (m_j u_j).  Pair coefficients for the engine's generic equations:
A_ij = (gamma-1) u_i u_j f_ij / q_i,  B_ij = (gamma-1) u_i u_j f_ji / q_j.
"""

import numba as nb

NAME = "disph"
CITATION = "Saitoh & Makino (2013), ApJ 768, 44; Hopkins (2013), MNRAS 428, 2840"


@nb.njit(inline="always", cache=True)
def density_pair(a0, a1, mass_j, u_j, w, dwh):
    """a0 accumulates sum m_j u_j w (-> q H^D), a1 sum m_j u_j [D w + q w'] (-> -dq/dH H^(D+1))."""
    energy_j = mass_j * u_j
    return a0 + energy_j * w, a1 + energy_j * dwh


@nb.njit(inline="always", cache=True)
def density_finish(a0, a1, rho, number_density, drho_dh, dn_dh, mass_i, u_i, h, dim, gamma):
    """``a0``, ``a1`` arrive already scaled to q and dq/dH by the engine."""
    q = a0
    dq_dh = a1
    pressure = (gamma - 1.0) * q
    scale = h / (dim * number_density)
    denominator = 1.0 + scale * dn_dh
    big_f = scale * dq_dh / denominator if denominator > 1.0e-4 else 0.0  # theory.md §3.3 guard
    return pressure, q / u_i, q, big_f


@nb.njit(inline="always", cache=True)
def force_pair(s0_i, s1_i, s0_j, s1_j, mass_i, mass_j, u_i, u_j, gamma):
    # (gamma-1) u_i u_j f_ij / q_i with f_ij = 1 - F_i/(m_j u_j), written with one division each
    a_ij = (gamma - 1.0) * u_i * (mass_j * u_j - s1_i) / (mass_j * s0_i)
    b_ij = (gamma - 1.0) * u_j * (mass_i * u_i - s1_j) / (mass_i * s0_j)
    return a_ij, b_ij


@nb.njit(inline="always", cache=True)
def predict_state(s0, s1, density, u, density_ratio, energy_ratio, gamma):
    """State between density evaluations: q and F scale like rho u.
    Returns (s0, s1, pressure, scheme density)."""
    scale = density_ratio * energy_ratio
    q = s0 * scale
    return q, s1 * scale, (gamma - 1.0) * q, q / u
