"""Exact Riemann solver against published star states and conservation laws."""

import numpy as np
import pytest

from disph.exact.riemann import sample_riemann, solve_riemann

# theory.md §11.1: (rho_R, p_R, gamma) -> p*, v*, rho*_L, rho*_R, shock speed[, fan head, fan tail]
SOD_TABLE = [
    ((0.125, 0.1, 1.4), (0.30313, 0.92745, 0.42632, 0.26557, 1.75216, -1.18322, -0.07027)),
    ((0.125, 0.1, 5.0 / 3.0), (0.29395, 0.84119, 0.47969, 0.22981, 1.84447, -1.29099, -0.16940)),
    ((0.25, 0.1795, 1.4), (0.42935, 0.67310, 0.54666, 0.45733, 1.48474)),
    ((0.25, 0.1795, 5.0 / 3.0), (0.42173, 0.61421, 0.59569, 0.40940, 1.57753)),
]


@pytest.mark.parametrize(("right", "expected"), SOD_TABLE)
def test_sod_star_states_match_physics_table(right, expected):
    rho_r, p_r, gamma = right
    star = solve_riemann(1.0, 0.0, 1.0, rho_r, 0.0, p_r, gamma)
    got = [star.p_star, star.v_star, star.rho_star_l, star.rho_star_r, star.right_shock_speed]
    if len(expected) == 7:
        got += [star.left_head_speed, star.left_tail_speed]
    # The table is printed to 5 decimals: 1e-4 relative covers the rounding (>= 0.0703 -> 7e-6 abs).
    np.testing.assert_allclose(got, expected, rtol=1e-4)
    assert not star.left_is_shock and star.right_is_shock


# Toro (2009), Table 4.3 (gamma = 1.4): left state, right state, p*, v*, rho*_L, rho*_R.
TORO_TESTS = [
    ((1.0, -2.0, 0.4), (1.0, 2.0, 0.4), (0.00189, 0.0, 0.02185, 0.02185)),
    ((1.0, 0.0, 1000.0), (1.0, 0.0, 0.01), (460.894, 19.5975, 0.57506, 5.99924)),
    ((1.0, 0.0, 0.01), (1.0, 0.0, 100.0), (46.0950, -6.19633, 5.99242, 0.57511)),
    ((5.99924, 19.5975, 460.894), (5.99242, -6.19633, 46.0950), (1691.64, 8.68975, 14.2823, 31.0426)),
]


@pytest.mark.parametrize(("left", "right", "expected"), TORO_TESTS)
def test_toro_table_4_3(left, right, expected):
    star = solve_riemann(*left, *right, 1.4)
    got = np.array([star.p_star, star.v_star, star.rho_star_l, star.rho_star_r])
    # Toro prints 6 significant digits (5 for 0.00189): 1e-3 relative on p* of test 1, 1e-4 elsewhere;
    # v* = 0 exactly in the symmetric test.
    np.testing.assert_allclose(got, expected, rtol=3e-3 if expected[1] == 0.0 else 1e-4, atol=1e-12)


@pytest.mark.parametrize(
    ("left", "right"),
    [((1.0, -2.0, 0.4), (1.0, 2.0, 0.4)), ((1.0, 1.0, 1.0), (1.0, -1.0, 1.0)), ((0.3, 0.0, 2.0), (0.3, 0.0, 2.0))],
)
def test_symmetric_problems_have_resting_contact(left, right):
    for gamma in (1.4, 5.0 / 3.0):
        star = solve_riemann(*left, *right, gamma)
        # Mirror symmetry forces v* = 0 and equal star densities (round-off only).
        assert abs(star.v_star) < 1e-12
        assert star.rho_star_l == pytest.approx(star.rho_star_r, rel=1e-12)
        assert star.left_head_speed == pytest.approx(-star.right_head_speed, rel=1e-12)


def test_vacuum_generating_and_invalid_states_are_rejected():
    with pytest.raises(ValueError, match="vacuum"):
        solve_riemann(1.0, -10.0, 0.4, 1.0, 10.0, 0.4, 1.4)
    with pytest.raises(ValueError, match="rho"):
        solve_riemann(0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.4)
    with pytest.raises(ValueError, match="gamma"):
        solve_riemann(1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0)


def test_near_vacuum_solution_stays_positive():
    # Toro's 123 problem comes within 0.2 % of vacuum; density and pressure must stay positive.
    x = np.linspace(-0.5, 0.5, 2001)
    rho, v, p, u = sample_riemann(x, 0.15, 0.0, (1.0, -2.0, 0.4), (1.0, 2.0, 0.4), 1.4)
    assert np.all(rho > 0.0) and np.all(p > 0.0) and np.all(u > 0.0)
    assert rho.min() == pytest.approx(0.02185, rel=1e-3)


