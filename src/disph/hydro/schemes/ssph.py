"""Standard SPH with grad-h terms (Springel & Hernquist 2002; theory.md §2).

Per-particle force state: s0 = f_i P_i / rho_i^2, with the grad-h factor
f_i = [1 + H_i/(D rho_i) d rho_i/d H_i]^-1.  Pair coefficients for the engine's
generic momentum/energy equations (see :mod:`disph.hydro.engine`):
A_ij = s0_i, B_ij = s0_j.
"""

import numba as nb

NAME = "ssph"
CITATION = "Springel & Hernquist (2002), MNRAS 333, 649"


@nb.njit(inline="always", cache=True)
def density_pair(a0, a1, mass_j, u_j, w, dwh):
    """SSPH needs no accumulators beyond the engine's rho, n and their H derivatives."""
    return a0, a1


@nb.njit(inline="always", cache=True)
def density_finish(a0, a1, rho, number_density, drho_dh, dn_dh, mass_i, u_i, h, dim, gamma):
    """Returns (pressure, scheme density, s0, s1); densities in mass/length^D."""
    pressure = (gamma - 1.0) * rho * u_i
    denominator = 1.0 + h / (dim * rho) * drho_dh
    f = 1.0 / denominator if denominator > 1.0e-4 else 1.0  # guard as theory.md §3.3
    return pressure, rho, f * pressure / (rho * rho), 0.0


@nb.njit(inline="always", cache=True)
def force_pair(s0_i, s1_i, s0_j, s1_j, mass_i, mass_j, u_i, u_j, gamma):
    return s0_i, s0_j


@nb.njit(inline="always", cache=True)
def predict_state(s0, s1, density, u, density_ratio, energy_ratio, gamma):
    """State of a particle between its density evaluations: rho and u scaled by the given
    ratios (P/rho^2 ~ u/rho).  Returns (s0, s1, pressure, scheme density)."""
    return s0 * energy_ratio / density_ratio, s1, (gamma - 1.0) * density * u, density
