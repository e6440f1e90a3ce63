"""Plot the pressure pulse: P against the distance from the centre for SSPH and DISPH
at each snapshot (particles and shell means), with linear acoustics.  The initial bump in u (density uniform) has
no velocity, so the pressure perturbation obeys the wave equation with dp/dt = 0 at
t = 0; its spherical solution is p'(r, t) = [(r - ct) f(r - ct) + (r + ct) f(r + ct)] / (2r)
with f the (even) initial profile, summed here over the 27 nearest periodic images.
Prints a JSON summary.

    python plot_solution.py [--runs output] [--figure pulse.png] [--summary FILE]
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from disph.io.snapshot import read_snapshot

RUNS = (("ssph", "SSPH", "tab:red"), ("disph", "DISPH", "tab:blue"))
AMPLITUDE, WIDTH, U0, RHO0 = 1e-2, 0.1, 1.0, 1.0  # the problem's defaults (disph.ics.problems.sound_wave_3d)


def acoustic_pressure(points: np.ndarray, t: float, gamma: float) -> np.ndarray:
    """Linear-acoustics pressure at ``points`` (N, 3) in the periodic unit cube."""
    c = np.sqrt(gamma * (gamma - 1.0) * U0)
    p0 = (gamma - 1.0) * RHO0 * U0
    bump = (gamma - 1.0) * RHO0 * U0 * AMPLITUDE  # initial pressure excess at the centre

    def profile(s):
        return bump * np.exp(-s * s / (2.0 * WIDTH**2))

    total = np.full(points.shape[0], p0)
    for shift in itertools.product((-1.0, 0.0, 1.0), repeat=3):
        r = np.linalg.norm(points - 0.5 - np.asarray(shift), axis=1)
        r = np.maximum(r, 1e-9)
        total += ((r - c * t) * profile(r - c * t) + (r + c * t) * profile(r + c * t)) / (2.0 * r)
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parent
    parser.add_argument("--runs", type=Path, default=here / "output")
    parser.add_argument("--figure", type=Path, default=here / "pulse.png")
    parser.add_argument("--summary", type=Path)
    args = parser.parse_args()

    snapshots = {name: sorted((args.runs / name).glob("snapshot_*.hdf5")) for name, _, _ in RUNS}
    count = len(snapshots["disph"])
    fig, axes = plt.subplots(1, count, figsize=(4.3 * count, 3.8), sharey=True, squeeze=False)
    summary = {}
    for name, label, colour in RUNS:
        errors = []
        for ax, path in zip(axes[0], snapshots[name]):
            snap = read_snapshot(path)
            gas = snap.gas
            x = gas.positions
            r = np.linalg.norm(x - 0.5, axis=1)
            exact = acoustic_pressure(x, snap.time, snap.gamma)
            inside = r < 0.45
            errors.append(float(np.mean(np.abs(gas.pressure[inside] - exact[inside]))))
            ax.plot(r, gas.pressure, ".", ms=1.0, alpha=0.15, color=colour)
            # shell means: the 1 % wave under the lattice's kernel-sum noise
            edges = np.linspace(0.0, 0.5, 21)
            shell = np.digitize(r, edges) - 1
            filled = [k for k in range(edges.size - 1) if np.any(shell == k)]
            means = [gas.pressure[shell == k].mean() for k in filled]
            ax.plot(0.5 * (edges[filled] + edges[np.array(filled) + 1]), means, "o-", ms=3, color=colour,
                    label=f"{label} (shell means)")
            rs = np.linspace(0.0, 0.5, 300)
            line = np.column_stack([0.5 + rs, np.full_like(rs, 0.5), np.full_like(rs, 0.5)])
            ax.plot(rs, acoustic_pressure(line, snap.time, snap.gamma), "k-", lw=1,
                    label="linear acoustics (along x)" if name == "disph" else None)
            ax.set_title(f"t = {snap.time:.2f}")
            ax.set_xlabel("r")
            ax.set_xlim(0, 0.5)
            ax.set_ylim(0.655, 0.68)
        run = json.loads((args.runs / name / "run.json").read_text())["summary"]
        summary[name] = {"l1_pressure_error_r_lt_0.45": errors, "particles": run["particles"], "steps": run["steps"],
                         "wall_seconds": run["wall_seconds"], "relative_energy_error": run["relative_energy_error"]}
    axes[0, 0].set_ylabel("P")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=110)
    text = json.dumps(summary, indent=1)
    if args.summary:
        args.summary.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
