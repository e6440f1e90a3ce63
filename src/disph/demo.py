"""The built-in default comparison: SSPH vs DISPH on the 3D Sod tube and the 2D
hydrostatic square, with figures and a summary.  (The Santa Barbara comparison will
replace it as the default once the cosmological driver lands.)"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .config import RunParameters
from .hydro.schemes import disph, ssph
from .runner import run_problem


def run_demo(output: Path, resolution: int = 32) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .exact.riemann import sample_riemann
    from .io.snapshot import read_snapshot

    output.mkdir(parents=True, exist_ok=True)
    summary = {}
    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5))
    for scheme, colour in ((ssph.NAME, "tab:red"), (disph.NAME, "tab:blue")):
        params = RunParameters()
        params.problem.name = "sod"
        params.problem.resolution = 32
        params.hydro.scheme = scheme
        params.output.directory = str(output / f"sod_{scheme}")
        params.output.snapshots = 2
        sod = run_problem(params)
        snap = read_snapshot(sod / "snapshot_0001.hdf5")
        gas = snap.gas
        x = gas.positions[:, 0]
        for ax, key, label in zip(axes[0], ("density", "velocities", "pressure"), ("density", "v_x", "pressure")):
            y = getattr(gas, key)[:, 0] if key == "velocities" else getattr(gas, key)
            ax.plot(x, y, ".", ms=1.5, color=colour, alpha=0.5, label=scheme.upper())
            ax.set_xlabel("x")
            ax.set_ylabel(label)
        params = RunParameters()
        params.problem.name = "square"
        params.problem.resolution = resolution
        params.hydro.scheme = scheme
        params.output.directory = str(output / f"square_{scheme}")
        params.output.snapshots = 2
        params.time.t_end = 1.0
        square = run_problem(params)
        snap = read_snapshot(square / "snapshot_0001.hdf5")
        gas = snap.gas
        ax = axes[1, 0 if scheme == ssph.NAME else 1]
        sc = ax.scatter(gas.positions[:, 0], gas.positions[:, 1], c=gas.pressure, s=2, vmin=2.0, vmax=3.0,
                        cmap="coolwarm")
        ax.set_title(f"{scheme.upper()} hydrostatic square, t = 1: pressure")
        ax.set_aspect("equal")
        offset = np.abs(gas.positions[:, :2] - 0.5)
        near = np.abs(np.maximum(offset[:, 0], offset[:, 1]) - 0.25) < 0.1
        summary[scheme] = {
            "sod": json.loads((sod / "run.json").read_text())["summary"],
            "square": json.loads((square / "run.json").read_text())["summary"],
            "square_pressure_scatter_near_contact": float(np.std(gas.pressure[near]) / 2.5),
        }
    fig.colorbar(sc, ax=axes[1, 1], label="pressure")
    xs = np.linspace(0.5, 1.5, 800)
    rho, v, p, _u = sample_riemann(xs, 0.2, 1.0, (1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 5.0 / 3.0)
    for ax, y in zip(axes[0], (rho, v, p)):
        ax.plot(xs, y, "k-", lw=1, label="exact")
        ax.set_xlim(0.5, 1.5)
    axes[0, 0].legend(markerscale=6)
    axes[0, 1].set_title("3D Sod tube, t = 0.2")
    axes[1, 2].axis("off")
    axes[1, 2].text(0.0, 0.5, "\n".join(
        f"{s.upper()}: pressure scatter near contact {summary[s]['square_pressure_scatter_near_contact']:.3f}"
        for s in summary), fontsize=10)
    fig.tight_layout()
    fig.savefig(output / "comparison.png", dpi=110)
    (output / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps({s: summary[s]["square_pressure_scatter_near_contact"] for s in summary}))
    print(f"figures and summary in {output}")
    return summary
