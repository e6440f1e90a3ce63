"""Hydro runs over MPI ranks reproduce the one-process runs (SPH across domains).

The two-rank tests launch ``mpirun -n 2 python -m disph.parallel.selftest`` and compare the
gathered particles with :class:`~disph.simulation.Simulation` run here:

* the 3D Sod tube (16 left cells per unit length, 8 right cells across: 4608 particles, H
  of 128 neighbours given) to t = 0.05, 7 block steps with shock and rarefaction formed;
* the Sedov blast (12^3, H from the mean density) for 30 steps: its centre lies on the
  domain boundary, so the limiter wakes particles of one rank for active particles of the
  other.
"""

import subprocess
import sys

import numpy as np
import pytest

from disph.parallel.comm import SerialCommunicator
from disph.parallel.run import DistributedSimulation
from disph.parallel.selftest import PROBLEMS, RESULT_FIELDS
from disph.simulation import Simulation

from .ranks import environment, mpirun

CASES = {  # problem: (resolution, cross-section cells, t_end, max_steps)
    "sod": (16, 8, 0.05, None),
    "sedov": (12, 0, 1.0, 30),
}


def _sorted(gas):
    order = np.argsort(gas.ids)
    return {k: gas.arrays[k][order] for k in RESULT_FIELDS}


def _energy_drift(history):
    return (history[-1].total_energy - history[0].total_energy) / history[0].total_energy


def _one_process(name):
    resolution, cross, t_end, max_steps = CASES[name]
    problem, config, settings = PROBLEMS[name](resolution, cross)
    sim = Simulation(problem.gas, config, timestep=settings)
    # the ranks build a new tree every step; the same here, so neighbours are summed in the same order
    sim.solver.keep_tree = False
    sim.run(t_end, max_steps=max_steps)
    return _sorted(sim.gas), sim


@pytest.fixture(scope="module")
def one_process():
    return {name: _one_process(name) for name in CASES}


def test_one_rank_of_the_distributed_run_is_the_one_process_run_bitwise(one_process):
    reference, sim = one_process["sod"]
    resolution, cross, t_end, _ = CASES["sod"]
    problem, config, settings = PROBLEMS["sod"](resolution, cross)
    distributed = DistributedSimulation(problem.gas, config, timestep=settings, comm=SerialCommunicator())
    distributed.run(t_end)
    assert distributed.step_count == sim.step_count > 3
    result = _sorted(distributed.gas)
    for name in RESULT_FIELDS:
        assert np.array_equal(result[name], reference[name]), name
    assert _energy_drift(distributed.history) == _energy_drift(sim.history)


def _run_two_ranks(name, out):
    resolution, cross, t_end, max_steps = CASES[name]
    env = environment()
    command = [mpirun(), "-n", "2", sys.executable, "-m", "disph.parallel.selftest", "--problem", name,
               "--resolution", str(resolution), "--cross-section", str(cross), "--t-end", str(t_end),
               "--check-ids", "--out", str(out)]
    if max_steps is not None:
        command += ["--max-steps", str(max_steps)]
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    return np.load(out)


@pytest.mark.parametrize("name", sorted(CASES))
def test_two_ranks_reproduce_one_process(one_process, tmp_path, name):
    reference, sim = one_process[name]
    result = _run_two_ranks(name, tmp_path / f"{name}_r2.npz")
    # both ranks worked, exchanged ghosts and balanced their cost
    assert int(result["ranks"]) == 2 and np.all(result["local_counts"] > 0) and np.all(result["bytes_sent"] > 0)
    assert int(result["rebalances"]) >= 1
    # never lost, never duplicated: the IDs were checked across ranks after every step, and
    # the gathered set is exactly the one-process set
    assert np.array_equal(result["ids"], reference["ids"])
    # one timeline: the same steps, bins and limiter wake-ups as one process
    assert int(result["steps"]) == sim.step_count
    assert np.array_equal(result["time_bin"], reference["time_bin"])
    assert int(result["wakeups"]) == sim.wakeups
    if name == "sedov":
        assert sim.wakeups > 0
    # Bitwise: in a periodic box every rank's tree sorts local particles and ghosts by the
    # Morton keys of the same global frame as the one-process tree, so each particle's
    # neighbours are gathered, and summed, in the same order; the active ghosts' density and
    # H come from the same neighbours and the same state as on their own rank.
    for field in RESULT_FIELDS:
        assert np.array_equal(result[field], reference[field]), field
    # conservation as in one process: total energy (summed over ranks each step) and momentum
    # (the energy sums are per rank, then over ranks: another order of the same terms, so they
    # agree to the round-off of ~10^4 terms, ~1e-14 relative, not bitwise)
    assert np.allclose(result["energy"], [r.total_energy for r in sim.history], rtol=1e-12, atol=0.0)
    momentum = (result["masses"][:, None] * result["velocities"]).sum(axis=0)
    reference_momentum = (reference["masses"][:, None] * reference["velocities"]).sum(axis=0)
    assert np.array_equal(momentum, reference_momentum)


@pytest.mark.parametrize("fault, message", [
    ("nan-energy", r"rank 1: ValueError: gas particle \d+: internal_energy = .*nan.* must be positive and finite"),
    ("unequal-courant", r"rank\(s\) 1 were given other hydro/time settings"),
])
def test_a_failing_rank_stops_every_rank_with_its_message(fault, message):
    """Bad input on one rank: every rank stops (never a hang), the message names the rank and
    the problem, and no result file is written."""
    import re

    env = environment()
    command = [mpirun(), "-n", "2", sys.executable, "-m", "disph.parallel.selftest", "--resolution", "16",
               "--cross-section", "8", "--t-end", "0.02", "--inject", fault]
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode != 0
    assert re.search(message, done.stdout + done.stderr), done.stdout + done.stderr


_SPLITTER_SCRIPT = """
import numpy as np
from disph.parallel.comm import world
from disph.parallel.domain import weighted_splitters
comm = world()
keys = np.arange(100) + 100 * comm.rank          # rank 0: keys 0..99, rank 1: keys 100..199
weights = np.full(100, 1.0 + 2.0 * comm.rank)    # weight 1 on rank 0, 3 on rank 1: total 400
splitter = weighted_splitters(keys[::-1].copy(), weights, comm)[0]
# one line, from rank 0 only: two ranks printing at once interleave their characters
every_rank, _ = comm.allgatherv(np.array([splitter], dtype=np.int64))
if comm.rank == 0:
    print("splitters", " ".join(str(int(value)) for value in every_rank))
"""


def test_splitters_balance_weight_not_count_across_ranks():
    """Half the weight (200) lies below key 134: keys 0..99 give 100, keys 100..133 give 34 x 3."""
    env = environment()
    done = subprocess.run([mpirun(), "-n", "2", sys.executable, "-c", _SPLITTER_SCRIPT], env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.split() == ["splitters", "134", "134"], done.stdout  # both ranks agree
