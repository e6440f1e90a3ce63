"""Plot the 3D Sod tube at t = 0.2: density, v_x and pressure of SSPH and DISPH particles
against the exact Riemann solution, around the main interface (|x - 1| < 0.5).  Prints
a JSON summary with the L1 errors.

    python plot_solution.py [--runs output] [--figure sod.png] [--summary FILE]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from disph.exact.riemann import sample_riemann
from disph.io.snapshot import read_snapshot

RUNS = (("ssph", "SSPH", "tab:red"), ("disph", "DISPH", "tab:blue"))
LEFT, RIGHT = (1.0, 0.0, 1.0), (0.125, 0.0, 0.1)  # (rho, v, P) of the problem's default


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parent
    parser.add_argument("--runs", type=Path, default=here / "output")
    parser.add_argument("--figure", type=Path, default=here / "sod.png")
    parser.add_argument("--summary", type=Path)
    args = parser.parse_args()

    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    summary = {}
    for name, label, colour in RUNS:
        path = max((args.runs / name).glob("snapshot_*.hdf5"))
        snap = read_snapshot(path)
        gas = snap.gas
        x = gas.positions[:, 0]
        window = np.abs(x - 1.0) < 0.5
        rho, v, p, _u = sample_riemann(x[window], snap.time, 1.0, LEFT, RIGHT, snap.gamma)
        values = {"density": gas.density_scheme[window], "v_x": gas.velocities[window, 0],
                  "pressure": gas.pressure[window]}
        run = json.loads((args.runs / name / "run.json").read_text())["summary"]
        summary[name] = {f"l1_{key}": float(np.mean(np.abs(values[key] - exact)))
                         for key, exact in zip(values, (rho, v, p))}
        summary[name].update(time=snap.time, particles=run["particles"], steps=run["steps"],
                             wall_seconds=run["wall_seconds"], relative_energy_error=run["relative_energy_error"])
        for ax, key in zip(axes, values):
            ax.plot(x[window], values[key], ".", ms=1.5, alpha=0.4, color=colour, label=label)
    xs = np.linspace(0.5, 1.5, 1000)
    exact = sample_riemann(xs, summary["disph"]["time"], 1.0, LEFT, RIGHT, 5.0 / 3.0)[:3]
    for ax, key, profile in zip(axes, ("density", "v_x", "pressure"), exact):
        ax.plot(xs, profile, "k-", lw=1, label="exact")
        ax.set_xlabel("x")
        ax.set_ylabel(key)
        ax.set_xlim(0.5, 1.5)
    axes[0].legend(markerscale=6)
    axes[1].set_title(f"3D Sod tube, t = {summary['disph']['time']:.2f}")
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=110)
    text = json.dumps(summary, indent=1)
    if args.summary:
        args.summary.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
