"""Exact solution of the 1D Riemann problem for an ideal gas.

The method is the one of Toro (2009), *Riemann Solvers and Numerical Methods
for Fluid Dynamics*, chapter 4.  Left (L) and right (R) states
:math:`(\\rho_K, v_K, P_K)` are joined by a left wave, a contact discontinuity
and a right wave.  The star pressure :math:`P_*` solves

.. math::

    f(P) = f_L(P) + f_R(P) + (v_R - v_L) = 0,

with, for :math:`K = L, R` and :math:`c_K = \\sqrt{\\gamma P_K/\\rho_K}`,

.. math::

    f_K(P) = \\begin{cases}
        (P - P_K)\\sqrt{A_K/(P + B_K)}, & P > P_K \\ \\text{(shock)}\\\\
        \\dfrac{2 c_K}{\\gamma - 1}\\left[(P/P_K)^{(\\gamma-1)/(2\\gamma)} - 1\\right],
            & P \\le P_K \\ \\text{(rarefaction)}
    \\end{cases}

where :math:`A_K = 2/((\\gamma+1)\\rho_K)` and
:math:`B_K = P_K(\\gamma-1)/(\\gamma+1)`.  The contact moves with
:math:`v_* = \\tfrac12(v_L+v_R) + \\tfrac12[f_R(P_*) - f_L(P_*)]`.  The star
densities follow from the Rankine–Hugoniot conditions (shock) or from the
isentrope (rarefaction).  :math:`f` is monotone and concave, so a Newton
iteration started from the two-rarefaction guess converges; a bracketing
bisection takes over if it does not.

The problem is scale free: all quantities are in whatever consistent
(dimensionless) units the caller uses.  Used for the Sod tubes of
theory.md §11.1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["GasState", "StarState", "solve_riemann", "sample_riemann"]


class GasState(NamedTuple):
    """A uniform ideal-gas state: density, velocity, pressure."""

    rho: float
    v: float
    p: float


@dataclass(frozen=True)
class StarState:
    """Solution of the Riemann problem between the two outer waves.

    Wave speeds are in the frame of the input velocities.  For a shock the
    head and tail speeds are both the shock speed.

    Attributes
    ----------
    p_star, v_star : pressure and velocity of the two star regions.
    rho_star_l, rho_star_r : densities left and right of the contact.
    left_is_shock, right_is_shock : kind of each outer wave.
    left_head_speed, left_tail_speed : outer (head) and inner (tail) edge of
        the left wave; equal for a shock.
    right_head_speed, right_tail_speed : same for the right wave (head is the
        outer, right-most edge).
    contact_speed : equals ``v_star``.
    gamma : the adiabatic index the state was solved for.
    """

    p_star: float
    v_star: float
    rho_star_l: float
    rho_star_r: float
    left_is_shock: bool
    right_is_shock: bool
    left_head_speed: float
    left_tail_speed: float
    right_head_speed: float
    right_tail_speed: float
    gamma: float

    @property
    def contact_speed(self) -> float:
        return self.v_star

    @property
    def left_shock_speed(self) -> float:
        """Left shock speed (NaN if the left wave is a rarefaction)."""
        return self.left_head_speed if self.left_is_shock else float("nan")

    @property
    def right_shock_speed(self) -> float:
        """Right shock speed (NaN if the right wave is a rarefaction)."""
        return self.right_head_speed if self.right_is_shock else float("nan")

    @property
    def wave_speeds(self) -> tuple[float, float, float, float, float]:
        """(left head, left tail, contact, right tail, right head), increasing."""
        return (
            self.left_head_speed,
            self.left_tail_speed,
            self.v_star,
            self.right_tail_speed,
            self.right_head_speed,
        )


def _check_state(name: str, rho: float, v: float, p: float) -> None:
    for field, value in (("rho", rho), ("v", v), ("p", p)):
        if not np.isfinite(value):
            raise ValueError(f"{name} state: {field} = {value!r} is not finite; pass finite numbers")
    if rho <= 0.0:
        raise ValueError(f"{name} state: rho = {rho!r} must be > 0 (vacuum states are not supported)")
    if p <= 0.0:
        raise ValueError(f"{name} state: p = {p!r} must be > 0 (vacuum states are not supported)")


def _pressure_function(p: float, rho_k: float, p_k: float, c_k: float, gamma: float) -> tuple[float, float]:
    """Toro's f_K(P) and its derivative df_K/dP (Toro 2009, eqs. 4.6–4.7, 4.37)."""
    if p > p_k:  # shock branch
        a_k = 2.0 / ((gamma + 1.0) * rho_k)
        b_k = p_k * (gamma - 1.0) / (gamma + 1.0)
        root = np.sqrt(a_k / (p + b_k))
        f = (p - p_k) * root
        df = root * (1.0 - 0.5 * (p - p_k) / (p + b_k))
    else:  # rarefaction branch
        exponent = (gamma - 1.0) / (2.0 * gamma)
        ratio = p / p_k
        f = 2.0 * c_k / (gamma - 1.0) * (ratio**exponent - 1.0)
        df = ratio ** (-(gamma + 1.0) / (2.0 * gamma)) / (rho_k * c_k)
    return f, df


