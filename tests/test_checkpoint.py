"""Checkpoint/restart continues a run bit for bit."""

import numpy as np

from disph.gravity.solver import TreeGravity
from disph.hydro.engine import HydroConfig
from disph.ics.problems import evrard_collapse, sedov_3d
from disph.io.checkpoint import load_checkpoint, save_checkpoint
from disph.simulation import Simulation, TimeSettings


def make_sim():
    problem = sedov_3d(12, t_end=0.02, injection_particles=32)
    config = HydroConfig(scheme="disph", dim=3, periodic=True, box_size=problem.box_size)
    return Simulation(problem.gas, config, timestep=TimeSettings(individual=True)), problem


def test_restart_is_bit_identical(tmp_path):
    straight, problem = make_sim()
    outputs = [0.01]
    straight.run(problem.t_end, outputs, max_steps=40)
    assert straight.step_count == 40

    first, _ = make_sim()
    first.run(problem.t_end, outputs, max_steps=20)
    path = save_checkpoint(tmp_path / "checkpoint.hdf5", first, {"note": "half way"})
    resumed, metadata = load_checkpoint(path)
    assert metadata == {"note": "half way"}
    resumed.run(problem.t_end, outputs, max_steps=40)

    assert resumed.step_count == straight.step_count and resumed.time == straight.time
    for name, array in straight.gas.arrays.items():
        assert np.array_equal(array, resumed.gas.arrays[name]), name
    assert [r.total_energy for r in resumed.history] == [r.total_energy for r in straight.history]
    assert resumed.wakeups == straight.wakeups


def test_restart_from_a_synchronised_time_is_bit_identical(tmp_path):
    """A checkpoint written between segments (at a snapshot) resumes with the limiter's lists rebuilt."""
    straight, _ = make_sim()
    straight.run(0.004, [0.002], max_steps=60)

    first, _ = make_sim()
    assert first.run(0.002, [0.002])
    assert first.segment is None
    resumed, _ = load_checkpoint(save_checkpoint(tmp_path / "checkpoint.hdf5", first))
    resumed.run(0.004, [0.002], max_steps=60)

    assert resumed.step_count == straight.step_count and resumed.time == straight.time
    for name, array in straight.gas.arrays.items():
        assert np.array_equal(array, resumed.gas.arrays[name]), name


def make_gravity_sim():
    problem = evrard_collapse(n_particles=500)
    config = HydroConfig(scheme="disph", dim=3, gamma=problem.gamma, periodic=False)
    sim = Simulation(problem.gas, config, gravity=TreeGravity(G=1.0),
                     timestep=TimeSettings(individual=True, limiter=True))
    return sim


def test_restart_with_a_kept_gravity_tree_is_bit_identical(tmp_path):
    """The gravity tree kept between steps is saved, so the resumed run refreshes the same tree."""
    straight = make_gravity_sim()
    straight.run(1.0, [1.0], max_steps=30)
    first = make_gravity_sim()
    for steps in range(10, 25):  # stop where the checkpoint falls between two rebuilds
        first.run(1.0, [1.0], max_steps=steps)
        if first.gravity._kept.refreshes > 0:
            break
    assert first.gravity._kept.refreshes > 0
    resumed, _ = load_checkpoint(save_checkpoint(tmp_path / "checkpoint.hdf5", first))
    assert resumed.gravity._kept.refreshes == first.gravity._kept.refreshes
    resumed.run(1.0, [1.0], max_steps=30)
    assert resumed.step_count == straight.step_count == 30
    for name, array in straight.gas.arrays.items():
        assert np.array_equal(array, resumed.gas.arrays[name]), name
