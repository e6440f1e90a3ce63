"""Any initial-condition file as disph :class:`~disph.ics.santa_barbara.InitialConditions` (``--ics FILE``).

Three kinds are recognised (``format="auto"``):

* disph IC or snapshot files (HDF5 whose ``/Code`` group names disph): read in their own
  units by :func:`disph.io.snapshot.read_initial_conditions`;
* GADGET/SWIFT HDF5 files (a ``/Header`` group, no disph ``/Code``), one file or a
  ``prefix.N.hdf5`` set;
* GADGET-2 binary files, SnapFormat 1 or 2, one file or a ``prefix.N`` set.

GADGET/SWIFT files are comoving; :func:`disph.io.gadget_ics.ics_from_gadget` converts them
to physical kpc, km/s and Msun at the file's redshift, with units from the file (HDF5
``/Units``) or the options (h-scaling, v/sqrt(a) velocities).
"""

from __future__ import annotations

import os

import h5py

from .gadget import first_file
from .gadget_ics import ics_from_gadget
from .snapshot import read_initial_conditions

FORMATS = ("auto", "disph", "gadget")
GADGET_OPTIONS = ("h", "length_unit_kpc_over_h", "mass_unit_msun_over_h", "velocity_unit_kms", "h_factors",
                  "sqrt_a_velocities", "redshift", "sphere_radius_mpc")


def detect_format(path) -> str:
    """"disph", "gadget-hdf5" or "gadget-binary" for an existing file or multi-file prefix; ValueError if none."""
    path = os.fspath(path)
    existing = first_file(path)
    if existing is None:
        raise ValueError(f"initial conditions {path}: no such file (nor {path}.0 or {path}.0.hdf5 of a multi-file set)")
    if not h5py.is_hdf5(existing):
        return "gadget-binary"
    try:
        with h5py.File(existing, "r") as f:
            code = f["Code"].attrs.get("Code", b"") if "Code" in f else b""
            has_header = "Header" in f
    except OSError as err:
        raise ValueError(f"initial conditions {existing}: not a readable HDF5 file ({err})") from None
    code = code.decode() if isinstance(code, bytes) else str(code)
    if code == "disph":
        return "disph"
    if not has_header:
        raise ValueError(f"initial conditions {existing}: HDF5 without a /Header group: neither disph nor GADGET/SWIFT")
    return "gadget-hdf5"


def load_initial_conditions(path, format: str = "auto", **gadget_options):
    """Read an IC file of any supported kind (see the module docstring) as InitialConditions.

    ``format``: "auto", "disph" or "gadget"; ``gadget_options``: keyword arguments of
    :func:`~disph.io.gadget_ics.ics_from_gadget` (``h``, the unit keys, ``h_factors``,
    ``sqrt_a_velocities``, ``redshift``, ``sphere_radius_mpc``); None values mean "from the
    file / the default".  They do not apply to disph files, which carry their own units.
    """
    if format not in FORMATS:
        raise ValueError(f"initial conditions format {format!r} is not allowed: expected one of {FORMATS}")
    unknown = sorted(set(gadget_options) - set(GADGET_OPTIONS))
    if unknown:
        raise ValueError(f"unknown initial-conditions option(s) {unknown}; allowed: {sorted(GADGET_OPTIONS)}")
    found = detect_format(path)
    if format == "disph" and found != "disph":
        raise ValueError(f"initial conditions {path}: format 'disph' requested but the file is {found}")
    if format == "gadget" and found == "disph":
        raise ValueError(f"initial conditions {path}: format 'gadget' requested but the file was written by disph")
    if found == "disph":
        return read_initial_conditions(path)
    options = {k: v for k, v in gadget_options.items() if v is not None or k == "sphere_radius_mpc"}
    return ics_from_gadget(path, **options)
