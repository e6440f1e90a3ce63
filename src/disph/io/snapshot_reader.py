"""Read SWIFT-layout snapshots (disph's own and SWIFT's) into the typed :class:`Snapshot`.

Each dataset is converted with the file's ``/Units`` and its own ``U_M``, ``U_L``, ``U_t``,
``a-scale`` and (optional) ``h-scale`` exponents, so comoving storage and other unit systems
come back as physical values; positions have ``Header/Shift`` removed; stored smoothing lengths
h are multiplied by ``HydroScheme/Kernel gamma`` to give support radii H.  Datasets outside the
field table are ignored.  Problems raise ValueError naming the file and the group, dataset or
attribute.
"""

from __future__ import annotations

import os

import h5py
import numpy as np

from disph.kernels import kernel_gamma
from disph.units import ASTRO_UNITS, DIMENSIONLESS_UNITS, UnitSystem

from .snapshot_data import (
    DEFAULT_KERNEL,
    DEFAULT_MEAN_MOLECULAR_WEIGHT,
    Cosmology,
    GasParticles,
    ParticleSpecies,
    Snapshot,
)
from .snapshot_schema import (
    DM_FIELDS,
    GAS_FIELDS,
    REQUIRED_FIELDS,
    UNIT_ATTRIBUTES,
    decoded,
)

_KNOWN_UNITS = (ASTRO_UNITS, DIMENSIONLESS_UNITS)


def _attrs(f, group: str) -> dict:
    return {k: decoded(v) for k, v in f[group].attrs.items()} if group in f else {}


def _file_units(f, path: str) -> UnitSystem:
    if "Units" not in f:
        raise ValueError(f"{path}: required group /Units is missing")
    attrs = f["Units"].attrs
    values = {}
    for key in ("length", "mass", "time"):
        if UNIT_ATTRIBUTES[key] not in attrs:
            raise ValueError(f"{path}: required attribute /Units {UNIT_ATTRIBUTES[key]!r} is missing")
        values[key] = float(np.ravel(attrs[UNIT_ATTRIBUTES[key]])[0])
    for known in _KNOWN_UNITS:
        if all(np.isclose(values[k], getattr(known, f"{k}_cgs"), rtol=1e-12, atol=0) for k in values):
            return known
    return UnitSystem(length_cgs=values["length"], mass_cgs=values["mass"],
                      velocity_cgs=values["length"] / values["time"], name="from file")


def _cosmology(f) -> Cosmology | None:
    attrs = _attrs(f, "Cosmology")
    flag = attrs.get("Cosmological run")
    if flag is not None and int(flag) != 1 or "h" not in attrs:
        return None
    omega_m = float(attrs.get("Omega_m", 1.0))
    return Cosmology(h=float(attrs["h"]), omega_m=omega_m, omega_b=float(attrs.get("Omega_b", 0.0)),
                     omega_lambda=float(attrs.get("Omega_lambda", 1.0 - omega_m)))


def _exponent(path: str, dataset, name: str, required: bool = True) -> float:
    if name not in dataset.attrs:
        if required:
            raise ValueError(f"{path}: dataset {dataset.name} lacks the attribute {name!r} needed to convert its units")
        return 0.0
    return float(np.ravel(dataset.attrs[name])[0])


def _physical(path: str, dataset, a: float, h: float) -> np.ndarray:
    """Stored values times a^(a-scale exponent) h^(h-scale exponent), still in the file's units."""
    for name in ("U_M exponent", "U_L exponent", "U_t exponent"):
        _exponent(path, dataset, name)
    a_exponent = _exponent(path, dataset, "a-scale exponent")
    factor = a**a_exponent * h ** _exponent(path, dataset, "h-scale exponent", False)
    data = np.asarray(dataset[...], dtype=np.float64)
    return data if factor == 1.0 else data * factor


def _species_fields(path: str, group, table: dict, count: int, meta: dict) -> dict:
    required = REQUIRED_FIELDS + (("internal_energy",) if group.name == "/PartType0" else ())
    for name in required:
        if table[name].dataset not in group:
            raise ValueError(f"{path}: required dataset {group.name}/{table[name].dataset} is missing")
    out = {}
    for name, spec in table.items():
        if spec.dataset not in group:
            continue
        dataset = group[spec.dataset]
        if dataset.shape[0] != count:
            raise ValueError(f"{path}: {dataset.name} has {dataset.shape[0]} rows, the group has {count} particles")
        if spec.kind in ("int", "bin"):
            out[name] = dataset[...]
            continue
        array = _physical(path, dataset, meta["a"], meta["h"])
        if spec.kind == "vector":
            array = np.ascontiguousarray(array.reshape(count, -1)[:, : meta["dimension"]])
        if name == "positions":
            array = array - meta["a"] * meta["shift"][: meta["dimension"]]
        elif name == "smoothing_length":
            array = array * meta["kernel_gamma"]
        out[name] = array
    return out


def _count(group) -> int:
    for name in ("Coordinates", "Masses", "ParticleIDs"):
        if name in group:
            return int(group[name].shape[0])
    return 0


