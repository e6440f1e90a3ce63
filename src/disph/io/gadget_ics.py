"""GADGET/SWIFT cosmological ICs -> disph :class:`~disph.ics.santa_barbara.InitialConditions`.

:func:`ics_from_gadget` sets up a run the way the seed paper did (theory.md §8.3-8.4):
sphere cut about the box centre, physical coordinates with the Hubble flow, optional split
of each DM particle into DM + gas.  The files are read by :mod:`disph.io.gadget`.

Unit and h-scaling conversions (:func:`ics_from_gadget`)
    GADGET cosmological ICs store comoving positions and the box in ``length_unit / h``
    (default unit 1 kpc, i.e. kpc/h), masses in ``mass_unit / h`` (default 1e10 Msun/h),
    velocities as v_pec / sqrt(a) in ``velocity_unit`` (default 1 km/s) and the specific
    internal energy u (physical) in velocity_unit^2.  The conversion to disph's physical ASTRO
    units is

    * comoving x [kpc] = x_file * length_unit_kpc_over_h / h (no /h if ``h_factors=False``);
    * physical r [kpc] = a (x - x_centre), centre = box centre;
    * peculiar v [km/s] = sqrt(a) v_file velocity_unit_kms (no sqrt(a) if ``sqrt_a_velocities=False``);
    * physical velocity = H(a) r + v_pec with the EdS H(a) = 0.1 h a^-3/2 km/s/kpc;
    * m [Msun] = m_file * mass_unit_msun_over_h / h;  u [(km/s)^2] = u_file velocity_unit_kms^2.

    SWIFT-style ICs are h-free with plain peculiar velocities: pass ``h_factors=False,
    sqrt_a_velocities=False``.  For HDF5 files with a /Units group (SWIFT or GADGET attribute
    names) the unit values are taken from the file unless given.  A sphere larger than half the
    converted box raises an error that suggests checking the length unit (files with
    BoxSize = 32 are in Mpc/h: ``length_unit_kpc_over_h=1000``).
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np

from disph import constants, cosmology, thermo
from disph.constants import DEFAULT_H, DEFAULT_MEAN_MOLECULAR_WEIGHT
from disph.ics.santa_barbara import (
    InitialConditions,
    cut_sphere,
    default_softening,
    physical_from_comoving,
    split_into_gas_and_dm,
)
from disph.io.gadget import N_TYPES, GadgetSnapshot, read_gadget


class _Conversion(NamedTuple):
    """File units -> disph ASTRO units for one IC set (see the module docstring)."""

    length_unit_kpc_over_h: float  # the file's units as resolved (given, from /Units or GADGET's)
    mass_unit_msun_over_h: float
    velocity_unit_kms: float
    length_mpc: float  # comoving Mpc per file length unit (h removed if h_factors)
    mass_msun: float  # Msun per file mass unit (h removed if h_factors)
    velocity_factor: float  # km/s of peculiar velocity per file velocity unit
    energy_factor: float  # (km/s)^2 per file internal-energy unit
    box_mpc: float  # comoving box side
    radius_mpc: float  # comoving sphere radius (inf: keep every particle)
    redshift: float
    scale_factor: float
    h: float


def _check_header(name: str, header: dict, h: float) -> None:
    """Reject entropy ICs, a non-positive h and non-EdS cosmologies; warn if the header's h differs."""
    if header.get("flag_entropy_ics", 0):
        raise ValueError(f"{name}: Flag_Entropy_ICs is set (gas carries entropy, not u); not supported")
    if not h > 0:
        raise ValueError(f"h must be > 0, got {h}")
    if header.get("h", 0.0) > 0 and not math.isclose(header["h"], h, rel_tol=1e-6):
        warnings.warn(f"{name}: header HubbleParam = {header['h']} but h = {h} is used", stacklevel=4)
    omega_m_file, omega_lambda_file = header.get("omega_m", 0.0), header.get("omega_lambda", 0.0)
    if (omega_m_file > 0 and not math.isclose(omega_m_file, 1.0, rel_tol=1e-3)) or abs(omega_lambda_file) > 1e-3:
        raise ValueError(
            f"{name}: header Omega0 = {omega_m_file}, OmegaLambda = {omega_lambda_file}; only Einstein-de Sitter "
            "(Omega_m = 1, Omega_Lambda = 0) ICs are supported (the Hubble flow and cosmic time assume it)"
        )


