"""SSPH gather densities, radial profiles, the Eq.-C1 entropy core and the entropy distribution."""

import math

import numpy as np
import pytest
from analysis_testdata import nfw_snapshot
from scipy.integrate import quad

from disph.analysis import AnalysisWarning, entropy_core, entropy_distribution, radial_profiles
from disph.analysis.sph import gather_density
from disph.analysis.synthetic import make_snapshot, nfw_enclosed_mass, random_directions, sample_radii
from disph.constants import KPC3_PER_MPC3
from disph.thermo import temperature


def test_gather_density_on_a_lattice_is_exact_and_holds_128_neighbours():
    # Cubic lattice of spacing 10 kpc, m = 1e6: rho = 1e3 Msun/kpc^3.  The Wendland C4 sum over a
    # lattice with H ~ 3.1 spacings reproduces the density to ~1e-3 (theory.md §1.3).
    g = np.arange(-12, 13) * 10.0
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    rng = np.random.default_rng(1)
    queries = rng.uniform(-20.0, 20.0, size=(200, 3))  # well inside: supports of ~31 kpc
    rho, support, _ = gather_density(pos, np.full(len(pos), 1e6), queries)
    assert np.all(np.abs(rho / 1e3 - 1.0) < 5e-3)
    inside = (np.linalg.norm(pos[None, :, :] - queries[:, None, :], axis=2) < support[:, None]).sum(axis=1)
    assert np.all(inside == 128)
    assert np.median(support) == pytest.approx(3.126 * 10.0, rel=0.03)  # theory.md §1.3: H = 3.126 dx


def test_nfw_dark_matter_profile_matches_shell_masses():
    # Shell density = [M(<r2) - M(<r1)] / V_shell of the sampled NFW; bins with > 400 particles
    # have Poisson errors < 5 %, so 12 % is a safe bound.
    snap, r200, m200 = nfw_snapshot(20000, seed=31)
    prof = radial_profiles(snap, np.zeros(3))
    e = prof.bin_edges
    dm_mass_fraction = 0.9
    expected = dm_mass_fraction * np.diff(nfw_enclosed_mass(e, m200, 5.0, r200)) / (4 / 3 * math.pi * np.diff(e**3))
    good = (prof.n_dm > 400) & (e[1:] < 2.5 * r200)
    assert good.sum() >= 6
    np.testing.assert_allclose(prof.dm_density[good], expected[good], rtol=0.12)
    np.testing.assert_allclose(prof.gas_density[good], expected[good] / 9.0, rtol=0.12)
    # uniform u = 1e6 (km/s)^2: every temperature variant equals 47.65e6 K
    t = prof.temperature_mass_weighted[prof.n_gas > 0]
    np.testing.assert_allclose(t, float(temperature(1.0e6)), rtol=1e-12)


def test_empty_bins_are_nan_with_a_warning():
    snap, _, _ = nfw_snapshot(2000, seed=32)
    with pytest.warns(AnalysisWarning, match="empty radial bins"):
        prof = radial_profiles(snap, np.zeros(3), bins=[1e-3, 2e-3, 100.0, 1e3])
    assert np.isnan(prof.dm_density[0]) and np.isnan(prof.entropy_mean[0]) and np.isfinite(prof.dm_density[2])


def _gas_sphere(entropy_of_r, n=40000, seed=33, r_core_density=300.0, r_out=4000.0):
    """Gas with density rho(r) = rho0 / (1 + (r/r_d)^2) and entropy s(r) + uniform noise in [-0.2, 0.2]."""
    rng = np.random.default_rng(seed)

    def density_shape(r):
        return 1.0 / (1.0 + (r / r_core_density) ** 2)

    r = sample_radii(n, density_shape, r_out, rng)
    pos = r[:, None] * random_directions(n, rng)
    rho0 = 1e5  # Msun/kpc^3; the particles carry the exact density, as a snapshot would
    rho = rho0 * density_shape(r)
    s = entropy_of_r(r) + rng.uniform(-0.2, 0.2, n)
    u = np.exp(s) * (rho * KPC3_PER_MPC3) ** (2.0 / 3.0) / float(temperature(1.0))
    gas = dict(positions=pos, velocities=np.zeros((n, 3)), masses=np.full(n, 1e9), internal_energy=u, density=rho)
    return make_snapshot(gas, None), density_shape


