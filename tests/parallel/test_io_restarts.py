"""Restarts refused with a clear error, the checkpoint untouched: one written by another code
version, or by another problem than the one named.  And the launch detection: without a launcher
(or with one rank) a run never imports mpi4py."""

import hashlib
import json
import subprocess
import sys

import h5py
import pytest

from disph import __version__, driver
from disph.cli import main
from disph.config import RunParameters
from disph.parallel.launch import launched_ranks
from disph.runner import run_problem

from .ranks import environment


@pytest.fixture(scope="module")
def stopped_run(tmp_path_factory):
    """A Sod run (resolution 8) stopped after 2 steps: its checkpoint and run.json."""
    out = tmp_path_factory.mktemp("stopped")
    params = RunParameters()
    params.problem.name, params.problem.resolution, params.time.t_end = "sod", 8, 0.05
    params.output.directory = str(out)
    run_problem(params, progress=False, max_steps=2)
    return out


def _digest(directory) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(directory.iterdir())}


def test_checkpoint_of_another_code_version_is_refused(stopped_run, tmp_path, capsys):
    other = tmp_path / "other"
    other.mkdir()
    for name in (driver.CHECKPOINT_NAME, "run.json"):
        (other / name).write_bytes((stopped_run / name).read_bytes())
    with h5py.File(other / driver.CHECKPOINT_NAME, "r+") as f:
        metadata = json.loads(f.attrs["metadata"])
        assert metadata["code_version"] == __version__
        f.attrs["metadata"] = json.dumps({**metadata, "code_version": "0.0.1"})
    before = _digest(other)
    capsys.readouterr()
    assert main(["run", "--restart", "--output", str(other), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"written by disph 0.0.1, this is disph {__version__}" in err, err
    assert str(other / driver.CHECKPOINT_NAME) in err
    assert _digest(other) == before  # nothing overwritten, nothing added


def test_checkpoint_of_another_problem_is_refused(stopped_run, capsys):
    before = _digest(stopped_run)
    capsys.readouterr()
    assert main(["run", "sedov", "--restart", "--output", str(stopped_run), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "is a checkpoint of problem 'sod', not 'sedov'" in err and err.count("\n") == 1, err
    assert _digest(stopped_run) == before


@pytest.mark.parametrize("environ, ranks", [
    ({}, 1), ({"PMI_SIZE": "1"}, 1), ({"PMI_SIZE": "4"}, 4), ({"OMPI_COMM_WORLD_SIZE": "3"}, 3),
    ({"PMI_SIZE": "x"}, 1),
])
def test_launched_ranks_read_from_the_launchers_environment(environ, ranks):
    assert launched_ranks(environ) == ranks


def test_a_run_without_a_launcher_never_imports_mpi4py():
    code = ("import sys\nfrom disph.parallel.launch import run_communicator\n"
            "from disph import cli, cosmological_run, driver, runner\n"
            "assert run_communicator({}) is None and run_communicator({'PMI_SIZE': '1'}) is None\n"
            "assert 'mpi4py' not in sys.modules, 'mpi4py imported'\n")
    env = {k: v for k, v in environment().items() if k not in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE")}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
