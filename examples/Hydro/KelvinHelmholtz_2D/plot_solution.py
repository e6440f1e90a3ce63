"""Plot the Kelvin-Helmholtz runs: mode amplitude M(t) of DISPH and SSPH against linear
theory (the initial value problem of linear_mode.py and the eigenvalue growth rate of
disph.exact.kelvin_helmholtz), and density maps at the last snapshot.  Prints a JSON
summary with the fitted growth rates.

    python plot_solution.py [--runs output] [--figure kelvin_helmholtz.png] [--summary FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from disph.exact.kelvin_helmholtz import kh_growth_rate
from disph.ics.instabilities import growth_rate_fit, kh_mode_amplitude
from disph.io.snapshot import read_snapshot

sys.path.insert(0, str(Path(__file__).resolve().parent))
from linear_mode import linear_mode_amplitude

RUNS = (("disph", "DISPH", "tab:blue"), ("ssph", "SSPH", "tab:red"))


def amplitude_history(folder: Path):
    snapshots = sorted(folder.glob("snapshot_*.hdf5"))
    if not snapshots:
        raise SystemExit(f"no snapshots in {folder}; run run.sh first")
    times, amplitudes = [], []
    for path in snapshots:
        snap = read_snapshot(path)
        gas = snap.gas
        times.append(snap.time)
        amplitudes.append(kh_mode_amplitude(gas.positions, gas.velocities, gas.masses, gas.density_scheme))
    return np.array(times), np.array(amplitudes), read_snapshot(snapshots[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parent
    parser.add_argument("--runs", type=Path, default=here / "output")
    parser.add_argument("--figure", type=Path, default=here / "kelvin_helmholtz.png")
    parser.add_argument("--summary", type=Path)
    args = parser.parse_args()

    reference_rate = kh_growth_rate().growth_rate
    fig = plt.figure(figsize=(13, 4.6))
    ax_m = fig.add_subplot(1, 3, 1)
    histories = {name: amplitude_history(args.runs / name) for name, _, _ in RUNS}
    t_max = max(h[0][-1] for h in histories.values())
    t_linear = np.arange(0.0, t_max + 1e-9, 0.025)
    m_linear = linear_mode_amplitude(t_linear)
    ax_m.semilogy(t_linear, m_linear, "k-", lw=1, label="linear theory (initial value problem)")
    anchor = np.argmin(np.abs(m_linear - 0.03))
    ax_m.semilogy(t_linear, m_linear[anchor] * np.exp(reference_rate * (t_linear - t_linear[anchor])), "k:", lw=1,
                  label=rf"$e^{{\sigma t}}$, $\sigma$ = {reference_rate:.3f}")
    summary = {"reference_growth_rate": reference_rate,
               "linear_ivp_growth_rate_fit": growth_rate_fit(t_linear, m_linear)}
    for column, (name, label, colour) in enumerate(RUNS):
        times, amplitudes, snap = histories[name]
        gas = snap.gas
        rate = growth_rate_fit(times, amplitudes)
        ax_m.semilogy(times, amplitudes, "o-", ms=3, color=colour, label=f"{label}: fitted rate {rate:.2f}")
        run = json.loads((args.runs / name / "run.json").read_text())["summary"]
        at_one = int(np.argmin(np.abs(times - 1.0)))
        summary[name] = {"growth_rate_fit": rate, "relative_to_reference": rate / reference_rate,
                         "amplitude_at_t1": float(amplitudes[at_one]), "time_of_amplitude": float(times[at_one]),
                         "linear_ivp_amplitude_at_t1": float(np.interp(times[at_one], t_linear, m_linear)),
                         "particles": run["particles"], "steps": run["steps"], "wall_seconds": run["wall_seconds"],
                         "relative_energy_error": run["relative_energy_error"]}
        ax = fig.add_subplot(1, 3, 2 + column)
        x = gas.positions
        sc = ax.scatter(x[:, 0], x[:, 1], c=gas.density_scheme, s=0.6, vmin=0.9, vmax=2.1, cmap="viridis",
                        rasterized=True)
        ax.set_aspect("equal")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_title(f"{label}: density, t = {snap.time:.2f}")
    ax_m.axhspan(0.015, 0.06, color="0.9", zorder=0, label="fit window")
    ax_m.set_xlabel("t")
    ax_m.set_ylabel("mode amplitude M")
    ax_m.set_ylim(3e-3, 0.5)
    ax_m.legend(fontsize=7, loc="upper left")
    fig.colorbar(sc, ax=fig.axes[1:], shrink=0.85, label=r"$\rho$")
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=110, bbox_inches="tight")
    text = json.dumps(summary, indent=1)
    if args.summary:
        args.summary.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
