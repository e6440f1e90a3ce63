"""Plot the mu-contact in the style of the paper's Fig. 20: P, T (mu kept) and mu (T kept)
against x at the last snapshot, DISPH left, SSPH + conductivity right, with the exact
equilibrium (P = T = 1, the initial mu step).  Prints a JSON summary.

    python plot_solution.py [--runs output] [--figure contact.png] [--summary FILE]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from disph.io.snapshot import read_snapshot

RUNS = (("disph", "DISPH"), ("ssph_ac", r"SSPH + AC ($\alpha_{AC,max} = 1$)"))


def last_snapshot(folder: Path) -> Path:
    snapshots = sorted(folder.glob("snapshot_*.hdf5"))
    if not snapshots:
        raise SystemExit(f"no snapshots in {folder}; run run.sh first")
    return snapshots[-1]


def profiles(path: Path) -> dict:
    snap = read_snapshot(path)
    gas = snap.gas
    gamma = snap.gamma
    x = gas.positions[:, 0]
    order = np.argsort(x)
    u = gas.internal_energy[order]
    mu = gas.mean_molecular_weight[order]
    return {
        "time": snap.time,
        "x": x[order],
        "pressure": gas.pressure[order],
        "temperature": (gamma - 1.0) * mu * u,  # mu kept: T = (gamma - 1) mu u (k_B/m_p = 1)
        "mu_if_t_kept": 1.0 / ((gamma - 1.0) * u),  # T kept at 1: mu = 1 / ((gamma - 1) u)
        "mu": mu,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parent
    parser.add_argument("--runs", type=Path, default=here / "output")
    parser.add_argument("--figure", type=Path, default=here / "contact.png")
    parser.add_argument("--summary", type=Path)
    args = parser.parse_args()

    fig, axes = plt.subplots(3, 2, figsize=(9, 8), sharex=True)
    summary = {}
    x_exact = np.linspace(0.0, 1.0, 1001)
    mu_exact = np.where((x_exact >= 0.25) & (x_exact < 0.75), 1.0, 2.0)
    for column, (name, label) in enumerate(RUNS):
        p = profiles(last_snapshot(args.runs / name))
        run = json.loads((args.runs / name / "run.json").read_text())["summary"]
        rows = (("pressure", "$P$", np.ones_like(x_exact)), ("temperature", r"$T$ ($\mu$ kept)", np.ones_like(x_exact)),
                ("mu_if_t_kept", r"$\mu$ ($T$ kept)", mu_exact))
        for row, (key, ylabel, exact) in enumerate(rows):
            ax = axes[row, column]
            ax.plot(x_exact, exact, "k-", lw=0.8, label="initial / exact")
            ax.plot(p["x"], p[key], "o", ms=2.5, color="tab:blue" if name == "disph" else "tab:red", label=label)
            if column == 0:
                ax.set_ylabel(ylabel)
        axes[0, column].set_title(f"{label}, t = {p['time']:.0f}")
        axes[0, column].set_ylim(0.8, 1.2)
        axes[1, column].set_ylim(0.5, 1.6)
        axes[2, column].set_ylim(0.8, 2.2)
        axes[2, column].set_xlabel("x")
        smeared = np.abs(p["mu_if_t_kept"] / p["mu"] - 1.0) > 0.1
        summary[name] = {
            "time": p["time"],
            "max_abs_pressure_error": float(np.abs(p["pressure"] - 1.0).max()),
            "rms_pressure_error": float(np.sqrt(np.mean((p["pressure"] - 1.0) ** 2))),
            "max_abs_temperature_error": float(np.abs(p["temperature"] - 1.0).max()),
            "particles_with_mu_off_by_10_percent": int(smeared.sum()),
            "particles": int(p["x"].size),
            "relative_energy_error": run["relative_energy_error"],
            "wall_seconds": run["wall_seconds"],
        }
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=110)
    text = json.dumps(summary, indent=1)
    if args.summary:
        args.summary.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
