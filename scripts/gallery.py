"""Run every hydro test example at its example resolution and write the gallery into docs/.

For each entry below this script runs ``examples/Hydro/<Example>/run.sh`` (which calls
``disph run`` once per scheme), then the example's ``plot_solution.py``, and writes
``docs/gallery/figures/<slug>.png`` plus a page ``docs/gallery/<slug>.md`` with the
set-up, the measured runtime, what the test shows and the numbers the plot script
measured; ``docs/gallery/index.md`` lists them all.

    python scripts/gallery.py                     # everything (about 50 minutes on 2 cores)
    python scripts/gallery.py --only contact kh   # some entries
    python scripts/gallery.py --skip blob3d
    python scripts/gallery.py --quick             # smoke run: tiny end times, figures to <work>/docs
    python scripts/gallery.py --replot            # figures and pages again from the runs in --work

Environment: ``DISPH`` (the command the run scripts call, default ``disph``),
``NUMBA_NUM_THREADS`` (threads).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "Hydro"


@dataclass(frozen=True)
class Entry:
    slug: str
    example: str
    title: str
    setup: str
    shows: str
    reference: str
    quick: str  # extra `disph run` arguments for --quick
    threads: int | None = None  # cap on NUMBA_NUM_THREADS (tiny problems run faster on one thread)


GALLERY = (
    Entry(
        "sod", "SodShock_3D", "Sod shock tube (3D)",
        "Periodic box [0, 2) x [0, w)^2, rho = 1, P = 1 for x < 1 and rho = 0.125, P = 0.1 beyond "
        "(equal-mass lattices, 14,400 particles), gamma = 5/3, 128 +- 8 neighbours, t = 0.2.",
        "Shock, contact and rarefaction against the exact Riemann solution. DISPH has no pressure blip "
        "at the contact; both schemes spread each jump over about two support radii.",
        "Exact Riemann solution (`disph.exact.riemann`).",
        "--t-end 0.01",
    ),
    Entry(
        "pulse", "PressurePulse_3D", "Adiabatic pressure pulse (3D)",
        "Periodic unit cube, 16^3 particles on a jittered lattice, uniform density, a Gaussian bump "
        "(sigma = 0.1, 1 %) in u at the centre, gamma = 5/3, t = 0.5.",
        "A smooth flow without shocks: the bump leaves as a spherical sound wave. Its amplitude is "
        "comparable to the kernel-sum noise of the jittered lattice (a few per cent per particle), so the "
        "shell means follow linear acoustics only roughly; the run checks smooth flow and energy "
        "conservation more than it resolves the wave.",
        "Linear acoustics of an isochoric bump, summed over periodic images (in plot_solution.py).",
        "--t-end 0.02",
    ),
    Entry(
        "square", "SquareTest_2D", "Hydrostatic square (2D)",
        "Periodic unit box, rho = 4 inside the central square of side 1/2, rho = 1 outside, P = 2.5, at "
        "rest; equal masses (1792 particles), 32 neighbours, t = 4.",
        "DISPH keeps the contact in pressure equilibrium and the square's corners; SSPH's pressure blip "
        "at the contact acts as a surface tension that rounds the square into a blob.",
        "The initial state (a static equilibrium).",
        "--t-end 0.05",
    ),
    Entry(
        "contact", "ContactMu_1D", "Composition (mu) contact (1D), paper Fig. 20",
        "Periodic 0 <= x < 1, mu = 1 in 0.25 <= x < 0.75 and mu = 2 outside, P = T = 1 (k_B/m_p = 1), "
        "rho = mu, gamma = 5/3; 150 equal-mass particles, 8 neighbours, t = 100 (about 100 crossings).",
        "DISPH keeps P and T flat and the mu step sharp. SSPH with artificial conductivity "
        "(alpha_AC,max = 1) removes SSPH's pressure blip by diffusing u, which either puts spikes into T "
        "(if mu is kept) or smears mu (if T is kept): the two readings of the paper's Fig. 20.",
        "P = T = 1 and the initial mu step.",
        "--t-end 1 --set output.snapshots=2",
        threads=1,
    ),
    Entry(
        "kelvin_helmholtz", "KelvinHelmholtz_2D", "Kelvin-Helmholtz instability (2D, McNally et al. 2012)",
        "Periodic unit box, P = 2.5, smooth shear layers of width 0.025 at y = 1/4, 3/4, density contrast "
        "2, v_x = +-0.5, seed v_y = 0.01 sin(4 pi x); 128 particles per unit length in the light gas "
        "(24.8k equal-mass particles), 64 neighbours, t = 2.",
        "Growth of the seeded mode's amplitude against linear theory. At 32 neighbours the kernel-sum "
        "noise swamps the 1 % seed at these resolutions (DISPH rate 2.0-2.3 at 64^2, 2.15 at 128^2); with "
        "64 neighbours DISPH matches theory at 64^2 and 128^2. SSPH is slower at 64^2 (rate -9 %, M(t = 1) "
        "-18 %) but nearly catches up at 128^2: with smooth layers and contrast 2, SSPH's surface-tension "
        "error is mild. DISPH's density q/u is noisy where the rolls mix gas of different u.",
        "Eigenvalue growth rate (`disph.exact.kelvin_helmholtz.kh_growth_rate`, 2.832) and the "
        "linearised initial value problem (examples/Hydro/KelvinHelmholtz_2D/linear_mode.py).",
        "--resolution 32 --t-end 0.1 --set output.snapshots=3",
    ),
    Entry(
        "blob2d", "Blob_2D", "Blob test (2D variant of Agertz et al. 2007)",
        "A cylindrical cloud of radius R = 1 and density contrast chi = 10 in pressure equilibrium with a "
        "Mach 2.7 wind, periodic tunnel 10 R x 30 R; 4 ambient spacings per R (5248 equal-mass particles, "
        "500 in the cloud), 32 neighbours, t = 4 t_KH with t_KH = 1.6 x 2 R chi^(1/2) / v_wind.",
        "Cold-cloud mass fraction (rho > 0.64 rho_cl, T < 0.9 T_amb) against time for SSPH, SSPH + AC and "
        "DISPH. SSPH's surface tension keeps the cloud together longest; conductivity and DISPH let the "
        "Kelvin-Helmholtz and Rayleigh-Taylor modes strip it.",
        "None (a qualitative comparison; grid codes destroy the cloud within a few t_KH).",
        "--resolution 2 --t-end 0.3 --set output.snapshots=2",
    ),
    Entry(
        "blob3d", "Blob_3D", "Blob test (3D, Agertz et al. 2007 tunnel)",
        "A spherical cloud (R = 1, chi = 10) in a Mach 2.7 wind, periodic tunnel 10 R x 10 R x 30 R; only 2 "
        "ambient spacings per R (24,272 equal-mass particles, 304 in the cloud), 128 +- 8 neighbours, "
        "t = 4 t_KH.",
        "The same diagnostic as the 2D variant in the original geometry, at a resolution where the cloud "
        "is only about three support radii across: a smoke test of the 3D set-up rather than a converged "
        "result.",
        "None (qualitative).",
        "--t-end 0.1 --set output.snapshots=2",
    ),
)


def format_value(value) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        if math.isnan(value):
            return "n/a"
        return f"{value:.4g}"
    return str(value)


def numbers_table(summary: dict) -> str:
    """A markdown table of the scalar numbers the plot script reported, one column per run."""
    runs = {k: v for k, v in summary.items() if isinstance(v, dict)}
    shared = {k: v for k, v in summary.items() if not isinstance(v, (dict, list))}
    lines = []
    if shared:
        lines += ["| quantity | value |", "|---|---|"]
        lines += [f"| {k} | {format_value(v)} |" for k, v in shared.items()]
        lines.append("")
    if runs:
        keys = []
        for values in runs.values():
            keys += [k for k, v in values.items() if not isinstance(v, (list, dict)) and k not in keys]
        lines += ["| quantity | " + " | ".join(runs) + " |", "|---|" + "---|" * len(runs)]
        for key in keys:
            lines.append(f"| {key} | " + " | ".join(format_value(runs[r].get(key, "")) for r in runs) + " |")
        series = sorted({k for values in runs.values() for k, v in values.items() if isinstance(v, list)})
        if series:
            lines += ["", "Series (one value per snapshot):", ""]
            for key in series:
                for run, values in runs.items():
                    if key in values:
                        lines.append(f"- {run} `{key}`: " + ", ".join(format_value(v) for v in values[key]))
    return "\n".join(lines)


def write_page(docs: Path, entry: Entry, timing: dict, summary: dict) -> None:
    folder = f"examples/Hydro/{entry.example}"
    text = f"""# {entry.title}

