"""The integer timeline of power-of-two bins (theory.md §7.3): bins <-> steps, activity,
growth only when aligned and by at most a factor 2, woken steps cut to an aligned bin."""

import numpy as np
import pytest

from disph.timestepping.timeline import MAX_BIN, aligned_bin, allowed_bin, bin_for_step, step_ticks


def test_step_ticks_are_exact_powers_of_two():
    bins = np.arange(MAX_BIN + 1)
    ticks = step_ticks(bins)
    assert ticks.dtype == np.int64
    np.testing.assert_array_equal(ticks, [2**b for b in range(MAX_BIN + 1)])


def test_bin_is_the_largest_step_not_above_the_wanted_one():
    tick = 0.37
    bins = np.arange(MAX_BIN + 1)
    exact = step_ticks(bins) * tick
    # a wanted step of exactly 2^b ticks gets bin b; a hair less gets b - 1; up to 2^(b+1) stays b
    np.testing.assert_array_equal(bin_for_step(exact, tick), bins)
    np.testing.assert_array_equal(bin_for_step(exact[1:] * (1 - 1e-12), tick), bins[:-1])
    np.testing.assert_array_equal(bin_for_step(exact[:-1] * 1.999999, tick), bins[:-1])
    # longer than the whole timeline: capped at MAX_BIN
    assert bin_for_step(np.array([1e30]), tick)[0] == MAX_BIN
    # round trip bins -> steps -> bins on random steps, and the chosen step never exceeds the wanted one
    rng = np.random.default_rng(3)
    wanted = tick * 2.0 ** rng.uniform(0, MAX_BIN, 1000)
    got = bin_for_step(wanted, tick)
    assert np.all(step_ticks(got) * tick <= wanted)
    assert np.all(step_ticks(got.astype(np.int64) + 1) * tick > wanted)


def test_a_step_below_one_tick_is_an_error_naming_the_particle():
    with pytest.raises(FloatingPointError, match="particle 2: gas time step"):
        bin_for_step(np.array([1.0, 2.0, 0.5, 0.1]), 1.0, "gas time step")
    with pytest.raises(FloatingPointError, match="particle 0"):
        bin_for_step(np.array([np.nan]), 1.0)


def test_steps_shrink_at_once_and_grow_by_one_bin_only_when_aligned():
    old = np.full(6, 3)
    # shrinking: immediate, whatever the time (ti is always a multiple of the old, longer step)
    np.testing.assert_array_equal(allowed_bin(np.array([0, 1, 2, 3, 2, 0]), old, 8), [0, 1, 2, 3, 2, 0])
    # growing from bin 3 (8 ticks) to 4 (16 ticks): allowed at ti = 32, not at ti = 40
    np.testing.assert_array_equal(allowed_bin(np.full(6, 4), old, 32), np.full(6, 4))
    np.testing.assert_array_equal(allowed_bin(np.full(6, 4), old, 40), np.full(6, 3))
    # at most one bin (a factor 2) per step, even when much longer steps are wanted and allowed
    np.testing.assert_array_equal(allowed_bin(np.full(6, 9), old, 1024), np.full(6, 4))


def test_aligned_bin_matches_brute_force():
    for ti in range(300):
        for wanted in range(10):
            expected = wanted if ti == 0 else max(b for b in range(wanted + 1) if ti % (1 << b) == 0)
            assert aligned_bin(np.array([wanted]), ti)[0] == expected


def test_block_steps_stay_aligned_and_activity_is_exact():
    # Drive the timeline as the run loop does, with random wanted bins: every step must start on a
    # multiple of its own length, so the active particles at each sync time are exactly those whose
    # step length divides the time, and nobody is skipped or stepped twice.
    rng = np.random.default_rng(11)
    n, top = 200, 8
    bins = aligned_bin(rng.integers(0, top + 1, n), 0).astype(np.int64)
    begin = np.zeros(n, dtype=np.int64)
    ti, end = 0, 1 << 14
    steps_taken = np.zeros(n, dtype=np.int64)
    while ti < end:
        ti = int((begin + step_ticks(bins)).min())
        active = begin + step_ticks(bins) == ti
        np.testing.assert_array_equal(active, ti % step_ticks(bins) == 0)
        steps_taken += active
        wanted = rng.integers(0, top + 1, n)
        bins[active] = allowed_bin(wanted[active], bins[active], ti)
        begin[active] = ti
        assert np.all(begin % step_ticks(bins) == 0)
    # the steps tile [0, end) exactly: the last sync time is `end` itself and everyone ends there
    assert ti == end and active.all()
    assert steps_taken.min() >= end >> top
