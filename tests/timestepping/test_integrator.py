"""The paper's Appendix B integrator in predict–correct form (theory.md §7.1), on problems with
exact answers: constant force (positions and velocities exact), force linear in time (velocities
exact, B5 being the trapezoid rule), du/dt linear in time (u exact, B6), the harmonic oscillator
(second order, bounded energy error), and the predicted state in mid-step."""

import numpy as np
import pytest

from disph.particles import make_dark_matter, make_gas
from disph.timestepping.integrator import drift, finish_step, start_step


def _one_particle(x0, v0):
    return make_dark_matter(np.array([x0], dtype=float), np.array([v0], dtype=float), 1.0, 0.0)


def _step(particles, t, dt, acceleration_at, substeps=1):
    """One integrator step of length dt from t, drifting in ``substeps`` pieces (as block steps do)."""
    active = np.ones(len(particles), dtype=np.bool_)
    start_step(particles, t, dt, active)
    for k in range(1, substeps + 1):
        drift(particles, dt / substeps, t + k * dt / substeps)
    particles.acceleration_gravity[:] = acceleration_at(particles.positions, t + dt)
    finish_step(particles, active)


def test_constant_force_is_integrated_exactly():
    a = np.array([0.3, -1.2, 0.7])
    x0, v0 = np.array([1.0, 2.0, -0.5]), np.array([0.1, 0.0, 2.0])
    p = _one_particle(x0, v0)
    p.acceleration_gravity[:] = a
    t = 0.0
    for dt in (0.1, 0.25, 0.05, 0.6):  # unequal steps, some drifted in pieces
        _step(p, t, dt, lambda x, _t: a, substeps=3)
        t += dt
    np.testing.assert_allclose(p.positions[0], x0 + v0 * t + 0.5 * a * t**2, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(p.velocities[0], v0 + a * t, rtol=1e-14, atol=1e-14)


def test_force_linear_in_time_gives_exact_velocities():
    # a(t) = a0 + j t: B5 (trapezoid in a) is exact for the velocity; positions are not (third order).
    a0, jerk = np.array([1.0, 0.0, -2.0]), np.array([0.5, 3.0, 1.0])
    p = _one_particle([0.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    p.acceleration_gravity[:] = a0
    t = 0.0
    for dt in (0.2, 0.1, 0.3):
        _step(p, t, dt, lambda x, time: a0 + jerk * time)
        t += dt
    np.testing.assert_allclose(p.velocities[0], [0.0, 1.0, 0.0] + a0 * t + 0.5 * jerk * t**2, rtol=1e-14, atol=1e-14)


def test_du_dt_linear_in_time_gives_exact_energy_and_predicted_u_follows_b4():
    gas = make_gas(np.zeros((1, 3)), np.zeros((1, 3)), 1.0, 2.0)
    rate0, slope = 0.4, -0.3  # du/dt = rate0 + slope t stays far from the u floor
    gas.du_dt[:] = rate0
    active = np.ones(1, dtype=np.bool_)
    t = 0.0
    for dt in (0.5, 0.25, 1.0):
        start_step(gas, t, dt, active)
        drift(gas, 0.4 * dt, t + 0.4 * dt)
        # B4: the predicted u in mid-step uses the step-start rate
        assert gas.internal_energy[0] == pytest.approx(gas.internal_energy_start[0] + gas.du_dt_start[0] * 0.4 * dt,
                                                       rel=1e-15)
        drift(gas, 0.6 * dt, t + dt)
        gas.du_dt[:] = rate0 + slope * (t + dt)
        finish_step(gas, active)
        t += dt
    assert gas.internal_energy[0] == pytest.approx(2.0 + rate0 * t + 0.5 * slope * t**2, rel=1e-14)


def test_predicted_state_in_mid_step():
    # B3 generalised: a particle drifted to t^n + tau carries v_p = v^n + a^n tau for the force loops;
    # its position moves along the half-step velocity (B2 applied piecewise, theory.md §7.1), so it is
    # x^n + v^(n+1/2) tau in mid-step and the exact x^n + v^n dt + a dt^2 / 2 at the step's end.
    a = np.array([2.0, 0.0, 0.0])
    p = _one_particle([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    p.acceleration_gravity[:] = a
    start_step(p, 0.0, 1.0, np.ones(1, dtype=np.bool_))
    drift(p, 0.25, 0.25)
    np.testing.assert_allclose(p.velocities[0], [1.0 + 2.0 * 0.25, 0.0, 0.0], rtol=1e-15)
    np.testing.assert_allclose(p.positions[0], [(1.0 + 0.5 * 2.0) * 0.25, 0.0, 0.0], rtol=1e-15)
    drift(p, 0.75, 1.0)
    np.testing.assert_allclose(p.positions[0], [1.0 + 0.5 * 2.0, 0.0, 0.0], rtol=1e-15)
    np.testing.assert_allclose(p.velocities[0], [1.0 + 2.0, 0.0, 0.0], rtol=1e-15)


def _oscillator_error(steps_per_period, periods=4):
    omega = 2.0 * np.pi
    p = _one_particle([1.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    p.acceleration_gravity[:] = -omega**2 * p.positions
    dt = 1.0 / steps_per_period
    energy = []
    for k in range(steps_per_period * periods):
        _step(p, k * dt, dt, lambda x, _t: -omega**2 * x)
        energy.append(0.5 * p.velocities[0, 0] ** 2 + 0.5 * omega**2 * p.positions[0, 0] ** 2)
    t = periods
    error = np.hypot(p.positions[0, 0] - np.cos(omega * t), (p.velocities[0, 0] + omega * np.sin(omega * t)) / omega)
    energy = np.array(energy)
    return error, np.max(np.abs(energy / (0.5 * omega**2) - 1.0))


def test_harmonic_oscillator_converges_at_second_order_with_bounded_energy():
    errors, energy_errors = zip(*(_oscillator_error(n) for n in (50, 100, 200)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # kick-drift-kick is second order: halving the step divides the phase error by 4
    np.testing.assert_allclose(orders, 2.0, atol=0.05)
    # symplectic: the energy error oscillates with amplitude ~ (omega dt)^2 / 4 and does not drift
    for n, e in zip((50, 100, 200), energy_errors):
        assert e < 0.3 * (2.0 * np.pi / n) ** 2


def test_predicted_and_corrected_u_never_fall_below_half_the_step_start_value():
    gas = make_gas(np.zeros((1, 3)), np.zeros((1, 3)), 1.0, 1.0)
    gas.du_dt[:] = -10.0
    active = np.ones(1, dtype=np.bool_)
    start_step(gas, 0.0, 1.0, active)
    drift(gas, 1.0, 1.0)
    assert gas.internal_energy[0] == 0.5
    gas.du_dt[:] = -10.0
    finish_step(gas, active)
    assert gas.internal_energy[0] == 0.5
