"""Plot the hydrostatic square: particle positions coloured by pressure at the last
snapshot for SSPH and DISPH (the exact solution is the initial square at rest with
P = 2.5), and the pressure scatter near the contact against time.  Prints a JSON summary.

    python plot_solution.py [--runs output] [--figure square.png] [--summary FILE]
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

RUNS = (("ssph", "SSPH", "tab:red"), ("disph", "DISPH", "tab:blue"))
PRESSURE = 2.5


def near_contact_scatter(gas) -> float:
    x = gas.positions
    chebyshev = np.maximum(np.abs(x[:, 0] - 0.5), np.abs(x[:, 1] - 0.5))
    near = np.abs(chebyshev - 0.25) < 0.1
    return float(np.std(gas.pressure[near]) / PRESSURE)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parent
    parser.add_argument("--runs", type=Path, default=here / "output")
    parser.add_argument("--figure", type=Path, default=here / "square.png")
    parser.add_argument("--summary", type=Path)
    args = parser.parse_args()

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.3))
    summary = {}
    for column, (name, label, colour) in enumerate(RUNS):
        snapshots = sorted((args.runs / name).glob("snapshot_*.hdf5"))
        times, scatter = [], []
        for path in snapshots:
            snap = read_snapshot(path)
            gas = snap.gas
            times.append(snap.time)
            scatter.append(near_contact_scatter(gas))
        axes[2].plot(times, scatter, "o-", color=colour, label=label)
        x = gas.positions
        dense = gas.density_scheme > 2.0
        ax = axes[column]
        sc = ax.scatter(x[:, 0], x[:, 1], c=gas.pressure, s=3, vmin=2.0, vmax=3.0, cmap="coolwarm")
        ax.plot([0.25, 0.75, 0.75, 0.25, 0.25], [0.25, 0.25, 0.75, 0.75, 0.25], "k-", lw=0.8)
        ax.set_aspect("equal")
        ax.set_title(f"{label}: pressure, t = {snap.time:.1f}")
        run = json.loads((args.runs / name / "run.json").read_text())["summary"]
        summary[name] = {"times": times, "pressure_scatter_near_contact": scatter, "dense_particles": int(dense.sum()),
                         "particles": run["particles"], "steps": run["steps"], "wall_seconds": run["wall_seconds"],
                         "relative_energy_error": run["relative_energy_error"]}
    fig.colorbar(sc, ax=axes[:2], shrink=0.85, label="P")
    axes[2].set_xlabel("t")
    axes[2].set_ylabel("std(P) / P near the contact")
    axes[2].set_yscale("log")
    axes[2].legend()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=110, bbox_inches="tight")
    text = json.dumps(summary, indent=1)
    if args.summary:
        args.summary.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
