"""Maps: mass conservation of projections, slice densities of a uniform slab, masks, bad input."""

import math

import numpy as np
import pytest

from disph.analysis import AnalysisWarning, make_maps
from disph.analysis.maps import projected_kernel_table
from disph.analysis.synthetic import make_snapshot
from disph.thermo import temperature

SPACING = 20.0  # kpc
PARTICLE_MASS = 8.0e6  # Msun -> rho = 1e3 Msun/kpc^3
RHO = PARTICLE_MASS / SPACING**3


def _slab(half_width=500.0, half_thickness=150.0, jitter=0.0, seed=0):
    """Uniform lattice slab |x|, |y| < half_width, |z| < half_thickness at u = 1e6 (km/s)^2."""
    gx = np.arange(-half_width + SPACING / 2, half_width, SPACING)
    gz = np.arange(-half_thickness + SPACING / 2, half_thickness, SPACING)
    pos = np.stack(np.meshgrid(gx, gx, gz, indexing="ij"), axis=-1).reshape(-1, 3)
    pos = pos + np.random.default_rng(seed).uniform(-jitter, jitter, pos.shape)
    n = len(pos)
    gas = dict(positions=pos, velocities=np.zeros((n, 3)), masses=np.full(n, PARTICLE_MASS),
               internal_energy=np.full(n, 1.0e6))
    return make_snapshot(gas, None)


def test_projected_kernel_is_normalised():
    # integral of F(b) 2 pi b db over the unit disc is 1 for any kernel normalised in 3D
    f = projected_kernel_table()
    b = np.linspace(0.0, 1.0, f.size)
    assert np.trapezoid(f * 2 * math.pi * b, b) == pytest.approx(1.0, abs=1e-5)


def test_projection_of_a_whole_slab_conserves_mass_exactly():
    # The map (radius 900 kpc) covers every kernel footprint: each particle's weights are
    # normalised over its footprint, so the total equals the slab mass to round-off.
    snap = _slab(jitter=3.0)
    maps = make_maps(snap, np.zeros(3), 900.0, pixel_size=30.0, kinds=("projection",), mask_outside=False)
    total = np.nansum(maps.images[("projection", "density")]) * maps.pixel_size**2
    assert total == pytest.approx(snap.gas.masses.sum(), rel=1e-10)


def test_interior_surface_density_and_slice_density_of_a_uniform_slab():
    # Inside the slab (map radius 300 kpc < 500 - H), Sigma = rho * 2 * 150 kpc and the mass in the
    # map is Sigma * (2 R)^2 within 1 % (the requirement); the slice density is rho within 1 %.
    snap = _slab()
    maps = make_maps(snap, np.zeros(3), 300.0, pixel_size=60.0, mask_outside=False)
    sigma = maps.images[("projection", "density")]
    mass_in_map = sigma.sum() * maps.pixel_size**2
    assert mass_in_map == pytest.approx(RHO * 300.0 * 600.0**2, rel=0.01)
    assert np.all(np.abs(sigma / (RHO * 300.0) - 1.0) < 0.03)
    assert np.mean(maps.images[("slice", "density")]) == pytest.approx(RHO, rel=0.01)
    # uniform temperature: kernel-weighted means are exact
    t = float(temperature(1.0e6))
    np.testing.assert_allclose(maps.images[("slice", "temperature")], t, rtol=1e-10)
    np.testing.assert_allclose(maps.images[("projection", "temperature")], t, rtol=1e-10)
    # pressure of the slice: (gamma - 1) rho u
    assert np.mean(maps.images[("slice", "pressure")]) == pytest.approx(2.0 / 3.0 * RHO * 1e6, rel=0.01)


def test_pixels_outside_radius_are_masked_and_grid_spans_the_circle():
    snap = _slab()
    maps = make_maps(snap, np.zeros(3), 300.0, pixel_size=60.0, kinds=("slice",), quantities=("density",))
    image = maps.images[("slice", "density")]
    assert image.shape == (10, 10) and maps.pixel_size == pytest.approx(60.0)
    assert np.isnan(image[0, 0]) and np.isfinite(image[5, 5])
    assert maps.extent == (-300.0, 300.0, -300.0, 300.0)


def test_maps_without_gas_or_radius_are_nan_with_warning():
    dm = dict(positions=np.random.default_rng(1).normal(size=(50, 3)), velocities=np.zeros((50, 3)),
              masses=np.ones(50))
    with pytest.warns(AnalysisWarning, match="no gas"):
        maps = make_maps(make_snapshot(None, dm), np.zeros(3), 100.0)
    assert all(np.all(np.isnan(v)) for v in maps.images.values())
    with pytest.warns(AnalysisWarning, match="undefined"):
        maps = make_maps(_slab(), np.zeros(3), math.nan)
    assert all(np.all(np.isnan(v)) for v in maps.images.values())
