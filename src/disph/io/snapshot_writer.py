"""Write snapshots in the SWIFT layout (see :mod:`disph.io.snapshot` for the conventions).

Writes are atomic: the file is written to ``path + ".tmp"`` and renamed.
"""

from __future__ import annotations

import math
import os

import h5py
import numpy as np

from disph import __version__, constants
from disph.kernels import DEFAULT_KERNEL, kernel_gamma
from disph.units import ASTRO_UNITS, UnitSystem

from .snapshot_schema import (
    DM_FIELDS,
    GAS_FIELDS,
    REQUIRED_FIELDS,
    SMOOTHING_LENGTH_CONVENTION,
    UNIT_ATTRIBUTES,
    attribute_value,
    dataset_attributes,
    field_spec,
    fixed_bytes,
)

BOX_MARGIN = 1.01
"""A vacuum-boundary run's box is this factor larger than the smallest origin-centred cube holding it."""

_H0_PER_H_CGS = 100.0 * constants.KM_PER_S_CGS / constants.MEGAPARSEC_CGS  # s^-1


def _prepared_array(species: str, name: str, values, count: int, dimension: int) -> np.ndarray:
    """One field as written: vectors padded to 3 columns, float64 / int64 / int8, finite."""
    spec = GAS_FIELDS[name]
    array = np.asarray(values)
    if spec.kind == "vector":
        if array.ndim == 1 and dimension == 1:
            array = array[:, None]
        if array.shape != (count, dimension):
            raise ValueError(f"{species}.{name} must have shape ({count}, {dimension}), got {array.shape}")
        padded = np.zeros((count, 3))
        padded[:, :dimension] = array
        array = padded
    elif array.shape != (count,):
        raise ValueError(f"{species}.{name} must have shape ({count},), got {array.shape}")
    if spec.kind in ("vector", "float"):
        array = np.ascontiguousarray(array, dtype=np.float64)
        bad = np.flatnonzero(~np.isfinite(array.reshape(count, -1)).all(axis=1))
        if bad.size:
            raise ValueError(f"{species}.{name}: non-finite value at particle index {bad[0]} ({bad.size} in all); "
                             "fix the state before writing")
        return array
    if array.dtype.kind not in "iu":
        raise ValueError(f"{species}.{name} must be integers, got dtype {array.dtype}")
    return np.ascontiguousarray(array, dtype=np.int64 if spec.kind == "int" else np.int8)


def _prepare_species(species: str, data: dict, table: dict, dimension: int) -> dict:
    """Validate one species' arrays; return {internal name: array ready to scale and write}."""
    if not isinstance(data, dict):
        raise TypeError(f"{species}: expected a dict of arrays keyed by internal field name, got {type(data).__name__}")
    unknown = sorted(set(data) - set(table))
    if unknown:
        raise ValueError(f"{species}: unknown field(s) {unknown}; allowed: {sorted(table)}")
    if not data:
        return {}
    missing = [name for name in REQUIRED_FIELDS if name not in data]
    if missing:
        raise ValueError(f"{species}: required field(s) {missing} missing (need {list(REQUIRED_FIELDS)})")
    positions = np.asarray(data["positions"])
    if positions.ndim == 1 and dimension == 1:
        positions = positions[:, None]
    if positions.ndim != 2 or positions.shape[1] != dimension:
        raise ValueError(f"{species}.positions must have shape (N, {dimension}), got {positions.shape}")
    count = positions.shape[0]
    return {name: _prepared_array(species, name, values, count, dimension) for name, values in data.items()}


