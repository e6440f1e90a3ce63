"""Comparison report over runs: figures in the style of the seed's Figs. 1–9, 12, 15, 16, 24, 25
and a machine-readable summary (JSON and CSV) beside the reference values of theory.md §10.

A run directory holds ``snapshot_*.hdf5`` files.  Every snapshot gets the cluster
(centre, R200, M200, gas fraction), profiles and entropy core; the clump finder runs
on the snapshots selected by ``clumps``; maps and the radial entropy distribution on
the last snapshot of each run.  Problems with one snapshot or one stage become
warnings and NaN entries, never an abort.  This module is the pipeline and the summary files;
the figures are drawn by :mod:`disph.analysis.figures`.
"""

from __future__ import annotations

import csv
import json
import math
import re
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from .clumps import (
    clump_state,
    find_clumps,
    select_tracking_clump,
    track_from_rows,
)
from .figures import safe_name, write_figures
from .halo import AnalysisWarning, find_cluster
from .maps import DEFAULT_PIXEL_SIZE, make_maps
from .profiles import entropy_core, entropy_distribution, radial_profiles
from .reference import REFERENCE_VALUES
from .snapshot import find_snapshots, load_snapshot

CLUMP_CHOICES = ("none", "last", "late", "all")
LATE_REDSHIFT = 0.12
"""Seed Fig. 16 stacks clumps from z = 0.12 to 0."""

CSV_FIELDS = ("kind", "run", "snapshot", "redshift", "time_gyr", "r200_kpc", "m200_msun", "gas_fraction",
              "core_radius_kpc", "core_entropy", "n_clumps", "note")


