"""The parameter schema: every TOML table and key of every run, declared once.

:data:`PARAMETER_SPECS` holds, per table and key, a :class:`Spec`: type, unit, default, range and a
one-line doc.  Everything else reads it: the run sections (:class:`RunParameters`, and
:class:`disph.cosmological_run.SantaBarbaraConfig` for the ``[santa_barbara]`` table) take their
fields and defaults from it (:func:`schema_dataclass`), every key of a parameter file and every
command-line option is checked against it, and ``disph run --help`` and ``docs/parameters.md``
(:func:`parameters_markdown`; ``python -m disph.config`` prints it) are generated from it.
Scheme, kernel and problem names are the registries' (:mod:`disph.hydro.schemes`,
:mod:`disph.kernels`, :mod:`disph.ics.problems`).

Test problems (``disph run``) read the tables ``problem``, ``hydro``, ``neighbours``,
``viscosity``, ``conductivity``, ``time``, ``gravity``, ``output`` and ``initial_conditions``;
the Santa Barbara job (``disph santa-barbara``) reads ``santa_barbara`` and
``initial_conditions``.  Unknown tables or keys are errors; a bad value raises
:class:`ParameterError` naming the table, the key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from . import kernels
from .constants import DEFAULT_GAMMA, DEFAULT_H
from .gravity.solver import TreeGravity
from .hydro import schemes
from .hydro.conductivity import ConductivityParams
from .hydro.schemes import disph as _disph_scheme
from .hydro.schemes import ssph as _ssph_scheme
from .hydro.viscosity import ViscosityParams
from .ics import problems
from .ics.santa_barbara import SB_DEFAULTS
from .io.initial_conditions import FORMATS as IC_FORMATS
from .neighbours import DEFAULT_NEIGHBOURS, NeighbourSettings
from .simulation import TimeSettings

# --------------------------------------------------------------------------------------
# What one key may hold
# --------------------------------------------------------------------------------------


class ParameterError(ValueError):
    """A parameter value that is not allowed; the message names the key, the value and what is allowed."""


_NOUNS = {"float": "a number", "int": "an integer", "bool": "true or false", "str": "a string",
          "floats": "a list of numbers"}
_PYTHON_TYPES = {"float": "float", "int": "int", "bool": "bool", "str": "str", "floats": "list"}


@dataclass(frozen=True)
class Spec:
    """What one parameter may hold, its default and what it means.

    ``kind``: "float", "int", "bool", "str" or "floats" (a list of numbers); ``unit``: its unit
    (shown in errors and docs); ``low``/``high``: bounds, exclusive where ``open_low``/``open_high``;
    ``choices``: the allowed strings, or a function returning them (a registry's ``names``);
    ``optional``: None (or the string "none") allowed; ``power_of_two``: ints only;
    ``default``: the value when the key is absent; ``default_doc``: the default in words where it
    is not one value (e.g. it depends on the dimension); ``doc``: one line on what it does.
    """

    kind: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False
    choices: tuple | Callable[[], list] = ()
    optional: bool = False
    power_of_two: bool = False
    default: object = None
    default_doc: str = ""
    doc: str = ""

    @property
    def options(self) -> tuple:
        """The allowed strings (empty: any string)."""
        return tuple(self.choices()) if callable(self.choices) else tuple(self.choices)

    def range_text(self) -> str:
        """The bounds in words ("> 0", "in [0, 1]"; empty when unbounded)."""
        if self.low is not None and self.high is not None:
            left, right = ("(" if self.open_low else "["), (")" if self.open_high else "]")
            return f"in {left}{self.low:g}, {self.high:g}{right}"
        if self.low is not None:
            return f"{'>' if self.open_low else '>='} {self.low:g}"
        if self.high is not None:
            return f"{'<' if self.open_high else '<='} {self.high:g}"
        return ""

    def allowed(self) -> str:
        """What is allowed, in words (e.g. "a number > 0 [kpc]")."""
        noun = _NOUNS[self.kind]
        if self.options:
            noun = "one of " + ", ".join(repr(c) for c in self.options)
        if self.power_of_two:
            noun = "a power of two"
        bounds = self.range_text()
        text = " ".join(filter(None, [noun, bounds])) + (" each" if self.kind == "floats" and bounds else "")
        if self.unit:
            text += f" [{self.unit}]"
        return text + (" or none" if self.optional else "")

    def default_text(self) -> str:
        """The default as written in a parameter file (or in words)."""
        if self.default_doc:
            return self.default_doc
        return _toml_value(self.default)

    def _in_range(self, x: float) -> bool:
        if not math.isfinite(x):
            return False
        if self.low is not None and (x < self.low or (self.open_low and x == self.low)):
            return False
        return not (self.high is not None and (x > self.high or (self.open_high and x == self.high)))

    def accepts(self, value) -> bool:
        """Whether ``value`` is allowed."""
        return self.convert(value) is not _BAD

    def convert(self, value):
        """``value`` as this kind (int -> float for numbers), or a private marker if not allowed."""
        if self.optional and (value is None or (isinstance(value, str) and value.lower() == "none")):
            return None
        if self.kind == "bool":
            return value if isinstance(value, bool) else _BAD
        if self.kind == "str":
            if not isinstance(value, str) or (self.choices and value not in self.options):
                return _BAD
            return value
        if self.kind == "floats":
            if not isinstance(value, (list, tuple)):
                return _BAD
            items = [self._number(v, float) for v in value]
            return _BAD if any(v is _BAD for v in items) else items
        return self._number(value, int if self.kind == "int" else float)

    def _number(self, value, kind):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return _BAD
        if kind is int and not isinstance(value, int):
            return _BAD
        if not self._in_range(float(value)):
            return _BAD
        if self.power_of_two and (value < 1 or int(value) & (int(value) - 1)):
            return _BAD
        return kind(value)


_BAD = object()


def _toml_value(value) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return f"{value:.10g}" if "e" in f"{value:.10g}" or "." in f"{value:.10g}" else f"{value:.1f}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def check_value(table: str, key: str, value, spec: Spec, source: str | None = None):
    """Return ``value`` converted to its kind, or raise :class:`ParameterError` naming the key,
    the value and what is allowed (``source``: the file or option it came from)."""
    converted = spec.convert(value)
    if converted is _BAD:
        where = f"{source}: " if source else ""
        raise ParameterError(f"{where}[{table}] {key} = {value!r} is not allowed: expected {spec.allowed()}")
    return converted


def check_table(table: str, values: dict, specs: dict, source: str | None = None, known_only: bool = False) -> dict:
    """Check every key of one table; unknown keys are errors unless ``known_only`` (then skipped)."""
    unknown = sorted(set(values) - set(specs))
    if unknown and not known_only:
        where = f"{source}: " if source else ""
        raise ParameterError(f"{where}unknown key(s) {unknown} in [{table}]; allowed: {sorted(specs)}")
    return {k: check_value(table, k, v, specs[k], source) if k in specs else v for k, v in values.items()}


# --------------------------------------------------------------------------------------
# The schema.  Defaults that the physics layer already declares are read from it.
# --------------------------------------------------------------------------------------


def _default_of(cls, name: str):
    """The default of field ``name`` of the dataclass ``cls``."""
    return next(f.default for f in dataclasses.fields(cls) if f.name == name)


def _positive(doc: str, default, unit: str = "", **extra) -> Spec:
    return Spec("float", unit, low=0.0, open_low=True, default=default, doc=doc, **extra)


_LATTICE = dict(low=16, high=256, power_of_two=True)
_BY_DIMENSION = ", ".join(f"{dim}D {int(target)}" for dim, (target, _tol) in sorted(DEFAULT_NEIGHBOURS.items()))


def _run_tables() -> dict[str, dict[str, Spec]]:
    """The tables of ``disph run`` (test problems, and runs of IC files)."""
    visc, cond, time = ViscosityParams, ConductivityParams, TimeSettings
    return {
        "problem": {
            "name": Spec("str", choices=lambda: problems.names(), default=problems.DEFAULT_PROBLEM,
                         doc="built-in problem"),
            "resolution": Spec("int", "particles per unit length", low=2, high=4096, optional=True,
                               default_doc="the problem's", doc="lattice resolution of the reference state"),
        },
        "hydro": {
            "scheme": Spec("str", choices=lambda: schemes.names(), default=_disph_scheme.NAME, doc="hydro scheme"),
            "kernel": Spec("str", choices=lambda: kernels.names(), default=kernels.DEFAULT_KERNEL, doc="SPH kernel"),
            "gamma": Spec("float", low=1.0, high=3.0, open_low=True, default=DEFAULT_GAMMA,
                          doc="adiabatic index"),
        },
        "neighbours": {
            "target": Spec("float", "neighbours", low=1.0, high=10000.0, default_doc=f"by dimension: {_BY_DIMENSION}",
                           doc="neighbour number (theory.md §1.3)"),
            "tolerance": Spec("float", "neighbours", low=0.0, high=10000.0,
                              default_doc="8 in 3D, 1e-3 x target in 1D and 2D",
                              doc="allowed deviation from the target"),
            "mode": Spec("str", choices=("count", "smoothed"), default_doc='"count" in 3D, "smoothed" in 1D and 2D',
                         doc="integer neighbour count, or the kernel-weighted number N_sph"),
            "max_iterations": Spec("int", low=1, high=10000, default=_default_of(NeighbourSettings, "max_iterations"),
                                   doc="Newton-Raphson + bisection iterations of the smoothing-length solver"),
        },
        "viscosity": {
            "alpha_min": Spec("float", low=0.0, high=10.0, default=_default_of(visc, "alpha_min"),
                              doc="floor of the Morris-Monaghan alpha (theory.md §4.2)"),
            "alpha_max": Spec("float", low=0.0, high=10.0, default=_default_of(visc, "alpha_max"),
                              doc="ceiling of alpha"),
            "beta": Spec("float", low=0.0, high=100.0, default=_default_of(visc, "beta"),
                         doc="signal-velocity coefficient, v_sig = c_i + c_j - beta w_ij (theory.md §4.1)"),
            "decay_constant": Spec("float", low=0.0, high=10.0, default=_default_of(visc, "decay_constant"),
                                   doc="C_tau in the decay time H / (2 C_tau c)"),
            "time_dependent": Spec("bool", default=_default_of(visc, "time_dependent"),
                                   doc="evolve alpha (else it stays alpha_max)"),
            "rosswog": Spec("bool", default=_default_of(visc, "rosswog"),
                            doc="source (alpha_max - alpha) max(-div v, 0) (Rosswog et al. 2000)"),
            "balsara": Spec("bool", default=_default_of(visc, "balsara"), doc="Balsara switch (theory.md §4.3)"),
        },
        "conductivity": {
            "enabled": Spec("bool", default=_default_of(cond, "enabled"), doc="artificial conductivity (theory.md §5)"),
            "alpha_max": Spec("float", low=0.0, high=10.0, open_low=True, default=_default_of(cond, "alpha_max"),
                              doc="the paper's alpha_AC,max"),
            "prefactor": Spec("float", low=0.0, high=100.0, open_low=True, default=_default_of(cond, "prefactor"),
                              doc="the literal 4 of the paper's Eq. 8"),
        },
        "time": {
            "courant": Spec("float", low=0.0, high=1.0, open_low=True, default=_default_of(time, "courant"),
                            doc="C_CFL on the support radius (theory.md §7.2)"),
            "energy_factor": _positive("step <= f u / |du/dt|", _default_of(time, "energy_factor")),
            "acceleration_eta": _positive("step <= sqrt(2 eta eps / |a|) (with gravity)",
                                          _default_of(time, "acceleration_eta")),
            "t_end": _positive("end time", None, "problem time units", optional=True, default_doc="the problem's"),
            "individual": Spec("bool", optional=True, default_doc="on with gravity, else off",
                               doc="hierarchical block steps (else one global step)"),
            "limiter": Spec("bool", default=_default_of(time, "limiter"),
                            doc="Saitoh & Makino (2009) time-step limiter (theory.md §7.4)"),
            "fast": Spec("bool", default=_default_of(time, "fast"),
                         doc="separate gravity and hydro steps (FAST, theory.md §7.5)"),
        },
        "gravity": {
            "theta": Spec("float", "rad", low=0.0, high=2.0, default=_default_of(TreeGravity, "theta"),
                          doc="tree opening angle (problems with self-gravity, theory.md §6)"),
            "quadrupole": Spec("bool", default=_default_of(TreeGravity, "quadrupole"),
                               doc="quadrupole moments in the tree"),
        },
        "output": {
            "directory": Spec("str", default="output", doc="output folder"),
            "snapshots": Spec("int", low=1, high=100000, default=5,
                              doc="snapshots evenly spaced in time, including start and end"),
            "checkpoint_minutes": _positive("wall time between checkpoints (besides one at every snapshot)", 10.0,
                                            "minutes"),
        },
    }


def _initial_conditions_table() -> dict[str, Spec]:
    """An IC file to run (``disph run --ics``, ``disph santa-barbara --ics``) and how to read it."""
    return {
        "file": Spec("str", optional=True, doc="IC file or multi-file prefix (disph, GADGET binary 1/2, "
                                               "GADGET/SWIFT HDF5)"),
        "format": Spec("str", choices=IC_FORMATS, default=IC_FORMATS[0], doc="file kind (auto: detect)"),
        "h": _positive("Hubble parameter of GADGET files", DEFAULT_H, "H0 / (100 km/s/Mpc)", high=2.0),
        "length_unit_kpc_over_h": _positive("GADGET length unit (1000 for Mpc/h)", None, "kpc/h", optional=True,
                                            default_doc="the file's /Units, else 1"),
        "mass_unit_msun_over_h": _positive("GADGET mass unit", None, "Msun/h", optional=True,
                                           default_doc="the file's /Units, else 1e10"),
        "velocity_unit_kms": _positive("GADGET velocity unit", None, "km/s", optional=True,
                                       default_doc="the file's /Units, else 1"),
        "h_factors": Spec("bool", default=True, doc="lengths and masses carry 1/h (false: SWIFT style)"),
        "sqrt_a_velocities": Spec("bool", default=True, doc="velocities are GADGET's v/sqrt(a)"),
        "redshift": _positive("redshift of the file", None, optional=True, default_doc="the header's"),
        "sphere_radius_mpc": _positive("comoving sphere cut about the box centre (none: every particle)",
                                       SB_DEFAULTS.sphere_radius_mpc, "comoving Mpc", optional=True),
        "z_end": Spec("float", low=0.0, default=0.0, doc="final redshift"),
        "output_redshifts": Spec("floats", low=0.0, optional=True, default_doc="the Santa Barbara job's",
                                 doc="snapshot redshifts, decreasing"),
    }


def _santa_barbara_table() -> dict[str, Spec]:
    """The Santa Barbara job (theory.md §8; :class:`disph.cosmological_run.SantaBarbaraConfig`)."""
    sb, eps = SB_DEFAULTS, "physical kpc"
    return {
        "grid_size": Spec("int", "particles per dimension", **_LATTICE, default=sb.grid_size,
                          doc="IC lattice (2 x ~0.52 N^3 particles in the sphere)"),
        "seed": Spec("int", low=0, high=2**32 - 1, default=sb.seed, doc="random seed of the ICs"),
        "scheme": Spec("str", choices=lambda: schemes.names(), default=_disph_scheme.NAME, doc="hydro scheme"),
        "conductivity_alpha_max": Spec("float", low=0.0, high=10.0, open_low=True, optional=True,
                                       doc="artificial conductivity with this alpha_AC,max (none: off)"),
        "z_start": Spec("float", low=0.0, high=1000.0, open_low=True, default=sb.z_start,
                        doc="initial redshift (an IC file: its own)"),
        "z_end": Spec("float", low=0.0, high=1000.0, default=0.0, doc="final redshift"),
        "peak_overdensity_z0": Spec("float", "linear overdensity at z = 0", low=-10.0, high=100.0, optional=True,
                                    default=sb.peak_overdensity_z0,
                                    doc="smoothed central peak (1.31 = 2.35 sigma of the box, theory.md §8.1)"),
        "peak_height": Spec("float", "sigma_G of the box's modes", low=-10.0, high=10.0, optional=True,
                            default=sb.peak_height, doc="the peak in sigma instead (give one of the two)"),
        "softening_grid_size": Spec("int", "particles per dimension", **_LATTICE, optional=True,
                                    default_doc="grid_size", doc="softenings of this lattice (seed's mixed runs)"),
        "output_redshifts": Spec("floats", low=0.0, high=1000.0, optional=True,
                                 default_doc="paper epochs + every 130 Myr below z = 0.12",
                                 doc="snapshot redshifts, decreasing"),
        "softening_dm": _positive("DM softening at low redshift", None, eps, optional=True,
                                  default_doc="20 kpc x 128 / N"),
        "softening_gas": _positive("gas softening at low redshift", None, eps, optional=True,
                                   default_doc="half the DM one"),
        "theta": Spec("float", "rad", low=0.0, high=2.0, default=_default_of(TreeGravity, "theta"),
                      doc="tree opening angle"),
        "courant": Spec("float", low=0.0, high=1.0, open_low=True, default=_default_of(TimeSettings, "courant"),
                        doc="C_CFL on the support radius"),
        "acceleration_eta": _positive("step <= sqrt(2 eta eps / |a|)", _default_of(TimeSettings, "acceleration_eta")),
        "max_step_fraction": _positive("largest step (theory.md §7.2)", 0.02, "of cosmic time", high=1.0),
        "limiter": Spec("bool", default=True, doc="time-step limiter (theory.md §7.4)"),
        "fast": Spec("bool", default=True, doc="separate gravity and hydro steps (FAST, theory.md §7.5), as the seed"),
        "neighbours": Spec("float", "neighbours", low=1.0, high=10000.0, default=DEFAULT_NEIGHBOURS[3][0],
                           doc="neighbour number"),
        "neighbour_tolerance": Spec("float", "neighbours", low=0.0, high=10000.0, default=DEFAULT_NEIGHBOURS[3][1],
                                    doc="allowed deviation from it"),
        "softening_physical_below_z": Spec("float", low=0.0, default=3.0,
                                           doc="softenings physical below this z, comoving above"),
        "checkpoint_minutes": _positive("wall time between checkpoints (besides one at every snapshot)", 10.0,
                                        "minutes"),
        "output": Spec("str", default="santa_barbara", doc="output folder"),
        "ics": Spec("str", optional=True, doc="IC file to run instead of generating the ICs"),
    }


PARAMETER_SPECS: dict[str, dict[str, Spec]] = {
    **_run_tables(),
    "initial_conditions": _initial_conditions_table(),
    "santa_barbara": _santa_barbara_table(),
}
"""Every key of every TOML table: type, unit, default, range, doc."""

TABLE_DOCS = {
    "problem": "Which built-in problem to set up (``disph run NAME``).",
    "hydro": "The hydro scheme, the kernel and the equation of state.",
    "neighbours": "How smoothing lengths are chosen (theory.md §1.3).",
    "viscosity": "Artificial viscosity (theory.md §4).",
    "conductivity": "Artificial conductivity (theory.md §5).",
    "time": "Time-step control (theory.md §7).",
    "gravity": "Tree gravity of problems with self-gravity (evrard).",
    "output": "Snapshots and checkpoints.",
    "initial_conditions": "An IC file to run instead of a built-in problem or generated ICs; GADGET files are "
                          "comoving and converted to physical coordinates at the file's redshift.",
    "santa_barbara": "The Santa Barbara cluster job (theory.md §8), one scheme per table; "
                     "``disph santa-barbara --schemes`` runs several.",
}

RUN_TABLES = ("problem", "hydro", "neighbours", "viscosity", "conductivity", "time", "gravity", "output",
              "initial_conditions")
SANTA_BARBARA_TABLES = ("santa_barbara", "initial_conditions")


def schema_dataclass(table: str):
    """Class decorator: a dataclass whose first fields are the keys of ``table``, with the schema's
    defaults (the class's own annotated fields follow)."""

    def wrap(cls):
        own = dict(cls.__dict__.get("__annotations__", {}))
        annotations = {}
        for key, spec in PARAMETER_SPECS[table].items():
            annotations[key] = _PYTHON_TYPES[spec.kind] + (" | None" if spec.default is None else "")
            default = spec.default
            setattr(cls, key, field(default_factory=lambda d=default: list(d)) if isinstance(default, list)
                    else default)
        cls.__annotations__ = {**annotations, **own}
        return dataclass(cls)

    return wrap


_EXAMPLE_RUN = ("# disph run --params run.toml", "[problem]", f'name = "{problems.DEFAULT_PROBLEM}"', "resolution = 32",
                "[hydro]", f'scheme = "{_ssph_scheme.NAME}"', "[time]", "t_end = 0.2", "[output]",
                'directory = "run_output"', "snapshots = 5")
_EXAMPLE_SANTA_BARBARA = (f"# disph santa-barbara --params sb32.toml --schemes {_ssph_scheme.NAME}+ac1",
                          "[santa_barbara]",
                          "grid_size = 32", "z_end = 0.0", "output_redshifts = [3.0, 1.0, 0.5, 0.0]",
                          "checkpoint_minutes = 30.0")


def parameters_markdown() -> str:
    """The parameter reference (docs/parameters.md), generated from :data:`PARAMETER_SPECS`."""
    lines = ["# Parameters", "",
             "Generated from `disph.config.PARAMETER_SPECS` (`python -m disph.config > docs/parameters.md`); "
             "a test checks that the two agree.", "",
             f"`disph run --params FILE` reads the tables {', '.join(f'`[{t}]`' for t in RUN_TABLES)}; "
             f"`disph santa-barbara --params FILE` reads {', '.join(f'`[{t}]`' for t in SANTA_BARBARA_TABLES)}. "
             "Every key is optional; unknown tables or keys are errors, and a bad value is a one-line error "
             "naming the key, the value and what is allowed (exit status 2). `--set table.key=value` "
             "(disph run) overrides one key.", "", "Examples:", "", "```toml", *_EXAMPLE_RUN, "```", "",
             "```toml", *_EXAMPLE_SANTA_BARBARA, "```", ""]
    for table, specs in PARAMETER_SPECS.items():
        lines += [f"## `[{table}]`", "", TABLE_DOCS[table], "", "| key | default | allowed | meaning |",
                  "|---|---|---|---|"]
        for key, spec in specs.items():
            lines.append(f"| `{key}` | {spec.default_text()} | {spec.allowed()} | {spec.doc} |")
        lines.append("")
    return "\n".join(lines)


def tables_help(tables, width: int = 100) -> str:
    """The keys of ``tables`` with their defaults, for ``--help`` (lines of at most ``width``)."""
    lines = ["parameter file keys and defaults (TOML tables; docs/parameters.md explains each):"]
    for table in tables:
        line = f"  [{table}]"
        for key, spec in PARAMETER_SPECS[table].items():
            item = f" {key} = {spec.default_text()};"
            if len(line) + len(item) > width:  # wrap between keys, never inside one
                lines.append(line)
                line = "   "
            line += item
        lines.append(line.rstrip(";"))
    return "\n".join(lines)


# --------------------------------------------------------------------------------------
# The sections of a `disph run` parameter file
# --------------------------------------------------------------------------------------


@schema_dataclass("problem")
class ProblemSection:
    """Which built-in problem to set up and at what resolution (cells per unit length)."""


@schema_dataclass("hydro")
class HydroSection:
    """Scheme, kernel and adiabatic index."""


@schema_dataclass("time")
class TimeSection:
    """Time-step control and the end time."""


@schema_dataclass("gravity")
class GravitySection:
    """Tree gravity for problems with self-gravity (e.g. evrard)."""


@schema_dataclass("output")
class OutputSection:
    """Output folder, snapshot count, checkpoint cadence."""


@schema_dataclass("initial_conditions")
class InitialConditionsSection:
    """An IC file to run instead of a built-in problem (``disph run --ics FILE``), and how to read it."""

    def reader_options(self) -> dict:
        """The keyword arguments of :func:`disph.io.initial_conditions.load_initial_conditions`."""
        return {k: v for k, v in dataclasses.asdict(self).items() if k not in ("file", "z_end", "output_redshifts")}


@dataclass
class RunParameters:
    """All parameters of a run; section names are the TOML table names."""

    problem: ProblemSection = field(default_factory=ProblemSection)
    hydro: HydroSection = field(default_factory=HydroSection)
    neighbours: dict = field(default_factory=dict)
    viscosity: dict = field(default_factory=dict)
    conductivity: dict = field(default_factory=dict)
    time: TimeSection = field(default_factory=TimeSection)
    gravity: GravitySection = field(default_factory=GravitySection)
    output: OutputSection = field(default_factory=OutputSection)
    initial_conditions: InitialConditionsSection = field(default_factory=InitialConditionsSection)

    def neighbour_settings(self, dim: int) -> NeighbourSettings:
        return NeighbourSettings.for_dimension(dim, kernel=self.hydro.kernel, **self.neighbours)

    def viscosity_params(self) -> ViscosityParams:
        return ViscosityParams(**self.viscosity)

    def conductivity_params(self) -> ConductivityParams:
        return ConductivityParams(**self.conductivity)


_SECTIONS = {
    "problem": ProblemSection,
    "hydro": HydroSection,
    "neighbours": NeighbourSettings,
    "viscosity": ViscosityParams,
    "conductivity": ConductivityParams,
    "time": TimeSection,
    "gravity": GravitySection,
    "output": OutputSection,
    "initial_conditions": InitialConditionsSection,
}


def _check_keys(source: str, section: str, values: dict) -> dict:
    """The values of one table, each checked against :data:`PARAMETER_SPECS` (unknown keys are errors)."""
    return check_table(section, values, PARAMETER_SPECS[section], source)


def parameters_from_dict(data: dict, source: str = "parameters") -> RunParameters:
    """Build :class:`RunParameters` from nested dicts, rejecting unknown sections and keys."""
    unknown = sorted(set(data) - set(_SECTIONS))
    if unknown:
        raise ParameterError(f"{source}: unknown table(s) {unknown}; allowed: {sorted(_SECTIONS)}")
    params = RunParameters()
    for section, values in data.items():
        if not isinstance(values, dict):
            raise ParameterError(f"{source}: [{section}] must be a table, got {values!r}")
        values = _check_keys(source, section, values)
        current = getattr(params, section)
        if isinstance(current, dict):
            current.update(values)
        else:
            setattr(params, section, dataclasses.replace(current, **values))
    # validate eagerly so that errors name the file
    try:
        params.viscosity_params()
        params.conductivity_params()
        NeighbourSettings(**params.neighbours)
    except (TypeError, ValueError) as err:
        raise ParameterError(f"{source}: {err}") from None
    return params


def load_parameters(path: str | Path) -> RunParameters:
    """Read a TOML parameter file (see module docstring)."""
    path = Path(path)
    try:
        with path.open("rb") as handle:
            data = tomllib.load(handle)
    except FileNotFoundError:
        raise ValueError(f"parameter file {path} does not exist") from None
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"parameter file {path}: {err}") from None
    return parameters_from_dict(data, source=str(path))


def apply_override(params: RunParameters, assignment: str) -> None:
    """Apply ``section.key=value`` (value parsed as TOML) to ``params``."""
    if "=" not in assignment or "." not in assignment.split("=", 1)[0]:
        raise ParameterError(f"--set {assignment!r} must look like section.key=value")
    name, raw = assignment.split("=", 1)
    section, key = name.strip().split(".", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    if section not in _SECTIONS:
        raise ParameterError(f"--set {assignment}: unknown section {section!r}; allowed: {sorted(_SECTIONS)}")
    value = _check_keys(f"--set {assignment}", section, {key: value})[key]
    current = getattr(params, section)
    if isinstance(current, dict):
        current[key] = value
    else:
        setattr(params, section, dataclasses.replace(current, **{key: value}))


if __name__ == "__main__":
    print(parameters_markdown(), end="")
