"""The typed snapshot container: one dataclass per species plus the run's metadata.

Every array is a **physical** quantity in the unit system ``Snapshot.units`` (the file's internal
units after :func:`disph.io.snapshot_reader.read_snapshot`; kpc, Msun, km/s after
``snapshot.in_units(ASTRO_UNITS)``): positions in the run's own frame (any shift the file applied
is undone), velocities dr/dt including the Hubble flow, densities and energies physical.
``smoothing_length`` is the kernel **support radius** H (files store h = H / gamma_K).

Field names are those of :mod:`disph.io.snapshot_schema`.  Arrays are validated on construction
(shapes, finite values, positive masses) with errors naming the field and the particle index.
Nothing here modifies arrays in place; ``cache`` holds derived quantities of users (analysis).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from disph import constants
from disph.kernels import DEFAULT_KERNEL
from disph.kernels import kernel_gamma as _kernel_gamma
from disph.units import ASTRO_UNITS, UnitSystem

from .snapshot_schema import GAS_FIELDS

DEFAULT_MEAN_MOLECULAR_WEIGHT = constants.DEFAULT_MEAN_MOLECULAR_WEIGHT
"""Fully ionised primordial gas (theory.md §8.6), used when a file gives no MeanMolecularWeights."""

def _as_vectors(name: str, value, count: int | None = None) -> np.ndarray:
    array = np.ascontiguousarray(value, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] not in (1, 2, 3):
        raise ValueError(f"{name} must have shape (N, 3) (or (N, 1), (N, 2) in 1D, 2D), got {array.shape}")
    if count is not None and array.shape[0] != count:
        raise ValueError(f"{name} has {array.shape[0]} rows but the species has {count} particles")
    _check_finite(name, array)
    return array


def _as_scalars(name: str, value, count: int, positive: bool = False, non_negative: bool = False) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim == 0:
        array = np.full(count, float(array))
    array = np.ascontiguousarray(array)
    if array.shape != (count,):
        raise ValueError(f"{name} must have shape ({count},), got {array.shape}")
    _check_finite(name, array)
    if positive and (bad := np.flatnonzero(array <= 0.0)).size:
        raise ValueError(f"{name}[{bad[0]}] = {array[bad[0]]!r} is not positive; all values must be > 0")
    if non_negative and (bad := np.flatnonzero(array < 0.0)).size:
        raise ValueError(f"{name}[{bad[0]}] = {array[bad[0]]!r} is negative; all values must be >= 0")
    return array


def _as_integers(name: str, value, count: int, dtype) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in "iu":
        raise ValueError(f"{name} must be integers, got dtype {array.dtype}")
    if array.shape != (count,):
        raise ValueError(f"{name} must have shape ({count},), got {array.shape}")
    return np.ascontiguousarray(array, dtype=dtype)


def _check_finite(name: str, array: np.ndarray) -> None:
    bad = np.flatnonzero(~np.isfinite(array.reshape(array.shape[0], -1)).all(axis=1)) if array.size else []
    if len(bad):
        raise ValueError(f"{name}[{bad[0]}] is not finite ({array[bad[0]]!r}); remove or repair that particle")


@dataclass(kw_only=True, eq=False)
class ParticleSpecies:
    """One particle species (dark matter, or the part gas shares with it).

    positions, velocities: (N, dim) physical [length], [velocity]; masses: (N,) > 0 [mass];
    particle_ids: (N,) int64 (0..N-1 when not given); optional (N,) arrays: potential [velocity^2],
    softening (Plummer epsilon, physical) [length], time_bin (int8).
    """

    positions: np.ndarray
    velocities: np.ndarray
    masses: np.ndarray
    particle_ids: np.ndarray | None = None
    potential: np.ndarray | None = None
    softening: np.ndarray | None = None
    time_bin: np.ndarray | None = None
    name: str = "dm"

    def __post_init__(self) -> None:
        self.positions = _as_vectors(f"{self.name}.positions", self.positions)
        count = self.positions.shape[0]
        self.velocities = _as_vectors(f"{self.name}.velocities", self.velocities, count)
        if self.velocities.shape != self.positions.shape:
            raise ValueError(f"{self.name}.velocities has shape {self.velocities.shape}, "
                             f"positions {self.positions.shape}")
        self.masses = _as_scalars(f"{self.name}.masses", self.masses, count, positive=True)
        if self.particle_ids is None:
            self.particle_ids = np.arange(count, dtype=np.int64)
        self.particle_ids = _as_integers(f"{self.name}.particle_ids", self.particle_ids, count, np.int64)
        if self.time_bin is not None:
            self.time_bin = _as_integers(f"{self.name}.time_bin", self.time_bin, count, np.int8)
        if self.potential is not None:
            self.potential = _as_scalars(f"{self.name}.potential", self.potential, count)
        if self.softening is not None:
            self.softening = _as_scalars(f"{self.name}.softening", self.softening, count, non_negative=True)

    @property
    def count(self) -> int:
        """Number of particles."""
        return int(self.positions.shape[0])

    def arrays(self) -> dict:
        """The fields that hold arrays, by internal name (see :mod:`disph.io.snapshot_schema`)."""
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in GAS_FIELDS and isinstance(value, np.ndarray):
                out[f.name] = value
        return out


@dataclass(kw_only=True, eq=False)
class GasParticles(ParticleSpecies):
    """Gas particles: the common fields plus thermodynamics (all physical).

    internal_energy: (N,) specific internal energy u [velocity^2] (required); density: smoothed SSPH
    density [mass / length^3]; smoothing_length: support radius H [length]; mean_molecular_weight:
    scalar or (N,) (default :data:`disph.constants.DEFAULT_MEAN_MOLECULAR_WEIGHT`); density_scheme
    (DISPH: q / u), pressure, temperature (K, or
    (gamma - 1) mu u in dimensionless runs), entropy (seed Eq. 7), alpha_visc: optional (N,) arrays.
    """

    internal_energy: np.ndarray | None = None
    density: np.ndarray | None = None
    smoothing_length: np.ndarray | None = None
    mean_molecular_weight: np.ndarray | float = DEFAULT_MEAN_MOLECULAR_WEIGHT
    density_scheme: np.ndarray | None = None
    pressure: np.ndarray | None = None
    temperature: np.ndarray | None = None
    entropy: np.ndarray | None = None
    alpha_visc: np.ndarray | None = None
    name: str = "gas"

    def __post_init__(self) -> None:
        super().__post_init__()
        count = self.count
        if self.internal_energy is None:
            raise ValueError("gas.internal_energy is required (specific internal energy u)")
        self.internal_energy = _as_scalars("gas.internal_energy", self.internal_energy, count, non_negative=True)
        for name in ("density", "smoothing_length"):
            if getattr(self, name) is not None:
                setattr(self, name, _as_scalars(f"gas.{name}", getattr(self, name), count, positive=True))
        for name in ("density_scheme", "pressure", "temperature", "entropy", "alpha_visc"):
            if getattr(self, name) is not None:
                setattr(self, name, _as_scalars(f"gas.{name}", getattr(self, name), count))
        mu = np.asarray(self.mean_molecular_weight, dtype=np.float64)
        if mu.ndim == 0:
            if not (np.isfinite(mu) and mu > 0):
                raise ValueError(f"gas.mean_molecular_weight = {float(mu)!r} must be a positive number")
            self.mean_molecular_weight = float(mu)
        else:
            self.mean_molecular_weight = _as_scalars("gas.mean_molecular_weight", mu, count, positive=True)


@dataclass(frozen=True)
class Cosmology:
    """Background cosmology of a run: h = H0 / (100 km/s/Mpc) and the density parameters."""

    h: float
    omega_m: float
    omega_b: float = 0.0
    omega_lambda: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.h) and self.h > 0):
            raise ValueError(f"cosmology h = {self.h!r} must be a positive number")
        if self.omega_lambda is None:
            object.__setattr__(self, "omega_lambda", 1.0 - self.omega_m)

    def as_dict(self) -> dict:
        """The form :func:`disph.io.snapshot_writer.write_snapshot` takes (keys h, Omega_m, Omega_b, Omega_lambda)."""
        return {"h": self.h, "Omega_m": self.omega_m, "Omega_b": self.omega_b, "Omega_lambda": self.omega_lambda}


@dataclass(kw_only=True, eq=False)
class Snapshot:
    """A snapshot: gas and dark matter (either may be None) and the run's metadata.

    time: cosmic (or simulation) time [time unit] (NaN if unknown); redshift, scale_factor;
    units: the unit system of every array; cosmology: None for non-cosmological runs;
    gamma: adiabatic index; kernel_name, kernel_gamma (H / h); dimension; box_size: (3,) physical
    side of the box the file declares [length] (None if unknown); shift: (3,) physical offset the
    file added to the positions (already subtracted here); scheme_name; parameters (str -> str);
    self_gravity: whether the run had self-gravity (None if the file does not say);
    label, source: for messages; attributes: the file's /Header, decoded.
    """

    gas: GasParticles | None = None
    dm: ParticleSpecies | None = None
    time: float = math.nan
    redshift: float = 0.0
    scale_factor: float | None = None
    units: UnitSystem = ASTRO_UNITS
    cosmology: Cosmology | None = None
    gamma: float = 5.0 / 3.0
    kernel_name: str = DEFAULT_KERNEL
    kernel_gamma: float | None = None
    dimension: int = 3
    box_size: np.ndarray | None = None
    shift: np.ndarray = field(default_factory=lambda: np.zeros(3))
    scheme_name: str = "unknown"
    parameters: dict = field(default_factory=dict)
    self_gravity: bool | None = None
    code: str = ""
    code_version: str = ""
    label: str = ""
    source: str = ""
    attributes: dict = field(default_factory=dict, repr=False)
    cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if self.gas is not None and self.gas.count == 0:
            self.gas = None
        if self.dm is not None and self.dm.count == 0:
            self.dm = None
        if self.gas is None and self.dm is None:
            raise ValueError(f"snapshot {self.name} holds no particles (neither gas nor dm)")
        if not np.isfinite(self.redshift) or self.redshift <= -1.0:
            raise ValueError(f"redshift = {self.redshift!r} must be a finite number > -1")
        if self.scale_factor is None:
            self.scale_factor = 1.0 / (1.0 + self.redshift)
        if not (self.gamma > 1.0):
            raise ValueError(f"gamma = {self.gamma!r} must be > 1")
        if self.dimension not in (1, 2, 3):
            raise ValueError(f"dimension = {self.dimension!r} must be 1, 2 or 3")
        if self.kernel_gamma is None:
            self.kernel_gamma = _kernel_gamma(self.kernel_name, self.dimension)
        for part in self.species():
            if part.positions.shape[1] != self.dimension:
                raise ValueError(f"{part.name}.positions has {part.positions.shape[1]} columns in a "
                                 f"{self.dimension}D snapshot {self.name}")

    @property
    def name(self) -> str:
        """The file it came from, else its label, for messages."""
        return repr(self.source or self.label or "(in-memory snapshot)")

    @property
    def has_gas(self) -> bool:
        """True if the snapshot holds gas particles."""
        return self.gas is not None

    @property
    def h(self) -> float:
        """h of the run's cosmology (:data:`disph.constants.DEFAULT_H`, the Santa Barbara value, when the file
        has none)."""
        return self.cosmology.h if self.cosmology is not None else constants.DEFAULT_H

    @property
    def omega_matter(self) -> float:
        """Omega_m of the run's cosmology (1 when the file has none)."""
        return self.cosmology.omega_m if self.cosmology is not None else 1.0

    @property
    def time_gyr(self) -> float:
        """Cosmic time in Gyr (the Einstein–de Sitter age of the redshift if the file gives no time)."""
        if np.isfinite(self.time):
            return float(self.time * self.units.time_cgs / constants.GIGAYEAR_CGS)
        from disph.cosmology import cosmic_time

        return float(cosmic_time(self.redshift, self.h) * ASTRO_UNITS.time_cgs / constants.GIGAYEAR_CGS)

    def species(self) -> list[ParticleSpecies]:
        """Present species, gas first."""
        return [s for s in (self.gas, self.dm) if s is not None]

    def combined(self) -> dict:
        """Concatenated arrays of all particles (gas first, then dm), cached.

        Keys: positions, velocities, masses, is_gas (bool), index (index within the species),
        softening (Plummer epsilon per particle, NaN where the file gives none).
        """
        if "combined" not in self.cache:
            parts = self.species()
            self.cache["combined"] = {
                "positions": np.concatenate([s.positions for s in parts]),
                "velocities": np.concatenate([s.velocities for s in parts]),
                "masses": np.concatenate([s.masses for s in parts]),
                "is_gas": np.concatenate([np.full(s.count, s is self.gas) for s in parts]),
                "index": np.concatenate([np.arange(s.count) for s in parts]),
                "softening": np.concatenate(
                    [s.softening if s.softening is not None else np.full(s.count, np.nan) for s in parts]
                ),
            }
        return self.cache["combined"]

    def in_units(self, units: UnitSystem) -> Snapshot:
        """A copy with every array, the time, box and shift converted to ``units`` (self if already there)."""
        if units == self.units:
            return self
        length = units_ratio(self.units, units, "length")
        time_factor = units_ratio(self.units, units, "time")
        converted = [None if part is None else _converted_species(part, self.units, units)
                     for part in (self.gas, self.dm)]
        return dataclasses.replace(
            self, gas=converted[0], dm=converted[1], units=units, time=self.time * time_factor,
            box_size=None if self.box_size is None else self.box_size * length, shift=self.shift * length,
            cache={},
        )


def units_ratio(source: UnitSystem, target: UnitSystem, quantity: str) -> float:
    """Size of the ``quantity`` ("length", "mass" or "time") unit of ``source`` in ``target`` units."""
    return getattr(source, f"{quantity}_cgs") / getattr(target, f"{quantity}_cgs")


def _converted_species(part: ParticleSpecies, source: UnitSystem, target: UnitSystem) -> ParticleSpecies:
    values = {}
    for f in dataclasses.fields(part):
        value = getattr(part, f.name)
        if f.name in GAS_FIELDS and isinstance(value, np.ndarray) and GAS_FIELDS[f.name].kind in ("vector", "float"):
            value = value * GAS_FIELDS[f.name].unit_factor(source, target)
        values[f.name] = value
    return type(part)(**values)
