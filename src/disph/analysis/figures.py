"""Figures of the comparison report (seed Figs. 1–9, 12, 15, 16, 24, 25) from the run records
that :func:`disph.analysis.report.analyze_runs` builds: matplotlib's object API, no global
pyplot state.  :func:`write_figures` makes them all; one that fails is reported, never fatal.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from ..constants import DEFAULT_H
from ..cosmology import cosmic_time, redshift_of_time
from ..units import GYR_PER_TIME_UNIT
from .clumps import (
    stack_gas_mass_distance,
    substructure_mass_functions,
    track_from_rows,
)

_STYLES = [("k", "-"), ("tab:red", "--"), ("tab:blue", "-."), ("tab:green", ":"), ("tab:purple", "-"),
           ("tab:orange", "--"), ("tab:brown", "-."), ("tab:gray", ":")]


def safe_name(label: str) -> str:
    """``label`` with every character but letters, digits and ``-_.`` replaced by ``_`` (file names)."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in label)


def write_figures(runs, output: Path, summary: dict, log) -> list[str]:
    """Every figure of the report into ``output`` (PNG); returns their paths.  A figure that fails
    goes into ``summary["errors"]`` and the log, and the others are still made."""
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
        written.append(_save(fig, output / f"maps_{safe_name(run['label'])}.png"))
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
        written.append(_save(fig, output / f"entropy_distribution_{safe_name(run['label'])}.png"))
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
            if axis.get_legend_handles_labels()[0]:  # a panel can be empty (no gas in any clump)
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
