"""``mpirun -n 2 disph run …``: the same snapshot file as one process, checkpoints that restart on
another number of ranks, and ranks that fail or disagree stopping every rank with a message.

The run: the 3D Sod tube at resolution 16 (7,200 particles, no H in the ICs), DISPH, block steps
with the limiter, to t = 0.05 (8 steps), snapshots at t = 0 and 0.05.  Two ranks reproduce one
process bitwise here (docs/parallel.md, "Agreement with one process": a periodic box, and the
ranks start the smoothing-length solve from the one-process first guess), so the files are
compared bit for bit, every dataset and every attribute.
"""

import json
import re
import shutil
import signal
import subprocess
import sys
import time

import pytest

from disph import driver
from disph.cli import main
from disph.config import RunParameters
from disph.runner import run_problem

from .ranks import assert_same_file_contents, environment, mpirun, run_ranks

RUN = ["sod", "--resolution", "16", "--t-end", "0.05", "--set", "output.snapshots=2", "--quiet"]
STEPS = 8

_STOPPED_RUN = """
import sys
from disph.config import RunParameters
from disph.parallel.launch import run_communicator
from disph.runner import run_problem
params = RunParameters()
params.problem.name, params.problem.resolution, params.time.t_end = "sod", 16, 0.05
params.output.snapshots, params.output.directory = 2, sys.argv[1]
run_problem(params, progress=False, max_steps=int(sys.argv[2]), comm=run_communicator())
"""


def _params(directory) -> RunParameters:
    params = RunParameters()
    params.problem.name, params.problem.resolution, params.time.t_end = "sod", 16, 0.05
    params.output.snapshots, params.output.directory = 2, str(directory)
    return params


def _summary(directory) -> dict:
    return json.loads((directory / "run.json").read_text())["summary"]


@pytest.fixture(scope="module")
def one_process(tmp_path_factory):
    out = tmp_path_factory.mktemp("one_process")
    assert main(["run", *RUN, "--output", str(out)]) == 0
    assert _summary(out)["steps"] == STEPS
    return out


def test_two_ranks_write_the_file_of_one_process(one_process, tmp_path):
    done = run_ranks(2, "-m", "disph.cli", "run", *RUN, "--output", str(tmp_path))
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.count("wrote") == 1 and "2 MPI ranks" in done.stdout  # rank 0 speaks for the run
    for k in (0, 1):  # one file per snapshot, every dataset and attribute bitwise those of one process
        assert_same_file_contents(one_process / f"snapshot_{k:04d}.hdf5", tmp_path / f"snapshot_{k:04d}.hdf5")
    one, two = _summary(one_process), _summary(tmp_path)
    for key in ("particles", "steps", "wakeups", "finished"):
        assert one[key] == two[key], key
    # the energies are summed per rank, then over ranks: the same terms in another order, ~1e-15 of
    # the total each; the error (E - E0) / E0 then differs by ~1e-14 (measured 7e-14)
    assert abs(one["relative_energy_error"] - two["relative_energy_error"]) < 1e-12


def test_checkpoint_of_two_ranks_continues_on_one(one_process, tmp_path):
    """Stopped after 5 of the 8 steps on two ranks (mid-segment), continued by `disph run --restart`."""
    done = run_ranks(2, "-c", _STOPPED_RUN, str(tmp_path), "5")
    assert done.returncode == 0, done.stdout + done.stderr
    assert _summary(tmp_path)["steps"] == 5 and not (tmp_path / "snapshot_0001.hdf5").exists()
    assert main(["run", "--restart", "--output", str(tmp_path), "--quiet"]) == 0
    assert _summary(tmp_path)["steps"] == STEPS
    assert_same_file_contents(one_process / "snapshot_0001.hdf5", tmp_path / "snapshot_0001.hdf5")


def test_checkpoint_of_one_process_continues_on_two_ranks(one_process, tmp_path, monkeypatch):
    """The checkpoint written with snapshot 0 (between timeline segments: the ranks rebuild the
    limiter's neighbour lists across their domains), continued by `mpirun -n 2 disph run --restart`."""
    kept = tmp_path / "kept"
    save = driver.save_checkpoint

    def save_and_keep_the_first(path, sim, metadata):
        written = save(path, sim, metadata)
        if not kept.exists():
            assert sim.segment is None and sim.step_count == 0
            kept.mkdir()
            shutil.copy(written, kept / driver.CHECKPOINT_NAME)
        return written

    monkeypatch.setattr(driver, "save_checkpoint", save_and_keep_the_first)
    run_problem(_params(tmp_path / "first"), progress=False, max_steps=2)
    done = run_ranks(2, "-m", "disph.cli", "run", "--restart", "--output", str(kept), "--quiet")
    assert done.returncode == 0, done.stdout + done.stderr
    assert _summary(kept)["steps"] == STEPS
    assert_same_file_contents(one_process / "snapshot_0001.hdf5", kept / "snapshot_0001.hdf5")


