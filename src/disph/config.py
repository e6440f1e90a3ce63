"""Run parameters: a TOML file whose sections and keys are the API's dataclass fields.

Example (every key optional; unknown sections or keys are errors)::

    [problem]
    name = "sod"          # sod | square | pulse | sedov | evrard | contact | kelvin_helmholtz | blob | blob2d
    resolution = 32       # default: the problem's own

    [hydro]
    scheme = "disph"      # ssph | disph
    kernel = "wendland_c4"
    gamma = 1.6666666666666667

    [neighbours]
    target = 128
    tolerance = 8
    mode = "count"        # count | smoothed

    [viscosity]
    alpha_min = 0.1
    alpha_max = 1.0
    beta = 3.0
    decay_constant = 0.2
    time_dependent = true
    rosswog = true
    balsara = true

    [conductivity]
    enabled = false
    alpha_max = 1.0
    prefactor = 4.0

    [time]
    courant = 0.15
    energy_factor = 0.3
    acceleration_eta = 0.025
    t_end = 0.2           # default: the problem's
    individual = true     # hierarchical block steps (default: on with gravity, else off)
    limiter = true
    fast = false          # separate gravity and hydro steps (FAST)

    [gravity]             # used by problems with self-gravity (evrard)
    theta = 0.5
    quadrupole = true

    [output]
    directory = "output"
    snapshots = 5         # evenly spaced in time, including start and end

    [initial_conditions]  # run an IC file instead of a problem (see InitialConditionsSection)
    file = "ics.hdf5"     # disph, GADGET binary (format 1/2, prefix of a multi-file set) or GADGET/SWIFT HDF5
    length_unit_kpc_over_h = 1000.0   # GADGET files only; default: the file's /Units, else 1 (kpc/h)
    z_end = 0.0

Every key is checked against :data:`PARAMETER_SPECS` (type, unit, range); a bad value raises
:class:`ParameterError` naming the table, the key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .hydro.conductivity import ConductivityParams
from .hydro.viscosity import ViscosityParams
from .neighbours import NeighbourSettings

# --------------------------------------------------------------------------------------
# What every key may hold: type, unit, range.  One table per TOML table.
# --------------------------------------------------------------------------------------


class ParameterError(ValueError):
    """A parameter value that is not allowed; the message names the key, the value and what is allowed."""


@dataclass(frozen=True)
class Spec:
    """What one parameter may hold.

    ``kind``: "float", "int", "bool", "str" or "floats" (a list of numbers); ``unit``: its unit
    (shown in errors); ``low``/``high``: bounds, exclusive where ``open_low``/``open_high``;
    ``choices``: the allowed strings; ``optional``: None (or the string "none") allowed;
    ``power_of_two``: ints only.
    """

    kind: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False
    choices: tuple = ()
    optional: bool = False
    power_of_two: bool = False

    def allowed(self) -> str:
        """What is allowed, in words (e.g. "a number > 0 [kpc]")."""
        noun = {"float": "a number", "int": "an integer", "bool": "true or false", "str": "a string",
                "floats": "a list of numbers"}[self.kind]
        if self.choices:
            noun = "one of " + ", ".join(repr(c) for c in self.choices)
        if self.power_of_two:
            noun = "a power of two"
        bounds = []
        if self.low is not None and self.high is not None:
            left, right = ("(" if self.open_low else "["), (")" if self.open_high else "]")
            bounds.append(f"in {left}{self.low:g}, {self.high:g}{right}")
        elif self.low is not None:
            bounds.append(f"{'>' if self.open_low else '>='} {self.low:g}")
        elif self.high is not None:
            bounds.append(f"{'<' if self.open_high else '<='} {self.high:g}")
        text = " ".join([noun, *bounds]) + (" each" if self.kind == "floats" and bounds else "")
        if self.unit:
            text += f" [{self.unit}]"
        return text + (" or none" if self.optional else "")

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
        """``value`` as this kind (int -> float for numbers), or None if not allowed."""
        if self.optional and (value is None or (isinstance(value, str) and value.lower() == "none")):
            return None
        if self.kind == "bool":
            return value if isinstance(value, bool) else _BAD
        if self.kind == "str":
            if not isinstance(value, str) or (self.choices and value not in self.choices):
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


_POSITIVE = Spec("float", low=0.0, open_low=True)
_FRACTION = Spec("float", low=0.0, high=1.0, open_low=True)

PARAMETER_SPECS: dict[str, dict[str, Spec]] = {
    "problem": {"name": Spec("str"), "resolution": Spec("int", "particles per unit length", low=2, high=4096,
                                                        optional=True)},
    "hydro": {"scheme": Spec("str", choices=("ssph", "disph")),
              "kernel": Spec("str", choices=("wendland_c4", "cubic_spline")),
              "gamma": Spec("float", low=1.0, high=3.0, open_low=True)},
    "neighbours": {"target": Spec("float", "neighbours", low=1.0, high=10000.0),
                   "tolerance": Spec("float", "neighbours", low=0.0, high=10000.0),
                   "mode": Spec("str", choices=("count", "smoothed")),
                   "max_iterations": Spec("int", low=1, high=10000)},
    "viscosity": {"alpha_min": Spec("float", low=0.0, high=10.0), "alpha_max": Spec("float", low=0.0, high=10.0),
                  "beta": Spec("float", low=0.0, high=100.0), "decay_constant": Spec("float", low=0.0, high=10.0),
                  "time_dependent": Spec("bool"), "rosswog": Spec("bool"), "balsara": Spec("bool")},
    "conductivity": {"enabled": Spec("bool"), "alpha_max": Spec("float", low=0.0, high=10.0, open_low=True),
                     "prefactor": Spec("float", low=0.0, high=100.0, open_low=True)},
    "time": {"courant": _FRACTION, "energy_factor": _POSITIVE, "acceleration_eta": _POSITIVE,
             "t_end": Spec("float", "problem time units", low=0.0, open_low=True, optional=True),
             "individual": Spec("bool", optional=True), "limiter": Spec("bool"), "fast": Spec("bool")},
    "gravity": {"theta": Spec("float", "rad", low=0.0, high=2.0), "quadrupole": Spec("bool")},
    "output": {"directory": Spec("str"), "snapshots": Spec("int", low=1, high=100000)},
    "initial_conditions": {
        "file": Spec("str", optional=True),
        "format": Spec("str", choices=("auto", "disph", "gadget")),
        "h": Spec("float", "H0 / (100 km/s/Mpc)", low=0.0, high=2.0, open_low=True),
        "length_unit_kpc_over_h": Spec("float", "kpc/h", low=0.0, open_low=True, optional=True),
        "mass_unit_msun_over_h": Spec("float", "Msun/h", low=0.0, open_low=True, optional=True),
        "velocity_unit_kms": Spec("float", "km/s", low=0.0, open_low=True, optional=True),
        "h_factors": Spec("bool"),
        "sqrt_a_velocities": Spec("bool"),
        "redshift": Spec("float", low=0.0, open_low=True, optional=True),
        "sphere_radius_mpc": Spec("float", "comoving Mpc", low=0.0, open_low=True, optional=True),
        "z_end": Spec("float", low=0.0),
        "output_redshifts": Spec("floats", low=0.0, optional=True),
    },
    "santa_barbara": {
        "grid_size": Spec("int", "particles per dimension", low=16, high=256, power_of_two=True),
        "seed": Spec("int", low=0, high=2**32 - 1),
        "scheme": Spec("str", choices=("ssph", "disph")),
        "conductivity_alpha_max": Spec("float", low=0.0, high=10.0, open_low=True, optional=True),
        "z_start": Spec("float", low=0.0, high=1000.0, open_low=True),
        "z_end": Spec("float", low=0.0, high=1000.0),
        "peak_overdensity_z0": Spec("float", "linear overdensity at z = 0", low=-10.0, high=100.0, optional=True),
        "peak_height": Spec("float", "sigma_G of the box's modes", low=-10.0, high=10.0, optional=True),
        "softening_grid_size": Spec("int", "particles per dimension", low=16, high=256, power_of_two=True,
                                    optional=True),
        "output_redshifts": Spec("floats", low=0.0, high=1000.0, optional=True),
        "softening_dm": Spec("float", "physical kpc", low=0.0, open_low=True, optional=True),
        "softening_gas": Spec("float", "physical kpc", low=0.0, open_low=True, optional=True),
        "theta": Spec("float", "rad", low=0.0, high=2.0),
        "courant": _FRACTION,
        "acceleration_eta": _POSITIVE,
        "max_step_fraction": Spec("float", "of cosmic time", low=0.0, high=1.0, open_low=True),
        "limiter": Spec("bool"),
        "fast": Spec("bool"),
        "neighbours": Spec("float", "neighbours", low=1.0, high=10000.0),
        "neighbour_tolerance": Spec("float", "neighbours", low=0.0, high=10000.0),
        "softening_physical_below_z": Spec("float", low=0.0),
        "checkpoint_minutes": Spec("float", "minutes", low=0.0, open_low=True),
        "output": Spec("str"),
        "ics": Spec("str", optional=True),
    },
}
"""Every key of every TOML table (the [santa_barbara] table: :class:`disph.cosmological_run.SantaBarbaraConfig`)."""


@dataclass
class ProblemSection:
    """Which built-in problem to set up and at what resolution (cells per unit length)."""

    name: str = "sod"
    resolution: int | None = None  # None: the problem's own default


@dataclass
class HydroSection:
    scheme: str = "disph"
    kernel: str = "wendland_c4"
    gamma: float = 5.0 / 3.0


@dataclass
class TimeSection:
    courant: float = 0.15
    energy_factor: float = 0.3
    acceleration_eta: float = 0.025
    t_end: float | None = None
    individual: bool | None = None  # None: block steps for gravity problems, one global step otherwise
    limiter: bool = True
    fast: bool = False


@dataclass
class GravitySection:
    """Tree gravity for problems with self-gravity (e.g. evrard)."""

    theta: float = 0.5
    quadrupole: bool = True


@dataclass
class OutputSection:
    directory: str = "output"
    snapshots: int = 5


@dataclass
class InitialConditionsSection:
    """An IC file to run instead of a built-in problem (``disph run --ics FILE``), and how to read it.

    ``format``: "auto" (detect), "disph" (a disph IC/snapshot file in its own units) or
    "gadget" (GADGET binary format 1/2 or GADGET/SWIFT HDF5, one file or a multi-file set);
    the unit keys (None: from the file's /Units group, else GADGET's kpc/h, 1e10 Msun/h,
    km/s), ``h_factors`` (lengths and masses carry 1/h), ``sqrt_a_velocities`` (GADGET's
    v/sqrt(a) convention), ``h`` and ``redshift`` (None: the header's) apply to GADGET files,
    which are comoving and converted to physical coordinates at the file's redshift;
    ``sphere_radius_mpc``: the comoving sphere cut about the box centre (None: every particle).
    The run goes from the file's redshift to ``z_end`` with snapshots at ``output_redshifts``.
    """

    file: str | None = None
    format: str = "auto"
    h: float = 0.5
    length_unit_kpc_over_h: float | None = None
    mass_unit_msun_over_h: float | None = None
    velocity_unit_kms: float | None = None
    h_factors: bool = True
    sqrt_a_velocities: bool = True
    redshift: float | None = None
    sphere_radius_mpc: float | None = 32.0
    z_end: float = 0.0
    output_redshifts: list | None = None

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