def _box_and_shift(comoving_positions: list[np.ndarray], box_size, dimension: int) -> tuple[np.ndarray, np.ndarray]:
    """Comoving box side and the shift that puts every particle in [0, BoxSize) (SWIFT's convention).

    Without ``box_size`` (vacuum boundaries) the box is a cube BOX_MARGIN times the smallest
    origin-centred cube holding every particle, and the shift is half its side, so the run's
    origin sits at the box centre.  With ``box_size`` (periodic runs) each axis is shifted by the
    half its side if the particles lie in [-L/2, L/2), else by the smallest multiple of L/1024 that
    brings them into [0, L).
    """
    stacked = np.concatenate(comoving_positions) if comoving_positions else np.zeros((0, 3))
    if box_size is None:
        extent = float(np.abs(stacked).max()) if stacked.size else 0.0
        side = 2.0 * BOX_MARGIN * extent if extent > 0 else 1.0
        shift = np.zeros(3)
        shift[:dimension] = 0.5 * side
        return np.full(3, side), shift
    box = np.broadcast_to(np.asarray(box_size, dtype=float), (3,)).copy()
    shift = np.zeros(3)
    for axis in range(min(dimension, 3)):
        if not stacked.size or box[axis] <= 0:
            continue
        lo, hi, side = float(stacked[:, axis].min()), float(stacked[:, axis].max()), box[axis]
        if lo >= 0.0 and hi < side:
            continue
        if hi - lo >= side:
            raise ValueError(f"positions along axis {axis} span {hi - lo:g} >= the periodic box side {side:g}; "
                             "wrap them into the box before writing")
        if lo >= -0.5 * side and hi < 0.5 * side:
            shift[axis] = 0.5 * side  # a box centred on the origin
        else:
            step = side / 1024.0
            shift[axis] = step * math.ceil(-lo / step)
            if hi + shift[axis] >= side:
                shift[axis] = -lo
    return box, shift


def _cosmology_attributes(cosmology: dict | None, scale_factor: float, redshift: float, units: UnitSystem) -> dict:
    if cosmology is None:
        return {"Cosmological run": np.array([0]), "Scale-factor": np.array([1.0]), "Redshift": np.array([0.0])}
    try:
        h = float(cosmology["h"])
        omega_m = float(cosmology["Omega_m"])
        omega_b = float(cosmology.get("Omega_b", 0.0))
        omega_lambda = float(cosmology.get("Omega_lambda", 1.0 - omega_m))
    except KeyError as err:
        raise ValueError(f"cosmology dict needs at least 'h' and 'Omega_m'; missing {err}") from None
    hubble_internal = h * _H0_PER_H_CGS * units.time_cgs
    omega_k = 1.0 - omega_m - omega_lambda
    hubble_now = hubble_internal * math.sqrt(omega_m / scale_factor**3 + omega_k / scale_factor**2 + omega_lambda)
    zeros = ("Omega_r", "Omega_g", "Omega_nu_0", "Omega_nu", "w_a", "N_eff", "N_ur", "N_nu", "T_CMB_0 [K]")
    return {
        "Cosmological run": np.array([1]),
        "Scale-factor": np.array([float(scale_factor)]),
        "Redshift": np.array([float(redshift)]),
        "h": np.array([h]),
        "Omega_m": np.array([omega_m]),
        "Omega_b": np.array([omega_b]),
        "Omega_cdm": np.array([omega_m - omega_b]),
        "Omega_lambda": np.array([omega_lambda]),
        "Omega_k": np.array([omega_k]),
        **{key: np.array([0.0]) for key in zeros},
        "w_0": np.array([-1.0]),
        "w": np.array([-1.0]),
        "H0 [internal units]": np.array([hubble_internal]),
        "H [internal units]": np.array([hubble_now]),
    }


def _parameter_strings(parameters: dict | None, cosmology: dict | None, scale_factor: float, periodic: bool) -> dict:
    params = {str(k): str(v) for k, v in (parameters or {}).items()}
    if cosmology is not None:
        omega_m, omega_b = float(cosmology["Omega_m"]), float(cosmology.get("Omega_b", 0.0))
        params.setdefault("Cosmology:h", str(float(cosmology["h"])))
        params.setdefault("Cosmology:Omega_b", str(omega_b))
        params.setdefault("Cosmology:Omega_cdm", str(omega_m - omega_b))
        params.setdefault("Cosmology:Omega_lambda", str(float(cosmology.get("Omega_lambda", 1.0 - omega_m))))
        params.setdefault("Cosmology:a_begin", str(float(scale_factor)))
    params.setdefault("InitialConditions:periodic", "1" if periodic else "0")
    return params


