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
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .hydro.conductivity import ConductivityParams
from .hydro.viscosity import ViscosityParams
from .neighbours import NeighbourSettings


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
}


def _check_keys(source: str, section: str, values: dict) -> None:
    allowed = {f.name for f in dataclasses.fields(_SECTIONS[section])}
    if section == "neighbours":
        allowed.discard("kernel")
    unknown = sorted(set(values) - allowed)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {unknown} in [{section}]; allowed: {sorted(allowed)}")


def parameters_from_dict(data: dict, source: str = "parameters") -> RunParameters:
    """Build :class:`RunParameters` from nested dicts, rejecting unknown sections and keys."""
    unknown = sorted(set(data) - set(_SECTIONS))
    if unknown:
        raise ValueError(f"{source}: unknown section(s) {unknown}; allowed: {sorted(_SECTIONS)}")
    params = RunParameters()
    for section, values in data.items():
        if not isinstance(values, dict):
            raise ValueError(f"{source}: [{section}] must be a table")
        _check_keys(source, section, values)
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
        raise ValueError(f"{source}: {err}") from None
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
        raise ValueError(f"override {assignment!r} must look like section.key=value")
    name, raw = assignment.split("=", 1)
    section, key = name.strip().split(".", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    merged = {section: {key: value}}
    _check_keys("override", section, merged[section]) if section in _SECTIONS else None
    if section not in _SECTIONS:
        raise ValueError(f"override: unknown section {section!r}; allowed: {sorted(_SECTIONS)}")
    current = getattr(params, section)
    if isinstance(current, dict):
        current[key] = value
    else:
        setattr(params, section, dataclasses.replace(current, **{key: value}))
