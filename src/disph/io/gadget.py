"""Readers (and a writer) of GADGET-2 binary files (SnapFormat 1 and 2) and GADGET/SWIFT HDF5.

:func:`read_gadget_binary`, :func:`read_gadget_hdf5` and :func:`read_gadget` return the file
contents in the file's own units (:class:`GadgetSnapshot`); the conversion of cosmological
IC files to disph initial conditions is :func:`disph.io.gadget_ics.ics_from_gadget`.
:func:`write_gadget_binary` writes a GADGET-2 binary IC set (for exchange and tests).

Binary files
    Fortran-style records (int32 byte count, payload, the same count again).  Format 1 is the
    fixed block order HEAD, POS, VEL, ID, [MASS], [U], [RHO, HSML]; format 2 puts before every
    block an 8-byte record with a 4-character name ("POS ", "VEL ", ...).  The byte order is
    detected from the first record (256 bytes for the format-1 header, 8 for a format-2 name
    record); positions/velocities/masses may be float32 or float64 and IDs 4 or 8 bytes (found
    from the block sizes).  Multi-file sets ``prefix.0``, ``prefix.1`` ... are read when the
    header's num_files > 1 (pass ``prefix`` or ``prefix.0``).
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field

import h5py
import numpy as np

from disph.constants import DEFAULT_H

N_TYPES = 6

_HEADER_FIELDS = [
    ("npart", "i4", 6),
    ("massarr", "f8", 6),
    ("time", "f8", None),
    ("redshift", "f8", None),
    ("flag_sfr", "i4", None),
    ("flag_feedback", "i4", None),
    ("npartTotal", "u4", 6),
    ("flag_cooling", "i4", None),
    ("num_files", "i4", None),
    ("BoxSize", "f8", None),
    ("Omega0", "f8", None),
    ("OmegaLambda", "f8", None),
    ("HubbleParam", "f8", None),
    ("flag_stellarage", "i4", None),
    ("flag_metals", "i4", None),
    ("npartTotalHighWord", "u4", 6),
    ("flag_entropy_instead_u", "i4", None),
]
HEADER_BYTES = 256


def gadget_header_dtype(byte_order: str = "<") -> np.dtype:
    """numpy dtype of the 256-byte GADGET-2 binary header (the unused tail is padding)."""
    fields = [
        (name, byte_order + kind, shape) if shape else (name, byte_order + kind) for name, kind, shape in _HEADER_FIELDS
    ]
    dtype = np.dtype(fields)
    return np.dtype(
        {
            "names": dtype.names,
            "formats": [dtype.fields[n][0] for n in dtype.names],
            "offsets": [dtype.fields[n][1] for n in dtype.names],
            "itemsize": HEADER_BYTES,
        }
    )


@dataclass
class GadgetSnapshot:
    """Contents of a GADGET/SWIFT file set in the file's own units.

    ``particles[type]`` maps field names (positions, velocities, ids, masses, and for gas
    internal_energy, density, smoothing_length where present) to arrays.  ``header`` keys:
    num_part_total (list of 6+), mass_table, time, redshift, box_size, omega_m, omega_lambda,
    h, num_files, flag_entropy_ics, format ("gadget1", "gadget2", "hdf5"),
    byte_order.  ``units`` (HDF5 with a /Units group only) has length_cgs, mass_cgs,
    velocity_cgs.
    """

    header: dict
    particles: dict
    files: list
    units: dict | None = None
    info: dict = field(default_factory=dict)


# --------------------------------------------------------------------------------------
# Binary
# --------------------------------------------------------------------------------------


class _Records:
    """Sequential reader of Fortran records with explicit error messages."""

    def __init__(self, path: str, byte_order: str):
        self.path = path
        self.byte_order = byte_order
        self.handle = open(path, "rb")
        self.size = os.fstat(self.handle.fileno()).st_size

    def close(self):
        self.handle.close()

    def at_end(self) -> bool:
        return self.handle.tell() >= self.size

    def read(self, block: str) -> bytes:
        head = self.handle.read(4)
        if len(head) < 4:
            raise ValueError(f"{self.path}: truncated: the file ends where block {block} should start")
        (count,) = struct.unpack(self.byte_order + "i", head)
        remaining = self.size - self.handle.tell()
        if count < 0 or count > remaining:
            raise ValueError(
                f"{self.path}: truncated or corrupt in block {block}: the record says {count} bytes, "
                f"only {max(remaining - 4, 0)} remain"
            )
        payload = self.handle.read(count)
        tail = self.handle.read(4)
        if len(tail) < 4:
            raise ValueError(f"{self.path}: truncated in block {block}: closing record marker missing")
        (count_after,) = struct.unpack(self.byte_order + "i", tail)
        if count_after != count:
            raise ValueError(
                f"{self.path}: corrupt block {block}: record markers differ ({count} before, {count_after} after); "
                "the file is truncated, of mixed byte order or not a GADGET file"
            )
        return payload


def _detect_binary_format(path: str, byte_order: str | None) -> tuple[str, str]:
    with open(path, "rb") as fh:
        first = fh.read(4)
    if len(first) < 4:
        raise ValueError(f"{path}: truncated: too short to be a GADGET file ({len(first)} bytes)")
    little = struct.unpack("<i", first)[0]
    big = struct.unpack(">i", first)[0]
    found = None
    for order, value in (("<", little), (">", big)):
        if value in (HEADER_BYTES, 8):
            found = (order, "gadget1" if value == HEADER_BYTES else "gadget2")
            break
    if found is None:
        raise ValueError(
            f"{path}: not a GADGET-2 binary file: the first record length is {little} (little-endian) or "
            f"{big} (big-endian), neither 256 (SnapFormat 1 header) nor 8 (SnapFormat 2 block name)"
        )
    if byte_order is not None:
        wanted = {"<": "<", "little": "<", ">": ">", "big": ">"}.get(byte_order)
        if wanted is None:
            raise ValueError(f"byte_order must be 'little', 'big' or None (detect), got {byte_order!r}")
        if wanted != found[0]:
            raise ValueError(
                f"{path}: wrong byte order: the file is {'little' if found[0] == '<' else 'big'}-endian but "
                f"byte_order={byte_order!r} was requested (pass byte_order=None to detect it)"
            )
    return found


def _parse_header(payload: bytes, path: str, byte_order: str) -> dict:
    if len(payload) != HEADER_BYTES:
        raise ValueError(f"{path}: block HEAD has {len(payload)} bytes, expected {HEADER_BYTES}")
    raw = np.frombuffer(payload, dtype=gadget_header_dtype(byte_order), count=1)[0]
    npart = np.array(raw["npart"], dtype=np.int64)
    if np.any(npart < 0) or raw["num_files"] < 0:
        raise ValueError(f"{path}: block HEAD holds negative particle or file counts: wrong byte order or corrupt file")
    total = np.array(raw["npartTotal"], dtype=np.int64) + (np.array(raw["npartTotalHighWord"], dtype=np.int64) << 32)
    return {
        "num_part_file": npart,
        "num_part_total": total,
        "mass_table": np.array(raw["massarr"], dtype=float),
        "time": float(raw["time"]),
        "redshift": float(raw["redshift"]),
        "box_size": float(raw["BoxSize"]),
        "omega_m": float(raw["Omega0"]),
        "omega_lambda": float(raw["OmegaLambda"]),
        "h": float(raw["HubbleParam"]),
        "num_files": max(int(raw["num_files"]), 1),
        "flag_entropy_ics": int(raw["flag_entropy_instead_u"]),
    }


def _float_array(payload: bytes, count: int, components: int, path: str, block: str, byte_order: str) -> np.ndarray:
    values = count * components
    if values == 0:
        return np.zeros((0, components) if components > 1 else 0)
    width = len(payload) // values if values else 0
    if width not in (4, 8) or width * values != len(payload):
        raise ValueError(
            f"{path}: block {block} has {len(payload)} bytes, not {values} float32 or float64 values "
            f"({count} particles x {components})"
        )
    array = np.frombuffer(payload, dtype=f"{byte_order}f{width}").astype(np.float64)
    return array.reshape(count, components) if components > 1 else array


def _int_array(payload: bytes, count: int, path: str, block: str, byte_order: str) -> np.ndarray:
    if count == 0:
        return np.zeros(0, dtype=np.int64)
    width = len(payload) // count
    if width not in (4, 8) or width * count != len(payload):
        raise ValueError(f"{path}: block {block} has {len(payload)} bytes, not {count} 4- or 8-byte IDs")
    return np.frombuffer(payload, dtype=f"{byte_order}u{width}").astype(np.int64)


def _read_binary_file(path: str, byte_order_request: str | None) -> tuple[dict, dict]:
    byte_order, fmt = _detect_binary_format(path, byte_order_request)
    records = _Records(path, byte_order)
    try:
        blocks: dict[str, bytes] = {}
        if fmt == "gadget1":
            header = _parse_header(records.read("HEAD"), path, byte_order)
            npart = header["num_part_file"]
            variable_mass = bool(np.any((npart > 0) & (header["mass_table"] == 0)))
            order = ["POS", "VEL", "ID"] + (["MASS"] if variable_mass else [])
            for name in order:
                blocks[name] = records.read(name)
            if npart[0] > 0:
                for name in ("U", "RHO", "HSML"):
                    if records.at_end():
                        break
                    blocks[name] = records.read(name)
        else:
            header = None
            while not records.at_end():
                label = records.read("block-name record")
                if len(label) != 8:
                    raise ValueError(f"{path}: corrupt SnapFormat 2 block-name record of {len(label)} bytes")
                name = label[:4].decode("ascii", errors="replace").strip()
                payload = records.read(name)
                if name == "HEAD":
                    header = _parse_header(payload, path, byte_order)
                else:
                    blocks[name] = payload
            if header is None:
                raise ValueError(f"{path}: no HEAD block found")
        header.update(format=fmt, byte_order="little" if byte_order == "<" else "big")
    finally:
        records.close()

    npart = header["num_part_file"]
    n_total = int(npart.sum())
    for name in ("POS", "VEL", "ID"):
        if n_total and name not in blocks:
            raise ValueError(f"{path}: block {name} is missing")
    positions = _float_array(blocks.get("POS", b""), n_total, 3, path, "POS", byte_order)
    velocities = _float_array(blocks.get("VEL", b""), n_total, 3, path, "VEL", byte_order)
    ids = _int_array(blocks.get("ID", b""), n_total, path, "ID", byte_order)
    variable = (npart > 0) & (header["mass_table"] == 0)
    n_variable = int(npart[variable].sum())
    if n_variable and "MASS" not in blocks:
        raise ValueError(f"{path}: block MASS is missing but the mass table is 0 for types {np.flatnonzero(variable)}")
    masses_var = _float_array(blocks.get("MASS", b""), n_variable, 1, path, "MASS", byte_order) if n_variable else None
    gas_fields = {}
    for name, key in (("U", "internal_energy"), ("RHO", "density"), ("HSML", "smoothing_length")):
        if name in blocks and npart[0] > 0:
            gas_fields[key] = _float_array(blocks[name], int(npart[0]), 1, path, name, byte_order)

    particles = {}
    start = 0
    mass_start = 0
    for ptype in range(N_TYPES):
        count = int(npart[ptype])
        if count == 0:
            continue
        stop = start + count
        data = {"positions": positions[start:stop], "velocities": velocities[start:stop], "ids": ids[start:stop]}
        if variable[ptype]:
            data["masses"] = masses_var[mass_start : mass_start + count]
            mass_start += count
        else:
            data["masses"] = np.full(count, header["mass_table"][ptype])
        if ptype == 0:
            data.update(gas_fields)
        particles[ptype] = data
        start = stop
    return header, particles


def _file_set(path_or_prefix, suffix: str = "") -> list[str]:
    path = os.fspath(path_or_prefix)
    if os.path.isfile(path):
        return [path]
    numbered = f"{path}.0{suffix}"
    if os.path.isfile(numbered):
        return [numbered]
    raise FileNotFoundError(f"GADGET file {path} not found (nor {numbered})")


def _sibling_files(first: str, num_files: int, suffix: str = "") -> list[str]:
    if num_files <= 1:
        return [first]
    stem = first[: len(first) - len(suffix)] if suffix and first.endswith(suffix) else first
    if not stem.endswith(".0"):
        raise ValueError(
            f"{first}: the header says the snapshot is split into {num_files} files, but the name does not end in "
            f"'.0{suffix}'; pass the first file (prefix.0{suffix}) or the prefix"
        )
    prefix = stem[:-2]
    files = [f"{prefix}.{i}{suffix}" for i in range(num_files)]
    for name in files:
        if not os.path.isfile(name):
            raise FileNotFoundError(f"{name}: part of a {num_files}-file snapshot is missing")
    return files


def _merge(parts: list[dict]) -> dict:
    merged: dict = {}
    for part in parts:
        for ptype, data in part.items():
            target = merged.setdefault(ptype, {})
            for key, value in data.items():
                target.setdefault(key, []).append(value)
    for ptype, data in merged.items():
        counts = {key: sum(len(v) for v in values) for key, values in data.items()}
        expected = counts["positions"]
        for key, n in counts.items():
            if n != expected:
                raise ValueError(f"particle type {ptype}: field {key} is present in only some files of the set")
        merged[ptype] = {key: np.concatenate(values) for key, values in data.items()}
    return merged


def _check_totals(header: dict, particles: dict, files: list[str]) -> None:
    totals = np.asarray(header["num_part_total"], dtype=np.int64)
    for ptype in range(len(totals)):
        found = len(particles[ptype]["ids"]) if ptype in particles else 0
        if totals[ptype] and found != totals[ptype]:
            raise ValueError(
                f"{files[0]}: header total for particle type {ptype} is {totals[ptype]} but the "
                f"{len(files)} file(s) hold {found}"
            )


def read_gadget_binary(path_or_prefix, byte_order: str | None = None) -> GadgetSnapshot:
    """Read a GADGET-2 binary snapshot/IC set (SnapFormat 1 or 2, one or several files).

    ``byte_order``: None (detect), "little" or "big" (an error if the file is the other way).
    Arrays are float64 / int64 in the file's units.
    """
    first = _file_set(path_or_prefix)[0]
    header, particles = _read_binary_file(first, byte_order)
    files = _sibling_files(first, header["num_files"])
    parts = [particles]
    for other in files[1:]:
        other_header, other_particles = _read_binary_file(other, byte_order)
        if other_header["num_files"] != header["num_files"]:
            raise ValueError(f"{other}: num_files {other_header['num_files']} differs from {first}")
        parts.append(other_particles)
    merged = _merge(parts) if len(parts) > 1 else particles
    if len(files) == 1 and not np.any(header["num_part_total"]):
        header["num_part_total"] = header["num_part_file"].copy()
    _check_totals(header, merged, files)
    return GadgetSnapshot(header=header, particles=merged, files=files)


# --------------------------------------------------------------------------------------
# HDF5
# --------------------------------------------------------------------------------------

_HDF5_NAMES = {
    "positions": ("Coordinates",),
    "velocities": ("Velocities",),
    "ids": ("ParticleIDs",),
    "masses": ("Masses",),
    "internal_energy": ("InternalEnergy", "InternalEnergies"),
    "density": ("Density", "Densities"),
    "smoothing_length": ("SmoothingLength", "SmoothingLengths"),
}
_REQUIRED_HDF5 = ("positions", "velocities", "ids")


def _attr(attrs, name, default=None, path="", required=False):
    if name not in attrs:
        if required:
            raise ValueError(f"{path}: /Header attribute {name!r} is missing")
        return default
    value = attrs[name]
    if isinstance(value, (bytes, np.bytes_)):
        return value.decode()
    return np.asarray(value)


def _hdf5_units(f) -> dict | None:
    if "Units" not in f:
        return None
    attrs = f["Units"].attrs
    names = {
        "length_cgs": ("Unit length in cgs (U_L)", "UnitLength_in_cm"),
        "mass_cgs": ("Unit mass in cgs (U_M)", "UnitMass_in_g"),
    }
    out = {}
    for key, options in names.items():
        for option in options:
            if option in attrs:
                out[key] = float(np.ravel(attrs[option])[0])
                break
    if "UnitVelocity_in_cm_per_s" in attrs:
        out["velocity_cgs"] = float(np.ravel(attrs["UnitVelocity_in_cm_per_s"])[0])
    elif "Unit time in cgs (U_t)" in attrs and "length_cgs" in out:
        out["velocity_cgs"] = out["length_cgs"] / float(np.ravel(attrs["Unit time in cgs (U_t)"])[0])
    return out or None


def _read_hdf5_file(path: str) -> tuple[dict, dict, dict | None]:
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise ValueError(f"{path}: not a readable HDF5 file ({err})") from None
    with f:
        if "Header" not in f:
            raise ValueError(f"{path}: group /Header is missing (not a GADGET/SWIFT HDF5 file)")
        attrs = f["Header"].attrs
        npart = np.ravel(_attr(attrs, "NumPart_ThisFile", path=path, required=True)).astype(np.int64)
        n_types = len(npart)
        mass_table = _attr(attrs, "MassTable")
        mass_table = np.zeros(n_types) if mass_table is None else np.ravel(mass_table).astype(float)
        total = _attr(attrs, "NumPart_Total")
        total = npart.copy() if total is None else np.ravel(total).astype(np.int64)
        high = _attr(attrs, "NumPart_Total_HighWord")
        if high is not None:
            total = total + (np.ravel(high).astype(np.int64) << 32)
        box = _attr(attrs, "BoxSize", path=path, required=True)
        box_values = np.ravel(box).astype(float)
        if not np.allclose(box_values, box_values[0]):
            raise ValueError(f"{path}: /Header BoxSize {box_values} is not a cube")
        redshift = _attr(attrs, "Redshift")
        header = {
            "num_part_file": npart,
            "num_part_total": total,
            "mass_table": mass_table,
            "time": float(np.ravel(_attr(attrs, "Time", 0.0))[0]),
            "redshift": None if redshift is None else float(np.ravel(redshift)[0]),
            "box_size": float(box_values[0]),
            "omega_m": float(np.ravel(_attr(attrs, "Omega0", 0.0))[0]),
            "omega_lambda": float(np.ravel(_attr(attrs, "OmegaLambda", 0.0))[0]),
            "h": float(np.ravel(_attr(attrs, "HubbleParam", 0.0))[0]),
            "num_files": int(np.ravel(_attr(attrs, "NumFilesPerSnapshot", 1))[0]),
            "flag_entropy_ics": int(np.ravel(_attr(attrs, "Flag_Entropy_ICs", 0))[0]),
            "format": "hdf5",
            "byte_order": "n/a",
        }
        particles = {}
        for ptype in range(n_types):
            count = int(npart[ptype])
            if count == 0:
                continue
            group_name = f"PartType{ptype}"
            if group_name not in f:
                raise ValueError(f"{path}: /Header says {count} particles of type {ptype} but /{group_name} is missing")
            group = f[group_name]
            data = {}
            for key, options in _HDF5_NAMES.items():
                name = next((o for o in options if o in group), None)
                if name is None:
                    if key in _REQUIRED_HDF5 or (key == "masses" and mass_table[ptype] == 0):
                        reason = " and MassTable is 0 for this type" if key == "masses" else ""
                        raise ValueError(f"{path}: dataset /{group_name}/{options[0]} is missing{reason}")
                    continue
                array = group[name][...]
                expected = (count, 3) if key in ("positions", "velocities") else (count,)
                if array.shape != expected:
                    raise ValueError(f"{path}: /{group_name}/{name} has shape {array.shape}, expected {expected}")
                data[key] = array.astype(np.int64 if key == "ids" else np.float64)
            if "masses" not in data:
                data["masses"] = np.full(count, mass_table[ptype])
            particles[ptype] = data
        units = _hdf5_units(f)
    return header, particles, units


def read_gadget_hdf5(path) -> GadgetSnapshot:
    """Read GADGET-style or SWIFT-style HDF5 ICs/snapshots (one file or ``prefix.N.hdf5`` sets).

    Reads Coordinates, Velocities, ParticleIDs (required), Masses (required where MassTable is
    0), InternalEnergy/InternalEnergies, Density/Densities, SmoothingLength/SmoothingLengths.
    """
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1] if path.endswith((".hdf5", ".h5")) else ""
    first = _file_set(path, suffix or ".hdf5")[0]
    if not suffix:
        suffix = ".hdf5" if first.endswith(".hdf5") and not path.endswith(".hdf5") else ""
    header, particles, units = _read_hdf5_file(first)
    files = _sibling_files(first, header["num_files"], suffix)
    parts = [particles]
    for other in files[1:]:
        parts.append(_read_hdf5_file(other)[1])
    merged = _merge(parts) if len(parts) > 1 else particles
    _check_totals(header, merged, files)
    return GadgetSnapshot(header=header, particles=merged, files=files, units=units)


def first_file(path_or_prefix) -> str | None:
    """The file itself, or the first file ``prefix.0`` / ``prefix.0.hdf5`` of a multi-file set; None if none exists."""
    path = os.fspath(path_or_prefix)
    return next((c for c in (path, f"{path}.0", f"{path}.0.hdf5") if os.path.isfile(c)), None)


def read_gadget(path_or_prefix) -> GadgetSnapshot:
    """Read a GADGET/SWIFT file of either kind (HDF5 is recognised by its signature)."""
    existing = first_file(path_or_prefix)
    if existing is None:
        raise FileNotFoundError(f"GADGET file {os.fspath(path_or_prefix)} not found")
    if h5py.is_hdf5(existing):
        return read_gadget_hdf5(existing)
    return read_gadget_binary(existing)


# --------------------------------------------------------------------------------------
# Binary writer
# --------------------------------------------------------------------------------------


def _fortran_record(payload: bytes) -> bytes:
    marker = struct.pack("<i", len(payload))
    return marker + payload + marker


def write_gadget_binary(path, particles: dict, *, time: float, redshift: float, box_size: float,
                        omega_m: float = 1.0, omega_lambda: float = 0.0, h: float = DEFAULT_H,
                        snap_format: int = 1, num_files: int = 1) -> list[str]:
    """Write a GADGET-2 binary IC set (little-endian, float64, 8-byte IDs) in the file's units.

    ``particles[type]`` (type 0 gas, 1-5 collisionless) maps positions (N, 3), velocities
    (N, 3), ids, masses and, for gas, internal_energy to arrays, in the units the reader will
    be told (GADGET's: comoving kpc/h, km/s / sqrt(a), 1e10 Msun/h, (km/s)^2).  Constant
    masses go to the header's mass table, others to the MASS block.  ``snap_format`` 1 or 2;
    ``num_files`` > 1 writes ``path.0`` ... ``path.{num_files-1}`` with the particles split
    evenly.  Each file is written to a temporary name and renamed.  Returns the file names.
    """
    if snap_format not in (1, 2):
        raise ValueError(f"snap_format must be 1 or 2, got {snap_format!r}")
    if not isinstance(num_files, int) or num_files < 1:
        raise ValueError(f"num_files must be an integer >= 1, got {num_files!r}")
    types = sorted(particles)
    if any(t not in range(N_TYPES) for t in types):
        raise ValueError(f"particle types must lie in 0..{N_TYPES - 1}, got {types}")
    totals = np.zeros(N_TYPES, dtype=np.int64)
    mass_table = np.zeros(N_TYPES)
    for t in types:
        masses = np.asarray(particles[t]["masses"], dtype=float)
        totals[t] = masses.size
        if masses.size and np.all(masses == masses[0]):
            mass_table[t] = masses[0]
    path = os.fspath(path)
    names = [path] if num_files == 1 else [f"{path}.{k}" for k in range(num_files)]
    pieces = {t: np.array_split(np.arange(totals[t]), num_files) for t in types}
    for k, name in enumerate(names):
        part = {t: {f: np.asarray(v)[pieces[t][k]] for f, v in particles[t].items()} for t in types}
        header = np.zeros(1, dtype=gadget_header_dtype("<"))
        header["npart"] = [len(part[t]["masses"]) if t in part else 0 for t in range(N_TYPES)]
        header["massarr"] = mass_table
        header["time"], header["redshift"], header["BoxSize"] = time, redshift, box_size
        header["npartTotal"] = totals & 0xFFFFFFFF
        header["npartTotalHighWord"] = totals >> 32
        header["num_files"] = num_files
        header["Omega0"], header["OmegaLambda"], header["HubbleParam"] = omega_m, omega_lambda, h
        blocks = [("HEAD", header.tobytes())]
        for block, field_name in (("POS ", "positions"), ("VEL ", "velocities")):
            blocks.append((block, np.concatenate([part[t][field_name] for t in types]).astype("<f8").tobytes()))
        blocks.append(("ID  ", np.concatenate([part[t]["ids"] for t in types]).astype("<u8").tobytes()))
        variable = [t for t in types if mass_table[t] == 0]
        if variable:
            blocks.append(("MASS", np.concatenate([part[t]["masses"] for t in variable]).astype("<f8").tobytes()))
        if 0 in part:
            blocks.append(("U   ", np.asarray(part[0]["internal_energy"]).astype("<f8").tobytes()))
        tmp = name + ".tmp"
        with open(tmp, "wb") as handle:
            for block, payload in blocks:
                if snap_format == 2:
                    handle.write(_fortran_record(block.encode() + struct.pack("<i", len(payload) + 8)))
                handle.write(_fortran_record(payload))
        os.replace(tmp, name)
    return names