def _star_pressure(left: GasState, right: GasState, gamma: float, c_l: float, c_r: float) -> float:
    dv = right.v - left.v

    def total(p: float) -> tuple[float, float]:
        f_l, df_l = _pressure_function(p, left.rho, left.p, c_l, gamma)
        f_r, df_r = _pressure_function(p, right.rho, right.p, c_r, gamma)
        return f_l + f_r + dv, df_l + df_r

    # Two-rarefaction guess (Toro 2009, eq. 4.46): exact if both waves are rarefactions.
    exponent = (gamma - 1.0) / (2.0 * gamma)
    p = (
        (c_l + c_r - 0.5 * (gamma - 1.0) * dv) / (c_l / left.p**exponent + c_r / right.p**exponent)
    ) ** (1.0 / exponent)
    p = max(p, 1e-14 * min(left.p, right.p))
    for _ in range(100):
        f, df = total(p)
        p_new = p - f / df
        if p_new <= 0.0:
            p_new = 0.5 * p
        if abs(p_new - p) <= 1e-15 * (p_new + p):
            return p_new
        p = p_new
    # Fallback: bisection on a bracket (f is monotone increasing in P).
    low, high = 0.0, max(left.p, right.p)
    while total(high)[0] < 0.0:
        high *= 2.0
    for _ in range(200):
        mid = 0.5 * (low + high)
        if total(mid)[0] < 0.0:
            low = mid
        else:
            high = mid
    return 0.5 * (low + high)


def solve_riemann(
    rho_l: float,
    v_l: float,
    p_l: float,
    rho_r: float,
    v_r: float,
    p_r: float,
    gamma: float,
) -> StarState:
    """Star state and wave speeds of the ideal-gas Riemann problem.

    Parameters
    ----------
    rho_l, v_l, p_l : left density, velocity, pressure (> 0, > 0).
    rho_r, v_r, p_r : right state.
    gamma : adiabatic index (> 1).

    Raises
    ------
    ValueError
        For non-positive density or pressure, ``gamma <= 1``, or data that
        create a vacuum (the pressure-positivity condition
        :math:`2(c_L+c_R)/(\\gamma-1) > v_R - v_L` fails; Toro 2009, eq. 4.40).
    """
    rho_l, v_l, p_l = float(rho_l), float(v_l), float(p_l)
    rho_r, v_r, p_r = float(rho_r), float(v_r), float(p_r)
    gamma = float(gamma)
    _check_state("left", rho_l, v_l, p_l)
    _check_state("right", rho_r, v_r, p_r)
    if not (np.isfinite(gamma) and gamma > 1.0):
        raise ValueError(f"gamma = {gamma!r} must be a finite number > 1")
    left, right = GasState(rho_l, v_l, p_l), GasState(rho_r, v_r, p_r)
    c_l = np.sqrt(gamma * p_l / rho_l)
    c_r = np.sqrt(gamma * p_r / rho_r)
    if 2.0 * (c_l + c_r) / (gamma - 1.0) <= v_r - v_l:
        raise ValueError(
            "the states separate into a vacuum (2(c_L+c_R)/(gamma-1) <= v_R - v_L); "
            "reduce the velocity jump v_R - v_L"
        )

    p_star = _star_pressure(left, right, gamma, c_l, c_r)
    f_l, _ = _pressure_function(p_star, rho_l, p_l, c_l, gamma)
    f_r, _ = _pressure_function(p_star, rho_r, p_r, c_r, gamma)
    v_star = 0.5 * (v_l + v_r) + 0.5 * (f_r - f_l)
    rho_star_l, left_is_shock, left_head, left_tail = _outer_wave(left, c_l, -1.0, p_star, v_star, gamma)
    rho_star_r, right_is_shock, right_head, right_tail = _outer_wave(right, c_r, 1.0, p_star, v_star, gamma)
    return StarState(
        p_star=float(p_star),
        v_star=float(v_star),
        rho_star_l=float(rho_star_l),
        rho_star_r=float(rho_star_r),
        left_is_shock=bool(left_is_shock),
        right_is_shock=bool(right_is_shock),
        left_head_speed=float(left_head),
        left_tail_speed=float(left_tail),
        right_head_speed=float(right_head),
        right_tail_speed=float(right_tail),
        gamma=gamma,
    )


