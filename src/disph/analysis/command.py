"""Command line of the analysis: ``disph analyze RUN [RUN ...] --output DIR``.

The main CLI attaches :func:`add_analyze_arguments` to its ``analyze`` sub-parser and
calls :func:`run_analyze` with the parsed namespace; :func:`main_analyze` does both
for a plain argument list (also ``python -m disph.analysis``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .maps import DEFAULT_PIXEL_SIZE
from .report import CLUMP_CHOICES, analyze_runs, print_table
from .snapshot import find_snapshots, load_snapshot


def add_analyze_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``analyze`` options to ``parser`` (a sub-parser of the main CLI)."""
    parser.add_argument("runs", nargs="+", metavar="RUN",
                        help="run directories holding snapshot_*.hdf5 files, or single snapshot files")
    parser.add_argument("-o", "--output", required=True, help="directory for the figures and summary files")
    parser.add_argument("--labels", nargs="+", default=None, help="one label per run (default: directory names)")
    parser.add_argument("--clumps", choices=CLUMP_CHOICES, default="last",
                        help="snapshots to run the clump finder on: none, last (default), late (z <= 0.12, "
                             "for the stacked clump figure and the clump track) or all")
    parser.add_argument("--no-maps", action="store_true", help="skip the maps of the last snapshot")
    parser.add_argument("--no-figures", action="store_true", help="write only the summaries")
    parser.add_argument("--pixel-size", type=float, default=DEFAULT_PIXEL_SIZE, help="map pixel in kpc (default 60)")
    parser.add_argument("--softening-dm", type=float, default=None,
                        help="DM softening for potentials, kpc (default: the snapshot's Softenings)")
    parser.add_argument("--softening-gas", type=float, default=None,
                        help="gas softening for potentials, kpc (default: the snapshot's Softenings)")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    return parser


def check_run_path(path: str) -> None:
    """Raise ValueError naming ``path`` and why unless it is a run folder or a readable snapshot.

    A run folder holds at least one ``snapshot_*.hdf5``; a file must load with
    :func:`~disph.analysis.snapshot.load_snapshot` (it is then analysed as a run of one snapshot).
    """
    target = Path(path)
    if not target.exists():
        raise ValueError(f"{path}: no such file or folder")
    if target.is_dir():
        if not find_snapshots(target):
            raise ValueError(f"{path}: not a run folder (it holds no snapshot_*.hdf5 files)")
        return
    try:
        load_snapshot(target)
    except Exception as err:  # noqa: BLE001 - any failure to read means "not a readable snapshot"
        reason = str(err).replace(str(target), "").strip(" :") or type(err).__name__
        raise ValueError(f"{path}: not a readable snapshot ({type(err).__name__}: {reason})") from None


def run_analyze(args: argparse.Namespace) -> int:
    """Run the report for parsed arguments; returns the exit status (0, or 1 if nothing could be analysed).

    Raises ValueError (the CLI's exit status 2) when a RUN path is neither a run folder nor
    a readable snapshot file.
    """
    for path in args.runs:
        check_run_path(path)
    summary = analyze_runs(
        args.runs, args.output, labels=args.labels, clumps=args.clumps, maps=not args.no_maps,
        pixel_size=args.pixel_size, softening_dm=args.softening_dm, softening_gas=args.softening_gas,
        figures=not args.no_figures, verbose=not args.quiet,
    )
    if not args.quiet:
        print_table(summary)
    analysed = any(rec.get("r200_kpc") is not None or "redshift" in rec
                   for run in summary["runs"] for rec in run["snapshots"])
    return 0 if analysed else 1


def main_analyze(argv: list[str] | None = None) -> int:
    """Entry point for ``disph analyze`` given the arguments after ``analyze``."""
    parser = add_analyze_arguments(argparse.ArgumentParser(
        prog="disph analyze", description="Santa Barbara cluster analysis and DISPH/SSPH comparison report"))
    args = parser.parse_args(argv)
    try:
        return run_analyze(args)
    except ValueError as err:
        print(f"disph analyze: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main_analyze())
