"""Plain-array snapshot container and the reader for SWIFT-layout HDF5 snapshots.

All arrays in :class:`SnapshotData` are **physical** quantities in the
astrophysical unit system of :mod:`disph.units`: positions and smoothing lengths
in kpc, velocities in km/s (as stored, i.e. including the Hubble flow for runs in
physical coordinates), masses in Msun, specific energies and potentials in
(km/s)^2, densities in Msun/kpc^3, time in kpc/(km/s).

``smoothing_length`` is the kernel **support radius** H (physics.md §0).  Files
store SWIFT's h = H / gamma_K; :func:`load_snapshot` multiplies by the
``Kernel gamma`` attribute of ``/HydroScheme``.

The analysis never modifies these arrays in place; derived quantities that are
expensive (SSPH densities, support radii) are cached on the snapshot object.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..constants import DEFAULT_H, DEFAULT_MEAN_MOLECULAR_WEIGHT
from ..cosmology import cosmic_time
from ..units import ASTRO_UNITS, GYR_PER_TIME_UNIT

DEFAULT_KERNEL_GAMMA = 2.207940
"""H / h for the 3D Wendland C4 kernel, used when a file does not state it."""

DEFAULT_HUBBLE_PARAM = DEFAULT_H

_SNAPSHOT_NAME = re.compile(r"snapshot_(\d+)\.hdf5$")


def _as_vectors(name: str, value, count: int | None = None) -> np.ndarray:
    array = np.ascontiguousarray(value, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {array.shape}")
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
    if positive:
        bad = np.flatnonzero(array <= 0.0)
        if bad.size:
            raise ValueError(f"{name}[{bad[0]}] = {array[bad[0]]!r} is not positive; all values must be > 0")
    if non_negative:
        bad = np.flatnonzero(array < 0.0)
        if bad.size:
            raise ValueError(f"{name}[{bad[0]}] = {array[bad[0]]!r} is negative; all values must be >= 0")
    return array


def _check_finite(name: str, array: np.ndarray) -> None:
    bad = np.flatnonzero(~np.isfinite(array.reshape(array.shape[0], -1)).all(axis=1)) if array.size else []
    if len(bad):
        raise ValueError(f"{name}[{bad[0]}] is not finite ({array[bad[0]]!r}); remove or repair that particle")


@dataclass(kw_only=True, eq=False)
class ParticleSpecies:
    """One particle species (dark matter, or the common part of gas).

    positions: (N, 3) kpc physical; velocities: (N, 3) km/s; masses: (N,) Msun;
    particle_ids: (N,) integers; potential: optional (N,) specific potential in (km/s)^2.
    """

    positions: np.ndarray
    velocities: np.ndarray
    masses: np.ndarray
    particle_ids: np.ndarray | None = None
    potential: np.ndarray | None = None
    name: str = "dm"

    def __post_init__(self) -> None:
        self.positions = _as_vectors(f"{self.name}.positions", self.positions)
        count = self.positions.shape[0]
        self.velocities = _as_vectors(f"{self.name}.velocities", self.velocities, count)
        self.masses = _as_scalars(f"{self.name}.masses", self.masses, count, positive=True)
        if self.particle_ids is None:
            self.particle_ids = np.arange(count, dtype=np.int64)
        self.particle_ids = np.ascontiguousarray(self.particle_ids).astype(np.int64, copy=False)
        if self.particle_ids.shape != (count,):
            raise ValueError(f"{self.name}.particle_ids must have shape ({count},), got {self.particle_ids.shape}")
        if self.potential is not None:
            self.potential = _as_scalars(f"{self.name}.potential", self.potential, count)

    @property
    def count(self) -> int:
        """Number of particles."""
        return int(self.positions.shape[0])


@dataclass(kw_only=True, eq=False)
class GasParticles(ParticleSpecies):
    """Gas particles: the common fields plus thermodynamics.

    internal_energy: (N,) specific internal energy u in (km/s)^2 (required);
    density: (N,) smoothed SSPH density in Msun/kpc^3 (optional; computed with
    128 neighbours when absent); smoothing_length: (N,) support radius H in kpc
    (optional); mean_molecular_weight: scalar or (N,) (default :data:`disph.constants.DEFAULT_MEAN_MOLECULAR_WEIGHT`).
    """

    internal_energy: np.ndarray | None = None
    density: np.ndarray | None = None
    smoothing_length: np.ndarray | None = None
    mean_molecular_weight: np.ndarray | float = DEFAULT_MEAN_MOLECULAR_WEIGHT
    name: str = "gas"

    def __post_init__(self) -> None:
        super().__post_init__()
        count = self.count
        if self.internal_energy is None:
            raise ValueError("gas.internal_energy is required (specific internal energy u in (km/s)^2)")
        self.internal_energy = _as_scalars("gas.internal_energy", self.internal_energy, count, non_negative=True)
        if self.density is not None:
            self.density = _as_scalars("gas.density", self.density, count, positive=True)
        if self.smoothing_length is not None:
            self.smoothing_length = _as_scalars("gas.smoothing_length", self.smoothing_length, count, positive=True)
        mu = np.asarray(self.mean_molecular_weight, dtype=np.float64)
        if mu.ndim == 0:
            if not (np.isfinite(mu) and mu > 0):
                raise ValueError(f"gas.mean_molecular_weight = {float(mu)!r} must be a positive number")
            self.mean_molecular_weight = float(mu)
        else:
            self.mean_molecular_weight = _as_scalars("gas.mean_molecular_weight", mu, count, positive=True)


@dataclass(kw_only=True, eq=False)
class SnapshotData:
    """A snapshot as plain arrays (see the module docstring for units).

    gas / dm may be ``None`` (or empty) when a species is absent; at least one must
    hold particles.  ``time`` is the cosmic time in kpc/(km/s) (NaN if unknown; then
    the Einstein–de Sitter age of ``redshift`` is used where a time is needed).
    """

    gas: GasParticles | None = None
    dm: ParticleSpecies | None = None
    redshift: float = 0.0
    scale_factor: float | None = None
    time: float = math.nan
    label: str = ""
    gamma: float = 5.0 / 3.0
    hubble_param: float = DEFAULT_HUBBLE_PARAM
    omega_matter: float = 1.0
    source: str = ""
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
        if not (self.hubble_param > 0.0):
            raise ValueError(f"hubble_param = {self.hubble_param!r} must be > 0")

    @property
    def name(self) -> str:
        """The file it came from, else its label, for messages."""
        return repr(self.source or self.label or "(in-memory snapshot)")

    @property
    def has_gas(self) -> bool:
        """True if the snapshot holds gas particles."""
        return self.gas is not None

    @property
    def time_gyr(self) -> float:
        """Cosmic time in Gyr (Einstein–de Sitter age of the redshift if the file gives none)."""
        time = self.time if np.isfinite(self.time) else cosmic_time(self.redshift, self.hubble_param)
        return float(time * GYR_PER_TIME_UNIT)

    def species(self) -> list[ParticleSpecies]:
        """Present species, gas first."""
        return [s for s in (self.gas, self.dm) if s is not None]

    def combined(self) -> dict:
        """Concatenated arrays of all particles (gas first, then dm), cached.

        Keys: positions, velocities, masses, is_gas (bool), index (index within the
        species), softening_key (0 gas, 1 dm).
        """
        if "combined" not in self.cache:
            parts = self.species()
            self.cache["combined"] = {
                "positions": np.concatenate([s.positions for s in parts]),
                "velocities": np.concatenate([s.velocities for s in parts]),
                "masses": np.concatenate([s.masses for s in parts]),
                "is_gas": np.concatenate([np.full(s.count, s is self.gas) for s in parts]),
                "index": np.concatenate([np.arange(s.count) for s in parts]),
            }
        return self.cache["combined"]


# ----------------------------------------------------------------------------------------------
# Reader for the SWIFT layout (shared snapshot-format description)
# ----------------------------------------------------------------------------------------------

_UNIT_ATTRS = {
    "mass": "Unit mass in cgs (U_M)",
    "length": "Unit length in cgs (U_L)",
    "time": "Unit time in cgs (U_t)",
}

_REQUIRED = {
    "PartType0": ("Coordinates", "Velocities", "Masses", "ParticleIDs", "InternalEnergies"),
    "PartType1": ("Coordinates", "Velocities", "Masses", "ParticleIDs"),
}


def _attr_scalar(attrs, name: str):
    value = attrs[name]
    if isinstance(value, (bytes, np.bytes_)):
        return value.decode()
    array = np.asarray(value)
    if array.dtype.kind in "SO":
        item = array.ravel()[0]
        return item.decode() if isinstance(item, bytes) else str(item)
    return float(array.ravel()[0])


def _conversion_factor(path: str, dataset, units_cgs: dict, scale_factor: float, hubble_param: float) -> float:
    """Factor taking the stored values of ``dataset`` to physical astro units."""
    exponents = {}
    for key, attr in (("mass", "U_M exponent"), ("length", "U_L exponent"), ("time", "U_t exponent")):
        if attr not in dataset.attrs:
            raise ValueError(f"{path}: dataset {dataset.name} lacks the attribute {attr!r} needed to convert its units")
        exponents[key] = _attr_scalar(dataset.attrs, attr)
    if "a-scale exponent" not in dataset.attrs:
        raise ValueError(f"{path}: dataset {dataset.name} lacks the attribute 'a-scale exponent'")
    a_exponent = _attr_scalar(dataset.attrs, "a-scale exponent")
    h_exponent = _attr_scalar(dataset.attrs, "h-scale exponent") if "h-scale exponent" in dataset.attrs else 0.0
    astro = {"mass": ASTRO_UNITS.mass_cgs, "length": ASTRO_UNITS.length_cgs, "time": ASTRO_UNITS.time_cgs}
    factor = 1.0
    for key, exponent in exponents.items():
        if exponent != 0.0:
            factor *= (units_cgs[key] / astro[key]) ** exponent
    return factor * scale_factor**a_exponent * hubble_param**h_exponent


def _read_dataset(path, group, name, units_cgs, scale_factor, hubble_param, required=True, convert=True):
    if name not in group:
        if required:
            raise ValueError(f"{path}: required dataset {group.name}/{name} is missing")
        return None
    dataset = group[name]
    data = dataset[...]
    if not convert:
        return data
    return np.asarray(data, dtype=np.float64) * _conversion_factor(path, dataset, units_cgs, scale_factor, hubble_param)


def find_snapshots(run_dir: str | Path) -> list[Path]:
    """Files ``snapshot_*.hdf5`` in ``run_dir``, ordered by their number (then name)."""
    run_dir = Path(run_dir)
    files = [p for p in run_dir.glob("snapshot_*.hdf5") if p.is_file()]

    def key(p: Path):
        match = _SNAPSHOT_NAME.search(p.name)
        return (int(match.group(1)) if match else math.inf, p.name)

    return sorted(files, key=key)


def load_snapshot(path: str | Path, label: str | None = None) -> SnapshotData:
    """Read a SWIFT-layout HDF5 snapshot into physical astro units.

    Each dataset is converted with the ``/Units`` CGS factors and its ``U_M``,
    ``U_L``, ``U_t``, ``a-scale`` (and optional ``h-scale``) exponents; stored
    smoothing lengths h are multiplied by ``/HydroScheme`` ``Kernel gamma`` to give
    support radii H.  Raises ValueError naming the file and the missing field.
    """
    import h5py

    path = Path(path)
    spath = str(path)
    if not path.is_file():
        raise ValueError(f"{spath}: no such snapshot file")
    with h5py.File(path, "r") as f:
        if "Header" not in f:
            raise ValueError(f"{spath}: required group /Header is missing")
        header = f["Header"].attrs
        redshift = _attr_scalar(header, "Redshift") if "Redshift" in header else None
        scale_factor = _attr_scalar(header, "Scale-factor") if "Scale-factor" in header else None
        if redshift is None and scale_factor is None:
            raise ValueError(f"{spath}: /Header has neither 'Redshift' nor 'Scale-factor'")
        if redshift is None:
            redshift = 1.0 / scale_factor - 1.0
        if scale_factor is None:
            scale_factor = 1.0 / (1.0 + redshift)
        if "Units" not in f:
            raise ValueError(f"{spath}: required group /Units is missing")
        units_cgs = {}
        for key, attr in _UNIT_ATTRS.items():
            if attr not in f["Units"].attrs:
                raise ValueError(f"{spath}: required attribute /Units {attr!r} is missing")
            units_cgs[key] = _attr_scalar(f["Units"].attrs, attr)
        time = math.nan
        if "Time" in header:
            time = _attr_scalar(header, "Time") * units_cgs["time"] / ASTRO_UNITS.time_cgs
        hubble_param = DEFAULT_HUBBLE_PARAM
        omega_matter = 1.0
        if "Cosmology" in f:
            cosmo = f["Cosmology"].attrs
            if "h" in cosmo:
                hubble_param = _attr_scalar(cosmo, "h")
            if "Omega_m" in cosmo:
                omega_matter = _attr_scalar(cosmo, "Omega_m")
        gamma = 5.0 / 3.0
        kernel_gamma = DEFAULT_KERNEL_GAMMA
        if "HydroScheme" in f:
            hydro = f["HydroScheme"].attrs
            if "Adiabatic index" in hydro:
                gamma = _attr_scalar(hydro, "Adiabatic index")
            if "Kernel gamma" in hydro:
                kernel_gamma = _attr_scalar(hydro, "Kernel gamma")

        args = (spath,)
        conv = dict(units_cgs=units_cgs, scale_factor=scale_factor, hubble_param=hubble_param)
        gas = dm = None
        if "PartType0" in f and _count(f["PartType0"]) > 0:
            g = f["PartType0"]
            for name in _REQUIRED["PartType0"]:
                if name not in g:
                    raise ValueError(f"{spath}: required dataset /PartType0/{name} is missing")
            smoothing = _read_dataset(*args, g, "SmoothingLengths", **conv, required=False)
            mu = DEFAULT_MEAN_MOLECULAR_WEIGHT
            if "MeanMolecularWeights" in g:
                mu = np.asarray(g["MeanMolecularWeights"][...], dtype=np.float64)
            gas = GasParticles(
                positions=_read_dataset(*args, g, "Coordinates", **conv),
                velocities=_read_dataset(*args, g, "Velocities", **conv),
                masses=_read_dataset(*args, g, "Masses", **conv),
                particle_ids=_read_dataset(*args, g, "ParticleIDs", **conv, convert=False),
                internal_energy=_read_dataset(*args, g, "InternalEnergies", **conv),
                density=_read_dataset(*args, g, "Densities", **conv, required=False),
                smoothing_length=None if smoothing is None else smoothing * kernel_gamma,
                potential=_read_dataset(*args, g, "Potentials", **conv, required=False),
                mean_molecular_weight=mu,
            )
        if "PartType1" in f and _count(f["PartType1"]) > 0:
            d = f["PartType1"]
            for name in _REQUIRED["PartType1"]:
                if name not in d:
                    raise ValueError(f"{spath}: required dataset /PartType1/{name} is missing")
            dm = ParticleSpecies(
                positions=_read_dataset(*args, d, "Coordinates", **conv),
                velocities=_read_dataset(*args, d, "Velocities", **conv),
                masses=_read_dataset(*args, d, "Masses", **conv),
                particle_ids=_read_dataset(*args, d, "ParticleIDs", **conv, convert=False),
                potential=_read_dataset(*args, d, "Potentials", **conv, required=False),
                name="dm",
            )
    if gas is None and dm is None:
        raise ValueError(f"{spath}: neither /PartType0 (gas) nor /PartType1 (dark matter) holds particles")
    return SnapshotData(
        gas=gas,
        dm=dm,
        redshift=float(redshift),
        scale_factor=float(scale_factor),
        time=float(time),
        label=label if label is not None else path.parent.name,
        gamma=float(gamma),
        hubble_param=float(hubble_param),
        omega_matter=float(omega_matter),
        source=spath,
    )


def _count(group) -> int:
    if "Coordinates" in group:
        return int(group["Coordinates"].shape[0])
    if "Masses" in group:
        return int(group["Masses"].shape[0])
    return 0
