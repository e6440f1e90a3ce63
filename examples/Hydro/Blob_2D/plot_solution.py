"""Plot the blob runs: cold-cloud mass fraction (rho > 0.64 rho_cl, T < 0.9 T_amb, Agertz et
al. 2007) against t / t_KH for SSPH, SSPH + AC and DISPH, and density maps that follow the cloud
(a slab |x - x_cloud| < R in 3D) at four times.  Works for the 2D and the 3D example.  Prints a
JSON summary.

    python plot_solution.py [--runs output] [--figure blob.png] [--summary FILE]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from disph.ics.instabilities import blob, cold_cloud_mass, temperature
from disph.io.snapshot import read_snapshot

RUNS = (("ssph", "SSPH", "tab:red"), ("ssph_ac", "SSPH + AC", "tab:orange"), ("disph", "DISPH", "tab:blue"))
MAP_TIMES_KH = (0.0, 1.0, 2.0, 3.0)
MAP_LENGTH = 14.0  # cloud radii shown along the wind, centred on the cloud


def history(folder: Path):
    snapshots = sorted(folder.glob("snapshot_*.hdf5"))
    if not snapshots:
        raise SystemExit(f"no snapshots in {folder}; run run.sh first")
    snap = read_snapshot(snapshots[0])
    # the problem's own parameters (cloud density, T_amb, t_KH) from the same generator
    problem = blob(int(snap.parameters["resolution"]), dim=snap.dimension)
    extra = problem.extra
    times, cold, frames = [], [], {}
    for path in snapshots:
        snap = read_snapshot(path)
        gas = snap.gas
        t = temperature(gas.internal_energy, gas.mean_molecular_weight, snap.gamma)
        cold.append(cold_cloud_mass(gas.masses, gas.density_scheme, t, extra["cloud_density"],
                                    extra["ambient_temperature"]))
        times.append(snap.time / extra["t_kh"])
        frames[round(times[-1], 3)] = (gas.positions, gas.density_scheme, gas.particle_ids)
    cold = np.array(cold)
    return np.array(times), cold / cold[0], cold[0] / extra["cloud_mass"], frames, problem


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parent
    parser.add_argument("--runs", type=Path, default=here / "output")
    parser.add_argument("--figure", type=Path, default=here / "blob.png")
    parser.add_argument("--summary", type=Path)
    args = parser.parse_args()

    results = {name: history(args.runs / name) for name, _, _ in RUNS}
    problem = next(iter(results.values()))[4]
    dim = problem.dim
    box = np.asarray(problem.box_size)
    centre = problem.extra["cloud_centre"]
    cloud_ids = problem.extra["cloud_ids"]
    fig = plt.figure(figsize=(14, 7.5))
    grid = fig.add_gridspec(len(RUNS), 1 + len(MAP_TIMES_KH), width_ratios=[3.2] + [1.0] * len(MAP_TIMES_KH))
    ax_f = fig.add_subplot(grid[:, 0])
    summary = {"dimension": dim, "particles": len(problem.gas), "cloud_particles": len(problem.extra["cloud_ids"]),
               "t_kh": problem.extra["t_kh"]}
    for row, (name, label, colour) in enumerate(RUNS):
        t_kh, fraction, initial, frames, _ = results[name]
        ax_f.plot(t_kh, fraction, "o-", ms=3, color=colour, label=label)
        run = json.loads((args.runs / name / "run.json").read_text())["summary"]
        late = t_kh >= 1.0
        summary[name] = {"times_t_kh": [float(t) for t in t_kh], "cold_fraction": [float(f) for f in fraction],
                         "mean_fraction_after_1_t_kh": float(np.mean(fraction[late])) if late.any() else None,
                         "initial_cold_over_cloud_mass": float(initial), "steps": run["steps"],
                         "wall_seconds": run["wall_seconds"], "relative_energy_error": run["relative_energy_error"]}
        for column, wanted in enumerate(MAP_TIMES_KH):
            ax = fig.add_subplot(grid[row, 1 + column])
            key = min(frames, key=lambda k: abs(k - wanted))
            x, rho, ids = frames[key]
            # follow the cloud down the periodic tunnel: centre on its particles' (circular) mean
            length = box[-1]
            phase = np.exp(2j * np.pi * x[np.isin(ids, cloud_ids), -1] / length).mean()
            along = (x[:, -1] - np.angle(phase) * length / (2 * np.pi) + 0.5 * length) % length - 0.5 * length
            keep = np.abs(along) < 0.5 * MAP_LENGTH
            if dim == 3:  # a slab through the cloud's initial centre
                keep &= np.abs(x[:, 0] - centre[0]) < 1.0
            across, along, rho = x[keep, -2], along[keep], rho[keep]
            order = np.argsort(rho)
            ax.scatter(across[order], along[order], c=np.log10(rho[order]), s=0.5 if dim == 2 else 1.5, vmin=-0.3,
                       vmax=1.2, cmap="magma", rasterized=True)
            ax.set_xlim(0, box[-2])
            ax.set_ylim(-0.5 * MAP_LENGTH, 0.5 * MAP_LENGTH)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(f"t = {key:.1f} $t_{{KH}}$", fontsize=9)
            if column == 0:
                ax.set_ylabel(label, fontsize=9)
    ax_f.set_xlabel(r"$t / t_{KH}$")
    ax_f.set_ylabel(r"cold cloud mass fraction ($\rho > 0.64\rho_{cl}$, $T < 0.9T_{amb}$)")
    peak = max(float(np.max(r[1])) for r in results.values())
    ax_f.set_ylim(0, max(1.1, 1.05 * peak))  # compression can push more mass past the density cut
    ax_f.set_title(f"{dim}D blob, {len(problem.gas)} particles ({len(problem.extra['cloud_ids'])} in the cloud)")
    ax_f.legend()
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=80)
    text = json.dumps(summary, indent=1)
    if args.summary:
        args.summary.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
