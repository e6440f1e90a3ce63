"""The ``disph`` command line.

    disph santa-barbara             the main job: SB cluster with SSPH and DISPH + comparison
    disph analyze RUN [RUN ...]     cluster analysis and comparison figures
    disph demo                      SSPH vs DISPH on hydro tests (Sod tube, hydrostatic square)
    disph run sod --scheme disph    one built-in problem (sod, square, pulse)
    disph run --params run.toml     the same from a parameter file (keys: disph.config)
    disph warmup                    compile (and cache) every numba kernel ahead of time
    disph ics santa-barbara -o f    Santa Barbara initial conditions
    disph santa-barbara --ics FILE  the main job from an IC file (disph, GADGET binary/HDF5, SWIFT)
    mpirun -n R disph run ...       `run` and `santa-barbara` across R MPI ranks (the [mpi] extra)

Exit status: 0 done, 1 nothing could be analysed, 2 bad input (one line on stderr),
128 + N stopped by signal N after writing a checkpoint.  Across MPI ranks an error on any rank
prints that rank's message and stops every rank (MPI_Abort, status 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

MPI_COMMANDS = ("run", "santa-barbara")
"""The commands that run across MPI ranks when ``mpirun`` starts them (:mod:`disph.parallel.launch`)."""

EPILOG = """\
examples:
  disph santa-barbara                 # 2x16^3 SSPH and DISPH to z = 0, then the comparison
  disph santa-barbara --grid-size 32 --schemes ssph,disph,ssph+ac1 --output sb32
  disph santa-barbara --output sb32 --restart      # continue after a stop
  disph santa-barbara --output sb32 --restart --z-end 0   # extend a run that ended at a higher z
  disph analyze sb32/ssph sb32/disph --output sb32/comparison
  disph demo --output demo            # SSPH vs DISPH: Sod tube and hydrostatic square, with figures
  disph run sod --scheme ssph --resolution 32 --output sod_ssph
  disph run square --scheme disph --set time.t_end=2.0 --set output.snapshots=9
  disph run --params run.toml
  disph ics santa-barbara --grid-size 32 --seed 1 -o sb32.hdf5
  disph santa-barbara --ics sb32.hdf5 --output sb32_file            # run an IC file
  disph run --ics ics_gadget --length-unit-kpc-over-h 1000 --scheme disph --output g   # GADGET, Mpc/h

Exit status: 0 done, 2 bad input, 128+N stopped by signal N (checkpoint written; --restart continues).

