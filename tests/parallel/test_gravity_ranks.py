"""Gravity across ranks (the locally essential tree of :mod:`disph.parallel.gravity`) against
the one-process tree and direct summation, and gas + dark matter runs on one rank of the
distributed loop against the one-process loop."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from disph.cosmological_ranks import run_santa_barbara_ranks
from disph.cosmological_run import SantaBarbaraConfig, initial_conditions_for, santa_barbara_plan, simulation_from_ics
from disph.gravity import TreeGravity, build_gravity_tree, direct_accelerations, tree_accelerations
from disph.parallel.comm import SerialCommunicator
from disph.parallel.gravity import DistributedTreeGravity

from .gravity_forces_ranks import clustered_particles
from .ranks import environment as _environment
from .ranks import mpirun as _mpirun


def _relative_errors(a, reference):
    return np.linalg.norm(a - reference, axis=1) / np.linalg.norm(reference, axis=1)


def _rms(e):
    return float(np.sqrt(np.mean(e**2)))


def test_one_rank_is_the_one_process_tree_bitwise():
    """On one rank nothing is exchanged: the same tree (rebuilt each call) and the same walk."""
    gas, dm = clustered_particles()
    reference_gas, reference_dm = gas.copy(), dm.copy()
    TreeGravity(G=1.0, max_refreshes=0).compute(reference_gas, reference_dm, gas.ids % 3 == 0, None)
    DistributedTreeGravity(TreeGravity(G=1.0), SerialCommunicator()).compute(gas, dm, gas.ids % 3 == 0, None)
    for s, r in ((gas, reference_gas), (dm, reference_dm)):
        assert np.array_equal(s.acceleration_gravity, r.acceleration_gravity)
        assert np.array_equal(s.potential, r.potential)


@pytest.fixture(scope="module")
def one_process_forces():
    """Direct summation, and the one-process tree at theta = 0.5 and at 0.55."""
    gas, dm = clustered_particles()
    x = np.vstack([gas.positions, dm.positions])
    m = np.concatenate([gas.masses, dm.masses])
    eps = np.concatenate([gas.softening, dm.softening])
    tree, moments = build_gravity_tree(x, m, eps)
    trees = {theta: tree_accelerations(tree, moments, x, m, eps, theta=theta) for theta in (0.5, 0.55)}
    return np.concatenate([gas.ids, dm.ids]), direct_accelerations(x, m, eps, G=1.0), trees


@pytest.mark.parametrize("targets", ["all", "block", "rank0"])
def test_two_ranks_are_as_accurate_as_one_process(one_process_forces, tmp_path, targets):
    """2 ranks against direct summation and the one-process tree (3000 particles, theta = 0.5).

    Measured (all targets / every third gas particle and all DM as targets): relative force
    error against direct summation rms 1.56e-4 / 1.69e-4 on 2 ranks, 1.58e-4 / 1.65e-4 in one
    process; 99th percentile 5.3e-4 / 5.8e-4 and 5.5e-4 / 5.7e-4; potential errors rms 1.7e-5 /
    1.8e-5 and 1.7e-5 / 1.7e-5, 99th percentile 6.1e-5 / 6.1e-5 and 5.7e-5 / 5.4e-5.  Each rank's
    tree is the octree of its own particles (other cells, so other opening decisions and
    another summation order), which moves the errors either way by up to 11 %; one process at
    theta = 0.55 (10 % larger) has errors 13-34 % larger (rms 1.95e-4 / 1.92e-4, potential 99th
    percentile 7.6e-5 / 7.3e-5).  Tolerance: the 2-rank errors (rms and 99th percentile, forces
    and potentials) at most the one-process errors at theta = 0.55, and the 2-rank forces
    closer to the one-process ones (rms 8.7e-5 measured) than either is to direct summation."""
    ids, (acc_direct, pot_direct), trees = one_process_forces
    out = tmp_path / "forces.npz"
    script = Path(__file__).with_name("gravity_forces_ranks.py")
    done = subprocess.run([_mpirun(), "-n", "2", sys.executable, str(script), str(out), targets], env=_environment(),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    r = np.load(out)
    assert np.array_equal(np.concatenate([r["gas_ids"], r["dm_ids"]]), ids)  # every particle, once
    assert np.all(r["counts"] > 0)  # both ranks hold particles and imported the other's mass near their targets
    assert np.all(r["received"] > 0) if targets != "rank0" else (r["received"][0] > 0 and r["received"][1] == 0)
    acc = np.vstack([r["gas_acceleration_gravity"], r["dm_acceleration_gravity"]])
    pot = np.concatenate([r["gas_potential"], r["dm_potential"]])
    if targets == "block":
        active = np.concatenate([r["gas_ids"] % 3 == 0, np.ones(len(r["dm_ids"]), dtype=bool)])
    elif targets == "rank0":  # rank 1 had no targets (and still took part in every exchange)
        active = np.any(acc != 0.0, axis=1)
        assert active.sum() == r["counts"][0]
    else:
        active = np.ones(len(ids), dtype=bool)
    assert np.all(acc[~active] == 0.0) and np.all(pot[~active] == 0.0)  # only the targets were set

    def errors(a, p):
        return (_relative_errors(a[active], acc_direct[active]), np.abs(p[active] / pot_direct[active] - 1.0))

    for ranks, coarser in zip(errors(acc, pot), errors(*trees[0.55])):
        assert _rms(ranks) <= _rms(coarser)
        assert np.percentile(ranks, 99) <= np.percentile(coarser, 99)
    acc_tree = trees[0.5][0]
    between = _relative_errors(acc[active], acc_tree[active])
    assert _rms(between) < min(_rms(errors(acc, pot)[0]), _rms(_relative_errors(acc_tree[active], acc_direct[active])))


def test_one_rank_santa_barbara_steps_are_the_one_process_steps_bitwise():
    """Gas + dark matter, FAST, block steps and the limiter: 30 steps of 2 x 16^3 through the
    distributed loop on one rank equal the one-process loop (tree rebuilt each step in both)."""
    config = SantaBarbaraConfig(grid_size=16, scheme="disph", z_end=5.0, output_redshifts=[5.0])
    assert config.fast
    distributed = run_santa_barbara_ranks(config, SerialCommunicator(), max_steps=30)
    ics, config = initial_conditions_for(config)
    one = simulation_from_ics(ics, config)
    one.gravity.max_refreshes = 0
    one.gravity.__post_init__()
    one.solver.keep_tree = False
    plan = santa_barbara_plan(config)
    one.run(plan.t_end, sorted(set(plan.output_times) | set(plan.sync_times)), on_output=lambda s, _k: plan.on_sync(s),
            max_steps=30)
    assert distributed.time == one.time and distributed.step_count == one.step_count == 30
    for a, b in ((distributed.gas, one.gas), (distributed.dm, one.dm)):
        ia, ib = np.argsort(a.ids), np.argsort(b.ids)
        names = ("positions", "velocities", "acceleration_gravity", "potential", "time_bin")
        for name in names + (("grav_bin", "internal_energy", "smoothing_length") if a is distributed.gas else ()):
            assert np.array_equal(a.arrays[name][ia], b.arrays[name][ib]), name
    assert [r.total_energy for r in distributed.history] == [r.total_energy for r in one.history]
