"""The Evrard example end to end at a tiny size: the CLI run with the example's parameter
file, then the example's plot script against the 1D reference (theory.md §11.6)."""

import json
import subprocess
import sys
from pathlib import Path

from disph.cli import main

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "Gravity" / "EvrardCollapse_3D"


def test_evrard_example_runs_and_plots(tmp_path):
    runs = tmp_path / "runs"
    for scheme in ("ssph", "disph"):
        code = main(["run", "--params", str(EXAMPLE / "params.toml"), "--scheme", scheme, "--resolution", "12",
                     "--t-end", "0.8", "--set", "output.snapshots=5", "--output", str(runs / scheme), "--quiet"])
        assert code == 0
    summary_path = tmp_path / "summary.json"
    subprocess.run([sys.executable, str(EXAMPLE / "plot_solution.py"), str(runs), "--figure",
                    str(tmp_path / "evrard.png"), "--summary", str(summary_path), "--shells", "200"],
                   check=True, capture_output=True)
    assert (tmp_path / "evrard.png").stat().st_size > 10_000
    summary = json.loads(summary_path.read_text())
    for scheme in ("ssph", "disph"):
        run = summary[scheme]
        assert run["particles"] == 912 and abs(run["profile_time"] - 0.8) < 1e-9
        # To t = 0.8 (before the bounce) the N = 20,672 run keeps energy to 3e-4; at ~900
        # particles the collapse is smoothed over a seventh of the mass, allow 3e-3.
        assert run["snapshot_energy_error_max"] < 3e-3
        # Infall before the bounce: E_kin(0.8) = 0.413 in the 1D reference (theory.md §11.6).
        # At 912 particles 128 neighbours span a seventh of the mass and the infall is
        # smoothed: measured 0.24 for both schemes; assert the collapse is under way and not
        # faster than the reference.
        assert 0.5 * 0.413 < run["kinetic_peak"] < 1.05 * 0.413
        # Binned v_r within 0.01 < r < 0.8 (infall speeds up to 1.6): measured 0.37, dominated by
        # the unresolved accretion shock at r ~ 0.14.
        assert run["radial_velocity_mean_abs_deviation"] < 0.5