Snapshots are HDF5 in the SWIFT layout (readable by swiftsimio, pynbody, yt).
Smoothing lengths in disph are kernel support radii H; files store h = H/gamma_K.
"""


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (``disph run: error: ...``) and exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_ics_arguments(parser: argparse.ArgumentParser) -> None:
    """``--ics FILE`` and the unit options of GADGET/SWIFT files (the [initial_conditions] keys)."""
    group = parser.add_argument_group("initial conditions from a file (disph, GADGET binary 1/2, GADGET/SWIFT HDF5)")
    group.add_argument("--ics", metavar="FILE", help="IC file or multi-file prefix to run instead of generating ICs")
    from .config import PARAMETER_SPECS

    formats = PARAMETER_SPECS["initial_conditions"]["format"].options
    group.add_argument("--ics-format", choices=formats, help="file kind (default: detect)")
    group.add_argument("--length-unit-kpc-over-h", type=float, help="GADGET length unit in kpc/h (1000 for Mpc/h)")
    group.add_argument("--mass-unit-msun-over-h", type=float, help="GADGET mass unit in Msun/h (default 1e10)")
    group.add_argument("--velocity-unit-kms", type=float, help="GADGET velocity unit in km/s (default 1)")
    group.add_argument("--no-h-factors", action="store_true", help="lengths and masses carry no 1/h (SWIFT style)")
    group.add_argument("--no-sqrt-a-velocities", action="store_true",
                       help="velocities are peculiar velocities, not GADGET's v/sqrt(a)")
    group.add_argument("--ics-redshift", type=float, help="redshift of the file (default: its header)")
    group.add_argument("--sphere-radius-mpc", type=float,
                       help="comoving sphere cut about the box centre (default 32; 0 keeps every particle)")


_ICS_OPTIONS = {"ics_format": "format", "length_unit_kpc_over_h": "length_unit_kpc_over_h",
                "mass_unit_msun_over_h": "mass_unit_msun_over_h", "velocity_unit_kms": "velocity_unit_kms",
                "ics_redshift": "redshift", "sphere_radius_mpc": "sphere_radius_mpc"}


def _ics_options_from_args(args) -> dict:
    """The [initial_conditions] keys given on the command line, checked."""
    from .config import PARAMETER_SPECS, check_value

    options = {key: getattr(args, name) for name, key in _ICS_OPTIONS.items() if getattr(args, name) is not None}
    if options.get("sphere_radius_mpc") == 0:
        options["sphere_radius_mpc"] = None
    if args.no_h_factors:
        options["h_factors"] = False
    if args.no_sqrt_a_velocities:
        options["sqrt_a_velocities"] = False
    specs = PARAMETER_SPECS["initial_conditions"]
    return {k: check_value("initial_conditions", k, v, specs[k], _option_name(k)) for k, v in options.items()}


def _option_name(key: str) -> str:
    names = {v: k for k, v in _ICS_OPTIONS.items()}
    return "--" + names.get(key, key).replace("_", "-")


def _check_option(table: str, key: str, value, option: str):
    """A command-line value checked against the spec of the TOML key it sets."""
    from .config import PARAMETER_SPECS, check_value

    return check_value(table, key, value, PARAMETER_SPECS[table][key], option)


def _build_parser() -> argparse.ArgumentParser:
    from . import __version__
    from .config import PARAMETER_SPECS

    parser = _Parser(
        prog="disph",
        description="Cosmological N-body + SPH with standard SPH (SSPH) and density-independent SPH (DISPH).",
        epilog=EPILOG + f"\nParameter-file tables: {', '.join(f'[{t}]' for t in PARAMETER_SPECS)} "
                        "(keys: disph run --help, disph santa-barbara --help, docs/parameters.md).\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"disph {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_run_parser(sub)
    demo = sub.add_parser("demo", help="the built-in default comparison of SSPH and DISPH")
    demo.add_argument("--output", default="demo", help="output folder (default: demo)")
    demo.add_argument("--resolution", type=int, default=32, help="resolution of the square (default 32)")
    sub.add_parser("warmup", help="compile every numba kernel once (cached for later runs)")
    _add_santa_barbara_parser(sub)
    analyze = sub.add_parser("analyze", help="cluster analysis and comparison figures of finished runs",
                             description="Centre, R200, M200, gas fraction, profiles, entropy core, maps and clumps "
                                         "of every snapshot of every run; overlay figures and summary.json/csv.")
    from .analysis import add_analyze_arguments

    add_analyze_arguments(analyze)
    _add_ics_parser(sub)
    return parser


def _add_run_parser(sub) -> None:
    from .config import RUN_TABLES, tables_help
    from .hydro import schemes
    from .ics import problems

    names = ", ".join(problems.names())
    run = sub.add_parser("run", help="run a built-in test problem", epilog=tables_help(RUN_TABLES),
                         formatter_class=argparse.RawDescriptionHelpFormatter,
                         description="Run a built-in problem and write snapshots, checkpoints and run.json. "
                                     f"Problems: {names}.")
    run.add_argument("problem", nargs="?", help=names)
    run.add_argument("--params", help="TOML parameter file (keys below; docs/parameters.md)")
    run.add_argument("--scheme", choices=schemes.names(), help="hydro scheme")
    run.add_argument("--resolution", type=int, help="particles per unit length of the reference state")
    run.add_argument("--t-end", type=float, help="end time (problem units)")
    run.add_argument("--output", help="output folder (default: output)")
    run.add_argument("--conductivity", type=float, metavar="ALPHA_MAX",
                     help="switch artificial conductivity on with this alpha_AC,max")
    run.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE",
                     help="override one parameter, e.g. --set viscosity.alpha_min=0.05")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--restart", action="store_true",
                     help="continue the run in --output from its checkpoint (its parameters are the checkpoint's)")
    _add_memory_argument(run)
    _add_ics_arguments(run)


def _add_memory_argument(parser) -> None:
    parser.add_argument("--no-memory-check", dest="check_memory", action="store_false",
                        help="start even if the projected memory (particles x 2.2 kB, BENCHMARKS.md) exceeds what "
                             "the machine has available")


def _add_santa_barbara_parser(sub) -> None:
    from .config import SANTA_BARBARA_TABLES, tables_help
    from .cosmological_run import MAIN_JOB_SCHEMES
    from .hydro import schemes

    sb_run = sub.add_parser(
        "santa-barbara", help="the main job: Santa Barbara cluster with SSPH and DISPH, then the comparison",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=tables_help(SANTA_BARBARA_TABLES),
        description="Make Santa Barbara ICs, run each scheme from z = 63 to z = 0 (physical coordinates, vacuum "
                    "boundary, tree gravity, block steps with the limiter), write snapshots and checkpoints, then "
                    "analyse the runs (R200, M200, gas fraction, profiles, entropy core) into OUTPUT/comparison.")
    sb_run.add_argument("--grid-size", type=int,
                        help="IC lattice per dimension (power of two; default 16: ~2x2100 particles, minutes)")
    default = ",".join(MAIN_JOB_SCHEMES)
    sb_run.add_argument("--schemes", default=default,
                        help=f"comma-separated: {', '.join(schemes.names())}, each optionally +ac<ALPHA> for "
                             f"artificial conductivity (e.g. {MAIN_JOB_SCHEMES[0]}+ac1); default {default}")
    sb_run.add_argument("--seed", type=int, help="random seed of the ICs (default 2016)")
    sb_run.add_argument("--softening-grid-size", type=int, metavar="N",
                        help="mixed resolution: softenings of the N^3 set (seed §3.1; N < grid size: high mass, "
                             "low spatial resolution; N > grid size: low mass, high spatial resolution)")
    sb_run.add_argument("--z-end", type=float, help="final redshift (default 0); with --restart, a lower one "
                        "extends the checkpoint's run (a finished one too)")
    sb_run.add_argument("--output", default="santa_barbara", help="output folder (one subfolder per scheme)")
    sb_run.add_argument("--params", help="TOML file with [santa_barbara] and [initial_conditions] tables (keys below)")
    sb_run.add_argument("--restart", action="store_true", help="continue each scheme from its checkpoint")
    sb_run.add_argument("--no-analysis", action="store_true", help="skip the comparison report")
    sb_run.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_memory_argument(sb_run)
    _add_ics_arguments(sb_run)


def _add_ics_parser(sub) -> None:
    from .ics.santa_barbara import SB_DEFAULTS

    ics = sub.add_parser("ics", help="make or convert initial conditions")
    ics_sub = ics.add_subparsers(dest="ics_kind", metavar="KIND", required=True)
    sb = ics_sub.add_parser("santa-barbara", help="constrained SCDM Santa Barbara cluster ICs (theory.md §8)",
                            description="Gaussian random field with a peak of the 10 Mpc-smoothed field at the centre "
                                        "of a 64 Mpc box (delta_G(z=0) = 1.31 = 2.35 sigma of the box's modes by "
                                        "default; --peak-height 3 for a true 3 sigma peak), Zel'dovich "
                                        "displacements at z_start, a 32 Mpc sphere in physical coordinates with the "
                                        "Hubble flow, split into DM (0.9) and gas (0.1). The defaults are the main "
                                        "job's. Units: kpc, km/s, Msun.")
    sb.add_argument("--grid-size", type=int, default=SB_DEFAULTS.grid_size,
                    help="particles per dimension, power of two 16..256")
    sb.add_argument("--parent-grid-size", type=int, help="make the field on this finer grid and block-average")
    sb.add_argument("--seed", type=int, default=SB_DEFAULTS.seed)
    sb.add_argument("--z-start", type=float, default=SB_DEFAULTS.z_start)
    peak = sb.add_mutually_exclusive_group()
    peak.add_argument("--peak-height", type=float,
                      help="peak height in units of sigma_G of the box (3: a true 3 sigma)")
    peak.add_argument("--peak-overdensity-z0", type=float, default=SB_DEFAULTS.peak_overdensity_z0,
                      help="smoothed central overdensity at z = 0 (default 1.31 = 2.35 sigma_G)")
    sb.add_argument("--zero-gradient", action=argparse.BooleanOptionalAction, default=SB_DEFAULTS.zero_gradient,
                    help="constrain the peak's gradient to zero (default on)")
    sb.add_argument("--mean-curvature", action=argparse.BooleanOptionalAction, default=SB_DEFAULTS.mean_curvature,
                    help="constrain the peak's curvature to its mean, so the centre is a maximum (default on)")
    sb.add_argument("--softening-dm", type=float, help="DM softening [kpc] (default 20 kpc x 128/N)")
    sb.add_argument("--softening-gas", type=float, help="gas softening [kpc] (default half the DM one)")
    sb.add_argument("-o", "--output", required=True, help="HDF5 file to write")
    gadget = ics_sub.add_parser("gadget", help="convert GADGET binary/HDF5 ICs (comoving, h^-1) to disph ICs")
    gadget.add_argument("input", help="GADGET file or multi-file prefix")
    gadget.add_argument("--length-unit-kpc-over-h", type=float, help="file length unit in kpc/h (1000 for Mpc/h)")
    gadget.add_argument("-o", "--output", required=True, help="HDF5 file to write")


def _cmd_run(args) -> int:
    from .config import RunParameters, apply_override, load_parameters

    params = load_parameters(args.params) if args.params else RunParameters()
    if args.problem:
        params.problem.name = args.problem
    if args.scheme:
        params.hydro.scheme = args.scheme
    if args.resolution is not None:
        params.problem.resolution = _check_option("problem", "resolution", args.resolution, "--resolution")
    if args.t_end is not None:
        params.time.t_end = _check_option("time", "t_end", args.t_end, "--t-end")
    if args.output:
        params.output.directory = args.output
    if args.conductivity is not None:
        alpha = _check_option("conductivity", "alpha_max", args.conductivity, "--conductivity")
        params.conductivity.update(enabled=True, alpha_max=alpha)
    for assignment in args.set:
        apply_override(params, assignment)
    ics_options = _ics_options_from_args(args)
    if args.ics or ics_options:
        params.initial_conditions = dataclasses.replace(params.initial_conditions, **ics_options,
                                                        **({"file": args.ics} if args.ics else {}))
    from .cosmological_run import RUN_KIND as COSMOLOGICAL
    from .cosmological_run import SantaBarbaraConfig, config_from_run_parameters, run_santa_barbara
    from .driver import checkpoint_kind

    directory, progress, comm = params.output.directory, not args.quiet, args.comm
    if args.restart and (params.initial_conditions.file is not None or checkpoint_kind(directory) == COSMOLOGICAL):
        # the parameters are the checkpoint's: the IC file need not be named again
        return _report(lambda: run_santa_barbara(SantaBarbaraConfig(output=directory), progress, restart=True,
                                                 comm=comm, check_memory=args.check_memory), comm)
    if params.initial_conditions.file is not None:
        config = config_from_run_parameters(params)
        return _report(lambda: run_santa_barbara(config, progress=progress, comm=comm,
                                                 check_memory=args.check_memory), comm)
    from .runner import run_problem

    return _report(lambda: run_problem(params, progress=progress, restart=args.restart, comm=comm,
                                       expect_problem=args.problem if args.restart else None,
                                       check_memory=args.check_memory), comm)


def _report(start_run, comm=None) -> int:
    """Run ``start_run()``; print (on rank 0) where it wrote, or the stop and its exit status."""
    from .interrupts import RunInterrupted

    first = comm is None or comm.rank == 0
    try:
        out = start_run()
    except RunInterrupted as stop:
        if first:
            print(f"disph run: {stop}", file=sys.stderr)
        return stop.exit_status
    if first:
        print(f"wrote {out}" + (f" ({comm.size} MPI ranks)" if comm is not None else ""))
    return 0


def _cmd_demo(args) -> int:
    from .demo import run_demo

    run_demo(Path(args.output), resolution=args.resolution)
    return 0


def _cmd_warmup(_args) -> int:
    from .warmup import warm_up

    start = time.perf_counter()
    warm_up(verbose=True)
    print(f"compiled in {time.perf_counter() - start:.1f} s")
    return 0


def _read_toml(path: str, tables: tuple[str, ...]) -> dict:
    """The tables of a TOML parameter file; unknown tables are errors."""
    import tomllib

    try:
        with open(path, "rb") as handle:
            data = tomllib.load(handle)
    except FileNotFoundError:
        raise ValueError(f"parameter file {path} does not exist") from None
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"parameter file {path}: {err}") from None
    unknown = sorted(set(data) - set(tables))
    if unknown:
        raise ValueError(f"{path}: unknown table(s) {unknown}; allowed: {list(tables)}")
    for table, values in data.items():
        if not isinstance(values, dict):
            raise ValueError(f"{path}: [{table}] must be a table, got {values!r}")
    return data


def _parse_scheme_entry(entry: str) -> tuple[str, float | None]:
    """"ssph", "disph" or "ssph+ac<ALPHA>" -> (scheme, alpha_AC,max or None)."""
    scheme, alpha = entry.strip(), None
    if "+ac" in scheme:
        scheme, alpha_text = scheme.split("+ac", 1)
        try:
            alpha = float(alpha_text or 1.0)
        except ValueError:
            alpha = alpha_text
        alpha = _check_option("santa_barbara", "conductivity_alpha_max", alpha, f"--schemes {entry}")
    return _check_option("santa_barbara", "scheme", scheme, f"--schemes {entry}"), alpha


def _santa_barbara_options(args) -> dict:
    """The [santa_barbara] keys given as command-line options (those not given left out)."""
    given = (("grid_size", args.grid_size), ("seed", args.seed), ("z_end", args.z_end),
             ("softening_grid_size", args.softening_grid_size))
    return {key: value for key, value in given if value is not None}


def _santa_barbara_configs(args):

    from .config import PARAMETER_SPECS, check_table
    from .cosmological_run import SantaBarbaraConfig

    base, ics_options = {}, {}
    if args.params:
        data = _read_toml(args.params, ("santa_barbara", "initial_conditions"))
        base = check_table("santa_barbara", dict(data.get("santa_barbara", {})), PARAMETER_SPECS["santa_barbara"],
                           args.params)
        ics_options = check_table("initial_conditions", dict(data.get("initial_conditions", {})),
                                  PARAMETER_SPECS["initial_conditions"], args.params)
    ics_options.update(_ics_options_from_args(args))
    ics_file = args.ics or ics_options.pop("file", None) or base.pop("ics", None)
    ics_options.pop("file", None)
    for key in ("z_end", "output_redshifts"):  # [initial_conditions] keys of `disph run`
        if key in ics_options:
            base.setdefault(key, ics_options.pop(key))
    configs = []
    for entry in args.schemes.split(","):
        scheme, alpha = _parse_scheme_entry(entry)
        # command-line options override the parameter file, which overrides the defaults
        overrides = {k: _check_option("santa_barbara", k, v, "--" + k.replace("_", "-"))
                     for k, v in _santa_barbara_options(args).items()}
        if ics_file is not None:
            overrides.update(ics=ics_file, ics_options=ics_options)
        values = {**base, **overrides, "scheme": scheme, "conductivity_alpha_max": alpha}
        config = SantaBarbaraConfig(**values)
        config = dataclasses.replace(config, output=str(Path(args.output) / config.label))
        configs.append(config)
    return configs


def _check_restart_options(args, configs) -> None:
    """With --restart a run continues with its checkpoint's parameters: an option given on the
    command line that differs from them is refused (never silently ignored).  The exception is
    --z-end, which moves the end of the run (:func:`disph.cosmological_run.run_santa_barbara`)."""
    from .driver import CHECKPOINT_NAME, load_run_metadata

    given = {k: v for k, v in _santa_barbara_options(args).items() if k != "z_end"}
    for config in configs:
        if not given or not (Path(config.output) / CHECKPOINT_NAME).exists():
            continue  # nothing to compare (a missing checkpoint is reported by the restart itself)
        metadata = load_run_metadata(config.output)
        stored = metadata.get("parameters", metadata.get("config", {}))
        for key, value in given.items():
            if key in stored and stored[key] != value:
                raise ValueError(f"--restart: {config.output} continues its checkpoint's parameters ({key} = "
                                 f"{stored[key]!r}); --{key.replace('_', '-')} {value!r} differs: leave it out, or "
                                 "start a new run in another --output")


def _cmd_santa_barbara(args) -> int:
    from .cosmological_run import run_santa_barbara
    from .ics.santa_barbara import describe_peak
    from .interrupts import RunInterrupted

    configs = _santa_barbara_configs(args)
    if args.restart:
        _check_restart_options(args, configs)
    comm = args.comm
    first = comm is None or comm.rank == 0
    runs = []
    for config in configs:
        source = f"ICs from {config.ics}" if config.ics else f"2 x {config.grid_size}^3 lattice, z = {config.z_start:g}"
        if first and args.restart:  # the run's parameters are the checkpoint's, not the defaults
            end = f" -> z = {args.z_end:g}" if args.z_end is not None else ""
            print(f"== {config.label}: continuing {config.output} from its checkpoint{end}")
        elif first:
            print(f"== {config.label}: {source} -> z = {config.z_end:g}")
            if not config.ics:
                print(f"   {describe_peak(config.peak_overdensity_z0, config.peak_height)}")
        try:
            runs.append(run_santa_barbara(config, progress=not args.quiet, restart=args.restart, comm=comm,
                                          check_memory=args.check_memory,
                                          z_end=args.z_end if args.restart else None))
        except RunInterrupted as stop:
            if first:
                print(f"disph santa-barbara: {config.label}: {stop}", file=sys.stderr)
            return stop.exit_status
    if not first:
        return 0  # the comparison reads the snapshots rank 0 wrote
    if not args.no_analysis:
        from .analysis.report import analyze_runs

        analyze_runs([str(r) for r in runs], str(Path(args.output) / "comparison"),
                     labels=[c.label for c in configs])
        print(f"comparison in {Path(args.output) / 'comparison'}")
    return 0


def _cmd_analyze(args) -> int:
    from .analysis import run_analyze
    from .config import Spec, check_value

    for name, unit in (("pixel_size", "kpc"), ("softening_dm", "kpc"), ("softening_gas", "kpc")):
        check_value("analyze", name, getattr(args, name), Spec("float", unit, low=0.0, open_low=True, optional=True),
                    "--" + name.replace("_", "-"))

    return run_analyze(args)


def _check_ics_santa_barbara_options(args) -> None:
    for key, option in (("grid_size", "--grid-size"), ("seed", "--seed"), ("z_start", "--z-start"),
                        ("softening_dm", "--softening-dm"), ("softening_gas", "--softening-gas"),
                        ("peak_overdensity_z0", "--peak-overdensity-z0"), ("peak_height", "--peak-height")):
        _check_option("santa_barbara", key, getattr(args, key), option)
    if args.parent_grid_size is not None:
        _check_option("santa_barbara", "grid_size", args.parent_grid_size, "--parent-grid-size")


def _cmd_ics(args) -> int:
    from .io.snapshot import write_initial_conditions

    if args.ics_kind == "santa-barbara":
        from .ics.santa_barbara import make_santa_barbara_ics

        _check_ics_santa_barbara_options(args)
        ics = make_santa_barbara_ics(
            grid_size=args.grid_size, seed=args.seed, z_start=args.z_start, peak_height=args.peak_height,
            zero_gradient=args.zero_gradient, softening_dm=args.softening_dm, softening_gas=args.softening_gas,
            parent_grid_size=args.parent_grid_size, mean_curvature=args.mean_curvature,
            peak_overdensity_z0=None if args.peak_height is not None else args.peak_overdensity_z0,
        )
    else:
        from .io.gadget_ics import ics_from_gadget

        unit = args.length_unit_kpc_over_h
        if unit is not None:
            _check_option("initial_conditions", "length_unit_kpc_over_h", unit, "--length-unit-kpc-over-h")
        ics = ics_from_gadget(args.input, length_unit_kpc_over_h=unit)
    path = write_initial_conditions(args.output, ics)
    print(f"wrote {path}: {ics.n_gas} gas + {ics.n_dm} DM particles at z = {ics.redshift:g}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = _build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    handlers = {"run": _cmd_run, "demo": _cmd_demo, "warmup": _cmd_warmup, "ics": _cmd_ics,
                "santa-barbara": _cmd_santa_barbara, "analyze": _cmd_analyze}
    args.comm = None
    try:
        if args.command in MPI_COMMANDS:
            from .parallel.launch import run_communicator

            args.comm = run_communicator()
        return handlers[args.command](args)
    except Exception as err:
        if args.comm is not None:  # several ranks: never leave the others waiting
            from .parallel.launch import abort_on_error

            abort_on_error(args.comm, args.command, err)
        if not isinstance(err, (ValueError, OSError)):
            raise
        message = " ".join(str(err).split())  # bad input: one line, no traceback
        print(f"disph {args.command}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