def _file_units(units: dict, length_unit_kpc_over_h, mass_unit_msun_over_h, velocity_unit_kms):
    """(kpc/h, Msun/h, km/s) per file unit: the given values, else the file's /Units, else GADGET's defaults."""
    if length_unit_kpc_over_h is None:
        length_unit_kpc_over_h = units.get("length_cgs", constants.KILOPARSEC_CGS) / constants.KILOPARSEC_CGS
    if mass_unit_msun_over_h is None:
        mass_unit_msun_over_h = units.get("mass_cgs", 1e10 * constants.SOLAR_MASS_CGS) / constants.SOLAR_MASS_CGS
    if velocity_unit_kms is None:
        velocity_unit_kms = units.get("velocity_cgs", constants.KM_PER_S_CGS) / constants.KM_PER_S_CGS
    return length_unit_kpc_over_h, mass_unit_msun_over_h, velocity_unit_kms


def _redshift_of(name: str, header: dict, redshift: float | None) -> float:
    """The given redshift, else the header's Redshift, else 1/Time - 1; it must be > 0."""
    if redshift is None:
        redshift = header.get("redshift")
        if redshift is None:
            if not header.get("time", 0.0) > 0:
                raise ValueError(f"{name}: neither Redshift nor a positive Time (= a) in the header; pass redshift=")
            redshift = 1.0 / header["time"] - 1.0
    if not redshift > 0:
        raise ValueError(f"{name}: redshift {redshift} is not > 0; cosmological ICs are expected")
    return redshift


def _sphere_radius(name: str, header: dict, box_mpc: float, sphere_radius_mpc, length_unit_kpc_over_h,
                   h_factors: bool) -> float:
    """The comoving sphere radius in Mpc (inf for None); it must fit in half the box."""
    if not box_mpc > 0:
        raise ValueError(f"{name}: BoxSize {header['box_size']} is not > 0")
    radius = math.inf if sphere_radius_mpc is None else float(sphere_radius_mpc)
    if sphere_radius_mpc is not None and radius > box_mpc / 2.0 * (1 + 1e-12):
        raise ValueError(
            f"{name}: the sphere of {radius} Mpc does not fit in the box of {box_mpc:g} comoving Mpc "
            f"(BoxSize {header['box_size']} x {length_unit_kpc_over_h} kpc{'/h' if h_factors else ''}); "
            "check length_unit_kpc_over_h (1 for kpc/h files, 1000 for Mpc/h)"
        )
    return radius


def _conversion(data: GadgetSnapshot, name: str, h: float, length_unit_kpc_over_h, mass_unit_msun_over_h,
                velocity_unit_kms, h_factors: bool, sqrt_a_velocities: bool, redshift,
                sphere_radius_mpc) -> _Conversion:
    """Check the header and resolve the units, redshift, box and sphere of ``data``."""
    header = data.header
    _check_header(name, header, h)
    length_unit_kpc_over_h, mass_unit_msun_over_h, velocity_unit_kms = _file_units(
        data.units or {}, length_unit_kpc_over_h, mass_unit_msun_over_h, velocity_unit_kms
    )
    h_divisor = h if h_factors else 1.0
    length_kpc = length_unit_kpc_over_h / h_divisor
    redshift = _redshift_of(name, header, redshift)
    a = 1.0 / (1.0 + redshift)
    box_mpc = header["box_size"] * length_kpc / 1000.0
    return _Conversion(
        length_unit_kpc_over_h=length_unit_kpc_over_h,
        mass_unit_msun_over_h=mass_unit_msun_over_h,
        velocity_unit_kms=velocity_unit_kms,
        length_mpc=length_kpc / 1000.0,
        mass_msun=mass_unit_msun_over_h / h_divisor,
        velocity_factor=velocity_unit_kms * (math.sqrt(a) if sqrt_a_velocities else 1.0),
        energy_factor=velocity_unit_kms**2,
        box_mpc=box_mpc,
        radius_mpc=_sphere_radius(name, header, box_mpc, sphere_radius_mpc, length_unit_kpc_over_h, h_factors),
        redshift=redshift,
        scale_factor=a,
        h=h,
    )


