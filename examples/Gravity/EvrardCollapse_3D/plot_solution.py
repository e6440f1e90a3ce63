"""Plot the Evrard collapse runs against the 1D Lagrangian reference (disph.exact.evrard_reference):
energies against time (seed Fig. 21), and radial profiles of density, pressure and radial
velocity at t = 0.8 (seed Figs. 22-23).  Prints a JSON summary per run: wall time, steps,
energy error at the end, the kinetic and thermal peaks, and the mean |log10| deviation of the
binned density and pressure profiles from the reference at t = 0.8.

    python plot_solution.py [RUNS] [--figure evrard.png] [--summary FILE] [--shells 3000]

RUNS holds one folder per run (ssph, disph, ssph_s, disph_s; missing ones are skipped),
each written by ``disph run evrard`` with a snapshot at t = 0.8.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from disph.exact.evrard1d import evrard_reference
from disph.io.snapshot import read_snapshot

RUNS = (("ssph", "SSPH", "tab:red", "-"), ("disph", "DISPH", "tab:blue", "-"),
        ("ssph_s", "SSPH(S)", "tab:orange", "--"), ("disph_s", "DISPH(S)", "tab:cyan", "--"))
PROFILE_TIME = 0.8
BINS = np.logspace(-2.3, 0.0, 41)


def radial_profile(path: Path):
    """Binned (r, rho, P, v_r) medians of one snapshot about the centre of mass."""
    snap = read_snapshot(path)
    gas = snap.gas
    x = gas.positions - np.average(gas.positions, axis=0, weights=gas.masses)
    r = np.linalg.norm(x, axis=1)
    v_r = np.einsum("ij,ij->i", gas.velocities, x) / np.maximum(r, 1e-12)
    which = np.digitize(r, BINS) - 1
    rows = []
    for b in range(len(BINS) - 1):
        sel = which == b
        if sel.sum() < 10:
            continue
        rows.append((np.sqrt(BINS[b] * BINS[b + 1]), np.median(gas.density[sel]),
                     np.median(gas.pressure[sel]), np.median(v_r[sel])))
    return snap.time, np.array(rows)


def snapshot_energy(gas: dict) -> float:
    """Kinetic + thermal + potential energy of a snapshot (the potential counts each pair once)."""
    m = gas.masses
    return float(np.sum(m * (0.5 * np.einsum("ij,ij->i", gas.velocities, gas.velocities)
                             + gas.internal_energy + 0.5 * gas.potential)))


def main() -> None:
    here = Path(__file__).resolve().parent
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="?", type=Path, default=here / "output")
    parser.add_argument("--figure", type=Path, default=here / "evrard.png")
    parser.add_argument("--summary", type=Path)
    parser.add_argument("--shells", type=int, default=3000, help="shells of the 1D reference (default 3000)")
    args = parser.parse_args()

    found = [run for run in RUNS if (args.runs / run[0] / "run.json").exists()]
    if not found:
        raise SystemExit(f"no runs (folders {', '.join(r[0] for r in RUNS)} with run.json) under {args.runs}")
    reference = evrard_reference(n_shells=args.shells, t_end=3.0, output_times=(PROFILE_TIME,))
    profile_ref = reference.profiles[PROFILE_TIME]

    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    ax_energy, ax_error, ax_blank = axes[0]
    ax_blank.axis("off")
    for values, label in ((reference.kinetic_energy, "kinetic"), (reference.thermal_energy, "thermal"),
                          (reference.potential_energy, "potential"), (reference.total_energy, "total")):
        ax_energy.plot(reference.times, values, "k-", lw=2.5, alpha=0.3,
                       label="1D reference" if label == "kinetic" else None)
    summary = {}
    for name, label, colour, style in found:
        log = json.loads((args.runs / name / "run.json").read_text())
        hist = log["history"]
        t = np.array([h["time"] for h in hist])
        kin, therm, pot = (np.array([h[k] for h in hist]) for k in ("kinetic_energy", "thermal_energy",
                                                                      "potential_energy"))
        total = kin + therm + pot
        for values in (kin, therm, pot, total):
            ax_energy.plot(t, values, style, color=colour, lw=1, label=label if values is kin else None)
        # Between synchronisation points the stored potentials of inactive particles are
        # stale, so the error curve uses the snapshots (all particles synchronised there).
        snapshots = sorted((args.runs / name).glob("snapshot_*.hdf5"))
        times, totals = [], []
        for p in snapshots:
            snap = read_snapshot(p)
            gas = snap.gas
            times.append(snap.time)
            totals.append(snapshot_energy(gas))
        totals = np.array(totals)
        ax_error.plot(times, (totals - totals[0]) / abs(totals[0]), style + "o", ms=3, color=colour, label=label)
        path = snapshots[int(np.argmin(np.abs(np.array(times) - PROFILE_TIME)))]
        t_snap, prof = radial_profile(path)
        rho_ref, v_ref, p_ref = profile_ref.interpolate(prof[:, 0])
        inside = (prof[:, 0] > 0.01) & (prof[:, 0] < 0.8)
        for ax, column in zip(axes[1], (1, 2, 3)):
            ax.plot(prof[:, 0], prof[:, column], "o" if style == "-" else "s", ms=3, mfc="none", color=colour,
                    label=label)
        peak_k = int(np.argmax(kin))
        peak_t = int(np.argmax(therm))
        summary[name] = {
            **log["summary"],
            "snapshot_energy_error_max": float(np.max(np.abs(totals - totals[0])) / abs(totals[0])),
            "kinetic_peak": float(kin[peak_k]), "kinetic_peak_time": float(t[peak_k]),
            "thermal_peak": float(therm[peak_t]), "thermal_peak_time": float(t[peak_t]),
            "profile_time": float(t_snap),
            "density_mean_abs_log10_deviation": float(np.mean(np.abs(np.log10(prof[inside, 1] / rho_ref[inside])))),
            "pressure_mean_abs_log10_deviation": float(np.mean(np.abs(np.log10(prof[inside, 2] / p_ref[inside])))),
            "radial_velocity_mean_abs_deviation": float(np.mean(np.abs(prof[inside, 3] - v_ref[inside]))),
        }
    for ax, values, key in zip(axes[1], (profile_ref.rho, profile_ref.pressure, profile_ref.v),
                               ("density", "pressure", "radial velocity")):
        ax.plot(profile_ref.r, values, "k-", lw=1, label="1D reference")
        ax.set_xscale("log")
        if key != "radial velocity":
            ax.set_yscale("log")
        ax.set_xlabel("r")
        ax.set_ylabel(key)
        ax.set_xlim(BINS[0], 1.0)
        ax.set_title(f"{key}, t = {PROFILE_TIME}")
    reference_peaks = {"kinetic": reference.extremum("kinetic"), "thermal": reference.extremum("thermal")}
    summary["reference"] = {"shells": args.shells, "kinetic_peak": reference_peaks["kinetic"][1],
                            "kinetic_peak_time": reference_peaks["kinetic"][0],
                            "thermal_peak": reference_peaks["thermal"][1],
                            "thermal_peak_time": reference_peaks["thermal"][0]}
    lines = [f"{'run':9s} {'steps':>6s} {'wall [s]':>9s} {'|dE/E|(3)':>10s} {'E_kin max':>10s}"]
    for name, label, _colour, _style in found:
        run = summary[name]
        lines.append(f"{label:9s} {run['steps']:6d} {run['wall_seconds']:9.0f} {run['relative_energy_error']:10.2e} "
                     f"{run['kinetic_peak']:10.3f}")
    lines.append(f"{'1D ref.':9s} {'':6s} {'':9s} {'':10s} {reference_peaks['kinetic'][1]:10.3f}")
    ax_blank.text(0.0, 0.9, "\n".join(lines), family="monospace", fontsize=9, va="top", transform=ax_blank.transAxes)
    ax_energy.set_xlabel("t")
    ax_energy.set_ylabel("energy")
    ax_energy.set_title("kinetic, thermal, potential, total")
    ax_energy.legend(fontsize=8)
    ax_error.set_xlabel("t")
    ax_error.set_ylabel("(E - E0) / |E0| at the snapshots")
    ax_error.legend(fontsize=8)
    axes[1][0].legend(fontsize=8)
    fig.suptitle(f"Evrard collapse, N = {summary[found[0][0]]['particles']:,}")
    fig.tight_layout()
    fig.savefig(args.figure, dpi=110)
    text = json.dumps(summary, indent=1)
    print(text)
    if args.summary:
        args.summary.write_text(text)


if __name__ == "__main__":
    main()