def _header(*, time, redshift, scale_factor, box, shift, counts, dimension, periodic, run_name, extra) -> dict:
    n_part = np.zeros(7, dtype=np.int64)
    n_part[0], n_part[1] = counts
    header = {
        "Code": fixed_bytes("SWIFT"),
        "BoxSize": box,
        "Shift": shift,
        "Dimension": np.array([dimension]),
        "Time": np.array([float(time)]),
        "Redshift": np.array([float(redshift)]),
        "Scale-factor": np.array([float(scale_factor)]),
        "NumPart_ThisFile": n_part,
        "NumPart_Total": n_part.copy(),
        "NumPart_Total_HighWord": np.zeros(7, dtype=np.int64),
        "MassTable": np.zeros(7),
        "NumFilesPerSnapshot": np.array([1]),
        "ThisFile": np.array([0]),
        "Flag_Entropy_ICs": np.array([0]),
        "OutputType": fixed_bytes("FullVolume"),
        "Periodic": np.array([1 if periodic else 0]),
        "Coordinates": fixed_bytes(
            "the run integrates physical positions x; Coordinates hold x / a + Shift (comoving, in [0, BoxSize)); "
            "velocities are physical dr/dt including the Hubble flow"
        ),
        "RunName": fixed_bytes(run_name),
    }
    for key, value in (extra or {}).items():
        if key in header:
            raise ValueError(f"extra_header key {key!r} would overwrite a standard Header attribute")
        header[key] = attribute_value(value)
    return header


def _metadata_groups(*, header, cosmology, scale_factor, redshift, units, counts, self_gravity, parameters,
                     hydro) -> dict:
    """Attributes of every metadata group, by group name (SWIFT's set)."""
    unit_values = {"mass": units.mass_cgs, "length": units.length_cgs, "time": units.time_cgs,
                   "current": 1.0, "temperature": 1.0}
    unit_attributes = {UNIT_ATTRIBUTES[k]: np.array([v]) for k, v in unit_values.items()}
    return {
        "Header": header,
        "Units": unit_attributes,
        "InternalCodeUnits": dict(unit_attributes),
        "Cosmology": _cosmology_attributes(cosmology, scale_factor, redshift, units),
        "Policy": {"cosmological integration": np.array([0 if cosmology is None else 1]),
                   "hydro": np.array([1 if counts[0] else 0]), "self gravity": np.array([1 if self_gravity else 0])},
        "Parameters": {k: fixed_bytes(v) for k, v in parameters.items()},
        "HydroScheme": hydro,
        "SubgridScheme": {},
        "Code": {"Code": fixed_bytes("disph"), "Code Version": fixed_bytes(__version__),
                 "Layout": fixed_bytes("SWIFT snapshot layout; comoving storage of a physical-coordinate run")},
    }


def _stored(name: str, array: np.ndarray, a: float, gamma: float, shift: np.ndarray, gamma_kernel: float, units):
    """Physical value -> the comoving value SWIFT stores: f_c = a^-e f (positions also + Shift)."""
    exponent = field_spec(name, units).scale_factor_exponent(gamma)
    if name == "smoothing_length":
        array = array / gamma_kernel
    if exponent != 0.0 and a != 1.0:
        array = array * a ** (-exponent)
    if name == "positions":
        array = array + shift
    return array


