"""Temperature, internal energy and the seed's entropy (theory.md §8.6, §11.8)."""

import math

import numpy as np
import pytest

from disph import thermo
from disph.constants import BOLTZMANN_CGS, DEFAULT_MEAN_MOLECULAR_WEIGHT, PROTON_MASS_CGS
from disph.units import DIMENSIONLESS_UNITS


def test_temperature_factor_of_theory_md():
    # theory.md §8.6: T[K] = 47.65 u[(km/s)^2] for mu = 0.59, gamma = 5/3 (4 significant figures).
    assert DEFAULT_MEAN_MOLECULAR_WEIGHT == 0.59
    assert thermo.kelvin_per_specific_energy() == pytest.approx(47.65, rel=2e-4)
    # the same factor from its definition, in cgs
    expected = (2.0 / 3.0) * 0.59 * PROTON_MASS_CGS * 1.0e10 / BOLTZMANN_CGS
    assert thermo.kelvin_per_specific_energy() == pytest.approx(expected, rel=1e-14)


def test_temperature_and_internal_energy_are_inverse():
    u = np.array([1.0, 2.1, 3.0e4])
    mu = np.array([0.59, 1.22, 0.6])
    t = thermo.temperature(u, mu)
    np.testing.assert_allclose(thermo.internal_energy(t, mu), u, rtol=1e-15)
    # per-particle mu scales T linearly
    np.testing.assert_allclose(t / mu, thermo.temperature(u, 1.0), rtol=1e-15)


def test_reduced_temperature_of_dimensionless_problems():
    # mu-contact test (theory.md §11.8): u = 1.5 / mu gives T = (gamma - 1) mu u = 1 with k_B / m_p = 1.
    mu = np.array([1.0, 2.0])
    np.testing.assert_allclose(thermo.temperature(1.5 / mu, mu, units=None), 1.0, rtol=1e-15)
    # a cgs unit system, by contrast, converts with m_p / k_B
    assert thermo.kelvin_per_specific_energy(1.0, units=DIMENSIONLESS_UNITS) == pytest.approx(
        (2.0 / 3.0) * PROTON_MASS_CGS / BOLTZMANN_CGS, rel=1e-15)


def test_seed_entropy_definition_and_inverse():
    # s = ln(T / rho[Msun/Mpc^3]^(2/3)); rho = 1e-9 Msun/kpc^3 is 1 Msun/Mpc^3, so s = ln T there.
    assert float(thermo.entropy(1.0e7, 1.0e-9)) == pytest.approx(math.log(1.0e7), rel=1e-14)
    # theory.md §8.6: with rho in Msun/kpc^3, s = ln T - (2/3) ln rho - 13.8155
    assert float(thermo.entropy(1.0e7, 50.0)) == pytest.approx(
        math.log(1.0e7) - (2.0 / 3.0) * math.log(50.0) - 13.8155, abs=1e-4)
    rho = np.array([1.0e2, 1.0e5])
    s = np.array([-4.0, -7.5])
    u = thermo.internal_energy_from_entropy(s, rho)
    np.testing.assert_allclose(thermo.entropy_from_internal_energy(u, rho), s, rtol=1e-13)
    with np.errstate(all="raise"):
        assert thermo.entropy(0.0, 1.0) == -np.inf


def test_bad_mean_molecular_weight_is_named():
    with pytest.raises(ValueError, match="mean_molecular_weight"):
        thermo.temperature(1.0, 0.0)
    with pytest.raises(ValueError, match="mean_molecular_weight"):
        thermo.internal_energy(1.0, np.array([0.59, -1.0]))
