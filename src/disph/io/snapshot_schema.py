"""What a disph snapshot holds: the particle-field table and the HDF5 attribute conventions.

One table maps every internal field name (the attribute of :class:`disph.io.snapshot_data.GasParticles`
and :class:`~disph.io.snapshot_data.ParticleSpecies`) to its SWIFT dataset name, its unit exponents in
(mass, length, time, temperature), its scale-factor exponent and a description.  The writer, the reader
and the unit conversion of the container all read this table; nothing else spells a dataset name.

Scale-factor exponents follow SWIFT: a stored (comoving) value f_c gives the physical one as
f = a^e f_c.  For the internal energy and the pressure e depends on the adiabatic index
(u: 3 - 3 gamma, P: -3 gamma), so the table holds e = a_exponent + a_gamma * gamma.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from disph.units import DIMENSIONLESS_UNITS, UnitSystem


@dataclass(frozen=True)
class FieldSpec:
    """One particle field.

    name: internal name; dataset: SWIFT dataset name; mass, length, time, temperature: unit exponents;
    a_exponent, a_gamma: scale-factor exponent a_exponent + a_gamma * gamma (SWIFT convention);
    kind: "vector" (N, 3), "float", "int" (int64) or "bin" (int8); description: written to the file.
    """

    name: str
    dataset: str
    mass: float
    length: float
    time: float
    temperature: float
    a_exponent: float
    a_gamma: float
    kind: str
    description: str

    def scale_factor_exponent(self, gamma: float) -> float:
        """SWIFT's ``a-scale exponent`` of this field for adiabatic index ``gamma``."""
        return self.a_exponent + self.a_gamma * gamma

    def unit_factor(self, source: UnitSystem, target: UnitSystem) -> float:
        """Factor taking a value in ``source`` units to ``target`` units (temperatures stay in K)."""
        factor = 1.0
        for exponent, ratio in (
            (self.mass, source.mass_cgs / target.mass_cgs),
            (self.length, source.length_cgs / target.length_cgs),
            (self.time, source.time_cgs / target.time_cgs),
        ):
            if exponent:
                factor *= ratio**exponent
        return factor


def _spec(name, dataset, exponents, a_exponent, kind, description, a_gamma=0.0) -> FieldSpec:
    return FieldSpec(name, dataset, *exponents, float(a_exponent), float(a_gamma), kind, description)


_LENGTH, _VELOCITY, _MASS, _ENERGY = (0, 1, 0, 0), (0, 1, -1, 0), (1, 0, 0, 0), (0, 2, -2, 0)
_DENSITY, _NONE = (1, -3, 0, 0), (0, 0, 0, 0)

_FIELDS = (
    _spec("positions", "Coordinates", _LENGTH, 1, "vector",
          "Comoving co-ordinates x / a + Header/Shift of the particles (the run itself integrates physical "
          "positions x; subtract Header/Shift and multiply by a to get them back)"),
    _spec("velocities", "Velocities", _VELOCITY, 0, "vector",
          "Physical velocities dr/dt of the particles, including the Hubble flow about the run's origin "
          "(not SWIFT's peculiar velocity)"),
    _spec("masses", "Masses", _MASS, 0, "float", "Masses of the particles"),
    _spec("particle_ids", "ParticleIDs", _NONE, 0, "int", "Unique IDs of the particles"),
    _spec("smoothing_length", "SmoothingLengths", _LENGTH, 1, "float",
          "Comoving smoothing lengths h = H / gamma_K, H the kernel support radius "
          "(HydroScheme/Kernel gamma gives gamma_K)"),
    _spec("internal_energy", "InternalEnergies", _ENERGY, 3, "float",
          "Comoving specific internal energies u a^(3 (gamma - 1)) of the particles", a_gamma=-3.0),
    _spec("density", "Densities", _DENSITY, -3, "float",
          "Comoving smoothed (SSPH) mass densities sum_j m_j W(r_ij, H_i) times a^3"),
    _spec("density_scheme", "DensitiesScheme", _DENSITY, -3, "float",
          "Comoving densities of the hydro scheme itself (DISPH: q / u; SSPH: same as Densities) times a^3"),
    _spec("pressure", "Pressures", (1, -1, -2, 0), 0, "float",
          "Comoving pressures of the hydro scheme, P a^(3 gamma)", a_gamma=-3.0),
    _spec("temperature", "Temperatures", (0, 0, 0, 1), 0, "float",
          "Temperatures T = (gamma - 1) mu m_p u / k_B"),
    _spec("entropy", "LogEntropies", _NONE, 0, "float",
          "Seed-paper entropy s = ln(T[K] / rho[Msun Mpc^-3]^(2/3)) with rho the physical SSPH density "
          "(dimensionless; not SWIFT's P / rho^gamma)"),
    _spec("alpha_visc", "ViscosityParameters", _NONE, 0, "float",
          "Artificial-viscosity parameters alpha of the particles"),
    _spec("time_bin", "TimeBins", _NONE, 0, "bin", "Time bins (step = base step * 2^bin) of the particles"),
    _spec("mean_molecular_weight", "MeanMolecularWeights", _NONE, 0, "float",
          "Mean molecular weights mu (in units of the proton mass)"),
    _spec("potential", "Potentials", _ENERGY, -1, "float",
          "Gravitational potentials times a (the physical potential is a^-1 times the stored value)"),
    _spec("softening", "Softenings", _LENGTH, 1, "float",
          "Comoving Plummer softening lengths epsilon_i / a (pair softening sqrt(eps_i^2 + eps_j^2))"),
)