![{entry.title}](figures/{entry.slug}.png)

**Set-up.** {entry.setup}

**What it shows.** {entry.shows}

**Reference.** {entry.reference}

**Runtime.** {timing["wall_seconds"] / 60:.1f} min for all runs of the example together (measured
{timing["date"]} on {timing["cores"]} cores, NUMBA_NUM_THREADS={timing["threads"]}, numba cache warm).

**Run it.**

    bash {folder}/run.sh
    python {folder}/plot_solution.py

**Measured.**

{numbers_table(summary)}
"""
    (docs / f"{entry.slug}.md").write_text(text)


def write_index(docs: Path) -> None:
    lines = ["# Hydro test gallery", "",
             "Every page is written by `python scripts/gallery.py`, which runs the examples in",
             "`examples/Hydro/` at their example resolution and records the figures and numbers.", ""]
    for entry in GALLERY:
        if (docs / f"{entry.slug}.md").exists():
            lines.append(f"- [{entry.title}]({entry.slug}.md)")
    if (docs / "evrard.md").exists():  # written by hand from the Evrard example (too long for this script)
        lines.append("- [Evrard collapse (3D, self-gravity)](evrard.md) — from "
                     "`examples/Gravity/EvrardCollapse_3D/run.sh`, not the gallery script")
    (docs / "index.md").write_text("\n".join(lines) + "\n")


def run_entry(entry: Entry, work: Path, docs: Path, quick: bool, replot: bool = False) -> float:
    folder = EXAMPLES / entry.example
    out = work / entry.slug
    if out.exists() and not replot:
        shutil.rmtree(out)
    env = dict(os.environ)
    if quick:
        env["EXTRA"] = entry.quick
    if entry.threads is not None:
        current = int(env.get("NUMBA_NUM_THREADS", os.cpu_count() or 1))
        env["NUMBA_NUM_THREADS"] = str(min(current, entry.threads))
    record = out / "gallery_run.json"
    if replot:  # reuse the runs in ``out`` and the runtime recorded with them
        if not record.exists():
            raise SystemExit(f"--replot: no gallery run of {entry.slug} in {out}")
        timing = json.loads(record.read_text())
    else:
        start = time.perf_counter()
        subprocess.run(["bash", str(folder / "run.sh"), str(out)], check=True, env=env)
        timing = {"wall_seconds": time.perf_counter() - start, "date": datetime.date.today().isoformat(),
                  "threads": env.get("NUMBA_NUM_THREADS", str(os.cpu_count())), "cores": os.cpu_count()}
        record.write_text(json.dumps(timing))
    figure = docs / "figures" / f"{entry.slug}.png"
    summary_path = out / "summary.json"
    subprocess.run([sys.executable, str(folder / "plot_solution.py"), "--runs", str(out), "--figure", str(figure),
                    "--summary", str(summary_path)], check=True, env=env, stdout=subprocess.DEVNULL)
    summary = json.loads(summary_path.read_text())
    write_page(docs, entry, timing, summary)
    return timing["wall_seconds"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    slugs = [e.slug for e in GALLERY]
    parser.add_argument("--only", nargs="+", choices=slugs, help="run only these entries")
    parser.add_argument("--skip", nargs="+", choices=slugs, default=[], help="leave these entries out")
    parser.add_argument("--quick", action="store_true", help="tiny end times (smoke test); pages go to <work>/docs")
    parser.add_argument("--replot", action="store_true",
                        help="do not run: redo figures and pages from the runs already in --work")
    parser.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "disph-gallery",
                        help="folder for the runs' snapshots (default: a folder in the system's temporary directory)")
    parser.add_argument("--docs", type=Path, help="gallery folder (default docs/gallery)")
    args = parser.parse_args(argv)
    docs = args.docs or (args.work / "docs" if args.quick else ROOT / "docs" / "gallery")
    (docs / "figures").mkdir(parents=True, exist_ok=True)
    chosen = [e for e in GALLERY if (args.only is None or e.slug in args.only) and e.slug not in args.skip]
    for entry in chosen:
        print(f"[gallery] {entry.slug}: {'replotting' if args.replot else 'running'} {entry.example}", flush=True)
        wall = run_entry(entry, args.work, docs, args.quick, args.replot)
        print(f"[gallery] {entry.slug}: {wall / 60:.1f} min -> {docs / (entry.slug + '.md')}", flush=True)
    write_index(docs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
