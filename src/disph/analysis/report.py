"""Comparison report over runs: figures in the style of the seed's Figs. 1–9, 12, 15, 16, 24, 25
and a machine-readable summary (JSON and CSV) beside the reference values of theory.md §10.

A run directory holds ``snapshot_*.hdf5`` files.  Every snapshot gets the cluster
(centre, R200, M200, gas fraction), profiles and entropy core; the clump finder runs
on the snapshots selected by ``clumps``; maps and the radial entropy distribution on
the last snapshot of each run.  Problems with one snapshot or one stage become
warnings and NaN entries, never an abort.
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

from ..constants import DEFAULT_H
from ..cosmology import cosmic_time, redshift_of_time
from ..units import GYR_PER_TIME_UNIT
from .clumps import (
    clump_state,
    find_clumps,
    select_tracking_clump,
    stack_gas_mass_distance,
    substructure_mass_functions,
    track_from_rows,
)
from .halo import AnalysisWarning, find_cluster
from .maps import DEFAULT_PIXEL_SIZE, make_maps
from .profiles import entropy_core, entropy_distribution, radial_profiles
from .reference import REFERENCE_VALUES
from .snapshot import find_snapshots, load_snapshot

CLUMP_CHOICES = ("none", "last", "late", "all")
LATE_REDSHIFT = 0.12
"""Seed Fig. 16 stacks clumps from z = 0.12 to 0."""

_STYLES = [("k", "-"), ("tab:red", "--"), ("tab:blue", "-."), ("tab:green", ":"), ("tab:purple", "-"),
           ("tab:orange", "--"), ("tab:brown", "-."), ("tab:gray", ":")]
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
        summary["figures"] = _safe_figures(runs, output, summary, log)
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
            with open(output / f"clumps_{_safe_name(run['label'])}.csv", "w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=list(run["final_clumps"][0].keys()))
                writer.writeheader()
                writer.writerows(run["final_clumps"])


def _safe_name(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in label)


# ----------------------------------------------------------------------------------------------
# Figures (matplotlib object API, no global pyplot state)
# ----------------------------------------------------------------------------------------------


def _safe_figures(runs, output: Path, summary: dict, log) -> list[str]:
    written = []
    makers = [_figure_profiles, _figure_entropy_profiles, _figure_profile_evolution, _figure_core_history,
              _figure_maps, _figure_entropy_distribution, _figure_mass_functions, _figure_clump_gas_distance,
              _figure_clump_track]
    for maker in makers:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                written.extend(str(p) for p in maker(runs, output))
        except Exception as exc:  # noqa: BLE001 - a failed figure must not lose the others or the summary
            message = f"figure {maker.__name__[8:]} failed: {type(exc).__name__}: {exc}"
            summary["errors"].append(message)
            log(f"ERROR {message}")
    return written


def _new_figure(nrows=1, ncols=1, size=(6.0, 4.5)):
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    return path


def _style(k):
    return _STYLES[k % len(_STYLES)]


def _final_profiles(run):
    for rec in reversed(run["snapshots"]):
        if rec.get("_profiles") is not None:
            return rec, rec["_profiles"]
    return None, None


def _figure_profiles(runs, output):
    fig, ax = _new_figure(2, 2, (9.0, 7.0))
    panels = [(ax[0, 0], "dm_density", r"$\rho_{\rm DM}$ [M$_\odot$ kpc$^{-3}$]", True),
              (ax[0, 1], "gas_density", r"$\rho_{\rm gas}$ [M$_\odot$ kpc$^{-3}$]", True),
              (ax[1, 0], "temperature_mass_weighted", "T [K]", True),
              (ax[1, 1], "entropy_mean", r"s = ln(T / $\rho^{2/3}$)", False)]
    plotted = False
    for k, run in enumerate(runs):
        rec, prof = _final_profiles(run)
        if prof is None:
            continue
        color, ls = _style(k)
        for axis, name, _, _ in panels:
            axis.plot(prof.radius / 1e3, getattr(prof, name), color=color, ls=ls,
                      label=f"{run['label']} (z = {rec['redshift']:.2f})")
        plotted = True
    if not plotted:
        return []
    for axis, _, ylabel, logy in panels:
        axis.set_xscale("log")
        axis.set_xlim(0.01, 10.0)  # the seed's profile range (Appendix C footnote)
        if logy:
            axis.set_yscale("log")
        axis.set_xlabel(r"$R_d$ [Mpc]")
        axis.set_ylabel(ylabel)
    ax[1, 1].axhline(-4.0, color="0.6", lw=0.8, ls=":", label="seed DISPH core s = -4")
    ax[1, 1].axhline(-3.0, color="0.8", lw=0.8, ls="--", label="mesh codes s = -3")
    ax[0, 0].legend(fontsize=7)
    ax[1, 1].legend(fontsize=7)
    return [_save(fig, output / "profiles.png")]


def _figure_entropy_profiles(runs, output):
    fig, ax = _new_figure()
    plotted = False
    for k, run in enumerate(runs):
        _, prof = _final_profiles(run)
        if prof is None:
            continue
        color, ls = _style(k)
        ax[0, 0].plot(prof.radius / 1e3, prof.entropy_mean, color=color, ls=ls, label=run["label"])
        plotted = True
    if not plotted:
        return []
    ax[0, 0].axhline(-4.0, color="0.6", lw=0.8, ls=":", label="seed DISPH core")
    ax[0, 0].set_xscale("log")
    ax[0, 0].set_xlabel(r"$R_d$ [Mpc]")
    ax[0, 0].set_ylabel("s")
    ax[0, 0].legend(fontsize=8)
    return [_save(fig, output / "entropy_profiles.png")]


def _figure_profile_evolution(runs, output):
    targets = (1.0, 0.5, 0.0)
    widths = (0.7, 1.4, 2.6)
    fig, ax = _new_figure(2, 1, (6.0, 8.0))
    plotted = False
    for k, run in enumerate(runs):
        recs = [r for r in run["snapshots"] if r.get("_profiles") is not None]
        if not recs:
            continue
        color, ls = _style(k)
        z = np.array([r["redshift"] for r in recs])
        for target, width in zip(targets, widths, strict=True):
            j = int(np.argmin(np.abs(z - target)))
            if abs(z[j] - target) > 0.25:
                continue
            prof = recs[j]["_profiles"]
            label = f"{run['label']} z = {z[j]:.2f}"
            ax[0, 0].plot(prof.radius / 1e3, prof.entropy_mean, color=color, ls=ls, lw=width, label=label)
            ax[1, 0].plot(prof.radius / 1e3, prof.gas_density, color=color, ls=ls, lw=width, label=label)
            plotted = True
    if not plotted:
        return []
    for axis in ax[:, 0]:
        axis.set_xscale("log")
        axis.set_xlabel(r"$R_d$ [Mpc]")
    ax[1, 0].set_yscale("log")
    ax[0, 0].set_ylabel("s")
    ax[1, 0].set_ylabel(r"$\rho_{\rm gas}$ [M$_\odot$ kpc$^{-3}$]")
    ax[0, 0].legend(fontsize=7)
    return [_save(fig, output / "profile_evolution.png")]


def _redshift_axis(axis, h=DEFAULT_H):
    secondary = axis.secondary_xaxis(
        "top", functions=(lambda t: redshift_of_time(np.maximum(t, 1e-3) / GYR_PER_TIME_UNIT, h),
                          lambda z: cosmic_time(np.maximum(z, -0.99), h) * GYR_PER_TIME_UNIT))
    secondary.set_xlabel("z (Einstein–de Sitter)")


def _figure_core_history(runs, output):
    written = []
    for quantity, ylabel, name, ref in (("core_radius_kpc", r"$R_{\rm core}$ [kpc]", "core_radius.png", 150.0),
                                        ("core_entropy", "mean core entropy s", "core_entropy.png", -4.0)):
        fig, ax = _new_figure()
        plotted = False
        for k, run in enumerate(runs):
            t = np.array([r.get("time_gyr", math.nan) for r in run["snapshots"]], dtype=float)
            y = np.array([r.get(quantity, math.nan) for r in run["snapshots"]], dtype=float)
            good = np.isfinite(t) & np.isfinite(y)
            if not np.any(good):
                continue
            color, ls = _style(k)
            ax[0, 0].plot(t[good], y[good], color=color, ls=ls, marker="o", ms=2, label=run["label"])
            plotted = True
        if not plotted:
            continue
        t0 = cosmic_time(0.0) * GYR_PER_TIME_UNIT
        ax[0, 0].plot([t0], [ref], marker="*", color="0.4", ls="none", ms=9, label="seed DISPH, z = 0")
        ax[0, 0].set_xlabel("cosmic age [Gyr]")
        ax[0, 0].set_ylabel(ylabel)
        _redshift_axis(ax[0, 0])
        ax[0, 0].legend(fontsize=8)
        written.append(_save(fig, output / name))
    return written


_MAP_LOG = {"density": True, "temperature": True, "entropy": False, "pressure": True}


def _figure_maps(runs, output):
    written = []
    for run in runs:
        maps = run.get("maps")
        if maps is None or not maps.images:
            continue
        kinds = sorted({k for k, _ in maps.images}, key=lambda k: k != "slice")
        quantities = [q for q in ("density", "temperature", "entropy", "pressure") if any(
            (k, q) in maps.images for k in kinds)]
        fig, ax = _new_figure(len(kinds), len(quantities), (3.2 * len(quantities), 3.0 * len(kinds)))
        extent = [e / 1e3 for e in maps.extent]
        for i, kind in enumerate(kinds):
            for j, quantity in enumerate(quantities):
                axis = ax[i, j]
                image = maps.images.get((kind, quantity))
                if image is None:
                    axis.set_axis_off()
                    continue
                data = np.log10(image) if _MAP_LOG[quantity] else image
                if not np.any(np.isfinite(data)):
                    axis.set_title(f"{kind} {quantity}: no data", fontsize=8)
                    continue
                shown = axis.imshow(data, origin="lower", extent=extent, cmap="viridis" if quantity != "entropy"
                                    else "magma")
                fig.colorbar(shown, ax=axis, shrink=0.8)
                axis.set_title(f"{kind}: {'log10 ' if _MAP_LOG[quantity] else ''}{quantity}", fontsize=8)
                axis.set_xlabel("Mpc", fontsize=7)
        fig.suptitle(f"{run['label']} (within R200, pixel {maps.pixel_size:.0f} kpc)", fontsize=9)
        written.append(_save(fig, output / f"maps_{_safe_name(run['label'])}.png"))
    return written


def _figure_entropy_distribution(runs, output):
    written = []
    for run in runs:
        dist = run.get("entropy_distribution")
        if dist is None or not np.any(np.isfinite(dist.fraction)) or dist.fraction.sum() == 0:
            continue
        fig, ax = _new_figure()
        with np.errstate(divide="ignore"):
            shown = ax[0, 0].pcolormesh(dist.radius_edges / 1e3, dist.entropy_edges,
                                        np.log10(np.where(dist.fraction > 0, dist.fraction, np.nan)).T,
                                        cmap="viridis", shading="flat")
        ax[0, 0].set_xscale("log")
        ax[0, 0].set_xlabel(r"$R_d$ [Mpc]")
        ax[0, 0].set_ylabel("s")
        fig.colorbar(shown, ax=ax[0, 0], label="log10 particle fraction")
        ax[0, 0].set_title(run["label"], fontsize=9)
        written.append(_save(fig, output / f"entropy_distribution_{_safe_name(run['label'])}.png"))
    return written


def _figure_mass_functions(runs, output):
    fig, ax = _new_figure(1, 2, (10.0, 4.5))
    plotted = False
    for k, run in enumerate(runs):
        if not run["clump_catalogues"]:
            continue
        catalogue, _ = run["clump_catalogues"][-1]
        (m_all, n_all), (m_gas, n_gas) = substructure_mass_functions(catalogue)
        color, ls = _style(k)
        if m_all.size:
            ax[0, 0].step(m_all, n_all, where="post", color=color, ls=ls, label=run["label"])
            plotted = True
        if m_gas.size:
            ax[0, 1].step(m_gas, n_gas, where="post", color=color, ls=ls, label=run["label"])
    if not plotted:
        for axis in ax[0]:
            axis.text(0.5, 0.5, "no substructure clumps", ha="center", va="center", transform=axis.transAxes)
    titles = ("all substructures (Fig. 24)", "baryons in substructures (Fig. 25)")
    for axis, title in zip(ax[0], titles, strict=True):
        if plotted:
            axis.set_xscale("log")
            axis.set_yscale("log")
            axis.legend(fontsize=8)
        axis.set_xlabel(r"M [M$_\odot$]")
        axis.set_ylabel(r"N($\geq$ M)")
        axis.set_title(title, fontsize=9)
    if not any(run["clump_catalogues"] for run in runs):
        return []
    return [_save(fig, output / "clump_mass_functions.png")]


def _figure_clump_gas_distance(runs, output):
    fig, ax = _new_figure()
    plotted = False
    markers = ["o", "x", "s", "+", "^", "v"]
    for k, run in enumerate(runs):
        if not run["clump_catalogues"]:
            continue
        cats = [c for c, _ in run["clump_catalogues"]]
        r200s = [r for _, r in run["clump_catalogues"]]
        d, m = stack_gas_mass_distance(cats, r200s)
        if d.size:
            color, _ = _style(k)
            marker = markers[k % len(markers)]
            style = dict(facecolors="none", edgecolors=color) if marker in "os^v" else dict(color=color)
            ax[0, 0].scatter(d / 1e3, m, marker=marker, s=14, label=f"{run['label']} ({len(cats)} snapshots)",
                             **style)
            plotted = True
    if not plotted:
        return []
    ax[0, 0].set_yscale("log")
    ax[0, 0].set_xlabel("distance from the cluster centre [Mpc]")
    ax[0, 0].set_ylabel(r"gas mass of clump [M$_\odot$]")
    ax[0, 0].legend(fontsize=8)
    return [_save(fig, output / "clump_gas_mass_distance.png")]


def _figure_clump_track(runs, output):
    tracks = [(k, run, track_from_rows(run["track_rows"])) for k, run in enumerate(runs) if len(run["track_rows"]) > 1]
    if not tracks:
        return []
    fig, ax = _new_figure(3, 1, (6.0, 9.0))
    for k, run, tr in tracks:
        color, ls = _style(k)
        ax[0, 0].plot(tr.time_gyr, tr.distance, color=color, ls=ls, label=run["label"])
        for radius, width in ((tr.radius_25, 0.7), (tr.radius_50, 1.4), (tr.radius_75, 2.4)):
            ax[1, 0].plot(tr.time_gyr, radius, color=color, ls=ls, lw=width)
        ax[2, 0].plot(tr.time_gyr, tr.entropy_mean, color=color, ls=ls, lw=2.2)
        ax[2, 0].plot(tr.time_gyr, tr.entropy_p10, color=color, ls=ls, lw=0.7)
        ax[2, 0].plot(tr.time_gyr, tr.entropy_p90, color=color, ls=ls, lw=0.7)
    ax[0, 0].set_ylabel("distance [kpc]")
    ax[1, 0].set_ylabel("25/50/75% radii [kpc]")
    ax[2, 0].set_ylabel("clump gas entropy")
    ax[2, 0].set_xlabel("cosmic age [Gyr]")
    ax[0, 0].legend(fontsize=8)
    return [_save(fig, output / "clump_track.png")]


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
