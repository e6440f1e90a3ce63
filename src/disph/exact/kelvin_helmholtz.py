"""Linear growth rate of the Kelvin–Helmholtz instability for smooth shear layers.

Set-up of McNally, Lyra & Passy (2012) (theory.md §11.3): a periodic unit box,
uniform pressure :math:`P_0 = 2.5`, :math:`\\gamma = 5/3`, and the smoothed
density / velocity profile :func:`mcnally_profile` with two shear layers of
width :math:`L = 0.025` at :math:`y = 1/4` and :math:`y = 3/4`.

For perturbations :math:`\\propto e^{i(kx - \\omega t)}` of an inviscid,
compressible, isobaric shear flow :math:`U(y)`, :math:`\\rho(y)`, the pressure
eigenfunction obeys the compressible Rayleigh equation (e.g. Blumen 1970;
Drazin & Reid 1981)

.. math::

    p'' - \\left(\\frac{2\\Omega'}{\\Omega} + \\frac{\\rho'}{\\rho}\\right) p'
        - \\left(k^2 - \\frac{\\Omega^2}{c_s^2}\\right) p = 0,
    \\qquad \\Omega = \\omega - k U(y), \\quad c_s^2 = \\gamma P_0/\\rho(y).

(Derivation: linearised continuity + adiabatic energy give
:math:`-i\\Omega p = -\\rho c_s^2 (i k u + v')`; the momentum equations give
:math:`v = -i p'/(\\rho\\Omega)` and :math:`u = k p/(\\rho\\Omega) + i U' v/\\Omega`.)
The incompressible limit is :math:`c_s \\to \\infty`.  The growth rate is
:math:`\\sigma = \\mathrm{Im}\\,\\omega`.

The flow is mirror-symmetric about :math:`y = 0` and :math:`y = 1/2`, so the
modes of the periodic box are those of :math:`0 \\le y \\le 1/2` with either
:math:`p = 0` (``"odd"``: :math:`v_y` even about the mirror lines, which is
the symmetry of the seed :math:`v_y \\propto \\sin kx` used in the set-up) or
:math:`p' = 0` (``"even"``) at both ends.  The two differ by
:math:`O(e^{-k/2})` because the layers are :math:`1/2` apart.  The eigenvalue is found by
shooting: integrate from both ends to the layer centre :math:`y = 1/4` and
zero the Wronskian :math:`p_a p_b' - p_a' p_b` there by a complex secant
(Newton) iteration on :math:`\\omega`.

theory.md §11.3 quotes :math:`\\sigma = 2.82` (compressible) and 3.02
(incompressible) for :math:`k = 4\\pi`.  Units: box length 1, the profile's
velocities and pressure as given (dimensionless).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["McNallyParameters", "mcnally_profile", "kh_growth_rate", "KelvinHelmholtzMode"]


@dataclass(frozen=True)
class McNallyParameters:
    """Parameters of the McNally et al. (2012) profile (defaults as published)."""

    rho_1: float = 1.0
    rho_2: float = 2.0
    velocity_1: float = 0.5
    velocity_2: float = -0.5
    layer_width: float = 0.025
    pressure: float = 2.5
    gamma: float = 5.0 / 3.0


@dataclass(frozen=True)
class KelvinHelmholtzMode:
    """Result of :func:`kh_growth_rate`: complex frequency and derived quantities."""

    wavenumber: float
    omega: complex
    compressible: bool
    symmetry: str

    @property
    def growth_rate(self) -> float:
        return float(self.omega.imag)

    @property
    def phase_speed(self) -> float:
        return float(self.omega.real / self.wavenumber)


def mcnally_profile(
    y: np.ndarray, params: McNallyParameters = McNallyParameters()
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Density, x-velocity and their y-derivatives of the McNally et al. (2012) profile.

    ``y`` is taken modulo 1.  Returns ``(rho, v_x, drho_dy, dvx_dy)``.
    """
    y = np.mod(np.asarray(y, dtype=np.float64), 1.0)
    rho_m = 0.5 * (params.rho_1 - params.rho_2)
    u_m = 0.5 * (params.velocity_1 - params.velocity_2)
    width = params.layer_width
    rho = np.empty_like(y)
    vx = np.empty_like(y)
    drho = np.empty_like(y)
    dvx = np.empty_like(y)
    # theory.md §11.3 table; each quarter is one exponential tail.
    quarters = (
        (y < 0.25, +1.0, 0.25, params.rho_1, params.velocity_1, -1.0),
        ((y >= 0.25) & (y < 0.5), -1.0, 0.25, params.rho_2, params.velocity_2, +1.0),
        ((y >= 0.5) & (y < 0.75), +1.0, 0.75, params.rho_2, params.velocity_2, +1.0),
        (y >= 0.75, -1.0, 0.75, params.rho_1, params.velocity_1, -1.0),
    )
    for mask, direction, centre, rho_base, u_base, sign in quarters:
        tail = np.exp(direction * (y[mask] - centre) / width)
        rho[mask] = rho_base + sign * rho_m * tail
        vx[mask] = u_base + sign * u_m * tail
        drho[mask] = sign * rho_m * tail * direction / width
        dvx[mask] = sign * u_m * tail * direction / width
    return rho, vx, drho, dvx