def _convert_species(data: GadgetSnapshot, ptypes, conversion: _Conversion) -> dict | None:
    """Particles of ``ptypes`` inside the sphere, in physical kpc and km/s (Hubble flow added) and Msun.

    Returns None when the file holds none of these types; ``n_all`` counts them before the cut.
    """
    arrays = [data.particles[t] for t in ptypes if t in data.particles]
    if not arrays:
        return None
    box_mpc, radius = conversion.box_mpc, conversion.radius_mpc
    positions = np.concatenate([d["positions"] for d in arrays]) * conversion.length_mpc
    if math.isfinite(radius):
        mask, offsets = cut_sphere(positions, box_mpc, radius)
    else:
        mask = np.ones(len(positions), dtype=bool)
        offsets = positions - box_mpc / 2.0
        offsets -= box_mpc * np.round(offsets / box_mpc)
    vpec = np.concatenate([d["velocities"] for d in arrays])[mask] * conversion.velocity_factor
    r, v = physical_from_comoving(offsets, vpec, conversion.scale_factor, conversion.h)
    out = {
        "positions": r,
        "velocities": v,
        "masses": np.concatenate([d["masses"] for d in arrays])[mask] * conversion.mass_msun,
        "ids": np.concatenate([d["ids"] for d in arrays])[mask],
        "n_all": sum(len(d["ids"]) for d in arrays),
    }
    if "internal_energy" in arrays[0]:
        out["internal_energy"] = np.concatenate([d["internal_energy"] for d in arrays])[mask] * conversion.energy_factor
    return out


def _fields_from_split(data: GadgetSnapshot, dm: dict, dm_fraction: float, u: float, mu: float, eps_dm: float,
                       eps_gas: float) -> dict:
    """InitialConditions fields from DM-only files: each DM particle split into DM + gas (theory.md §8.4)."""
    if not 0.0 < dm_fraction < 1.0:
        raise ValueError(f"dm_fraction must lie in (0, 1), got {dm_fraction}")
    offset = int(data.particles[1]["ids"].max()) if 1 in data.particles else int(dm["ids"].max())
    offset = max(offset, int(dm["ids"].max()))
    return split_into_gas_and_dm(
        dm["positions"],
        dm["velocities"],
        dm["masses"],
        dm["ids"],
        n_lattice=offset,
        dm_fraction=dm_fraction,
        internal_energy=u,
        mean_molecular_weight=mu,
        softening_dm=eps_dm,
        softening_gas=eps_gas,
    )


def _fields_as_read(gas: dict | None, dm: dict, u_default: float, mu: float, eps_dm: float, eps_gas: float) -> dict:
    """InitialConditions fields from the file's own gas (none if ``gas`` is None); u defaults to ``u_default``."""
    if gas is None:
        gas = {
            "positions": np.zeros((0, 3)),
            "velocities": np.zeros((0, 3)),
            "masses": np.zeros(0),
            "ids": np.zeros(0, dtype=np.int64),
        }
    n_gas = len(gas["masses"])
    return {
        "gas_positions": gas["positions"],
        "gas_velocities": gas["velocities"],
        "gas_masses": gas["masses"],
        "gas_internal_energy": gas.get("internal_energy", np.full(n_gas, u_default)),
        "gas_ids": gas["ids"].astype(np.int64),
        "gas_softening": np.full(n_gas, eps_gas),
        "gas_mean_molecular_weight": np.full(n_gas, mu),
        "dm_positions": dm["positions"],
        "dm_velocities": dm["velocities"],
        "dm_masses": dm["masses"],
        "dm_ids": dm["ids"].astype(np.int64),
        "dm_softening": np.full(len(dm["masses"]), eps_dm),
    }


def _parameters(data: GadgetSnapshot, conversion: _Conversion, h_factors: bool, sqrt_a_velocities: bool,
                sphere_radius_mpc, eps_dm: float, eps_gas: float) -> dict:
    """How the IC set was made, for InitialConditions.parameters (strings and numbers)."""
    return {
        "generator": "disph.io.gadget.ics_from_gadget",
        "source_files": ",".join(data.files),
        "source_format": data.header.get("format", "?"),
        "length_unit_kpc_over_h": conversion.length_unit_kpc_over_h,
        "mass_unit_msun_over_h": conversion.mass_unit_msun_over_h,
        "velocity_unit_kms": conversion.velocity_unit_kms,
        "h_factors": h_factors,
        "sqrt_a_velocities": sqrt_a_velocities,
        "box_comoving_mpc": conversion.box_mpc,
        "sphere_radius_mpc": "none" if sphere_radius_mpc is None else conversion.radius_mpc,
        "softening_dm_kpc": eps_dm,
        "softening_gas_kpc": eps_gas,
        "coordinates": "physical kpc relative to the box centre; velocities include the Hubble flow",
    }


