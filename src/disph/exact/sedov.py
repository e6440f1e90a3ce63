"""Self-similar Sedov–Taylor blast wave in a uniform, cold medium.

Energy :math:`E` released at :math:`t = 0` at the origin of a medium of
uniform density :math:`\\rho_0` and zero pressure drives a strong shock of
radius (Sedov 1959; Taylor 1950)

.. math::

    R(t) = \\xi_0 \\left(E t^2/\\rho_0\\right)^{1/(D+2)},

:math:`D = 2` (cylindrical, :math:`E` per unit length) or :math:`D = 3`
(spherical).  With :math:`\\xi = r/R`, :math:`U = \\dot R = \\alpha R/t`,
:math:`\\alpha = 2/(D+2)` and the ansatz :math:`v = U f(\\xi)`,
:math:`\\rho = \\rho_0 g(\\xi)`, :math:`P = \\rho_0 U^2 h(\\xi)`, the Euler
equations become (primes are :math:`d/d\\xi`, :math:`w = f - \\xi`)

.. math::

    w g' + g f' + (D-1) g f/\\xi = 0, \\qquad
    w f' - \\tfrac{D}{2} f + h'/g = 0, \\qquad
    w\\,(h'/h - \\gamma g'/g) = D,

so that

.. math::

    f' = \\frac{h[D - \\gamma(D-1)f/\\xi] - \\tfrac{D}{2} g f w}{\\gamma h - g w^2}.

They are integrated inward from the strong-shock (Rankine–Hugoniot) values
:math:`f = h = 2/(\\gamma+1)`, :math:`g = (\\gamma+1)/(\\gamma-1)` at
:math:`\\xi = 1`.  Near the centre :math:`f \\to \\xi/\\gamma`,
:math:`h \\to` const and :math:`g \\propto \\xi^{D/(\\gamma-1)}`, which is used
below the last integration point.  Energy conservation fixes

.. math::

    \\xi_0^{-(D+2)} = \\alpha^2 S_D \\int_0^1 \\left(\\tfrac12 g f^2 + \\frac{h}{\\gamma-1}\\right)\\xi^{D-1}\\,d\\xi,

:math:`S_2 = 2\\pi`, :math:`S_3 = 4\\pi` (the direct ODE route of Sedov 1959;
Kamm & Timmes 2007 give the equivalent closed form).  Reference values in
theory.md §11.2.  Units: any consistent set (the problem is scale free).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["SedovSolution", "sedov_solution", "sedov_xi0", "sedov_shock_radius", "sedov_profile"]

# Inner end of the ODE integration in xi; the centre asymptotics take over below the
# point where the inward integration stays closest to them (see _solve).
_XI_INNER = 1e-4


@dataclass(frozen=True)
class SedovSolution:
    """Dimensionless Sedov solution for one (gamma, dim).

    ``xi`` increases from about 1e-3 to 1; ``f, g, h`` are the velocity,
    density and pressure shape functions defined in the module docstring;
    ``xi0`` is the shock-radius constant.
    """

    gamma: float
    dim: int
    xi0: float
    xi: np.ndarray
    f: np.ndarray
    g: np.ndarray
    h: np.ndarray

    def shape_functions(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """f, g, h at ``xi`` in [0, 1] (outside that range the caller decides)."""
        xi = np.asarray(xi, dtype=np.float64)
        log_xi = np.log(np.clip(xi, self.xi[0], 1.0))
        log_grid = np.log(self.xi)
        f = np.interp(log_xi, log_grid, self.f)
        g = np.exp(np.interp(log_xi, log_grid, np.log(self.g)))
        h = np.exp(np.interp(log_xi, log_grid, np.log(self.h)))
        inner = xi < self.xi[0]
        if np.any(inner):
            # Centre asymptotics: f ~ xi/gamma (f/xi frozen), h const, g ~ xi^(D/(gamma-1)).
            scale = np.maximum(xi[inner], 0.0) / self.xi[0]
            f[inner] = self.f[0] * scale
            g[inner] = self.g[0] * scale ** (self.dim / (self.gamma - 1.0))
        return f, g, h


def _check(gamma: float, dim: int) -> tuple[float, int]:
    gamma = float(gamma)
    if not (np.isfinite(gamma) and 1.0 < gamma < 7.0):
        raise ValueError(f"gamma = {gamma!r} must lie in (1, 7) (the standard, non-hollow Sedov solution)")
    if dim not in (2, 3):
        raise ValueError(f"dim = {dim!r} must be 2 (cylindrical) or 3 (spherical)")
    return gamma, int(dim)


@lru_cache(maxsize=32)
def _solve(gamma: float, dim: int, n_points: int) -> SedovSolution:
    def rhs(s: float, y: np.ndarray) -> np.ndarray:
        # Independent variable s = ln xi; y = (f, ln g, ln h).
        xi = np.exp(s)
        f, g, h = y[0], np.exp(y[1]), np.exp(y[2])
        w = f - xi
        df = (h * (dim - gamma * (dim - 1) * f / xi) - 0.5 * dim * g * f * w) / (gamma * h - g * w * w)
        dlng = -(df + (dim - 1) * f / xi) / w
        dlnh = gamma * dlng + dim / w
        return np.array([xi * df, xi * dlng, xi * dlnh])

    from scipy.integrate import solve_ivp  # here, not at import: every run imports this module (via disph.exact)

    y_shock = np.array([2.0 / (gamma + 1.0), np.log((gamma + 1.0) / (gamma - 1.0)), np.log(2.0 / (gamma + 1.0))])
    s_grid = np.linspace(0.0, np.log(_XI_INNER), n_points)
    sol = solve_ivp(rhs, (0.0, s_grid[-1]), y_shock, method="DOP853", t_eval=s_grid, rtol=1e-12, atol=1e-14)
    if sol.t.size < n_points // 4:
        raise RuntimeError(f"Sedov ODE integration failed for gamma={gamma}, dim={dim}: {sol.message}")
    xi = np.exp(sol.t)
    f, g, h = sol.y[0], np.exp(sol.y[1]), np.exp(sol.y[2])
    # Integrating inward, round-off excites a mode growing like xi^-D that drives f/xi away
    # from its central value 1/gamma.  Keep the solution down to where gamma f/xi - 1 is
    # smallest (the true solution tends to it) and use the centre asymptotics below that.
    deviation = np.abs(gamma * f / xi - 1.0)
    deep = np.nonzero(xi < 0.5)[0]
    cut = deep[np.argmin(deviation[deep])] + 1
    xi, f, g, h = (np.ascontiguousarray(a[:cut][::-1]) for a in (xi, f, g, h))
    # Energy integral in ln xi (trapezoid on a fine log grid) plus the analytic centre part.
    integrand = (0.5 * g * f * f + h / (gamma - 1.0)) * xi**dim
    energy_integral = np.trapezoid(integrand, np.log(xi))
    xi_c = xi[0]
    energy_integral += h[0] * xi_c**dim / (dim * (gamma - 1.0))
    energy_integral += 0.5 * g[0] * f[0] ** 2 * xi_c**dim / (dim / (gamma - 1.0) + 2.0 + dim)
    alpha = 2.0 / (dim + 2.0)
    surface = 2.0 * np.pi if dim == 2 else 4.0 * np.pi
    xi0 = (alpha**2 * surface * energy_integral) ** (-1.0 / (dim + 2.0))
    for array in (xi, f, g, h):  # shared through the cache: keep them immutable
        array.flags.writeable = False
    return SedovSolution(gamma=gamma, dim=dim, xi0=float(xi0), xi=xi, f=f, g=g, h=h)


def sedov_solution(gamma: float, dim: int) -> SedovSolution:
    """The dimensionless solution (cached) for adiabatic index ``gamma`` and ``dim`` = 2 or 3."""
    gamma, dim = _check(gamma, dim)
    return _solve(gamma, dim, 20001)


def sedov_xi0(gamma: float, dim: int) -> float:
    """Dimensionless constant :math:`\\xi_0` of :math:`R = \\xi_0 (E t^2/\\rho_0)^{1/(D+2)}`."""
    return sedov_solution(gamma, dim).xi0


def sedov_shock_radius(energy: float, rho0: float, t: float, gamma: float, dim: int) -> float:
    """Shock radius at time ``t`` for blast energy ``energy`` in density ``rho0``.

    In 2D ``energy`` is the energy per unit length of the cylinder.
    """
    xi0 = sedov_xi0(gamma, dim)
    _check_positive(energy=energy, rho0=rho0, t=t)
    return float(xi0 * (energy * t * t / rho0) ** (1.0 / (dim + 2.0)))


def sedov_profile(
    r: np.ndarray, t: float, energy: float, rho0: float, gamma: float, dim: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Density, radial velocity and pressure at radii ``r`` and time ``t`` > 0.

    Outside the shock the medium is undisturbed: ``rho0``, zero velocity and
    zero pressure (the cold-medium limit of the similarity solution).
    """
    solution = sedov_solution(gamma, dim)
    _check_positive(energy=energy, rho0=rho0, t=t)
    r = np.asarray(r, dtype=np.float64)
    if np.any(r < 0.0) or not np.all(np.isfinite(r)):
        raise ValueError("r must be finite and >= 0")
    shock_radius = solution.xi0 * (energy * t * t / rho0) ** (1.0 / (dim + 2.0))
    shock_speed = 2.0 / (dim + 2.0) * shock_radius / t
    xi = r / shock_radius
    f, g, h = solution.shape_functions(xi)
    inside = xi <= 1.0
    rho = np.where(inside, rho0 * g, rho0)
    v = np.where(inside, shock_speed * f, 0.0)
    p = np.where(inside, rho0 * shock_speed**2 * h, 0.0)
    return rho, v, p


def _check_positive(**values: float) -> None:
    for name, value in values.items():
        if not (np.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} = {value!r} must be finite and > 0")