_RAISING_RANK = """
import sys, time
from disph.parallel import run
record = run.DistributedSimulation._record
def failing(self, *args):
    if self.comm.rank == 1 and self.step_count == 3:
        open(sys.argv[1], "w").write(repr(time.time()))
        raise RuntimeError("injected failure")
    return record(self, *args)
run.DistributedSimulation._record = failing
from disph.cli import main
sys.exit(main(["run", "sod", "--resolution", "16", "--t-end", "0.05", "--quiet", "--output", sys.argv[2]]))
"""


def test_a_rank_that_raises_stops_the_other_within_seconds(tmp_path):
    """Rank 1 raises outside any collective check (rank 0 is already in the next step's exchange):
    the CLI's MPI_Abort ends both, with rank 1's message."""
    marker = tmp_path / "raised_at"
    done = run_ranks(2, "-c", _RAISING_RANK, str(marker), str(tmp_path / "run"), timeout=300)
    ended = time.time()
    assert done.returncode != 0
    assert "disph run: rank 1 of 2: error: injected failure" in done.stderr, done.stderr
    assert ended - float(marker.read_text()) < 10.0  # measured 0.02 s (a hang would hit the timeout)


def test_ranks_given_other_parameters_stop_before_writing(tmp_path):
    out = tmp_path / "run"
    base = [sys.executable, "-m", "disph.cli", "run", "sod", "--resolution", "16", "--quiet", "--output", str(out)]
    command = [mpirun(), "-n", "1", *base, "--t-end", "0.05", ":", "-n", "1", *base, "--t-end", "0.06"]
    done = subprocess.run(command, env=environment(), capture_output=True, text=True, timeout=300)
    assert done.returncode != 0
    assert re.search(r"rank\(s\) 1 were given other run parameters .* than rank 0", done.stderr), done.stderr
    assert not out.exists()


def test_sigterm_to_mpirun_writes_a_final_checkpoint(tmp_path):
    """SIGTERM to mpirun (forwarded to every rank) once snapshot 0 exists: all ranks stop at the
    same step, write one checkpoint and run.json, and exit 128 + 15."""
    out = tmp_path / "run"
    command = [mpirun(), "-n", "2", sys.executable, "-m", "disph.cli", "run", "sod", "--resolution", "16",
               "--t-end", "0.2", "--set", "output.snapshots=3", "--quiet", "--output", str(out)]
    process = subprocess.Popen(command, env=environment(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while not (out / "snapshot_0000.hdf5").exists() and process.poll() is None and time.time() < deadline:
        time.sleep(0.1)
    process.send_signal(signal.SIGTERM)
    _stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + signal.SIGTERM, stderr
    assert "stopped by SIGTERM" in stderr and stderr.count("stopped by SIGTERM") == 1
    summary = _summary(out)
    assert not summary["finished"] and summary["steps"] >= 0 and summary["particles"] == 7200
    assert driver.load_run_metadata(out)["kind"] == "problem"


def test_santa_barbara_job_under_mpirun_writes_one_snapshot_with_every_particle(tmp_path):
    # `mpirun -n 2 disph santa-barbara`: the main job's command across ranks, 2 x 16^3 DISPH from
    # z = 63 to 58 (a few steps; the cluster comparison of the ranks is
    # test_santa_barbara_ranks.py's). One file per snapshot, rank 0's, with every ID once.
    import h5py
    import numpy as np

    from disph.cosmological_run import SantaBarbaraConfig, initial_conditions_for

    out, params = tmp_path / "sb", tmp_path / "sb.toml"
    params.write_text("[santa_barbara]\nz_end = 58.0\noutput_redshifts = [60.0, 58.0]\n")
    done = run_ranks(2, "-m", "disph.cli", "santa-barbara", "--schemes", "disph", "--params", str(params),
                     "--output", str(out), "--no-analysis", "--quiet")
    assert done.returncode == 0, done.stderr
    ics, _ = initial_conditions_for(SantaBarbaraConfig(grid_size=16, scheme="disph", z_end=58.0))
    snapshots = sorted((out / "disph").glob("snapshot_*.hdf5"))
    assert len(snapshots) == 2 and not list((out / "disph").glob("*.tmp*"))
    with h5py.File(snapshots[-1], "r") as f:
        assert abs(float(np.ravel(f["Header"].attrs["Redshift"])[0]) - 58.0) < 1e-9
        for group, ids in (("PartType0", ics.gas_ids), ("PartType1", ics.dm_ids)):
            written = f[group]["ParticleIDs"][...]
            assert np.array_equal(written, np.sort(ids))  # ID order, none lost or duplicated
    assert _summary(out / "disph")["finished"]
