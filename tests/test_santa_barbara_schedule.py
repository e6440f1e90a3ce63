"""The synchronisation grid of the Santa Barbara run lets the largest time bin reach the step
ceiling Delta t <= f t of theory.md §7.2 (bins are power-of-two fractions of a segment, §7.3)."""

import math

import numpy as np
import pytest

from disph import cosmology
from disph.cosmological_run import SantaBarbaraConfig, build_simulation, santa_barbara_plan, segment_log_length
from disph.timestepping.timeline import MAX_BIN


@pytest.mark.parametrize("fraction", [0.02, 0.01, 0.005])
def test_largest_bin_is_the_ceiling_on_every_grid_segment(fraction):
    config = SantaBarbaraConfig(max_step_fraction=fraction, output_redshifts=[0.0])
    grid = [float(cosmology.cosmic_time(config.z_start, 0.5)), *santa_barbara_plan(config).sync_times]
    for t0, t1 in zip(grid[:-1], grid[1:]):
        ceiling = fraction * t0
        step = (t1 - t0) / 2.0  # the largest bin below MAX_BIN: half a segment
        assert ceiling * (1.0 - 1e-5) < step <= ceiling


def test_segments_stay_short_for_a_loose_ceiling():
    # f = 0.1 would need segments of Delta ln t = 0.18; the grid keeps 0.04 (about 25 per e-fold)
    assert segment_log_length(0.1) == 0.04
    assert segment_log_length(0.02) == pytest.approx(math.log(1.04), rel=1e-5)


def test_first_step_of_the_run_is_the_ceiling():
    # 2 x 16^3 at z = 63: every particle's own criteria allow more than the ceiling, so the whole
    # first segment runs in the largest bin, two steps of f t_start (was four of 0.51 f t_start)
    config = SantaBarbaraConfig(grid_size=16)
    sim = build_simulation(config)
    t0 = sim.time
    t1 = t0 * math.exp(segment_log_length(config.max_step_fraction))
    sim.run(t1, [t1], max_steps=1)
    assert sim.segment["top_bin"] == MAX_BIN - 1
    assert np.all(sim.dm.time_bin == MAX_BIN - 1) and np.all(sim.gas.time_bin == MAX_BIN - 1)
    assert sim.history[1].dt == pytest.approx(config.max_step_fraction * t0, rel=1e-5)
    assert sim.history[1].dt <= config.max_step_fraction * t0
