"""Rebuild the tables and figures of docs/santa_barbara.md from the campaign's run folders.

    python scripts/campaign_report.py RUNS          # analyse, write figures and refresh the doc's tables
    python scripts/campaign_report.py RUNS --dry    # print the tables only

RUNS is the folder that ``scripts/campaign.sh RUNS`` fills (``RUNS/sb<N>/<label>/snapshot_*.hdf5``).
Each comparison set below is analysed with ``disph.analysis.analyze_runs`` (the figures of
``disph analyze``) into ``RUNS/analysis/<set>/``; the doc's figures are those figures, side by
side where the doc shows two, reduced to a 128-colour palette so that each stays under ~150 kB.
Only finished runs (``run.json`` says so) enter figures and result tables; the status table
lists every run of the queue.  The tables replace the text between ``<!-- BEGIN campaign:NAME -->``
and ``<!-- END campaign:NAME -->`` in the doc; everything else in the doc is left as written.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "santa_barbara.md"
FIGURES = ROOT / "docs" / "figures" / "santa_barbara"
MAX_FIGURE_BYTES = 150_000

GRIDS = (32, 64, 128)
LABELS = ("ssph", "disph", "ssph_ac0.01", "ssph_ac0.1", "ssph_ac1", "ssph_ac5")
QUEUED = {32: LABELS, 64: LABELS[:5], 128: ()}
"""The runs scripts/campaign.sh queues, per grid size (128^3 waits for the speed work)."""

# name -> (runs as (grid, label), analyze_runs options)
SETS = {
    "sb32_schemes": ([(32, "ssph"), (32, "disph")], dict(clumps="last", maps=True)),
    "sb32_ac": ([(32, label) for label in LABELS], dict(clumps="none", maps=False)),
    "sb64_schemes": ([(64, "ssph"), (64, "disph")], dict(clumps="last", maps=True)),
    "sb64_ac": ([(64, label) for label in LABELS[:5]], dict(clumps="none", maps=False)),
    "resolution": ([(32, "ssph"), (32, "disph"), (64, "ssph"), (64, "disph")], dict(clumps="none", maps=False)),
}

# doc figure -> (set, source figures of that set, "h" side by side / "v" stacked)
DOC_FIGURES = {
    "sb32_profiles.png": ("sb32_schemes", ["profiles.png"], "h"),
    "sb32_profile_evolution.png": ("sb32_schemes", ["profile_evolution.png"], "h"),
    "sb32_core_history.png": ("sb32_ac", ["core_radius.png", "core_entropy.png"], "h"),
    "sb32_entropy_profiles_ac.png": ("sb32_ac", ["entropy_profiles.png"], "h"),
    "sb32_maps.png": ("sb32_schemes", ["maps_ssph.png", "maps_disph.png"], "v"),
    "sb32_entropy_distribution.png": ("sb32_schemes", ["entropy_distribution_ssph.png",
                                                        "entropy_distribution_disph.png"], "h"),
    "sb64_profiles.png": ("sb64_schemes", ["profiles.png"], "h"),
    "sb64_core_history.png": ("sb64_ac", ["core_radius.png", "core_entropy.png"], "h"),
    "sb64_entropy_profiles_ac.png": ("sb64_ac", ["entropy_profiles.png"], "h"),
    "sb64_clump_mass_functions.png": ("sb64_schemes", ["clump_mass_functions.png"], "h"),
    "resolution_entropy_profiles.png": ("resolution", ["entropy_profiles.png"], "h"),
}

HISTORY_REDSHIFTS = (3.0, 2.0, 1.0, 0.5, 0.0)

# The seed's values (Saitoh & Makino 2016 §4.1, §4.4, §4.5 and §5), as the doc quotes them.
SEED_Z0_ROWS = (
    "| seed, 2 × 128³ and 2 × 256³, SSPH | ~2,900 (mean of its 4 runs) | ~1.4 (mean of its 4 runs) "
    "| 0.093–0.094 | none at 2 × 256³ (cusp) | below −4 |",
    "| seed, 2 × 128³ and 2 × 256³, DISPH | ~2,900 | ~1.4 | 0.097–0.098 | ~150 | ~ −4 |",
    "| seed, 2 × 256³, SSPH+AC α_AC,max ≥ 0.1 | – | – | – | 220–280 | rising with α_AC,max |",
    "| Frenk et al. 1999, twelve codes (theory.md §10.2) | ~2,700 | ~1.1 | SPH ~0.09, mesh ~0.1 | mesh: flat core "
    "| mesh ~ −3 (± 1) |",
)


def run_dir(runs: Path, grid: int, label: str) -> Path:
    return runs / f"sb{grid}" / label


def run_status(runs: Path, grid: int, label: str) -> dict:
    """State of one queued run: finished / running or stopped (with its last snapshot) / not started."""
    folder = run_dir(runs, grid, label)
    snapshots = sorted(folder.glob("snapshot_*.hdf5"))
    status = {"grid": grid, "label": label, "snapshots": len(snapshots), "state": "not started",
              "last_redshift": math.nan, "steps": None, "wall_seconds": None}
    info = folder / "run.json"
    if info.is_file():
        record = json.loads(info.read_text())
        record = record.get("summary", record)  # run.json: {"summary", "parameters", "history"}; older: flat
        status.update(steps=record["steps"], wall_seconds=record["wall_seconds"])
        status["state"] = "finished" if record["finished"] else "stopped (checkpoint)"
    elif (folder / "checkpoint.hdf5").is_file() or snapshots:
        status["state"] = "running or stopped (checkpoint)"
    elif (runs / "logs" / f"sb{grid}_{label}.log").is_file():
        status["state"] = "started (no checkpoint yet)"
    if snapshots:
        import h5py

        with h5py.File(snapshots[-1], "r") as f:
            status["last_redshift"] = float(np.ravel(f["Header"].attrs["Redshift"])[0])
    return status


def analyse(runs: Path, name: str, finished: set) -> Path | None:
    """Run analyze_runs on the finished runs of one set; None when fewer than two are finished."""
    from disph.analysis import analyze_runs

    members, options = SETS[name]
    members = [m for m in members if m in finished]
    grids = {grid for grid, _ in members}
    if len(members) < 2 or (name == "resolution" and len(grids) < 2):
        return None
    labels = [label if len(grids) == 1 else f"{label} {grid}³" for grid, label in members]
    output = runs / "analysis" / name
    print(f"analysing {name}: {', '.join(labels)}", flush=True)
    analyze_runs([run_dir(runs, g, lab) for g, lab in members], output, labels=labels, verbose=False, **options)
    return output


def write_figure(sources: list[Path], layout: str, target: Path) -> None:
    """Join ``sources`` side by side ("h") or stacked ("v"), palette-reduce and shrink to the byte limit."""
    from PIL import Image

    images = [Image.open(p).convert("RGB") for p in sources]
    if layout == "h":
        height = max(im.height for im in images)
        canvas = Image.new("RGB", (sum(im.width for im in images), height), "white")
        x = 0
        for im in images:
            canvas.paste(im, (x, 0))
            x += im.width
    else:
        width = max(im.width for im in images)
        canvas = Image.new("RGB", (width, sum(im.height for im in images)), "white")
        y = 0
        for im in images:
            canvas.paste(im, (0, y))
            y += im.height
    scale = min(1.0, 1600 / canvas.width)
    while True:
        size = (max(1, round(canvas.width * scale)), max(1, round(canvas.height * scale)))
        small = canvas.resize(size, Image.LANCZOS) if scale < 1.0 else canvas
        small.quantize(colors=128).save(target, optimize=True)
        if target.stat().st_size <= MAX_FIGURE_BYTES or scale < 0.3:
            return
        scale *= 0.85


def summary_runs(analysis: Path | None) -> dict:
    """label -> list of snapshot records of one analysis (empty without one)."""
    if analysis is None:
        return {}
    summary = json.loads((analysis / "summary.json").read_text())
    return {run["label"]: run for run in summary["runs"]}


def fmt(value, spec: str, scale: float = 1.0) -> str:
    if value is None or not isinstance(value, (int, float)) or not math.isfinite(value):
        return "–"
    return format(value * scale, spec).replace("-", "−")


def status_table(statuses: list[dict]) -> str:
    lines = ["| grid | run | state | snapshots | last z | steps | step time [s] |", "|---|---|---|---|---|---|---|"]
    for s in statuses:
        lines.append(f"| 2 × {s['grid']}³ | {s['label']} | {s['state']} | {s['snapshots']} | "
                     f"{fmt(s['last_redshift'], '.3f')} | {s['steps'] if s['steps'] is not None else '–'} | "
                     f"{fmt(s['wall_seconds'], '.0f')} |")
    for grid in GRIDS:
        if not QUEUED[grid]:
            lines.append(f"| 2 × {grid}³ | all | not queued (run time, see the text) | – | – | – | – |")
    return "\n".join(lines)


def z0_table(grid_runs: dict) -> str:
    lines = ["| run | R200 [kpc] | M200 [10¹⁵ M⊙] | f_gas | r_core (Eq. C1) [kpc] | s_core | "
             "clumps in R200 |", "|---|---|---|---|---|---|---|"]
    for grid, runs in grid_runs.items():
        for label, run in runs.items():
            last = run["snapshots"][-1]
            clumps = run.get("final_clumps")
            n_sub = "–" if clumps is None else str(sum(1 for c in clumps if not c.get("is_host")))
            lines.append(f"| 2 × {grid}³ {label} | {fmt(last.get('r200_kpc'), ',.0f')} | "
                         f"{fmt(last.get('m200_msun'), '.3f', 1e-15)} | {fmt(last.get('gas_fraction'), '.4f')} | "
                         f"{fmt(last.get('core_radius_kpc'), '.0f')} | {fmt(last.get('core_entropy'), '.2f')} | "
                         f"{n_sub} |")
    lines.extend(SEED_Z0_ROWS)
    return "\n".join(lines)


def history_table(grid_runs: dict) -> str:
    header = " | ".join(f"z = {z:g}" for z in HISTORY_REDSHIFTS)
    lines = [f"| run | {header} |", "|---|" + "---|" * len(HISTORY_REDSHIFTS)]
    for grid, runs in grid_runs.items():
        for label, run in runs.items():
            cells = []
            for target in HISTORY_REDSHIFTS:
                recs = [r for r in run["snapshots"] if r.get("redshift") is not None]
                rec = min(recs, key=lambda r: abs(r["redshift"] - target))
                if abs(rec["redshift"] - target) > 0.05:
                    cells.append("–")
                else:
                    cells.append(f"{fmt(rec.get('core_radius_kpc'), '.0f')} / {fmt(rec.get('core_entropy'), '.2f')}")
            lines.append(f"| 2 × {grid}³ {label} | " + " | ".join(cells) + " |")
    lines.append("| seed DISPH (both resolutions) | ~20 / −7 | – | – | ~100 / ~ −4 | ~150 / ~ −4 |")
    return "\n".join(lines)


def resolution_table(runs: Path, grid_runs: dict) -> str:
    """Particle masses, softenings, particles in R200 and the gas kernel support at the centre, z = 0."""
    from disph.analysis import load_snapshot

    lines = ["| run | m_gas [M⊙] | m_DM [M⊙] | ε_gas / ε_DM [kpc] | gas / DM particles in R200 | "
             "kernel support H at the centre [kpc] |", "|---|---|---|---|---|---|"]
    for grid, grid_summary in grid_runs.items():
        for label in ("ssph", "disph"):
            if label not in grid_summary:
                continue
            last = grid_summary[label]["snapshots"][-1]
            snap = load_snapshot(run_dir(runs, grid, label) / last["file"])
            centre_energy = np.asarray(last["centre_min_energy_kpc"])
            centre_density = np.asarray(last["density_weighted_centre_kpc"])
            counts = [int(np.count_nonzero(((part.positions - centre_energy) ** 2).sum(axis=1) < last["r200_kpc"] ** 2))
                      for part in (snap.gas, snap.dm)]
            nearest = np.argsort(((snap.gas.positions - centre_density) ** 2).sum(axis=1))[:128]
            support = float(np.median(snap.gas.smoothing_length[nearest]))
            lines.append(f"| 2 × {grid}³ {label} | {snap.gas.masses[0]:.2e} | {snap.dm.masses[0]:.2e} | "
                         f"{snap.gas.softening[0]:.0f} / {snap.dm.softening[0]:.0f} | {counts[0]:,} / {counts[1]:,} | "
                         f"{support:.0f} |")
    lines.append("| seed low resolution (2 × 128³) | 8.8e+08 | 7.8e+09 | 10 / 20 | – | – |")
    lines.append("| seed high resolution (2 × 256³) | 1.1e+08 | 9.6e+08 | 5 / 10 | – | – |")
    return "\n".join(lines)


def seed_scatter_table(seed_runs: Path, output: Path) -> str:
    """z = 0 values of the 2 x 16^3 runs of several seeds (folders s<SEED>_<scheme>), their scatter and
    the paired DISPH - SSPH differences."""
    from disph.analysis import analyze_runs

    def folder(seed: int, scheme: str) -> Path:  # s<SEED>_<scheme> or s<SEED>/<scheme> (disph santa-barbara)
        flat = seed_runs / f"s{seed}_{scheme}"
        return flat if flat.is_dir() else seed_runs / f"s{seed}" / scheme

    names = {m.group(1) for p in seed_runs.iterdir() if (m := re.fullmatch(r"s(\d+)(_ssph|_disph)?", p.name))}
    seeds = sorted(int(n) for n in names if folder(int(n), "ssph").is_dir() and folder(int(n), "disph").is_dir())
    dirs = [folder(seed, scheme) for seed in seeds for scheme in ("ssph", "disph")]
    print(f"analysing the seed runs: {len(seeds)} seeds", flush=True)
    labels = [f"s{seed}_{scheme}" for seed in seeds for scheme in ("ssph", "disph")]
    summary = analyze_runs(dirs, output, labels=labels, clumps="none", maps=False, figures=False,
                           verbose=False)
    keys = ("m200_msun", "r200_kpc", "gas_fraction", "core_radius_kpc", "core_entropy")
    values = {run["label"]: [run["snapshots"][-1].get(k, math.nan) for k in keys] for run in summary["runs"]}
    lines = ["| seed | M200 [10¹⁵ M⊙] SSPH / DISPH | R200 [kpc] | f_gas | r_core [kpc] | s_core |",
             "|---|---|---|---|---|---|"]
    specs = ((".3f", 1e-15), (",.0f", 1.0), (".4f", 1.0), (".0f", 1.0), (".2f", 1.0))
    for seed in seeds:
        ssph, disph = values[f"s{seed}_ssph"], values[f"s{seed}_disph"]
        cells = [f"{fmt(a, spec, sc)} / {fmt(b, spec, sc)}"
                 for a, b, (spec, sc) in zip(ssph, disph, specs, strict=True)]
        lines.append(f"| {seed} | " + " | ".join(cells) + " |")
    table = np.array([[values[f"s{seed}_{scheme}"] for scheme in ("ssph", "disph")] for seed in seeds])
    mean, sd = np.nanmean(table, axis=0), np.nanstd(table, axis=0, ddof=1)
    cells = [f"{fmt(mean[0, k], spec, sc)} ± {fmt(sd[0, k], spec, sc)} / {fmt(mean[1, k], spec, sc)} ± "
             f"{fmt(sd[1, k], spec, sc)}" for k, (spec, sc) in enumerate(specs)]
    lines.append("| mean ± sd | " + " | ".join(cells) + " |")
    diff = table[:, 1, :] - table[:, 0, :]
    cells = [f"{fmt(np.nanmean(diff[:, k]), '+' + spec.lstrip(','), sc)} ± "
             f"{fmt(np.nanstd(diff[:, k], ddof=1), spec, sc)}" for k, (spec, sc) in enumerate(specs)]
    lines.append("| DISPH − SSPH, same seed (mean ± sd) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def replace_block(text: str, name: str, body: str) -> str:
    pattern = re.compile(rf"(<!-- BEGIN campaign:{name} -->\n).*?(<!-- END campaign:{name} -->)", re.S)
    if not pattern.search(text):
        raise SystemExit(f"{DOC}: no <!-- BEGIN campaign:{name} --> ... <!-- END campaign:{name} --> block")
    return pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), text)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, help="the folder scripts/campaign.sh writes")
    parser.add_argument("--seed-runs", type=Path, help="folder of 2 x 16^3 runs s<SEED>_ssph, s<SEED>_disph "
                        "(the seed-scatter table); without it that table is left as it is")
    parser.add_argument("--dry", action="store_true", help="print the tables; write no figures, leave the doc")
    args = parser.parse_args(argv)
    statuses = [run_status(args.runs, grid, label) for grid in GRIDS for label in QUEUED[grid]]
    finished = {(s["grid"], s["label"]) for s in statuses if s["state"] == "finished"}
    analyses = {} if args.dry else {name: analyse(args.runs, name, finished) for name in SETS}
    if args.dry:  # the tables from analyses already on disk
        analyses = {name: (args.runs / "analysis" / name) if (args.runs / "analysis" / name / "summary.json").is_file()
                    else None for name in SETS}
    grid_runs = {grid: summary_runs(analyses.get(f"sb{grid}_ac")) for grid in (32, 64)}
    for grid in (32, 64):  # the clump counts come from the two-scheme sets
        for label, run in summary_runs(analyses.get(f"sb{grid}_schemes")).items():
            if label in grid_runs[grid]:
                grid_runs[grid][label]["final_clumps"] = run.get("final_clumps")
    tables = {"status": status_table(statuses), "resolution": resolution_table(args.runs, grid_runs),
              "z0": z0_table(grid_runs), "history": history_table(grid_runs)}
    if args.seed_runs is not None:
        tables["seeds"] = seed_scatter_table(args.seed_runs, args.runs / "analysis" / "seeds")
    if args.dry:
        for name, body in tables.items():
            print(f"{name}:\n{body}\n")
        return 0
    FIGURES.mkdir(parents=True, exist_ok=True)
    for target, (name, sources, layout) in DOC_FIGURES.items():
        paths = [analyses[name] / s for s in sources] if analyses.get(name) else []
        if paths and all(p.is_file() for p in paths):
            write_figure(paths, layout, FIGURES / target)
            print(f"wrote {FIGURES / target} ({(FIGURES / target).stat().st_size / 1e3:.0f} kB)")
    text = DOC.read_text()
    for name, body in tables.items():
        text = replace_block(text, name, body)
    DOC.write_text(text)
    print(f"refreshed the tables of {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