def _clean(obj):
    """JSON-safe copy: NaN/inf -> None, numpy scalars/arrays -> Python."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


class _Stage:
    """Run one analysis stage; on failure record the error and return None."""

    def __init__(self, record: dict, log):
        self.record = record
        self.log = log

    def __call__(self, name, func, *args, **kwargs):
        try:
            return func(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - a bad snapshot must not stop the report
            message = f"{name} failed: {type(exc).__name__}: {exc}"
            self.record["errors"].append(message)
            self.log(f"    ERROR {message}")
            warnings.warn(message, AnalysisWarning, stacklevel=2)
            return None


def _snapshot_redshift(path: Path) -> float:
    """Redshift from the header without reading particles (NaN if unreadable)."""
    try:
        import h5py

        with h5py.File(path, "r") as f:
            attrs = f["Header"].attrs
            if "Redshift" in attrs:
                return float(np.asarray(attrs["Redshift"]).ravel()[0])
            return 1.0 / float(np.asarray(attrs["Scale-factor"]).ravel()[0]) - 1.0
    except Exception:  # noqa: BLE001 - an unreadable header is reported when the file is loaded
        return math.nan


def _clump_selection(paths, choice: str) -> set:
    if choice == "none" or not paths:
        return set()
    if choice == "all":
        return set(range(len(paths)))
    chosen = {len(paths) - 1}
    if choice == "late":
        for k, p in enumerate(paths):
            if _snapshot_redshift(p) <= LATE_REDSHIFT + 1e-9:
                chosen.add(k)
    return chosen


def _unique_labels(run_dirs, labels):
    if labels is None:
        labels = [Path(d).resolve().name or str(d) for d in run_dirs]
    if len(labels) != len(run_dirs):
        raise ValueError(f"{len(labels)} labels given for {len(run_dirs)} runs")
    out, seen = [], {}
    for label in labels:
        seen[label] = seen.get(label, 0) + 1
        out.append(label if seen[label] == 1 else f"{label}_{seen[label]}")
    return out


def warning_summary(runs: list[dict]) -> list[str]:
    """One line per kind of analysis warning over all runs: how many snapshots gave it, and where.

    Warnings that differ only in numbers, lists or quoted names (bins, counts, files) are one kind; the
    first message of each kind is quoted.  Empty when nothing warned.
    """
    kinds: dict[str, dict] = {}
    total = 0
    for run in runs:
        for record in run["snapshots"]:
            total += 1
            for message in record.get("warnings", []):
                key = re.sub(r"'[^']*'|\[[^\]]*\]|[-+]?\d[\d.eE+-]*", "#", message)
                kind = kinds.setdefault(key, {"example": message, "where": []})
                kind["where"].append(f"{run['label']}/{record['file']}")
    if not kinds:
        return []
    lines = [f"analysis warnings ({len(kinds)} kinds over {total} snapshots; per snapshot in summary.json):"]
    for kind in kinds.values():
        where = kind["where"]
        shown = ", ".join(where[:3]) + (f", ... ({len(where) - 3} more)" if len(where) > 3 else "")
        lines.append(f"  {len(where)} x {kind['example']}  [{shown}]")
    return lines


def analyze_runs(run_dirs, output_dir, labels=None, *, clumps: str = "last", maps: bool = True,
                 pixel_size: float = DEFAULT_PIXEL_SIZE, softening_dm: float | None = None,
                 softening_gas: float | None = None, figures: bool = True, verbose: bool = True) -> dict:
    """Analyse every snapshot of every run, write figures and summaries to ``output_dir``.

    clumps: "none", "last" (default: last snapshot of each run), "late" (also every
    snapshot with z <= 0.12, for the stacked Fig. 16 and the clump track of Fig. 15)
    or "all".  Returns the summary dict that is also written to ``summary.json``.
    """
    if clumps not in CLUMP_CHOICES:
        raise ValueError(f"clumps = {clumps!r}; choose one of {CLUMP_CHOICES}")
    run_dirs = [Path(d) for d in run_dirs]
    if not run_dirs:
        raise ValueError("give at least one run directory")
    labels = _unique_labels(run_dirs, labels)
    output = Path(output_dir)
    output.mkdir(parents=True, exist_ok=True)

    def log(message):
        if verbose:
            print(message, flush=True)

    started = time.time()
    summary = {"runs": [], "reference": list(REFERENCE_VALUES), "figures": [], "errors": [],
               "settings": dict(clumps=clumps, maps=maps, pixel_size_kpc=pixel_size,
                                softening_dm_kpc=softening_dm, softening_gas_kpc=softening_gas)}
    runs = []  # in-memory results for the figures
    tracking = {"gas_ids": None, "dm_ids": None, "time_gyr": None, "source": None}
    for run_dir, label in zip(run_dirs, labels, strict=True):
        run = {"label": label, "directory": str(run_dir), "snapshots": [], "clump_catalogues": [],
               "track_rows": [], "maps": None, "entropy_distribution": None, "final_clumps": None}
        runs.append(run)
        paths = find_snapshots(run_dir) if run_dir.is_dir() else [run_dir] if run_dir.is_file() else []
        if not paths:
            message = f"run {label!r}: no snapshot_*.hdf5 files in {run_dir}"
            summary["errors"].append(message)
            warnings.warn(message, AnalysisWarning, stacklevel=2)
            log(f"WARNING {message}")
            continue
        with_clumps = _clump_selection(paths, clumps)
        log(f"run {label}: {len(paths)} snapshots in {run_dir}")
        for k, path in enumerate(paths):
            record = {"file": path.name, "errors": [], "warnings": []}
            stage = _Stage(record, log)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", AnalysisWarning)
                snap = stage("load", load_snapshot, path, label)
                if snap is not None:
                    _analyze_snapshot(snap, record, stage, run, tracking, is_last=(k == len(paths) - 1),
                                      do_clumps=k in with_clumps, do_maps=maps, pixel_size=pixel_size,
                                      softening_dm=softening_dm, softening_gas=softening_gas)
            record["warnings"] = sorted({str(w.message) for w in caught if issubclass(w.category, AnalysisWarning)})
            run["snapshots"].append(record)
            log(f"  {path.name}: z = {record.get('redshift', math.nan):.3f}, R200 = "
                f"{record.get('r200_kpc', math.nan):.1f} kpc, M200 = {record.get('m200_msun', math.nan):.3e}, "
                f"f_gas = {record.get('gas_fraction', math.nan):.4f}, r_core = "
                f"{record.get('core_radius_kpc', math.nan):.1f} kpc, "
                f"s_core = {record.get('core_entropy', math.nan):.2f}")

    for run in runs:
        summary["runs"].append({
            "label": run["label"],
            "directory": run["directory"],
            "snapshots": [{k: v for k, v in rec.items() if not k.startswith("_")} for rec in run["snapshots"]],
            "final_clumps": run["final_clumps"],
            "clump_track": None if not run["track_rows"] else _clean(track_from_rows(run["track_rows"]).__dict__),
        })
    summary["warning_summary"] = warning_summary(summary["runs"])
    for line in summary["warning_summary"]:
        log(line)
    if figures:
        summary["figures"] = write_figures(runs, output, summary, log)
    summary["elapsed_s"] = time.time() - started
    _write_summaries(summary, output)
    log(f"wrote {output / 'summary.json'}, {output / 'summary.csv'} and {len(summary['figures'])} figures "
        f"in {summary['elapsed_s']:.1f} s")
    return _clean(summary)


def _analyze_snapshot(snap, record, stage, run, tracking, *, is_last, do_clumps, do_maps, pixel_size,
                      softening_dm, softening_gas):
    record.update(redshift=snap.redshift, scale_factor=snap.scale_factor, time_gyr=snap.time_gyr,
                  n_gas=0 if snap.gas is None else snap.gas.count, n_dm=0 if snap.dm is None else snap.dm.count)
    nan3 = [math.nan] * 3
    record.update(r200_kpc=math.nan, m200_msun=math.nan, gas_fraction=math.nan, core_radius_kpc=math.nan,
                  core_entropy=math.nan, n_clumps=None, centre_min_energy_kpc=nan3, density_weighted_centre_kpc=nan3)
    cluster = stage("cluster", find_cluster, snap, softening_dm=softening_dm, softening_gas=softening_gas)
    if cluster is None:
        return
    record.update(r200_kpc=cluster.r200, m200_msun=cluster.m200, gas_fraction=cluster.gas_fraction,
                  centre_min_energy_kpc=cluster.centre_min_energy.tolist(),
                  density_weighted_centre_kpc=cluster.density_weighted_centre.tolist())
    centre = cluster.profile_centre
    profiles = stage("profiles", radial_profiles, snap, centre)
    record["_profiles"] = profiles
    core = stage("entropy core", entropy_core, snap, centre, cluster.r200)
    if core is not None:
        record.update(core_radius_kpc=core.core_radius, core_entropy=core.core_entropy)
    if do_clumps:
        # distances and the host test from the cluster centre of seed §3.3 (the minimum-energy particle),
        # not the gas profile centre: in a merger the two are apart by more than the host radius
        catalogue = stage("clumps", find_clumps, snap, cluster.centre_min_energy, cluster.r200,
                          softening_dm=softening_dm, softening_gas=softening_gas)
        if catalogue is not None:
            record["n_clumps"] = len(catalogue)
            run["clump_catalogues"].append((catalogue, cluster.r200))
            if is_last:
                run["final_clumps"] = catalogue.summary_rows()
            if (tracking["gas_ids"] is None and snap.redshift <= LATE_REDSHIFT + 1e-9 and not is_last):
                chosen = stage("clump selection", select_tracking_clump, catalogue, snap, cluster.r200)
                if chosen is not None:
                    tracking.update(gas_ids=catalogue.gas_ids[chosen], dm_ids=catalogue.dm_ids[chosen],
                                    time_gyr=snap.time_gyr, source=f"{run['label']}/{record['file']}")
    if tracking["gas_ids"] is not None and snap.time_gyr >= tracking["time_gyr"] - 1e-6:
        row = stage("clump track", clump_state, snap, centre, tracking["gas_ids"], tracking["dm_ids"])
        if row is not None:
            run["track_rows"].append(row)
    if is_last:
        if do_maps:
            run["maps"] = stage("maps", make_maps, snap, centre, cluster.r200, pixel_size=pixel_size)
        run["entropy_distribution"] = stage("entropy distribution", entropy_distribution, snap, centre)


def _write_summaries(summary: dict, output: Path) -> None:
    with open(output / "summary.json", "w") as f:
        json.dump(_clean(summary), f, indent=1, allow_nan=False)
    with open(output / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for run in summary["runs"]:
            for rec in run["snapshots"]:
                writer.writerow({
                    "kind": "run", "run": run["label"], "snapshot": rec["file"],
                    "redshift": rec.get("redshift", math.nan), "time_gyr": rec.get("time_gyr", math.nan),
                    "r200_kpc": rec.get("r200_kpc", math.nan), "m200_msun": rec.get("m200_msun", math.nan),
                    "gas_fraction": rec.get("gas_fraction", math.nan),
                    "core_radius_kpc": rec.get("core_radius_kpc", math.nan),
                    "core_entropy": rec.get("core_entropy", math.nan),
                    "n_clumps": "" if rec.get("n_clumps") is None else rec["n_clumps"],
                    "note": "; ".join(rec.get("errors", [])),
                })
        for ref in summary["reference"]:
            column = {"r200": "r200_kpc", "m200": "m200_msun", "gas_fraction": "gas_fraction",
                      "core_radius": "core_radius_kpc", "core_entropy": "core_entropy"}[ref["quantity"]]
            row = {name: "" for name in CSV_FIELDS}
            value = ref["value"]
            if ref["low"] is not None:
                note = f"{ref['note']} (range {ref['low']}..{ref['high']})"
            else:
                note = ref["note"]
            row.update(kind="reference", run=f"{ref['source']}: {ref['scheme']}", redshift=ref["redshift"],
                       note=note, **{column: "" if value is None else value})
            writer.writerow(row)
    for run in summary["runs"]:
        if run.get("final_clumps"):
            with open(output / f"clumps_{safe_name(run['label'])}.csv", "w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=list(run["final_clumps"][0].keys()))
                writer.writeheader()
                writer.writerows(run["final_clumps"])


def print_table(summary: dict, stream=None) -> None:
    """Print the per-snapshot summary as a text table (to stdout by default)."""
    stream = sys.stdout if stream is None else stream
    header = f"{'run':<16} {'snapshot':<22} {'z':>6} {'R200/kpc':>9} {'M200/Msun':>10} {'f_gas':>7} " \
             f"{'r_core/kpc':>10} {'s_core':>7} {'clumps':>6}"
    print(header, file=stream)

    def fmt(value, spec):
        return format(value, spec) if isinstance(value, (int, float)) and value is not None else "nan"

    for run in summary["runs"]:
        for rec in run["snapshots"]:
            clumps = "-" if rec.get("n_clumps") is None else str(rec["n_clumps"])
            print(f"{run['label'][:16]:<16} {rec['file'][:22]:<22} {fmt(rec.get('redshift'), '6.3f'):>6} "
                  f"{fmt(rec.get('r200_kpc'), '9.1f'):>9} {fmt(rec.get('m200_msun'), '10.3e'):>10} "
                  f"{fmt(rec.get('gas_fraction'), '7.4f'):>7} {fmt(rec.get('core_radius_kpc'), '10.1f'):>10} "
                  f"{fmt(rec.get('core_entropy'), '7.2f'):>7} {clumps:>6}", file=stream)
