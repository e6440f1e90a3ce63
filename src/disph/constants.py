"""Physical constants (CGS) and the package-wide physical defaults (theory.md §8.1, §8.5, §8.6).

Every other unit in the package is derived from these numbers in one place
(:mod:`disph.units`); every default that more than one module needs (the mean
molecular weight, the Hubble parameter h of the Santa Barbara cosmology) is written
here once and imported everywhere else.
"""

GRAVITATIONAL_CONSTANT_CGS = 6.67430e-8  # cm^3 g^-1 s^-2
SOLAR_MASS_CGS = 1.98847e33  # g
PARSEC_CGS = 3.085677581e18  # cm
KILOPARSEC_CGS = 1.0e3 * PARSEC_CGS  # cm
MEGAPARSEC_CGS = 1.0e6 * PARSEC_CGS  # cm
KM_PER_S_CGS = 1.0e5  # cm s^-1
BOLTZMANN_CGS = 1.380649e-16  # erg K^-1
PROTON_MASS_CGS = 1.672622e-24  # g
YEAR_CGS = 3.15576e7  # s (Julian year)
MEGAYEAR_CGS = 1.0e6 * YEAR_CGS  # s
GIGAYEAR_CGS = 1.0e9 * YEAR_CGS  # s

KPC_PER_MPC = 1.0e3
"""Kiloparsecs in one megaparsec."""

KPC3_PER_MPC3 = 1.0e9
"""Cubic kiloparsecs in one cubic megaparsec (a density in Msun/kpc^3 times this is in Msun/Mpc^3)."""

DEFAULT_MEAN_MOLECULAR_WEIGHT = 0.59
"""Mean molecular weight mu of fully ionised primordial gas (theory.md §8.6)."""

DEFAULT_H = 0.5
"""Dimensionless Hubble parameter h of the Santa Barbara cosmology, H0 = 100 h km/s/Mpc (theory.md §8.1)."""

DEFAULT_GAMMA = 5.0 / 3.0
"""Adiabatic index of the ideal monatomic gas used throughout (theory.md §0)."""