def ics_from_gadget(
    source,
    *,
    h: float = DEFAULT_H,
    length_unit_kpc_over_h: float | None = None,
    mass_unit_msun_over_h: float | None = None,
    velocity_unit_kms: float | None = None,
    h_factors: bool = True,
    sqrt_a_velocities: bool = True,
    redshift: float | None = None,
    sphere_radius_mpc: float | None = 32.0,
    dm_fraction: float = 0.9,
    split_dm_into_gas: bool | None = None,
    initial_temperature: float = 100.0,
    mean_molecular_weight: float = DEFAULT_MEAN_MOLECULAR_WEIGHT,
    softening_dm: float | None = None,
    softening_gas: float | None = None,
) -> InitialConditions:
    """Convert cosmological GADGET/SWIFT ICs to disph InitialConditions (see the module docstring).

    ``source``: a path/prefix or a :class:`GadgetSnapshot`.  Unit arguments left as None are taken
    from the file's /Units group (HDF5) or else GADGET's defaults (1 kpc/h, 1e10 Msun/h, 1 km/s).
    ``redshift`` overrides the header.  ``sphere_radius_mpc`` (comoving) cuts the seed's sphere
    about the box centre; None keeps every particle (still centred on the box centre).
    Particles of types 1-5 become DM.  If the file has no gas (type 0) and
    ``split_dm_into_gas`` is not False, every DM particle is split into DM (``dm_fraction`` of the
    mass) and gas at the same place (gas id = DM id + the largest DM id), with
    u from ``initial_temperature`` and ``mean_molecular_weight``.  Softenings default to the seed's
    Table 1 scaled with the mean spacing of the DM lattice, N_eff = N_DM^(1/3).
    """
    data = source if isinstance(source, GadgetSnapshot) else read_gadget(source)
    name = data.files[0] if data.files else "<GadgetSnapshot>"
    conversion = _conversion(data, name, h, length_unit_kpc_over_h, mass_unit_msun_over_h, velocity_unit_kms,
                             h_factors, sqrt_a_velocities, redshift, sphere_radius_mpc)
    dm = _convert_species(data, range(1, N_TYPES + 1), conversion)
    gas = _convert_species(data, [0], conversion)
    if dm is None:
        raise ValueError(f"{name}: no collisionless (type 1-5) particles")
    n_eff = max(round(dm["n_all"] ** (1.0 / 3.0)), 1)
    eps_dm_default, eps_gas_default = default_softening(n_eff)
    eps_dm = eps_dm_default if softening_dm is None else float(softening_dm)
    eps_gas = eps_gas_default if softening_gas is None else float(softening_gas)
    mu = float(mean_molecular_weight)
    u_default = float(thermo.internal_energy(initial_temperature, mu))

    if gas is None and split_dm_into_gas is not False:
        fields = _fields_from_split(data, dm, dm_fraction, u_default, mu, eps_dm, eps_gas)
        omega_b_fraction = 1.0 - dm_fraction
    else:
        fields = _fields_as_read(gas, dm, u_default, mu, eps_dm, eps_gas)
        total = fields["gas_masses"].sum() + fields["dm_masses"].sum()
        omega_b_fraction = float(fields["gas_masses"].sum() / total) if total > 0 else 0.0
    omega_m = 1.0
    parameters = _parameters(data, conversion, h_factors, sqrt_a_velocities, sphere_radius_mpc, eps_dm, eps_gas)
    return InitialConditions(
        **fields,
        redshift=float(conversion.redshift),
        time=float(cosmology.cosmic_time(conversion.redshift, h)),
        scale_factor=conversion.scale_factor,
        h=h,
        Omega_m=float(omega_m),
        Omega_b=float(omega_m) * omega_b_fraction,
        seed=None,
        grid_size=n_eff if round(n_eff**3) == dm["n_all"] else None,
        parameters=parameters,
    )