def _eq_c1_quadrature(entropy_of_r, density_shape, r200):
    # Eq. C1 for the continuous profile: sum over particles -> integral over dN ~ rho r^2 dr;
    # the noise is independent of r and cancels between numerator and denominator.
    def w(r):
        return np.exp(-4.0 * (entropy_of_r(r) - entropy_of_r(0.0))) * density_shape(r) * r * r

    num = quad(lambda r: r * w(r), 0.0, r200, limit=400, points=[10, 100, 1000])[0]
    den = quad(w, 0.0, r200, limit=400, points=[10, 100, 1000])[0]
    return num / den


def test_entropy_core_recovers_a_cored_profile_and_a_cusp_is_much_smaller():
    r200 = 2500.0
    r_core = 150.0

    def cored(r):  # flat core of 150 kpc, outer slope 1.1 (Tozzi & Norman 2001)
        return -4.0 + np.log1p((np.asarray(r) / r_core) ** 1.1) * 1.1

    snap, shape = _gas_sphere(cored)
    expected = _eq_c1_quadrature(cored, shape, r200)
    assert 0.5 * r_core < expected < 2.0 * r_core  # the Eq.-C1 radius of this profile is set by its core
    core = entropy_core(snap, np.zeros(3), r200)
    assert core.core_radius == pytest.approx(expected, rel=0.10)
    # mean core entropy = mass-weighted mean of s(r) inside R_core (the noise averages out: 0.2/sqrt(N) ~ 0.01)
    def dn(r):
        return shape(r) * r * r

    mean_s = (quad(lambda r: cored(r) * dn(r), 0.0, core.core_radius)[0]
              / quad(dn, 0.0, core.core_radius)[0])
    assert core.core_entropy == pytest.approx(mean_s, abs=0.05)

    def cusp(r):  # power-law entropy K ~ r^1.1 down to the centre: no core
        return -4.0 + 1.2 * np.log(np.maximum(np.asarray(r), 1e-3) / 1000.0)

    snap_cusp, _ = _gas_sphere(cusp, seed=34)
    core_cusp = entropy_core(snap_cusp, np.zeros(3), r200)
    assert core_cusp.core_radius < 0.3 * core.core_radius


def test_entropy_window_rejects_a_cold_clump():
    # A cold (s - 3) clump of 2000 particles at 800 kpc: the ±0.5 band around the mean profile drops it,
    # so the core radius stays within 10 % of the clean value (without the band it would move to ~800 kpc).
    def cored(r):
        return -4.0 + np.log1p((np.asarray(r) / 150.0) ** 1.1) * 1.1

    snap, _ = _gas_sphere(cored, seed=35)
    clean = entropy_core(snap, np.zeros(3), 2500.0).core_radius
    gas = snap.gas
    rng = np.random.default_rng(36)
    clump = np.array([800.0, 0.0, 0.0]) + rng.normal(scale=20.0, size=(2000, 3))
    rho_clump = np.full(2000, 1e5)
    s_clump = cored(800.0) - 3.0
    u_clump = np.full(2000, np.exp(s_clump) * (1e5 * KPC3_PER_MPC3) ** (2 / 3) / float(temperature(1.0)))
    merged = make_snapshot(dict(positions=np.vstack([gas.positions, clump]), velocities=np.zeros((gas.count + 2000, 3)),
                                masses=np.full(gas.count + 2000, 1e9),
                                internal_energy=np.concatenate([gas.internal_energy, u_clump]),
                                density=np.concatenate([gas.density, rho_clump])), None)
    assert entropy_core(merged, np.zeros(3), 2500.0).core_radius == pytest.approx(clean, rel=0.10)


def test_entropy_core_bad_input_is_nan_with_warning():
    snap, _, _ = nfw_snapshot(2000, seed=37)
    with pytest.warns(AnalysisWarning, match="R200"):
        core = entropy_core(snap, np.zeros(3), math.nan)
    assert math.isnan(core.core_radius) and math.isnan(core.core_entropy)
    dm_only = make_snapshot(None, dict(positions=snap.dm.positions, velocities=snap.dm.velocities,
                                       masses=snap.dm.masses))
    with pytest.warns(AnalysisWarning, match="no gas"):
        assert math.isnan(entropy_core(dm_only, np.zeros(3), 1000.0).core_radius)


def test_entropy_distribution_fractions_sum_to_one():
    snap, _, _ = nfw_snapshot(3000, seed=38)
    dist = entropy_distribution(snap, np.zeros(3), entropy_edges=np.linspace(-20, 20, 81),
                                radius_edges=np.logspace(-2, 5, 40))
    assert dist.fraction.sum() == pytest.approx(1.0, abs=1e-12)
    assert dist.fraction.shape == (39, 80)
