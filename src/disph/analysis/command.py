"""Command line of the analysis: ``disph analyze RUN [RUN ...] --output DIR``.

The main CLI attaches :func:`add_analyze_arguments` to its ``analyze`` sub-parser and
calls :func:`run_analyze` with the parsed namespace; :func:`main_analyze` does both
for a plain argument list (also ``python -m disph.analysis``).
"""

from __future__ import annotations

import argparse
import sys

from .maps import DEFAULT_PIXEL_SIZE
from .report import CLUMP_CHOICES, analyze_runs, print_table


def add_analyze_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``analyze`` options to ``parser`` (a sub-parser of the main CLI)."""
    parser.add_argument("runs", nargs="+", metavar="RUN", help="run directories holding snapshot_*.hdf5 files")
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


def run_analyze(args: argparse.Namespace) -> int:
    """Run the report for parsed arguments; returns the exit status (0, or 1 if nothing could be analysed)."""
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
    return run_analyze(parser.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main_analyze())
