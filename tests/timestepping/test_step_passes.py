"""The run loop's compiled per-step passes against the formulas they implement: the step criteria
of theory.md §7.2 with the bin rules of §7.3 (evaluated only for the particles given), the
active sets and next sync time, the FAST velocity offset of §7.5 and the energy record."""

import numpy as np
import pytest

from disph.particles import make_gas
from disph.simulation import species_energies
from disph.timestepping.criteria import GRAVITY, GRAVITY_PLUS_HYDRO, NO_GRAVITY, wanted_bins
from disph.timestepping.integrator import shift_by_gravity_offset
from disph.timestepping.timeline import MAX_BIN, active_particles, allowed_bin, bin_for_step, next_sync, step_ticks

COURANT, ENERGY, ETA, MAX_STEP = 0.2, 0.3, 0.025, 0.5


def _fields(n, rng):
    h = rng.uniform(0.05, 0.2, n)
    v_sig = rng.uniform(0.5, 3.0, n)
    u = rng.uniform(0.5, 2.0, n)
    du_dt = rng.normal(0.0, 5.0, n)
    du_dt[::7] = 0.0  # no energy criterion there
    a_grav = rng.normal(0.0, 10.0, (n, 3))
    a_hydro = rng.normal(0.0, 10.0, (n, 3))
    softening = rng.uniform(0.01, 0.05, n)
    return h, v_sig, u, du_dt, a_grav, a_hydro, softening


def _reference_steps(fields, hydro, gravity):
    """The criteria of theory.md §7.2 written out with NumPy."""
    h, v_sig, u, du_dt, a_grav, a_hydro, softening = fields
    dt = np.full(h.size, MAX_STEP)
    if hydro:
        dt = np.minimum(dt, COURANT * h / v_sig)
        with np.errstate(divide="ignore"):
            dt = np.minimum(dt, np.where(du_dt != 0, ENERGY * u / np.abs(du_dt), np.inf))
    if gravity != NO_GRAVITY:
        a = a_grav + (a_hydro if gravity == GRAVITY_PLUS_HYDRO else 0.0)
        dt = np.minimum(dt, np.sqrt(2 * ETA * softening / np.linalg.norm(a, axis=1)))
    return dt


def _bins(index, fields, hydro, gravity, tick, top_bin, individual, old_bin, ti_now):
    h, v_sig, u, du_dt, a_grav, a_hydro, softening = fields
    steps, out = np.empty(index.size), np.empty(index.size, dtype=np.int64)
    bad = wanted_bins(index, MAX_STEP, hydro, gravity, COURANT, ENERGY, ETA, h, v_sig, u, du_dt, a_grav, a_hydro,
                      softening, tick, top_bin, individual, old_bin, ti_now, steps, out)
    return bad, steps, out


@pytest.mark.parametrize("hydro, gravity", [(True, GRAVITY_PLUS_HYDRO), (True, NO_GRAVITY), (False, GRAVITY)])
def test_new_bins_of_the_given_particles_follow_the_criteria_and_the_growth_rule(hydro, gravity):
    rng = np.random.default_rng(5)
    n = 400
    fields = _fields(n, rng)
    index = np.sort(rng.choice(n, 90, replace=False))
    tick, top_bin, ti_now = 1e-6, 17, 3 << 12
    old_bin = rng.integers(8, 16, n).astype(np.int8)
    bad, steps, got = _bins(index, fields, hydro, gravity, tick, top_bin, True, old_bin, ti_now)
    assert bad == -1
    wanted = _reference_steps(fields, hydro, gravity)[index]
    np.testing.assert_allclose(steps, wanted, rtol=1e-15)
    expected = allowed_bin(np.minimum(bin_for_step(wanted, tick), top_bin), old_bin[index], ti_now)
    np.testing.assert_array_equal(got, expected)
    # one global step (individual = False): everyone takes the smallest bin, then the growth rule
    _, _, shared = _bins(index, fields, hydro, gravity, tick, top_bin, False, old_bin, ti_now)
    low = np.minimum(bin_for_step(wanted, tick), top_bin).min()
    np.testing.assert_array_equal(shared, allowed_bin(np.full(index.size, low), old_bin[index], ti_now))


def test_a_step_below_one_tick_or_nan_is_reported_with_its_position():
    rng = np.random.default_rng(2)
    fields = _fields(50, rng)
    fields[1][[12, 30]] = [1e9, np.nan]  # huge signal velocity (step < tick), then a NaN
    index = np.arange(5, 40)
    bad, steps, _ = _bins(index, fields, True, NO_GRAVITY, 1e-6, MAX_BIN, True, np.zeros(50, np.int8), 0)
    assert index[bad] == 12 and steps[bad] < 1e-6
    fields[1][12] = 1.0
    bad, steps, _ = _bins(index, fields, True, NO_GRAVITY, 1e-6, MAX_BIN, True, np.zeros(50, np.int8), 0)
    assert index[bad] == 30 and np.isnan(steps[bad])


def test_active_sets_and_next_sync_time_match_the_timeline():
    rng = np.random.default_rng(8)
    bins = rng.integers(0, 9, 300).astype(np.int8)
    ti_now = 5 << 8
    begin = ti_now - step_ticks(bins) * rng.integers(0, 2, 300)  # half end a step at ti_now
    begin = (begin // step_ticks(bins)) * step_ticks(bins)
    mask, index = active_particles(begin, bins, ti_now)
    np.testing.assert_array_equal(mask, begin + step_ticks(bins) == ti_now)
    np.testing.assert_array_equal(index, np.flatnonzero(mask))
    assert next_sync(begin, bins) == int((begin + step_ticks(bins)).min())


def test_fast_velocity_offset_is_the_formula_and_undoes_itself():
    rng = np.random.default_rng(4)
    n = 64
    gas = make_gas(rng.random((n, 3)), rng.normal(size=(n, 3)), 1.0, 1.0)
    gas.acceleration_gravity[:] = rng.normal(size=(n, 3))
    gas.grav_bin[:] = rng.integers(0, 6, n)
    gas.ti_begin_grav[:] = rng.integers(0, 4, n) * 64
    t0, tick, t = 2.0, 1e-3, 2.2
    v0 = gas.velocities.copy()
    lag = t - (t0 + gas.ti_begin_grav * tick) - 0.5 * step_ticks(gas.grav_bin) * tick
    shift_by_gravity_offset(gas, +1, t0, tick, t)
    np.testing.assert_array_equal(gas.velocities, v0 + gas.acceleration_gravity * lag[:, None])
    shift_by_gravity_offset(gas, -1, t0, tick, t)
    np.testing.assert_allclose(gas.velocities, v0, rtol=0, atol=1e-14)


def test_energies_in_one_pass_equal_the_sums():
    rng = np.random.default_rng(6)
    m, v = rng.uniform(0.5, 2.0, 1000), rng.normal(size=(1000, 3))
    potential, u = rng.normal(size=1000), rng.uniform(1.0, 2.0, 1000)
    kin, therm, pot = species_energies(m, v, potential, u)
    assert kin == pytest.approx(0.5 * np.sum(m * np.sum(v * v, axis=1)), rel=1e-13)
    assert therm == pytest.approx(np.sum(m * u), rel=1e-13)
    assert pot == pytest.approx(0.5 * np.sum(m * potential), rel=1e-13)
    assert species_energies(m, v, potential, None)[1] == 0.0