def _conserved(rho, v, p, gamma):
    energy = p / (gamma - 1.0) + 0.5 * rho * v * v
    return np.array([rho, rho * v, energy]), np.array([rho * v, rho * v * v + p, v * (energy + p)])


CONSERVATION_CASES = [
    ((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4),
    ((1.0, 0.0, 1.0), (0.25, 0.0, 0.1795), 5.0 / 3.0),
    ((1.0, -2.0, 0.4), (1.0, 2.0, 0.4), 1.4),
    ((5.99924, 19.5975, 460.894), (5.99242, -6.19633, 46.0950), 1.4),
    ((1.0, 0.75, 1.0), (0.125, 0.0, 0.1), 5.0 / 3.0),
]


@pytest.mark.parametrize(("left", "right", "gamma"), CONSERVATION_CASES)
def test_sampled_solution_conserves_mass_momentum_energy(left, right, gamma):
    """d/dt of the integral over [a, b] equals the boundary flux difference F(U_L) - F(U_R)."""
    star = solve_riemann(*left, *right, gamma)
    t, x0 = 0.1, 0.0
    speeds = np.array(star.wave_speeds)
    a = x0 + t * speeds.min() - 1.0
    b = x0 + t * speeds.max() + 1.0
    breaks = np.concatenate([[a], np.sort(x0 + t * speeds), [b]])
    nodes, weights = np.polynomial.legendre.leggauss(40)
    integral = np.zeros(3)
    for lo, hi in zip(breaks[:-1], breaks[1:]):
        if hi <= lo:
            continue
        # 40-point Gauss-Legendre on each smooth piece: exact for constants, ~1e-15 for the fans.
        xq = 0.5 * (hi - lo) * nodes + 0.5 * (hi + lo)
        rho, v, p, _ = sample_riemann(xq, t, x0, left, right, gamma)
        integral += 0.5 * (hi - lo) * (_conserved(rho, v, p, gamma)[0] @ weights)
    u_left, f_left = _conserved(*(np.array([q]) for q in left), gamma)
    u_right, f_right = _conserved(*(np.array([q]) for q in right), gamma)
    initial = u_left[:, 0] * (x0 - a) + u_right[:, 0] * (b - x0)
    expected = initial + t * (f_left[:, 0] - f_right[:, 0])
    scale = np.abs(initial) + t * (np.abs(f_left[:, 0]) + np.abs(f_right[:, 0]))
    # Brief: conservation to 1e-6 (relative to the size of the terms).
    np.testing.assert_array_less(np.abs(integral - expected) / scale, 1e-6)


def test_sampled_profile_structure_and_jump_conditions():
    gamma, t = 1.4, 0.2
    left, right = (1.0, 0.0, 1.0), (0.125, 0.0, 0.1)
    star = solve_riemann(*left, *right, gamma)
    x_star_l = 0.5 * (star.left_tail_speed + star.v_star) * t
    x_star_r = 0.5 * (star.v_star + star.right_shock_speed) * t
    x = np.array([-0.5, x_star_l, x_star_r, 0.5])
    rho, v, p, u = sample_riemann(x, t, 0.0, left, right, gamma)
    np.testing.assert_allclose(rho, [1.0, star.rho_star_l, star.rho_star_r, 0.125], rtol=1e-12)
    np.testing.assert_allclose(p[1:3], star.p_star, rtol=1e-12)
    np.testing.assert_allclose(u, p / ((gamma - 1.0) * rho), rtol=1e-12)
    # Rankine-Hugoniot mass flux across the right shock: rho (v - S) continuous.
    shock = star.right_shock_speed
    assert star.rho_star_r * (star.v_star - shock) == pytest.approx(0.125 * (0.0 - shock), rel=1e-10)
    # Rarefaction is continuous at its head and tail (isentropic fan, Toro 2009 eq. 4.56).
    edges = np.array([star.left_head_speed, star.left_tail_speed]) * t
    inside = sample_riemann(edges + np.array([1e-9, -1e-9]), t, 0.0, left, right, gamma)[0]
    np.testing.assert_allclose(inside, [1.0, star.rho_star_l], rtol=1e-6)
    # t = 0 returns the initial step.
    rho0 = sample_riemann(np.array([-0.1, 0.1]), 0.0, 0.0, left, right, gamma)[0]
    np.testing.assert_array_equal(rho0, [1.0, 0.125])
