"""No lost work: a Santa Barbara run killed with SIGKILL mid-run (and one stopped by SIGTERM)
continues with --restart to the same final state, bit for bit, as an uninterrupted run."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numba
import numpy as np
import pytest

import disph

SOURCE = str(Path(disph.__file__).resolve().parents[1])
Z_END = 16.0
# the last segment (z = 32 -> 16) is long enough for a SIGTERM sent once the restarted run has
# written snapshot 1 to land inside the run
PARAMS = f"""[santa_barbara]
grid_size = 16
z_end = {Z_END}
output_redshifts = [40.0, 32.0, {Z_END}]
"""


def _command(output: Path, params: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "disph.cli", "santa-barbara", "--params", str(params), "--schemes", "disph",
            "--output", str(output), "--no-analysis", "--quiet", *extra]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = SOURCE + os.pathsep + env.get("PYTHONPATH", "")
    env["NUMBA_NUM_THREADS"] = str(numba.get_num_threads())  # the threads this test runs on (its worker's share)
    return env


def _start(output: Path, params: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(_command(output, params, *extra), env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_for(path: Path, process: subprocess.Popen, timeout: float = 300.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if process.poll() is not None:
            pytest.fail(f"the run ended (status {process.returncode}) before {path.name} appeared: "
                        f"{process.stderr.read()}")
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"{path} did not appear within {timeout} s")
        time.sleep(0.05)


def _final_state(run: Path) -> dict:
    with h5py.File(run / "disph" / "snapshot_0002.hdf5", "r") as f:
        assert abs(float(np.ravel(f["Header"].attrs["Redshift"])[0]) - Z_END) < 1e-9
        return {f"{group}/{name}": f[group][name][...] for group in ("PartType0", "PartType1") for name in f[group]}


@pytest.mark.slow
def test_sigkill_then_sigterm_then_restart_matches_uninterrupted_run(tmp_path):
    params = tmp_path / "sb.toml"
    params.write_text(PARAMS)
    env = _env()
    # Prime the numba cache so that every process below runs the same cached machine code.
    prime = tmp_path / "prime.toml"
    prime.write_text("[santa_barbara]\ngrid_size = 16\nz_end = 60.0\noutput_redshifts = [60.0]\n")
    subprocess.run(_command(tmp_path / "prime", prime), env=env, check=True, capture_output=True)

    straight = tmp_path / "straight"
    subprocess.run(_command(straight, params), env=env, check=True, capture_output=True)

    run = tmp_path / "interrupted"
    checkpoint = run / "disph" / "checkpoint.hdf5"
    process = _start(run, params)
    _wait_for(run / "disph" / "snapshot_0000.hdf5", process)  # the checkpoint of snapshot 0 follows it
    _wait_for(checkpoint, process)
    time.sleep(0.5)  # into the next segment: work after the checkpoint is lost and redone
    assert process.poll() is None, "the run finished before it could be killed"
    process.send_signal(signal.SIGKILL)
    assert process.wait(timeout=60) == -signal.SIGKILL
    assert not (run / "disph" / "snapshot_0002.hdf5").exists()

    first = run / "disph" / "snapshot_0001.hdf5"
    killed_at = first.stat().st_mtime_ns if first.exists() else -1  # the killed run may have written it
    process = _start(run, params, "--restart")
    _wait_for(first, process)
    while first.stat().st_mtime_ns == killed_at and process.poll() is None:  # written by the restart
        time.sleep(0.05)
    process.send_signal(signal.SIGTERM)
    _out, err = process.communicate(timeout=120)
    if process.returncode == 0:  # the signal came after the last step: nothing to test there
        pytest.skip("run finished before SIGTERM arrived")
    assert process.returncode == 128 + signal.SIGTERM, err
    assert "SIGTERM" in err and "--restart" in err and err.strip().count("\n") == 0, err

    subprocess.run(_command(run, params, "--restart"), env=env, check=True, capture_output=True)
    expected, got = _final_state(straight), _final_state(run)
    assert sorted(expected) == sorted(got)
    for name, array in expected.items():
        assert np.array_equal(array, got[name]), name


def test_checkpoint_at_every_snapshot_and_on_the_wall_clock(tmp_path, monkeypatch):
    from disph import driver
    from disph.cosmological_run import SantaBarbaraConfig, run_santa_barbara

    saved = []
    real = driver.save_checkpoint

    def recording(path, sim, metadata=None):
        saved.append((sim.step_count, sim.segment is None, len(list(Path(path).parent.glob("snapshot_*.hdf5")))))
        return real(path, sim, metadata)

    monkeypatch.setattr(driver, "save_checkpoint", recording)
    config = SantaBarbaraConfig(grid_size=16, output=str(tmp_path / "a"), z_end=56.0, output_redshifts=[60.0, 56.0])
    assert SantaBarbaraConfig().checkpoint_minutes <= 10.0
    run_santa_barbara(config, progress=False)
    # one after each snapshot (between segments, the snapshot already on disk), one at the end, nothing else
    assert [(between, n) for _, between, n in saved] == [(True, 1), (True, 2), (True, 2)]
    saved.clear()
    run_santa_barbara(SantaBarbaraConfig(**{**config.__dict__, "output": str(tmp_path / "b"),
                                            "checkpoint_minutes": 1e-9}), progress=False)
    steps = [s for s, _, _ in saved]
    assert len(saved) > 10 and steps == sorted(steps)  # a checkpoint after every step: the cadence is reached


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_builtin_problem_stops_on_signal_with_checkpoint_and_128_plus_signal(signum, tmp_path):
    from disph.io.checkpoint import load_checkpoint

    out = tmp_path / "square"
    process = subprocess.Popen([sys.executable, "-m", "disph.cli", "run", "square", "--resolution", "16", "--t-end",
                                "1000", "--output", str(out), "--quiet"], env=_env(), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    _wait_for(out / "snapshot_0000.hdf5", process)
    time.sleep(1.0)
    process.send_signal(signum)
    _out, err = process.communicate(timeout=120)
    assert process.returncode == 128 + signum, err
    assert err.count("\n") == 1 and signal.Signals(signum).name in err and "Traceback" not in err, err
    sim, metadata = load_checkpoint(out / "checkpoint.hdf5")
    assert 0 < sim.time < 1000 and metadata["parameters"]["problem"]["name"] == "square"
