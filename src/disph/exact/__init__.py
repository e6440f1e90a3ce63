"""Reference (exact or semi-analytic) solutions for the verification problems.

* :mod:`~disph.exact.riemann` — exact ideal-gas Riemann solver (Sod tubes, theory.md §11.1);
* :mod:`~disph.exact.sedov` — Sedov–Taylor blast wave, 2D and 3D (§11.2);
* :mod:`~disph.exact.kelvin_helmholtz` — linear KH growth rate of the McNally profile (§11.3);
* :mod:`~disph.exact.evrard1d` — 1D Lagrangian reference run of the Evrard collapse (§11.6).

All are dimensionless and depend on numpy/scipy (numba for the Evrard code) only.
"""

from .evrard1d import EvrardProfile, EvrardReference, evrard_reference
from .kelvin_helmholtz import KelvinHelmholtzMode, McNallyParameters, kh_growth_rate, mcnally_profile
from .riemann import GasState, StarState, sample_riemann, solve_riemann
from .sedov import SedovSolution, sedov_profile, sedov_shock_radius, sedov_solution, sedov_xi0

__all__ = [
    "EvrardProfile",
    "EvrardReference",
    "GasState",
    "KelvinHelmholtzMode",
    "McNallyParameters",
    "SedovSolution",
    "StarState",
    "evrard_reference",
    "kh_growth_rate",
    "mcnally_profile",
    "sample_riemann",
    "sedov_profile",
    "sedov_shock_radius",
    "sedov_solution",
    "sedov_xi0",
    "solve_riemann",
]