GAS_FIELDS = {spec.name: spec for spec in _FIELDS}
"""Gas fields, by internal name."""
_DM_NAMES = ("positions", "velocities", "masses", "particle_ids", "potential", "time_bin", "softening")
DM_FIELDS = {name: GAS_FIELDS[name] for name in _DM_NAMES}
"""Dark-matter fields, by internal name."""
REQUIRED_FIELDS = ("positions", "velocities", "masses", "particle_ids")
"""Fields every species with particles must hold."""

REDUCED_TEMPERATURE = _spec(
    "temperature", "Temperatures", _ENERGY, 3, "float",
    "(gamma - 1) mu u in code units (k_B / m_p = 1): a temperature in units of the code's specific energy, "
    "not Kelvin (dimensionless run)", a_gamma=-3.0,
)
"""How ``temperature`` is described in dimensionless runs, where it is (gamma - 1) mu u, not Kelvin."""

UNIT_ATTRIBUTES = {
    "mass": "Unit mass in cgs (U_M)",
    "length": "Unit length in cgs (U_L)",
    "time": "Unit time in cgs (U_t)",
    "current": "Unit current in cgs (U_I)",
    "temperature": "Unit temperature in cgs (U_T)",
}
"""Attribute names of /Units and /InternalCodeUnits."""

SMOOTHING_LENGTH_CONVENTION = (
    "SmoothingLengths holds h = H / gamma_K with H the kernel support radius (W = 0 for r >= H)"
)


def field_spec(name: str, units: UnitSystem) -> FieldSpec:
    """The spec written for field ``name`` in a run with ``units`` (temperature differs in dimensionless runs)."""
    if name == "temperature" and units == DIMENSIONLESS_UNITS:
        return REDUCED_TEMPERATURE
    return GAS_FIELDS[name]


def fixed_bytes(value: str) -> np.bytes_:
    """Fixed-length byte string (h5py writes str as variable length, which yt cannot decode)."""
    return np.bytes_(str(value).encode("utf-8"))


def attribute_value(value):
    """A Python value as SWIFT files hold it: a fixed-length byte string or a (length-1) array."""
    if isinstance(value, (str, bytes, np.bytes_)):
        return fixed_bytes(value.decode() if isinstance(value, bytes) else value)
    array = np.atleast_1d(np.asarray(value))
    if array.dtype.kind in "US":
        return fixed_bytes(" ".join(str(v) for v in array.ravel()))
    return array


def decoded(value):
    """An HDF5 attribute as Python: str for byte strings, a scalar for length-1 numeric arrays."""
    if isinstance(value, (bytes, np.bytes_)):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray) and value.size == 1 and value.dtype.kind in "fiub":
        return value.reshape(-1)[0].item()
    if isinstance(value, np.ndarray) and value.size == 1 and value.dtype.kind in "SO":
        item = value.reshape(-1)[0]
        return item.decode("utf-8") if isinstance(item, bytes) else str(item)
    return value


def dataset_attributes(spec: FieldSpec, units: UnitSystem, gamma: float, scale_factor: float) -> dict:
    """The per-dataset attributes SWIFT writes: unit and a/h exponents, CGS factors, description."""
    cgs = units.mass_cgs**spec.mass * units.length_cgs**spec.length * units.time_cgs**spec.time
    a_exponent = spec.scale_factor_exponent(gamma)
    symbols = (("g", spec.mass), ("cm", spec.length), ("s", spec.time), ("K", spec.temperature), ("a", a_exponent))
    expression = " ".join(f"{sym}^{exp:g}" for sym, exp in symbols if exp != 0)
    return {
        "U_M exponent": np.array([float(spec.mass)]),
        "U_L exponent": np.array([float(spec.length)]),
        "U_t exponent": np.array([float(spec.time)]),
        "U_I exponent": np.array([0.0]),
        "U_T exponent": np.array([float(spec.temperature)]),
        "a-scale exponent": np.array([a_exponent]),
        "h-scale exponent": np.array([0.0]),
        "Value stored as physical": np.array([0]),
        "Property can be converted to comoving": np.array([1]),
        "Conversion factor to CGS (not including cosmological corrections)": np.array([cgs]),
        "Conversion factor to physical CGS (including cosmological corrections)": np.array(
            [cgs * scale_factor**a_exponent]
        ),
        "Expression for physical CGS units": fixed_bytes(expression or "[ - ] "),
        "Description": fixed_bytes(spec.description),
    }
