"""Internal unit systems.

Test problems (Sod, Evrard, ...) run in dimensionless units with G given by the
problem (usually 1).  Cosmological runs use the *astrophysical* system

* length: 1 kpc (physical)
* velocity: 1 km/s
* mass: 1 solar mass
* time: 1 kpc / (km/s) = 0.97779 Gyr

in which G = 4.3009e-6 kpc (km/s)^2 / Msun (theory.md §8.5), derived here from
the CGS constants so that it is written down only once.
"""

from __future__ import annotations

from dataclasses import dataclass

from . import constants as c


@dataclass(frozen=True)
class UnitSystem:
    """A unit system given by its length, mass and velocity units in CGS."""

    length_cgs: float
    mass_cgs: float
    velocity_cgs: float
    name: str = "custom"

    @property
    def time_cgs(self) -> float:
        """Time unit in seconds."""
        return self.length_cgs / self.velocity_cgs

    @property
    def density_cgs(self) -> float:
        """Density unit in g cm^-3."""
        return self.mass_cgs / self.length_cgs**3

    @property
    def specific_energy_cgs(self) -> float:
        """Specific energy unit in erg g^-1."""
        return self.velocity_cgs**2

    @property
    def gravitational_constant(self) -> float:
        """G expressed in this unit system."""
        return c.GRAVITATIONAL_CONSTANT_CGS * self.mass_cgs * self.time_cgs**2 / self.length_cgs**3


ASTRO_UNITS = UnitSystem(
    length_cgs=c.KILOPARSEC_CGS,
    mass_cgs=c.SOLAR_MASS_CGS,
    velocity_cgs=c.KM_PER_S_CGS,
    name="kpc, Msun, km/s",
)
"""Internal units of cosmological runs."""

GYR_PER_TIME_UNIT = ASTRO_UNITS.time_cgs / c.GIGAYEAR_CGS
"""Gyr in one time unit kpc/(km/s) of :data:`ASTRO_UNITS` (0.9778)."""

MYR_PER_TIME_UNIT = ASTRO_UNITS.time_cgs / c.MEGAYEAR_CGS
"""Myr in one time unit kpc/(km/s) of :data:`ASTRO_UNITS` (977.8)."""

DIMENSIONLESS_UNITS = UnitSystem(length_cgs=1.0, mass_cgs=1.0, velocity_cgs=1.0, name="dimensionless")
"""Unit system of idealised test problems (G is set by the problem)."""