def _integrate(
    omega: complex, k: float, y_start: float, y_end: float, symmetry: str, params: McNallyParameters, compressible: bool
) -> tuple[complex, complex]:
    def rhs(y: float, state: np.ndarray) -> np.ndarray:
        rho, vx, drho, dvx = (a[0] for a in mcnally_profile(np.array([y]), params))
        big_omega = omega - k * vx
        d_big_omega = -k * dvx
        kappa_sq = k * k
        if compressible:
            kappa_sq -= big_omega**2 * rho / (params.gamma * params.pressure)
        p, dp = state
        return np.array([dp, (2.0 * d_big_omega / big_omega + drho / rho) * dp + kappa_sq * p])

    from scipy.integrate import solve_ivp  # here, not at import: every run imports this module (via the ICs)

    start = np.array([0.0, 1.0], dtype=complex) if symmetry == "odd" else np.array([1.0, 0.0], dtype=complex)
    sol = solve_ivp(rhs, (y_start, y_end), start, method="DOP853", rtol=1e-10, atol=1e-12)
    if not sol.success:
        raise RuntimeError(f"shooting integration failed at omega = {omega}: {sol.message}")
    return complex(sol.y[0, -1]), complex(sol.y[1, -1])


def kh_growth_rate(
    wavenumber: float = 4.0 * np.pi,
    params: McNallyParameters = McNallyParameters(),
    compressible: bool = True,
    symmetry: str = "odd",
    omega_guess: complex | None = None,
    tolerance: float = 1e-10,
) -> KelvinHelmholtzMode:
    """Most unstable linear mode of wavenumber ``wavenumber`` for the McNally profile.

    Parameters
    ----------
    wavenumber : k (> 0), in units of the inverse box length.
    params : profile parameters.
    compressible : solve the compressible (True) or incompressible Rayleigh equation.
    symmetry : ``"odd"`` (p = 0 on the mirror lines y = 0, 1/2) or ``"even"`` (p' = 0).
    omega_guess : starting frequency; default from the density-weighted mean velocity and
        the sharp-interface growth rate.
    tolerance : relative convergence tolerance on omega.
    """
    if not (np.isfinite(wavenumber) and wavenumber > 0.0):
        raise ValueError(f"wavenumber = {wavenumber!r} must be finite and > 0")
    if symmetry not in ("odd", "even"):
        raise ValueError(f"symmetry = {symmetry!r}; use 'odd' or 'even'")
    k = float(wavenumber)
    rho_1, rho_2, u_1, u_2 = params.rho_1, params.rho_2, params.velocity_1, params.velocity_2
    if omega_guess is None:
        sharp = k * abs(u_1 - u_2) * np.sqrt(rho_1 * rho_2) / (rho_1 + rho_2)
        omega_guess = complex(k * (rho_1 * u_1 + rho_2 * u_2) / (rho_1 + rho_2), 0.5 * sharp)
    centre = 0.25

    def mismatch(omega: complex) -> complex:
        p_a, dp_a = _integrate(omega, k, 0.0, centre, symmetry, params, compressible)
        p_b, dp_b = _integrate(omega, k, 0.5, centre, symmetry, params, compressible)
        scale = abs(p_a * p_b) + abs(dp_a * p_b) / k + abs(p_a * dp_b) / k
        return (p_a * dp_b - dp_a * p_b) / (k * scale)

    # Complex secant iteration (the mismatch is analytic in omega).
    omega_0, omega_1 = complex(omega_guess), complex(omega_guess) * (1.0 + 1e-3) + 1e-3j
    f_0, f_1 = mismatch(omega_0), mismatch(omega_1)
    for _ in range(60):
        if f_1 == f_0:
            break
        omega_2 = omega_1 - f_1 * (omega_1 - omega_0) / (f_1 - f_0)
        omega_0, f_0 = omega_1, f_1
        omega_1, f_1 = omega_2, mismatch(omega_2)
        if abs(omega_1 - omega_0) <= tolerance * abs(omega_1):
            break
    else:
        raise RuntimeError(f"KH eigenvalue iteration did not converge (last omega = {omega_1})")
    if omega_1.imag <= 0.0:
        raise RuntimeError(f"KH eigenvalue iteration converged to a non-growing mode omega = {omega_1}")
    return KelvinHelmholtzMode(wavenumber=k, omega=omega_1, compressible=compressible, symmetry=symmetry)
