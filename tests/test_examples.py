"""Every example under examples/ runs: its own run.sh with its parameter file, at a tiny
resolution for a few steps, then its plot script on what the runs wrote.

The examples tree is copied first (a plot script may import a sibling's), so plots and outputs
land in a temporary directory.
``run.sh`` takes the output folder as its argument, the disph command from ``DISPH`` and
extra ``disph run`` options from ``EXTRA``; the options below shrink each problem to a few
steps (the step counts are asserted, so a setting that stops exercising the loop fails).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numba
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

SMOKE = {
    # example: (--resolution, --t-end); the smallest sizes each problem accepts or close to them
    "Gravity/EvrardCollapse_3D": (12, 0.005),
    "Hydro/Blob_2D": (2, 0.004),
    "Hydro/Blob_3D": (2, 0.002),
    "Hydro/ContactMu_1D": (16, 0.05),
    "Hydro/KelvinHelmholtz_2D": (16, 0.002),
    "Hydro/PressurePulse_3D": (8, 0.01),
    "Hydro/SodShock_3D": (8, 0.01),
    "Hydro/SquareTest_2D": (16, 0.01),
}
TIMEOUT_S = 600


def _examples() -> list[str]:
    return sorted(str(p.parent.relative_to(EXAMPLES)) for p in EXAMPLES.glob("*/*/run.sh"))


def _environment() -> dict:
    env = dict(os.environ)
    # run this checkout's package, whatever is installed
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), *filter(None, [env.get("PYTHONPATH")])])
    env["DISPH"] = f"{sys.executable} -m disph.cli"
    # the threads this test runs on (a worker's share under xdist): a run with more threads than
    # the cores left to it spends CPU time waiting for them
    env["NUMBA_NUM_THREADS"] = str(numba.get_num_threads())
    env["MPLBACKEND"] = "Agg"
    return env


def test_every_example_has_smoke_settings():
    assert _examples(), "no examples found"
    assert set(_examples()) == set(SMOKE), "add the new example to SMOKE (or remove a stale entry)"


@pytest.mark.parametrize("name", sorted(SMOKE))
def test_example_runs_a_few_steps_and_plots(name, tmp_path):
    resolution, t_end = SMOKE[name]
    shutil.copytree(EXAMPLES, tmp_path / "examples", ignore=shutil.ignore_patterns("__pycache__", "output", "*.png"))
    folder = tmp_path / "examples" / name
    out = tmp_path / "output"
    env = _environment()
    env["EXTRA"] = f"--resolution {resolution} --t-end {t_end} --set output.snapshots=2"
    run_sh = folder / "run.sh"
    done = subprocess.run(["bash", str(run_sh), str(out)], env=env, capture_output=True, text=True,
                          timeout=TIMEOUT_S, cwd=tmp_path)
    assert done.returncode == 0, f"{name}/run.sh failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"

    runs = sorted(p.parent for p in out.glob("*/run.json"))
    assert runs, f"{name}/run.sh wrote no run"
    for run in runs:
        summary = json.loads((run / "run.json").read_text())["summary"]
        assert 1 <= summary["steps"] <= 60, f"{run.name}: {summary['steps']} steps (the smoke run should take a few)"
        assert abs(summary["relative_energy_error"]) < 1e-2  # a few steps cannot lose a percent of the energy
        assert len(list(run.glob("snapshot_*.hdf5"))) == 2

    if "plot_solution.py" not in run_sh.read_text():
        figure = tmp_path / "figure.png"
        done = subprocess.run([sys.executable, str(folder / "plot_solution.py"), "--runs", str(out), "--figure",
                               str(figure)], env=env, capture_output=True, text=True, timeout=TIMEOUT_S,
                              cwd=tmp_path)
        assert done.returncode == 0, f"{name}/plot_solution.py failed:\n{done.stderr[-3000:]}"
        assert figure.stat().st_size > 10_000
    else:
        assert any(folder.glob("*.png")), f"{name}/run.sh did not write its figure"
