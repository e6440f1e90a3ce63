"""Background cosmology (EdS and flat LCDM) and the SCDM power spectrum against theory.md §8.1/§8.5 and astropy."""

import math

import numpy as np
import pytest
from astropy.cosmology import FlatLambdaCDM

from disph import cosmology
from disph.constants import MEGAYEAR_CGS
from disph.units import ASTRO_UNITS, GYR_PER_TIME_UNIT

MYR_S = MEGAYEAR_CGS


def test_reference_numbers_of_physics_md():
    # theory.md §8.5 quotes 4 significant figures: rho_crit = 69.38 Msun/kpc^3, t(63) = 25.46 Myr,
    # t0 = 13.037 Gyr, H(z=63) = 25,600 km/s/Mpc.
    assert math.isclose(cosmology.critical_density_today(0.5), 69.38, rel_tol=2e-4)
    t63_myr = float(cosmology.cosmic_time(63.0)) * ASTRO_UNITS.time_cgs / MYR_S
    assert math.isclose(t63_myr, 25.46, rel_tol=2e-4)
    t0_gyr = cosmology.age_of_universe(0.5) * ASTRO_UNITS.time_cgs / (1e3 * MYR_S)
    assert math.isclose(t0_gyr, 13.037, rel_tol=1e-4)
    assert math.isclose(float(cosmology.hubble(1.0 / 64.0)) * 1000.0, 25600.0, rel_tol=1e-12)
    # background density scales as (1 + z)^3 exactly
    assert math.isclose(float(cosmology.background_density(63.0)), 69.382 * 64**3, rel_tol=1e-4)


def test_time_redshift_scale_factor_round_trip():
    z = np.array([0.0, 0.5, 1.0, 20.0, 63.0])
    t = cosmology.cosmic_time(z)
    np.testing.assert_allclose(cosmology.redshift_of_time(t), z, rtol=0, atol=1e-12 * 64)
    np.testing.assert_allclose(cosmology.scale_factor(t), 1.0 / (1.0 + z), rtol=1e-13)
    # H = (2/3) / t in EdS, to round-off
    np.testing.assert_allclose(cosmology.hubble(1.0 / (1.0 + z)), 2.0 / (3.0 * t), rtol=1e-13)


def test_ages_agree_with_astropy():
    # Independent implementation: astropy's EdS (Om0 = 1, no radiation) ages, to its integration accuracy.
    eds = FlatLambdaCDM(H0=50.0, Om0=1.0, Tcmb0=0.0)
    for z in (0.0, 1.0, 20.0, 63.0):
        ours_gyr = float(cosmology.cosmic_time(z)) * ASTRO_UNITS.time_cgs / (1e3 * MYR_S)
        assert math.isclose(ours_gyr, eds.age(z).to_value("Gyr"), rel_tol=1e-6)


def test_power_spectrum_normalisation():
    # theory.md §8.1: A = 4.34e6 Mpc^4 for sigma8 = 0.9, Gamma = 0.5 (3 significant figures);
    # the Gaussian sigma at R_G = 10 Mpc over all k is 0.682.
    amplitude = cosmology.power_spectrum_amplitude(0.9, 0.5, 0.5)
    assert math.isclose(amplitude, 4.34e6, rel_tol=2e-3)
    assert math.isclose(cosmology.sigma_r(16.0, amplitude), 0.9, rel_tol=1e-6)
    assert math.isclose(cosmology.sigma_r(10.0, amplitude, window="gaussian"), 0.682, rel_tol=1e-3)


def test_bbks_limits_and_shape_parameter():
    k = np.logspace(-5, 2, 200)
    transfer = cosmology.bbks_transfer(k, 0.5, 0.5)
    assert abs(transfer[0] - 1.0) < 1e-4  # T -> 1 on large scales
    assert np.all(np.diff(transfer) < 0)  # monotonically decreasing
    # T depends on k only through s = k / (Gamma h): halving Gamma equals doubling k
    np.testing.assert_allclose(
        cosmology.bbks_transfer(k, 0.25, 0.5), cosmology.bbks_transfer(2 * k, 0.5, 0.5), rtol=1e-14
    )


def test_flat_lcdm_background_agrees_with_astropy():
    # Closed-form flat LCDM t(a), a(t) and H(a) against astropy's numerical integration (no radiation).
    model = FlatLambdaCDM(H0=70.0, Om0=0.3, Tcmb0=0.0)
    for z in (0.0, 0.5, 3.0, 63.0):
        ours = float(cosmology.cosmic_time(z, 0.7, 0.3)) * GYR_PER_TIME_UNIT
        assert math.isclose(ours, model.age(z).to_value("Gyr"), rel_tol=1e-6)
        h_kms_mpc = float(cosmology.hubble(1.0 / (1.0 + z), 0.7, 0.3)) * 1000.0
        assert math.isclose(h_kms_mpc, model.H(z).to_value("km/(s Mpc)"), rel_tol=1e-12)
    z = np.array([0.0, 1.0, 10.0])
    t = cosmology.cosmic_time(z, 0.7, 0.3)
    np.testing.assert_allclose(cosmology.redshift_of_time(t, 0.7, 0.3), z, rtol=0, atol=1e-10)


def test_growth_factor_eds_exact_and_lcdm_checks():
    a = np.array([0.01, 0.1, 0.5, 1.0])
    np.testing.assert_array_equal(cosmology.growth_factor(a), a)
    np.testing.assert_array_equal(cosmology.growth_rate(a), 1.0)
    d = cosmology.growth_factor(a, 0.3)
    assert d[-1] == pytest.approx(1.0, rel=1e-14)
    # Matter domination at early times: D grows like a, with D/a -> 1 / g(1) = 1.2837 for Omega_m = 0.3
    # (Heath's integral, here evaluated at a = 1e-3 where Omega_L a^3 / Omega_m ~ 2e-9).
    assert float(cosmology.growth_factor(1e-3, 0.3)) / 1e-3 == pytest.approx(1.2837, rel=2e-4)
    # f = d ln D / d ln a against a centred difference of D, and f -> Omega_m(a)^0.55 within its 1 % accuracy
    eps = 1e-4
    for ai in (0.2, 0.5, 1.0):
        numeric = math.log(float(cosmology.growth_factor(ai * (1 + eps), 0.3))
                           / float(cosmology.growth_factor(ai * (1 - eps), 0.3))) / math.log((1 + eps) / (1 - eps))
        assert float(cosmology.growth_rate(ai, 0.3)) == pytest.approx(numeric, rel=1e-7)
        omega_m_a = 0.3 / (0.3 + 0.7 * ai**3)
        assert float(cosmology.growth_rate(ai, 0.3)) == pytest.approx(omega_m_a**0.55, rel=1e-2)


def test_bad_cosmological_parameters_are_named():
    with pytest.raises(ValueError, match="omega_m"):
        cosmology.hubble(1.0, 0.7, 1.5)
    with pytest.raises(ValueError, match="h = "):
        cosmology.cosmic_time(0.0, -0.5)
