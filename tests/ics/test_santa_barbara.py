"""Santa Barbara IC generator (theory.md §8): statistics, constraint, Zel'dovich kinematics, sphere, split."""

import math

import numpy as np
import pytest

from disph import cosmology, thermo
from disph.ics import santa_barbara as sb

BOX = 64.0


@pytest.fixture(scope="module")
def ics32():
    return sb.make_santa_barbara_ics(32, seed=11)


def _lagrangian_offsets(ids, grid_size, lattice_offset=0.0):
    """Comoving Lagrangian position minus box centre [Mpc] from the lattice-encoding IDs."""
    index = ids.astype(np.int64) - 1
    iz = index % grid_size
    iy = (index // grid_size) % grid_size
    ix = index // grid_size**2
    q = lattice_offset + BOX / grid_size * np.stack([ix, iy, iz], axis=1)
    return q - BOX / 2.0


def test_unconstrained_power_spectrum_matches_target_within_cosmic_variance():
    field = sb.gaussian_random_field(64, seed=5)
    _k, measured, expected, n_modes = sb.binned_power_spectrum(field)
    # each shell averages n_modes/2 independent complex modes with exponential |delta_k|^2,
    # so its relative scatter is sqrt(2 / n_modes)
    z_scores = (measured / expected - 1.0) / np.sqrt(2.0 / n_modes)
    assert np.all(np.abs(z_scores) < 4.0), z_scores  # 4 sigma per shell (54 shells)
    chi2_per_dof = float(np.mean(z_scores**2))
    # 54 shells; over 20 seeds chi2/dof averaged 1.02 with scatter 0.25, so this is a ~2.7 sigma band
    assert 0.5 < chi2_per_dof < 1.7, chi2_per_dof
    # total power: the power-weighted sum is dominated by the few hundred modes near the peak of
    # k^3 P(k); its seed-to-seed scatter is 1.3 % at 64^3, so allow 3 sigma
    total = float(np.sum(measured * n_modes) / np.sum(expected * n_modes))
    assert abs(total - 1.0) < 0.04


def test_sigma_of_box_modes_is_resolution_independent():
    # The 10 Mpc Gaussian kills every mode beyond k ~ 0.5 Mpc^-1, so sigma_G of the box's discrete
    # modes is the same for N = 16, 32, 64 (to the e^-60 weight of the missing high-k modes).
    sigmas = [sb.gaussian_sigma_of_box(sb.gaussian_random_field(n, seed=1), 10.0) for n in (16, 32, 64)]
    np.testing.assert_allclose(sigmas, sigmas[0], rtol=1e-10)
    assert math.isclose(sigmas[0], 0.5577, rel_tol=1e-3)


@pytest.mark.parametrize("zero_gradient", [False, True])
def test_constraint_holds_to_round_off(zero_gradient):
    n = 32
    field = sb.constrain_peak(sb.gaussian_random_field(n, seed=3), 3.0, 10.0, zero_gradient)
    target = field.info["constraint_target_z0"]
    assert math.isclose(target, 3.0 * field.info["sigma_gaussian_box_z0"], rel_tol=1e-14)
    # independent real-space check: smooth with the Gaussian, inverse FFT, read the centre cell
    k2 = sb._k_squared(n, BOX)
    smoothed_k = field.fourier * np.exp(-0.5 * k2 * 10.0**2)
    smoothed = np.fft.irfftn(smoothed_k, s=(n, n, n), axes=(0, 1, 2))
    centre = smoothed[n // 2, n // 2, n // 2]
    assert abs(centre - target) < 1e-12 * target
    # the constraint is the Gaussian-filtered maximum only if the gradient vanishes
    kx, ky, kz = sb._wavevectors(n, BOX)
    gradient = [
        np.fft.irfftn(1j * k * smoothed_k, s=(n, n, n), axes=(0, 1, 2))[n // 2, n // 2, n // 2] for k in (kx, ky, kz)
    ]
    gradient_scale = target / 10.0  # delta / R_G
    if zero_gradient:
        assert np.max(np.abs(gradient)) < 1e-12 * gradient_scale
    else:
        assert field.info["unconstrained_value_z0"] != pytest.approx(target)


def test_displacement_is_minus_gradient_inverse_of_density():
    field = sb.constrain_peak(sb.gaussian_random_field(32, seed=4))
    grid = sb.zeldovich_displacements(field)
    kx, ky, kz = sb._wavevectors(32, BOX)
    divergence_k = sum(1j * k * np.fft.rfftn(grid.displacement[a]) for a, k in enumerate((kx, ky, kz)))
    # delta = -div psi (theory.md §8.3), up to FFT round-off
    scale = np.abs(field.fourier).max()
    assert np.max(np.abs(divergence_k + field.fourier)) < 1e-10 * scale


def test_velocities_follow_displacements(ics32):
    a = ics32.scale_factor
    hubble = float(cosmology.hubble(a, 0.5))
    for positions, velocities, ids in (
        (ics32.dm_positions, ics32.dm_velocities, ics32.dm_ids),
        (ics32.gas_positions, ics32.gas_velocities, ics32.gas_ids - 32**3),
    ):
        lagrangian = 1000.0 * a * _lagrangian_offsets(ids, 32)  # physical kpc
        displacement = positions - lagrangian  # a D psi
        box_physical = 1000.0 * a * BOX  # particles at the face centres may wrap (minimum image)
        displacement -= box_physical * np.round(displacement / box_physical)
        peculiar = velocities - hubble * positions
        # growing mode in EdS: v_pec = a dD/dt psi = H(a) * (a D psi); exact up to round-off
        assert np.max(np.abs(peculiar - hubble * displacement)) < 1e-9 * np.abs(velocities).max()
    # rms comoving displacement ~0.2 Mpc at z = 63 (theory.md §8.3); long waves dominate, 40 % margin
    rms_comoving = np.sqrt(np.mean(np.sum(displacement**2, axis=1))) / (1000.0 * a)
    assert 0.12 < rms_comoving < 0.3


def test_peak_attracts_matter_inward(ics32):
    # A 3 sigma overdensity at the centre: matter within 10 Mpc (comoving) falls in.
    a = ics32.scale_factor
    hubble = float(cosmology.hubble(a, 0.5))
    r = ics32.dm_positions
    inner = np.linalg.norm(r, axis=1) < 10.0 * 1000.0 * a
    radial_peculiar = np.sum((ics32.dm_velocities[inner] - hubble * r[inner]) * r[inner], axis=1)
    assert np.mean(radial_peculiar) < 0.0


def test_sphere_count_and_mass(ics32):
    n = 32
    a = ics32.scale_factor
    # Expected count from linear theory: lattice density times (1 + a * delta_tophat(R = 32 Mpc)).
    field = sb.constrain_peak(sb.gaussian_random_field(n, seed=11))
    k = np.sqrt(sb._k_squared(n, BOX))
    px, py, pz = sb._phase_at(n, BOX, [BOX / 2] * 3)
    weights = sb._half_space_weights(n)
    delta_tophat = float(np.sum(weights * (field.fourier * cosmology.tophat_window(32.0 * k) * px * py * pz).real))
    delta_tophat /= n**3
    volume_in_cells = 4.0 / 3.0 * math.pi * (32.0 / (BOX / n)) ** 3
    expected = volume_in_cells * (1.0 + a * delta_tophat)
    # lattice points in a sphere of radius 16 spacings deviate from the volume by ~0.5 %
    assert ics32.n_dm == ics32.n_gas
    assert abs(ics32.n_dm / expected - 1.0) < 0.01
    # theory.md §8.4 masses at 128^3: 7.81e9 (DM) and 8.67e8 (gas) Msun; scale by (32/128)^3
    assert math.isclose(ics32.dm_masses[0] * (32 / 128) ** 3, 7.81e9, rel_tol=1e-3)
    assert math.isclose(ics32.gas_masses[0] * (32 / 128) ** 3, 8.67e8, rel_tol=1e-3)
    np.testing.assert_allclose(ics32.gas_masses / ics32.dm_masses, 0.1 / 0.9, rtol=1e-14)
    # total mass = mean density x physical sphere volume x (1 + delta), same 1 % tolerance
    rho = float(cosmology.background_density(63.0))
    sphere_mass = rho * 4.0 / 3.0 * math.pi * (32000.0 * a) ** 3 * (1.0 + a * delta_tophat)
    assert abs(ics32.total_mass / sphere_mass - 1.0) < 0.01
    # every particle lies inside the physical sphere of 0.5 Mpc
    assert np.linalg.norm(ics32.dm_positions, axis=1).max() < 32000.0 * a


def test_gas_and_dm_split_thermodynamics_and_metadata(ics32):
    np.testing.assert_array_equal(ics32.gas_positions, ics32.dm_positions)
    np.testing.assert_array_equal(ics32.gas_velocities, ics32.dm_velocities)
    temperature = thermo.temperature(ics32.gas_internal_energy, 0.59)
    np.testing.assert_allclose(temperature, 100.0, rtol=1e-14)
    np.testing.assert_array_equal(ics32.gas_mean_molecular_weight, 0.59)
    all_ids = np.concatenate([ics32.gas_ids, ics32.dm_ids])
    assert np.unique(all_ids).size == all_ids.size
    assert ics32.redshift == 63.0 and ics32.scale_factor == 1.0 / 64.0
    assert math.isclose(ics32.time, float(cosmology.cosmic_time(63.0)), rel_tol=1e-15)
    assert (ics32.h, ics32.Omega_m, ics32.seed, ics32.grid_size) == (0.5, 1.0, 11, 32)
    assert math.isclose(ics32.Omega_b, 0.1, rel_tol=1e-12)
    # softening: 20/10 kpc at 128^3 scaled with the spacing -> 80/40 kpc at 32^3
    np.testing.assert_array_equal(ics32.dm_softening, 80.0)
    np.testing.assert_array_equal(ics32.gas_softening, 40.0)


def test_softening_defaults_and_overrides():
    assert sb.default_softening(128) == (20.0, 10.0)
    assert sb.default_softening(256) == (10.0, 5.0)
    mixed = sb.make_santa_barbara_ics(16, seed=1, softening_dm=20.0, softening_gas=10.0)
    assert np.all(mixed.dm_softening == 20.0) and np.all(mixed.gas_softening == 10.0)


def test_seed_reproducibility():
    first = sb.make_santa_barbara_ics(16, seed=9)
    again = sb.make_santa_barbara_ics(16, seed=9)
    other = sb.make_santa_barbara_ics(16, seed=10)
    np.testing.assert_array_equal(first.dm_positions, again.dm_positions)
    assert first.n_dm != other.n_dm or not np.array_equal(first.dm_positions, other.dm_positions)


def test_block_average_grid_and_ics_agree():
    field = sb.constrain_peak(sb.gaussian_random_field(32, seed=2))
    fine = sb.zeldovich_displacements(field)
    coarse = sb.degrade_by_block_average(fine, 2)
    assert coarse.grid_size == 16
    assert math.isclose(coarse.lattice_offset_mpc, 0.5 * BOX / 32, rel_tol=1e-15)
    # the public pipeline with parent_grid_size does exactly this
    via_make = sb.make_santa_barbara_ics(16, seed=2, parent_grid_size=32, peak_height=3.0, peak_overdensity_z0=None)
    via_grid = sb.ics_from_zeldovich_grid(coarse)
    np.testing.assert_array_equal(via_make.dm_positions, via_grid.dm_positions)
    assert via_make.dm_softening[0] == 160.0  # N_eff = 16 after averaging
    # averaging particles of the fine ICs gives the same particles for blocks inside the sphere
    fine_ics = sb.ics_from_zeldovich_grid(fine)
    from_ics = sb.degrade_by_block_average(fine_ics, 2)
    common, i_ics, i_grid = np.intersect1d(from_ics.dm_ids, via_grid.dm_ids, return_indices=True)
    assert common.size > 0.8 * via_grid.n_dm  # a radius of 8 coarse cells: ~15 % of blocks straddle the edge
    np.testing.assert_allclose(from_ics.dm_positions[i_ics], via_grid.dm_positions[i_grid], rtol=0, atol=1e-9)
    np.testing.assert_allclose(from_ics.dm_velocities[i_ics], via_grid.dm_velocities[i_grid], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(from_ics.dm_masses, 8 * fine_ics.dm_masses[0], rtol=1e-14)


@pytest.mark.parametrize("bad", [15, 48, 8, 512, 32.0, "32", True])
def test_bad_grid_size_is_rejected(bad):
    with pytest.raises(ValueError, match="power of two"):
        sb.make_santa_barbara_ics(bad)


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match="sphere_radius_mpc"):
        sb.make_santa_barbara_ics(16, sphere_radius_mpc=40.0)
    with pytest.raises(ValueError, match="dm_fraction"):
        sb.make_santa_barbara_ics(16, dm_fraction=1.0)
    with pytest.raises(ValueError, match="parent_grid_size"):
        sb.make_santa_barbara_ics(32, parent_grid_size=16)
    with pytest.raises(TypeError, match="ZeldovichGrid or InitialConditions"):
        sb.degrade_by_block_average(np.zeros(8))


def test_absolute_peak_overdensity_option():
    # theory.md §8.1 quotes delta_G = 1.31 at z = 0 for "3 sigma" with the continuous-integral sigma (0.436)
    field = sb.constrain_peak(sb.gaussian_random_field(16, seed=8), peak_overdensity_z0=1.31)
    value, _ = sb.smoothed_overdensity(field, 10.0)
    assert abs(value - 1.31) < 1e-12
    assert math.isclose(field.info["peak_height"], 1.31 / field.info["sigma_gaussian_box_z0"], rel_tol=1e-14)
    ics = sb.make_santa_barbara_ics(16, seed=8, peak_height=None, peak_overdensity_z0=1.31)
    assert ics.parameters["constraint_target_z0"] == 1.31
