"""A run stopped inside a synchronisation segment finishes that segment when it continues, even
if the schedule it is given then lacks the segment's end (e.g. a restart under a changed grid)."""

import numpy as np

from disph.gravity.solver import TreeGravity
from disph.hydro.engine import HydroConfig
from disph.ics.problems import evrard_collapse
from disph.simulation import Simulation, TimeSettings


def _evrard():
    problem = evrard_collapse(8)
    return Simulation(problem.gas, HydroConfig(scheme="disph"), gravity=TreeGravity(G=1.0),
                      timestep=TimeSettings(individual=True))


def test_stopped_run_finishes_its_segment_under_a_new_schedule():
    t_sync, t_end = 0.05, 0.1
    straight = _evrard()
    straight.run(t_end, [t_sync])
    resumed = _evrard()
    assert not resumed.run(t_end, [t_sync], max_steps=straight.step_count // 4)
    assert resumed.segment is not None and resumed.segment["t_stop"] == t_sync
    resumed.run(t_end, [])  # the new schedule has no sync point at t_sync
    assert resumed.step_count == straight.step_count
    for name in ("positions", "velocities", "internal_energy", "smoothing_length"):
        assert np.array_equal(getattr(resumed.gas, name), getattr(straight.gas, name)), name