def _outer_wave(state: GasState, c_k: float, direction: float, p_star: float, v_star: float,
                gamma: float) -> tuple[float, bool, float, float]:
    """(star density, is a shock, head speed, tail speed) of the wave moving into ``state``.

    ``direction`` is -1 for the left wave and +1 for the right one.  A shock (P* > P_K) gets the
    Rankine–Hugoniot density and one speed (Toro 2009, eqs. 4.50, 4.52); a rarefaction the
    isentropic density and its head/tail speeds (eqs. 4.53–4.55).
    """
    is_shock = p_star > state.p
    if is_shock:
        g_ratio = (gamma - 1.0) / (gamma + 1.0)
        ratio = p_star / state.p
        rho_star = state.rho * (ratio + g_ratio) / (g_ratio * ratio + 1.0)
        speed = state.v + direction * c_k * np.sqrt(
            (gamma + 1.0) / (2.0 * gamma) * ratio + (gamma - 1.0) / (2.0 * gamma)
        )
        return rho_star, is_shock, speed, speed
    rho_star = state.rho * (p_star / state.p) ** (1.0 / gamma)
    c_star = c_k * (p_star / state.p) ** ((gamma - 1.0) / (2.0 * gamma))
    return rho_star, is_shock, state.v + direction * c_k, v_star + direction * c_star


def sample_riemann(
    x: np.ndarray,
    t: float,
    x0: float,
    left: tuple[float, float, float],
    right: tuple[float, float, float],
    gamma: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact solution at positions ``x`` and time ``t``.

    Parameters
    ----------
    x : positions (any shape).
    t : time since the discontinuity was released (>= 0).
    x0 : initial position of the discontinuity.
    left, right : (rho, v, p) of the initial left and right states.
    gamma : adiabatic index.

    Returns
    -------
    rho, v, p, u : density, velocity, pressure and specific internal energy
        :math:`u = P/((\\gamma-1)\\rho)`, arrays shaped like ``x``.  At
        ``t = 0`` the initial step is returned (points at ``x0`` get the right state).
    """
    rho_l, v_l, p_l = (float(q) for q in left)
    rho_r, v_r, p_r = (float(q) for q in right)
    t = float(t)
    if not (np.isfinite(t) and t >= 0.0):
        raise ValueError(f"t = {t!r} must be finite and >= 0")
    star = solve_riemann(rho_l, v_l, p_l, rho_r, v_r, p_r, gamma)
    x = np.asarray(x, dtype=np.float64)
    gamma = star.gamma
    if t == 0.0:
        xi = np.where(x < x0, -np.inf, np.inf)
    else:
        xi = (x - x0) / t  # similarity variable x/t
    rho = np.empty_like(xi)
    v = np.empty_like(xi)
    p = np.empty_like(xi)
    c_l = np.sqrt(gamma * p_l / rho_l)
    c_r = np.sqrt(gamma * p_r / rho_r)
    gp, gm = gamma + 1.0, gamma - 1.0

    def fill(mask: np.ndarray, rho_value: float, v_value: float, p_value: float) -> None:
        rho[mask] = rho_value
        v[mask] = v_value
        p[mask] = p_value

    left_of_contact = xi < star.v_star
    # Left side: undisturbed, fan (rarefaction only), star.
    fill(left_of_contact & (xi < star.left_head_speed), rho_l, v_l, p_l)
    fill(left_of_contact & (xi >= star.left_tail_speed), star.rho_star_l, star.v_star, star.p_star)
    if not star.left_is_shock:
        fan = left_of_contact & (xi >= star.left_head_speed) & (xi < star.left_tail_speed)
        xi_fan = xi[fan]
        base = 2.0 / gp + gm / (gp * c_l) * (v_l - xi_fan)  # Toro 2009, eq. 4.56
        rho[fan] = rho_l * base ** (2.0 / gm)
        v[fan] = 2.0 / gp * (c_l + 0.5 * gm * v_l + xi_fan)
        p[fan] = p_l * base ** (2.0 * gamma / gm)
    # Right side: star, fan, undisturbed.
    right_of_contact = ~left_of_contact
    fill(right_of_contact & (xi >= star.right_head_speed), rho_r, v_r, p_r)
    fill(right_of_contact & (xi < star.right_tail_speed), star.rho_star_r, star.v_star, star.p_star)
    if not star.right_is_shock:
        fan = right_of_contact & (xi < star.right_head_speed) & (xi >= star.right_tail_speed)
        xi_fan = xi[fan]
        base = 2.0 / gp - gm / (gp * c_r) * (v_r - xi_fan)  # Toro 2009, eq. 4.63
        rho[fan] = rho_r * base ** (2.0 / gm)
        v[fan] = 2.0 / gp * (-c_r + 0.5 * gm * v_r + xi_fan)
        p[fan] = p_r * base ** (2.0 * gamma / gm)
    u = p / (gm * rho)
    return rho, v, p, u
