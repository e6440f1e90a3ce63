"""One cluster at every resolution: nested white noise, the peak constraint, one set of defaults, mixed runs."""

import dataclasses
import inspect
import math

import numpy as np
import pytest

from disph.ics import santa_barbara as sb

BOX = 64.0


def _smoothed_on_fine_grid(fourier: np.ndarray, n: int, radius_mpc: float, m: int) -> np.ndarray:
    """Real-space field (rfftn coefficients of an n^3 lattice) smoothed with a Gaussian, on an m^3 lattice (m >= n).

    Zero-padding the Fourier coefficients evaluates the same band-limited field at the finer points.
    """
    smoothed = fourier * np.exp(-0.5 * sb._k_squared(n, BOX) * radius_mpc**2)
    padded = np.zeros(fourier.shape[:-3] + (m, m, m // 2 + 1), dtype=complex)
    half = n // 2
    rows = np.r_[0:half, m - half:m]
    source = np.r_[0:half, n - half:n]
    padded[..., rows[:, None, None], rows[None, :, None], np.arange(half + 1)[None, None, :]] = smoothed[
        ..., source[:, None, None], source[None, :, None], np.arange(half + 1)[None, None, :]
    ]
    return np.fft.irfftn(padded, s=(m, m, m), axes=(-3, -2, -1)) * (m / n) ** 3


def _field_from_displacement(grid: sb.ZeldovichGrid) -> np.ndarray:
    """rfftn of delta = -div psi, measured from the generated displacement lattice (not the DensityField)."""
    n = grid.grid_size
    kx, ky, kz = sb._wavevectors(n, grid.box_mpc)
    return -sum(1j * k * np.fft.rfftn(grid.displacement[a]) for a, k in enumerate((kx, ky, kz)))


def _default_grid(n: int, seed: int = sb.SB_DEFAULTS.seed, **constraint) -> sb.ZeldovichGrid:
    d = sb.SB_DEFAULTS
    field = sb.gaussian_random_field(n, d.box_comoving_mpc, seed, d.sigma8, d.gamma_shape, d.h, d.spectral_index)
    options = {"peak_height": d.peak_height, "zero_gradient": d.zero_gradient,
               "peak_overdensity_z0": d.peak_overdensity_z0, "mean_curvature": d.mean_curvature}
    options.update(constraint)
    field = sb.constrain_peak(field, smoothing_radius_mpc=d.smoothing_radius_mpc, **options)
    return sb.zeldovich_displacements(field)


# ---------------------------------------------------------------------------------------------------
# 1. Nested ICs
# ---------------------------------------------------------------------------------------------------


def test_mode_white_noise_is_a_function_of_the_wavevector_only():
    n = np.arange(-7, 8)
    w = sb.mode_white_noise(5, n[:, None, None], n[None, :, None], n[None, None, :])
    # Hermitian: w(-n) = conj w(n), so the real-space field is real
    mirrored, conjugate = w[::-1, ::-1, ::-1].copy(), np.conj(w)
    mirrored[7, 7, 7] = conjugate[7, 7, 7]  # n = 0 is arbitrary (always zeroed)
    np.testing.assert_array_equal(mirrored, conjugate)
    # the same wavevector drawn alone, or inside another array, has the same value
    assert sb.mode_white_noise(5, 3, -2, 1) == w[10, 5, 8]
    assert sb.mode_white_noise(6, 3, -2, 1) != w[10, 5, 8]
    # unit complex Gaussian: <|w|^2> = 1 with |w|^2 exponential (sd 1); 3375 modes -> sd of the mean 0.017
    assert abs(np.mean(np.abs(w) ** 2) - 1.0) < 0.07
    assert abs(np.mean(w.real**2) - 0.5) < 0.05 and abs(np.mean(w.real * w.imag)) < 0.04


def test_coarse_field_is_the_fine_field_truncated():
    coarse = sb.gaussian_random_field(16, seed=3)
    fine = sb.gaussian_random_field(32, seed=3)
    # physics-normalised delta_k = F / N^3 of every mode the 16^3 grid carries is the 32^3 grid's
    keep = np.r_[1:8, 9:16]  # drop k = 0 and the 16^3 Nyquist plane (index 8), zero there
    fine_index = np.r_[1:8, 25:32]
    a = coarse.fourier[np.ix_(keep, keep, np.arange(8))] / 16**3
    b = fine.fourier[np.ix_(fine_index, fine_index, np.arange(8))] / 32**3
    np.testing.assert_allclose(a, b, rtol=1e-13, atol=0)


def test_32_and_64_cubed_are_the_same_cluster():
    """At 2 x 32^3 and 2 x 64^3 (same seed) the 10 Mpc-smoothed overdensity at the peak
    and the 4 Mpc-smoothed displacement field agree to < 1 %."""
    grids = {n: _default_grid(n) for n in (32, 64)}
    # 10 Mpc-smoothed overdensity measured from each lattice's displacements, at the peak (box centre)
    # and on the whole coarse lattice
    density = {n: _smoothed_on_fine_grid(_field_from_displacement(g), n, 10.0, 64) for n, g in grids.items()}
    peak = {n: d[32, 32, 32] for n, d in density.items()}
    assert abs(peak[32] / peak[64] - 1.0) < 0.01, peak
    assert abs(peak[64] - sb.SB_DEFAULTS.peak_overdensity_z0) < 1e-6
    assert np.max(np.abs(density[32] - density[64])) < 0.01 * np.max(np.abs(density[64]))
    # displacements smoothed on 4 Mpc, compared at the 32^3 lattice points (every second 64^3 point)
    smoothed = {}
    for n, g in grids.items():
        psi_k = np.stack([np.fft.rfftn(g.displacement[a]) for a in range(3)])
        smoothed[n] = _smoothed_on_fine_grid(psi_k, n, 4.0, n)
    coarse, fine = smoothed[32], smoothed[64][:, ::2, ::2, ::2]
    scale = np.sqrt(np.mean(fine**2))
    assert np.max(np.abs(coarse - fine)) < 0.01 * scale
    # the difference is the modes the 32^3 grid cannot carry, x exp(-(k R)^2/2) < e^-19 at R = 4 Mpc
    assert np.max(np.abs(coarse - fine)) < 1e-6 * scale
    # the unsmoothed displacements differ by the small-scale modes only: a few per cent of the rms
    raw = np.abs(grids[32].displacement - grids[64].displacement[:, ::2, ::2, ::2])
    assert 1e-3 * scale < np.sqrt(np.mean(raw**2)) < 0.5 * scale


def test_particles_of_two_resolutions_trace_the_same_displacements():
    coarse = sb.make_santa_barbara_ics(16)
    fine = sb.make_santa_barbara_ics(32)
    # the 16^3 lattice point (i, j, k) is the 32^3 point (2i, 2j, 2k); IDs encode the lattice cell
    index = coarse.dm_ids - 1
    i, j, k = index // 256, (index // 16) % 16, index % 16
    fine_id = 1 + ((2 * i) * 32 + 2 * j) * 32 + 2 * k
    common, ic, jf = np.intersect1d(fine_id, fine.dm_ids, return_indices=True)
    assert common.size > 0.95 * coarse.n_dm
    offset = coarse.dm_positions[ic] - fine.dm_positions[jf]
    spacing = 1000.0 * BOX / 16 / 64.0  # physical kpc at z = 63
    # the same large-scale displacement; only the modes 16^3 cannot carry differ (rms a few % of a cell)
    assert np.sqrt(np.mean(offset**2)) < 0.05 * spacing


# ---------------------------------------------------------------------------------------------------
# 2. The peak
# ---------------------------------------------------------------------------------------------------


def test_default_peak_is_2_35_sigma_of_the_box_not_3_sigma():
    sigma = sb.box_sigma_gaussian()
    assert math.isclose(sigma, 0.5577, rel_tol=1e-3)
    assert math.isclose(sb.SB_DEFAULTS.peak_overdensity_z0 / sigma, 2.35, abs_tol=0.005)
    assert "2.35 sigma_G" in sb.describe_peak()
    assert "3.00 sigma_G" in sb.describe_peak(None, 3.0)
    true_3_sigma = sb.make_santa_barbara_ics(16, peak_height=3.0, peak_overdensity_z0=None)
    assert math.isclose(true_3_sigma.parameters["constraint_target_z0"], 3.0 * sigma, rel_tol=1e-12)
    with pytest.raises(ValueError, match="peak_height"):
        sb.make_santa_barbara_ics(16, peak_height=3.0)  # together with the default peak_overdensity_z0


@pytest.mark.parametrize("n", [16, 32])
def test_centre_is_the_requested_maximum_of_the_smoothed_field(n):
    grid = _default_grid(n)
    field_k = _field_from_displacement(grid)
    m = 64  # evaluation lattice of 1 Mpc
    smoothed = _smoothed_on_fine_grid(field_k, n, 10.0, m)
    centre = smoothed[m // 2, m // 2, m // 2]
    assert abs(centre - 1.31) < 1e-9
    x = np.arange(m) * BOX / m - BOX / 2
    r = np.sqrt(x[:, None, None] ** 2 + x[None, :, None] ** 2 + x[None, None, :] ** 2)
    # the default seed: no point within 20 Mpc is higher (a real maximum, not a saddle)
    assert np.max(smoothed[r <= 20.0]) <= centre + 1e-12
    # zero gradient at the centre (exact Fourier sum), and the field falls off along every axis
    measured = sb.DensityField(n, BOX, field_k, 0, 0.9, 0.5, 0.5, 1.0)
    value, gradient = sb.smoothed_overdensity(measured, 10.0)
    assert abs(value - 1.31) < 1e-9 and np.max(np.abs(gradient)) < 1e-10 * 1.31 / 10.0
    c = m // 2
    for axis in range(3):
        plus = [c, c, c]
        minus = [c, c, c]
        plus[axis] += 1
        minus[axis] -= 1
        assert smoothed[tuple(plus)] < centre and smoothed[tuple(minus)] < centre


def _nearest_higher_point(seed: int, **constraint) -> float:
    """Distance [Mpc] from the centre of the nearest point of the 10 Mpc-smoothed field higher than the centre."""
    grid = _default_grid(16, seed, **constraint)
    m = 32
    smoothed = _smoothed_on_fine_grid(_field_from_displacement(grid), 16, 10.0, m)
    centre = smoothed[m // 2, m // 2, m // 2]
    x = np.arange(m) * BOX / m - BOX / 2
    r = np.sqrt(x[:, None, None] ** 2 + x[None, :, None] ** 2 + x[None, None, :] ** 2)
    higher = smoothed > centre + 1e-9
    return float(r[higher].min()) if higher.any() else math.inf


def test_zero_gradient_alone_leaves_saddles_the_curvature_constraint_makes_maxima():
    """What holds for every realisation: with value + gradient only, the centre is a stationary point
    that is often a saddle (a higher point 2 Mpc away); with the mean curvature too it is a maximum
    of its neighbourhood.  A higher point far out remains legitimate: at 2.35 sigma, seed 12 of
    0-59 has one 17 Mpc away (1.7 R_G, where the constraint's correlation has fallen to 0.5)."""
    seeds = range(24)
    gradient_only = [_nearest_higher_point(s, mean_curvature=False) for s in seeds]
    assert sum(r < 5.0 for r in gradient_only) >= 3, gradient_only  # measured: seeds 11, 14, 21
    full = [_nearest_higher_point(s) for s in seeds]
    assert min(full) > 15.0, full
    assert sum(r <= 20.0 for r in full) <= 1, full  # all but seed 12 are the maximum within 20 Mpc


# ---------------------------------------------------------------------------------------------------
# 4. One source of defaults; 3. mixed resolutions
# ---------------------------------------------------------------------------------------------------


def test_main_job_cli_and_python_api_share_the_defaults(monkeypatch, tmp_path):
    from disph import cli, cosmological_run
    from disph.io.snapshot import read_initial_conditions

    d = sb.SB_DEFAULTS
    # Python API
    signature = inspect.signature(sb.make_santa_barbara_ics).parameters
    for name in ("grid_size", "seed", "z_start", "box_comoving_mpc", "sphere_radius_mpc", "h", "sigma8",
                 "gamma_shape", "peak_overdensity_z0", "peak_height", "zero_gradient", "mean_curvature",
                 "smoothing_radius_mpc", "dm_fraction", "initial_temperature", "mean_molecular_weight"):
        assert signature[name].default == getattr(d, name), name
    # main job
    config = cosmological_run.SantaBarbaraConfig()
    for name in ("grid_size", "seed", "z_start", "peak_overdensity_z0", "peak_height"):
        assert getattr(config, name) == getattr(d, name), name
    captured = {}

    def capture(**kwargs):
        captured.update(kwargs)
        raise RuntimeError("captured")

    monkeypatch.setattr(cosmological_run, "make_santa_barbara_ics", capture)
    with pytest.raises(RuntimeError, match="captured"):
        cosmological_run.build_simulation(config)
    monkeypatch.undo()
    main_job = sb.make_santa_barbara_ics(**captured)
    # `disph ics santa-barbara` with no options writes the main job's ICs
    path = tmp_path / "sb.hdf5"
    assert cli.main(["ics", "santa-barbara", "-o", str(path)]) == 0
    written = read_initial_conditions(path)
    api = sb.make_santa_barbara_ics()
    for ics in (written, main_job):
        assert ics.grid_size == api.grid_size and ics.seed == api.seed
        np.testing.assert_allclose(ics.dm_positions, api.dm_positions, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(ics.gas_velocities, api.gas_velocities, rtol=1e-12, atol=1e-9)


def test_mixed_resolution_from_the_main_job(tmp_path):
    from disph import cli, cosmological_run

    parser = cli._build_parser()
    args = parser.parse_args(["santa-barbara", "--grid-size", "32", "--softening-grid-size", "16",
                              "--schemes", "disph", "--output", str(tmp_path)])
    (config,) = cli._santa_barbara_configs(args)
    assert config.grid_size == 32 and config.softening_grid_size == 16
    assert config.label == "disph_eps16"

    class Particles:
        def __init__(self):
            self.softening = np.zeros(4)

    class FakeSimulation:
        gas, dm = Particles(), Particles()

    # high mass / low spatial resolution: 32^3 particles, the 16^3 set's softenings (physical below z = 3)
    cosmological_run.apply_softening(FakeSimulation, config, 0.0)
    assert sb.default_softening(16) == (160.0, 80.0)
    assert np.all(FakeSimulation.dm.softening == 160.0)
    assert np.all(FakeSimulation.gas.softening == 80.0)
    reverse = dataclasses.replace(config, grid_size=16, softening_grid_size=32)
    cosmological_run.apply_softening(FakeSimulation, reverse, 0.0)
    assert np.all(FakeSimulation.dm.softening == 80.0) and np.all(FakeSimulation.gas.softening == 40.0)
    with pytest.raises(ValueError, match="softening_grid_size"):
        cosmological_run.SantaBarbaraConfig(softening_grid_size=24)


def test_softening_schedule_of_the_santa_barbara_run():
    """Held choice: softenings fixed in comoving units above z = 3 and in physical units below, at the
    seed's Table 1 values scaled to the lattice (20/10 kpc at 128^3, so 160/80 kpc at 16^3)."""
    from disph import cosmological_run

    class Particles:
        def __init__(self):
            self.softening = np.zeros(3)

    class FakeSimulation:
        gas, dm = Particles(), Particles()

    config = cosmological_run.SantaBarbaraConfig()
    assert config.softening_physical_below_z == 3.0
    expected = {63.0: (10.0, 5.0), 3.0: (160.0, 80.0), 0.0: (160.0, 80.0), 7.0: (80.0, 40.0)}
    for z, (eps_dm, eps_gas) in expected.items():
        cosmological_run.apply_softening(FakeSimulation, config, z)
        np.testing.assert_allclose(FakeSimulation.dm.softening, eps_dm, rtol=1e-14)
        np.testing.assert_allclose(FakeSimulation.gas.softening, eps_gas, rtol=1e-14)
    at_128 = dataclasses.replace(config, grid_size=128)
    cosmological_run.apply_softening(FakeSimulation, at_128, 0.0)
    assert FakeSimulation.dm.softening[0] == 20.0 and FakeSimulation.gas.softening[0] == 10.0