def write_snapshot(
    path,
    *,
    time: float,
    redshift: float,
    scale_factor: float,
    gas: dict,
    dm: dict,
    units: UnitSystem = ASTRO_UNITS,
    cosmology: dict | None = None,
    parameters: dict | None = None,
    scheme_name: str = "unknown",
    kernel_name: str = DEFAULT_KERNEL,
    gamma: float = 5.0 / 3.0,
    box_size=None,
    extra_header: dict | None = None,
    dimension: int = 3,
    self_gravity: bool | None = None,
) -> str:
    """Write gas and DM particles to ``path`` in the SWIFT layout; return the path.

    ``gas`` and ``dm`` map internal field names (:data:`~disph.io.snapshot_schema.GAS_FIELDS`,
    :data:`~disph.io.snapshot_schema.DM_FIELDS`) to physical arrays in the internal units ``units``;
    only positions, velocities, masses and particle_ids are required (an empty dict writes no
    particles of that type).  ``smoothing_length`` is the support radius H.  ``time`` is cosmic
    time in internal units.  ``cosmology`` (keys h, Omega_m, Omega_b, Omega_lambda) or None for
    non-cosmological runs (then a = 1 in every conversion).  ``box_size``: the periodic box (None
    for vacuum boundaries).  ``parameters`` (str -> str) go to /Parameters, ``extra_header`` to
    /Header.  ``self_gravity``: recorded in /Policy; None means "if a non-zero potential is given".
    """
    path = os.fspath(path)
    if dimension not in (1, 2, 3):
        raise ValueError(f"dimension must be 1, 2 or 3, got {dimension!r}")
    for name, value in (("time", time), ("redshift", redshift), ("scale_factor", scale_factor), ("gamma", gamma)):
        if not math.isfinite(float(value)):
            raise ValueError(f"write_snapshot: {name} must be finite, got {value}")
    if cosmology is not None and not scale_factor > 0:
        raise ValueError(f"write_snapshot: scale_factor must be > 0 for a cosmological run, got {scale_factor}")
    gamma_kernel = kernel_gamma(kernel_name, dimension)
    species = {"PartType0": _prepare_species("gas", gas, GAS_FIELDS, dimension),
               "PartType1": _prepare_species("dm", dm, DM_FIELDS, dimension)}
    a = float(scale_factor) if cosmology is not None else 1.0
    box, shift = _box_and_shift([arrays["positions"] / a for arrays in species.values() if arrays], box_size, dimension)
    if self_gravity is None:
        self_gravity = any(np.any(arrays.get("potential", 0.0) != 0.0) for arrays in species.values())
    counts = tuple(len(arrays["particle_ids"]) if arrays else 0 for arrays in species.values())
    groups = _metadata_groups(
        header=_header(time=time, redshift=redshift, scale_factor=scale_factor, box=box, shift=shift, counts=counts,
                       dimension=dimension, periodic=box_size is not None,
                       run_name=str((parameters or {}).get("run_name", "disph")), extra=extra_header),
        cosmology=cosmology, scale_factor=scale_factor, redshift=redshift, units=units, counts=counts,
        self_gravity=bool(self_gravity), parameters=_parameter_strings(parameters, cosmology, scale_factor,
                                                                       box_size is not None),
        hydro={"Scheme": fixed_bytes(scheme_name), "Kernel function": fixed_bytes(kernel_name),
               "Kernel gamma": np.array([gamma_kernel]), "Adiabatic index": np.array([float(gamma)]),
               "Dimension": np.array([dimension]),
               "Smoothing length convention": fixed_bytes(SMOOTHING_LENGTH_CONVENTION)},
    )
    tmp = path + ".tmp"
    try:
        with h5py.File(tmp, "w") as f:
            for name, attrs in groups.items():
                _set_attrs(f.create_group(name), attrs)
            for group_name, arrays in species.items():
                if not arrays:
                    continue
                group = f.create_group(group_name)
                for name, array in arrays.items():
                    dataset = group.create_dataset(
                        GAS_FIELDS[name].dataset, data=_stored(name, array, a, gamma, shift, gamma_kernel, units)
                    )
                    _set_attrs(dataset, dataset_attributes(field_spec(name, units), units, gamma, a))
                _set_attrs(group, {"NumberOfParticles": np.array([len(arrays["particle_ids"])])})
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def _set_attrs(obj, attrs: dict) -> None:
    for key, value in attrs.items():
        obj.attrs[key] = value


def write_initial_conditions(path, ics, parameters: dict | None = None) -> str:
    """Write :class:`disph.ics.santa_barbara.InitialConditions` as a snapshot (ASTRO units).

    The generation parameters are stored in /Parameters under "ICs:<name>"; softenings and
    mean molecular weights go to Softenings and MeanMolecularWeights.
    """
    gas = {"positions": ics.gas_positions, "velocities": ics.gas_velocities, "masses": ics.gas_masses,
           "particle_ids": ics.gas_ids, "internal_energy": ics.gas_internal_energy,
           "mean_molecular_weight": ics.gas_mean_molecular_weight, "softening": ics.gas_softening} if ics.n_gas else {}
    dm = {"positions": ics.dm_positions, "velocities": ics.dm_velocities, "masses": ics.dm_masses,
          "particle_ids": ics.dm_ids, "softening": ics.dm_softening} if ics.n_dm else {}
    params = {f"ICs:{k}": str(v) for k, v in ics.parameters.items()}
    params.update({"ICs:seed": str(ics.seed), "ICs:grid_size": str(ics.grid_size)})
    params.update({str(k): str(v) for k, v in (parameters or {}).items()})
    return write_snapshot(path, time=ics.time, redshift=ics.redshift, scale_factor=ics.scale_factor, gas=gas, dm=dm,
                          units=ASTRO_UNITS, cosmology=ics.cosmology(), parameters=params,
                          scheme_name="none (initial conditions)", self_gravity=True)
