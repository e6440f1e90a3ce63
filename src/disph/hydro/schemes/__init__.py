"""Registry of hydro schemes.

A scheme is a module with ``NAME``, ``CITATION`` and three inlined numba
functions (no loops over particles):

* ``density_pair(a0, a1, mass_j, u_j, w, dwh) -> (a0, a1)``: extra sums of the
  density loop (w = C_D w(q), dwh = C_D [D w + q w'], both without H powers);
* ``density_finish(a0, a1, rho, n, drho_dh, dn_dh, mass_i, u_i, h, dim, gamma)
  -> (pressure, scheme_density, s0, s1)``: per-particle force state;
* ``predict_state(s0, s1, density, u, density_ratio, energy_ratio, gamma)
  -> (s0, s1, pressure, scheme_density)``: the state of a particle between its own
  density evaluations (used for inactive neighbours under block time steps);
* ``force_pair(s0_i, s1_i, s0_j, s1_j, mass_i, mass_j, u_i, u_j, gamma) -> (A_ij, B_ij)``:
  coefficients of the generic equations
  dv_i/dt = -sum_j m_j [A_ij grad_i W(H_i) + B_ij grad_i W(H_j)] + AV,
  du_i/dt =  sum_j m_j A_ij v_ij . grad_i W(H_i) + AV + AC.

Numba cannot cache a loop that receives functions, so the engine is specialised
by an integer scheme id and calls the dispatchers below, which the compiler folds
to the chosen scheme's functions.  Adding a scheme means one module and one
branch per dispatcher here.
"""

import numba as nb

from . import disph, ssph

SSPH = 0
DISPH = 1
SCHEMES = {ssph.NAME: (SSPH, ssph), disph.NAME: (DISPH, disph)}


def names() -> list[str]:
    """Registered scheme names, sorted (the choices of the parameter files and the CLI)."""
    return sorted(SCHEMES)


def get(name: str):
    """The scheme module registered as ``name``; ValueError naming the choices otherwise."""
    return _entry(name)[1]


def _entry(name: str) -> tuple:
    try:
        return SCHEMES[name]
    except KeyError:
        raise ValueError(f"unknown hydro scheme {name!r}; choose one of {names()}") from None


def scheme_id(name: str) -> int:
    """Integer id of a scheme name; raises ValueError for unknown names."""
    return _entry(name)[0]


@nb.njit(inline="always", cache=True)
def density_pair(sid, a0, a1, mass_j, u_j, w, dwh):
    if sid == DISPH:
        return disph.density_pair(a0, a1, mass_j, u_j, w, dwh)
    return ssph.density_pair(a0, a1, mass_j, u_j, w, dwh)


@nb.njit(inline="always", cache=True)
def density_finish(sid, a0, a1, rho, n, drho_dh, dn_dh, mass_i, u_i, h, dim, gamma):
    if sid == DISPH:
        return disph.density_finish(a0, a1, rho, n, drho_dh, dn_dh, mass_i, u_i, h, dim, gamma)
    return ssph.density_finish(a0, a1, rho, n, drho_dh, dn_dh, mass_i, u_i, h, dim, gamma)


@nb.njit(inline="always", cache=True)
def force_pair(sid, s0_i, s1_i, s0_j, s1_j, mass_i, mass_j, u_i, u_j, gamma):
    if sid == DISPH:
        return disph.force_pair(s0_i, s1_i, s0_j, s1_j, mass_i, mass_j, u_i, u_j, gamma)
    return ssph.force_pair(s0_i, s1_i, s0_j, s1_j, mass_i, mass_j, u_i, u_j, gamma)


@nb.njit(inline="always", cache=True)
def predict_state(sid, s0, s1, density, u, density_ratio, energy_ratio, gamma):
    if sid == DISPH:
        return disph.predict_state(s0, s1, density, u, density_ratio, energy_ratio, gamma)
    return ssph.predict_state(s0, s1, density, u, density_ratio, energy_ratio, gamma)