def read_snapshot(path, units: UnitSystem | None = None, label: str | None = None) -> Snapshot:
    """Read the snapshot at ``path``; arrays physical, in ``units`` (default: the file's own units).

    ``label`` (default: the name of the folder holding the file) is kept for messages and reports.
    """
    spath = os.fspath(path)
    if not os.path.isfile(spath):
        raise FileNotFoundError(f"snapshot {spath} does not exist")
    try:
        f = h5py.File(spath, "r")
    except OSError as err:
        raise ValueError(f"{spath}: not a readable HDF5 snapshot ({err})") from None
    with f:
        if "Header" not in f:
            raise ValueError(f"{spath}: required group /Header is missing; not a SWIFT-layout snapshot")
        header = _attrs(f, "Header")
        hydro = _attrs(f, "HydroScheme")
        file_units = _file_units(f, spath)
        cosmology = _cosmology(f)
        redshift = header.get("Redshift")
        scale_factor = header.get("Scale-factor")
        if redshift is None and scale_factor is None:
            raise ValueError(f"{spath}: /Header has neither 'Redshift' nor 'Scale-factor'")
        scale_factor = float(scale_factor) if scale_factor is not None else 1.0 / (1.0 + float(redshift))
        redshift = float(redshift) if redshift is not None else 1.0 / scale_factor - 1.0
        dimension = int(header.get("Dimension", hydro.get("Dimension", 3)))
        kernel_name = str(hydro.get("Kernel function", DEFAULT_KERNEL))
        a = scale_factor if cosmology is not None else 1.0
        shift = np.zeros(3)
        if "Shift" in header:
            shift[:] = np.broadcast_to(np.asarray(header["Shift"], dtype=float), (3,))
        gamma_kernel = float(hydro["Kernel gamma"]) if "Kernel gamma" in hydro else kernel_gamma(kernel_name, dimension)
        meta = {"a": a, "h": cosmology.h if cosmology is not None else 1.0, "dimension": dimension, "shift": shift,
                "kernel_gamma": gamma_kernel}
        parts = {}
        for group_name, table in (("PartType0", GAS_FIELDS), ("PartType1", DM_FIELDS)):
            if group_name in f and _count(f[group_name]) > 0:
                parts[group_name] = _species_fields(spath, f[group_name], table, _count(f[group_name]), meta)
        policy = _attrs(f, "Policy")
        code = _attrs(f, "Code")
        parameters = {k: str(v) for k, v in _attrs(f, "Parameters").items()}
    if not parts:
        raise ValueError(f"{spath}: neither /PartType0 (gas) nor /PartType1 (dark matter) holds particles")
    gas = parts.get("PartType0")
    if gas is not None:
        gas.setdefault("mean_molecular_weight", DEFAULT_MEAN_MOLECULAR_WEIGHT)
        gas = GasParticles(**gas)
    dm = ParticleSpecies(**parts["PartType1"]) if "PartType1" in parts else None
    box = header.get("BoxSize")
    snapshot = Snapshot(
        gas=gas, dm=dm, time=float(header.get("Time", np.nan)),
        redshift=redshift, scale_factor=scale_factor, units=file_units, cosmology=cosmology,
        gamma=float(hydro.get("Adiabatic index", 5.0 / 3.0)), kernel_name=kernel_name,
        kernel_gamma=gamma_kernel, dimension=dimension,
        box_size=None if box is None else a * np.broadcast_to(np.asarray(box, dtype=float), (3,)).copy(),
        shift=a * shift, scheme_name=str(hydro.get("Scheme", "unknown")), parameters=parameters,
        self_gravity=bool(policy["self gravity"]) if "self gravity" in policy else None,
        code=str(code.get("Code", header.get("Code", ""))), code_version=str(code.get("Code Version", "")),
        label=label if label is not None else os.path.basename(os.path.dirname(os.path.abspath(spath))),
        source=spath, attributes=header,
    )
    return snapshot if units is None else snapshot.in_units(units)


def read_initial_conditions(path):
    """Read a snapshot (e.g. from :func:`disph.io.snapshot_writer.write_initial_conditions`) as InitialConditions.

    Any unit system is accepted (arrays are converted to ASTRO units); the gas must hold internal
    energies, softenings and mean molecular weights and the DM softenings, else ValueError names
    the missing field and dataset.
    """
    from disph.ics.santa_barbara import InitialConditions

    snap = read_snapshot(path, units=ASTRO_UNITS)
    for part, needed in ((snap.gas, ("softening",)), (snap.dm, ("softening",))):
        for name in needed:
            if part is not None and getattr(part, name) is None:
                raise ValueError(f"{path}: {part.name} field {name!r} (dataset {GAS_FIELDS[name].dataset}) is "
                                 "missing; cannot build InitialConditions")
    if snap.gas is not None and np.ndim(snap.gas.mean_molecular_weight) == 0:
        raise ValueError(f"{path}: gas field 'mean_molecular_weight' (dataset MeanMolecularWeights) is missing; "
                         "cannot build InitialConditions")
    gas, dm = snap.gas, snap.dm
    empty3, empty, no_ids = np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64)
    cosmo = snap.cosmology or Cosmology(h=0.5, omega_m=1.0, omega_b=0.1)
    seed = snap.parameters.get("ICs:seed", "None")
    grid_size = snap.parameters.get("ICs:grid_size", "None")
    return InitialConditions(
        gas_positions=gas.positions if gas else empty3, gas_velocities=gas.velocities if gas else empty3,
        gas_masses=gas.masses if gas else empty, gas_internal_energy=gas.internal_energy if gas else empty,
        gas_ids=gas.particle_ids if gas else no_ids, gas_softening=gas.softening if gas else empty,
        gas_mean_molecular_weight=gas.mean_molecular_weight if gas else empty,
        dm_positions=dm.positions if dm else empty3, dm_velocities=dm.velocities if dm else empty3,
        dm_masses=dm.masses if dm else empty, dm_ids=dm.particle_ids if dm else no_ids,
        dm_softening=dm.softening if dm else empty,
        redshift=snap.redshift, time=snap.time, scale_factor=snap.scale_factor,
        h=cosmo.h, Omega_m=cosmo.omega_m, Omega_b=cosmo.omega_b,
        seed=None if seed == "None" else int(seed), grid_size=None if grid_size == "None" else int(grid_size),
        parameters={k[4:]: v for k, v in snap.parameters.items() if k.startswith("ICs:")},
    )
