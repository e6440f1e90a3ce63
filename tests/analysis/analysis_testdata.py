"""Test helpers for disph.analysis: a minimal SWIFT-layout snapshot writer and synthetic set-ups."""

from __future__ import annotations

import math

import h5py
import numpy as np

from disph import constants
from disph.analysis.snapshot import Snapshot
from disph.analysis.synthetic import make_snapshot, nfw_r200, random_directions, sample_nfw_radii
from disph.units import ASTRO_UNITS

MPC_CGS = constants.MEGAPARSEC_CGS
UNIT_MASS_CGS = 1.0e10 * constants.SOLAR_MASS_CGS
UNIT_LENGTH_CGS = MPC_CGS
UNIT_TIME_CGS = MPC_CGS / constants.KM_PER_S_CGS

# (name, attribute, U_M, U_L, U_t, a-scale exponent) in SWIFT's conventions
_FIELDS = {
    "Coordinates": ("positions", 0, 1, 0, 1),
    "Velocities": ("velocities", 0, 1, -1, 0),
    "Masses": ("masses", 1, 0, 0, 0),
    "InternalEnergies": ("internal_energy", 0, 2, -2, -2),
    "Densities": ("density", 1, -3, 0, -3),
    "SmoothingLengths": ("smoothing_length", 0, 1, 0, 1),
    "Potentials": ("potential", 0, 2, -2, -1),
    "Softenings": ("softening", 0, 1, 0, 1),
}


def _to_internal(exponents, a):
    e_m, e_l, e_t, e_a = exponents
    factor = ((UNIT_MASS_CGS / ASTRO_UNITS.mass_cgs) ** e_m * (UNIT_LENGTH_CGS / ASTRO_UNITS.length_cgs) ** e_l
              * (UNIT_TIME_CGS / ASTRO_UNITS.time_cgs) ** e_t * a**e_a)
    return 1.0 / factor


def write_swift_snapshot(path, snap: Snapshot, kernel_gamma: float | None = 2.207940, omit=(),
                         omit_attribute=None, h: float = 0.5):
    """Write ``snap`` (physical astro units) as a SWIFT-layout file with comoving storage.

    ``omit``: dataset paths like "PartType0/InternalEnergies" to leave out;
    ``omit_attribute``: (dataset path, attribute) to leave out.
    """
    a = snap.scale_factor
    with h5py.File(path, "w") as f:
        header = f.create_group("Header")
        header.attrs["Code"] = np.bytes_("SWIFT")
        header.attrs["BoxSize"] = np.array([64.0, 64.0, 64.0])
        header.attrs["Dimension"] = np.array([3])
        header.attrs["Redshift"] = np.array([snap.redshift])
        header.attrs["Scale-factor"] = np.array([a])
        if np.isfinite(snap.time):
            header.attrs["Time"] = np.array([snap.time * ASTRO_UNITS.time_cgs / UNIT_TIME_CGS])
        counts = [0] * 7
        counts[0] = 0 if snap.gas is None else snap.gas.count
        counts[1] = 0 if snap.dm is None else snap.dm.count
        header.attrs["NumPart_ThisFile"] = np.array(counts)
        header.attrs["NumFilesPerSnapshot"] = np.array([1])
        units = f.create_group("Units")
        for name, value in (("Unit mass in cgs (U_M)", UNIT_MASS_CGS), ("Unit length in cgs (U_L)", UNIT_LENGTH_CGS),
                            ("Unit time in cgs (U_t)", UNIT_TIME_CGS), ("Unit current in cgs (U_I)", 1.0),
                            ("Unit temperature in cgs (U_T)", 1.0)):
            units.attrs[name] = np.array([value])
        cosmo = f.create_group("Cosmology")
        cosmo.attrs["h"] = np.array([h])
        cosmo.attrs["Omega_m"] = np.array([1.0])
        hydro = f.create_group("HydroScheme")
        hydro.attrs["Adiabatic index"] = np.array([snap.gamma])
        if kernel_gamma is not None:
            hydro.attrs["Kernel gamma"] = np.array([kernel_gamma])
        f.create_group("SubgridScheme")
        for group_name, part in (("PartType0", snap.gas), ("PartType1", snap.dm)):
            if part is None:
                continue
            group = f.create_group(group_name)
            for dataset, (attr, *exponents) in _FIELDS.items():
                if f"{group_name}/{dataset}" in omit or not hasattr(part, attr):
                    continue
                value = getattr(part, attr)
                if value is None:
                    continue
                value = np.asarray(value, dtype=np.float64) * _to_internal(exponents, a)
                if dataset == "SmoothingLengths":
                    value = value / (kernel_gamma or 2.207940)
                d = group.create_dataset(dataset, data=value)
                labels = ("U_M exponent", "U_L exponent", "U_t exponent", "a-scale exponent")
                for label, e in zip(labels, exponents, strict=True):
                    if omit_attribute == (f"{group_name}/{dataset}", label):
                        continue
                    d.attrs[label] = np.array([float(e)])
                d.attrs["U_I exponent"] = np.array([0.0])
                d.attrs["U_T exponent"] = np.array([0.0])
                d.attrs["h-scale exponent"] = np.array([0.0])
            if f"{group_name}/ParticleIDs" not in omit:
                group.create_dataset("ParticleIDs", data=part.particle_ids)


def nfw_snapshot(n_per_species: int, m200: float = 1.0e15, concentration: float = 5.0, redshift: float = 0.0,
                 r_max_factor: float = 2.5, gas_fraction: float = 0.1, seed: int = 1, velocity_fraction: float = 0.3,
                 with_gas: bool = True) -> tuple[Snapshot, float, float]:
    """DM (+ gas) both following one NFW profile truncated at r_max_factor R200.

    Returns (snapshot, analytic R200, analytic M200).  Particle masses are set so that the
    profile holds exactly M200 inside R200 in expectation.
    """
    from disph.analysis.synthetic import nfw_enclosed_mass

    rng = np.random.default_rng(seed)
    r200 = nfw_r200(m200, redshift)
    total = nfw_enclosed_mass(r_max_factor * r200, m200, concentration, r200)
    v200 = math.sqrt(ASTRO_UNITS.gravitational_constant * m200 / r200)
    species = {}
    for name, fraction in (("dm", 1.0 - gas_fraction), ("gas", gas_fraction)):
        if name == "gas" and not with_gas:
            continue
        frac = fraction if with_gas else 1.0
        r = sample_nfw_radii(n_per_species, concentration, r200, r_max_factor * r200, rng)
        pos = r[:, None] * random_directions(n_per_species, rng)
        vel = rng.normal(scale=velocity_fraction * v200, size=(n_per_species, 3))
        species[name] = dict(positions=pos, velocities=vel, masses=np.full(n_per_species, frac * total / n_per_species))
    ids = np.arange(n_per_species)
    dm = dict(species["dm"], particle_ids=ids + n_per_species)
    gas = None
    if with_gas:
        gas = dict(species["gas"], particle_ids=ids, internal_energy=np.full(n_per_species, 1.0e6))
    snap = make_snapshot(gas, dm, redshift=redshift, label="nfw")
    return snap, r200, m200
