"""Potentials, lowest-energy centre, R200/M200 of NFW haloes, density-weighted centre."""

import math

import numpy as np
import pytest
from analysis_testdata import nfw_snapshot

from disph.analysis import AnalysisWarning, find_cluster
from disph.analysis.potential import (
    direct_potential,
    lowest_energy_particle,
    potential_from_sources,
    tree_potential,
    unbind,
)
from disph.analysis.synthetic import make_snapshot, sample_plummer
from disph.units import ASTRO_UNITS

G = ASTRO_UNITS.gravitational_constant


def _clustered(n, rng):
    # Hernquist-like cusp with a dense offset subclump: a hard case for tree errors
    u = rng.random(n)
    r = 200.0 * np.sqrt(u) / (1.0 - np.sqrt(u) + 1e-3)
    v = rng.normal(size=(n, 3))
    pos = np.minimum(r, 2e4)[:, None] * v / np.linalg.norm(v, axis=1)[:, None]
    pos[: n // 10] = rng.normal(scale=20.0, size=(n // 10, 3)) + 800.0
    return pos


def test_tree_potential_matches_direct_sum():
    # theory.md §6.2 expects ~1e-3 (median) for monopole BH; the simulation's quadrupole tree at
    # theta = 0.5 must stay below 5e-4 median and 3e-3 worst case on a clustered set with two softenings.
    rng = np.random.default_rng(11)
    n = 6000
    pos = _clustered(n, rng)
    mass = rng.uniform(1e8, 1e9, n)
    eps2 = np.where(rng.random(n) < 0.5, 10.0**2, 20.0**2)
    phi_tree = tree_potential(pos, mass, eps2, theta=0.5)
    phi_direct = direct_potential(pos, mass, eps2)
    error = np.abs(phi_tree / phi_direct - 1.0)
    assert np.median(error) < 5e-4 and error.max() < 3e-3


def test_potential_of_a_separate_source_set_matches_direct_sums():
    # the potential of removed members, used to update potentials during unbinding (targets massless in
    # the tree); at theta = 0.7 a monopole tree has errors ~1e-3 typical, <1e-2 worst (theory.md §6.2 table)
    rng = np.random.default_rng(14)
    sources = _clustered(5000, rng)
    targets = rng.normal(scale=500.0, size=(3000, 3))
    mass = rng.uniform(1e8, 1e9, 5000)
    phi = potential_from_sources(sources, mass, 100.0, targets, 400.0, theta=0.7)
    exact = np.array([-G * np.sum(mass / np.sqrt(((sources - t) ** 2).sum(axis=1) + 500.0)) for t in targets])
    error = np.abs(phi / exact - 1.0)
    assert np.median(error) < 1e-3 and error.max() < 1e-2


def test_direct_potential_of_two_particles_is_symmetrised_plummer():
    # phi_1 = -G m_2 / sqrt(r^2 + eps_1^2 + eps_2^2) (theory.md §6.1): no factor 1/2, no self term
    pos = np.array([[0.0, 0.0, 0.0], [30.0, 40.0, 0.0]])
    phi = direct_potential(pos, np.array([2e10, 3e10]), np.array([10.0**2, 20.0**2]))
    expected = -G / math.sqrt(50.0**2 + 10.0**2 + 20.0**2)
    assert phi == pytest.approx([expected * 3e10, expected * 2e10], rel=1e-12)


def test_lowest_energy_particle_agrees_with_brute_force():
    # The tree search with exact refinement must return the exact argmin of 1/2 v^2 + phi (direct sums over all pairs).
    rng = np.random.default_rng(12)
    n = 12000
    pos = _clustered(n, rng)
    vel = rng.normal(scale=150.0, size=(n, 3))
    mass = np.full(n, 1e9)
    eps2 = np.full(n, 15.0**2)
    index, energy, _ = lowest_energy_particle(pos, vel, mass, eps2)
    brute = 0.5 * (vel**2).sum(axis=1) + direct_potential(pos, mass, eps2)
    assert index == int(np.argmin(brute))
    assert energy == pytest.approx(brute.min(), rel=1e-10)


def test_unbinding_keeps_an_equilibrium_plummer_sphere_and_dissolves_a_hot_one():
    rng = np.random.default_rng(13)
    mass, scale, n = 1e12, 20.0, 1500
    pos, vel = sample_plummer(n, mass, scale, rng, r_max=10 * scale)
    m = np.full(n, mass / n)
    eps2 = np.full(n, 1.0)
    # Distribution-function velocities are bound in the full potential; truncation at 10 a removes
    # 1.5% of the mass, so only a few per cent of the members (near E = 0) may become unbound.
    bound = unbind(pos, vel, m, eps2, min_count=64)
    assert bound.mean() > 0.95
    # Three times the escape speed: nothing survives the 10 %-per-pass removal
    hot = unbind(pos, 3.0 * vel + rng.normal(scale=3 * math.sqrt(G * mass / scale), size=(n, 3)), m, eps2,
                 min_count=64)
    assert hot.sum() < 64
    # The tree path (above direct_limit) agrees with the direct path
    bound_tree = unbind(pos, vel, m, eps2, min_count=64, direct_limit=500)
    assert abs(int(bound_tree.sum()) - int(bound.sum())) <= 3


@pytest.mark.parametrize("redshift", [0.0, 0.5])
def test_r200_and_m200_of_a_sampled_nfw_halo(redshift):
    # Analytic: M200 = 200 rho_bg(z) 4/3 pi R200^3 with rho_bg = 69.38 (1+z)^3 Msun/kpc^3.
    # 2 x 20000 particles, ~56% inside R200: Poisson error on M200 ~0.6%, on R200 a third of that,
    # so 2 % (R200) and 3 % (M200) are several sigma.
    snap, r200, m200 = nfw_snapshot(20000, m200=1.0e15, redshift=redshift, seed=21)
    info = find_cluster(snap)
    assert info.r200 == pytest.approx(r200, rel=0.02)
    assert info.m200 == pytest.approx(m200, rel=0.03)
    assert info.gas_fraction == pytest.approx(0.1, abs=0.005)
    # The lowest-energy particle sits in the cusp: within 2 % of R200 from the true centre
    assert np.linalg.norm(info.centre_min_energy) < 0.02 * r200


def test_centre_uses_snapshot_potentials_when_present():
    # With potentials in the file, the centre is exactly the argmin of 1/2 v^2 + phi given.
    snap, _, _ = nfw_snapshot(3000, seed=22)
    rng = np.random.default_rng(0)
    phi_gas = -1e6 * rng.random(snap.gas.count)
    phi_dm = -1e6 * rng.random(snap.dm.count)
    phi_dm[17] = -1e9
    gas = dict(positions=snap.gas.positions, velocities=snap.gas.velocities, masses=snap.gas.masses,
               internal_energy=snap.gas.internal_energy, potential=phi_gas)
    dm = dict(positions=snap.dm.positions, velocities=snap.dm.velocities, masses=snap.dm.masses, potential=phi_dm)
    info = find_cluster(make_snapshot(gas, dm))
    assert info.centre_species == "dm" and info.centre_index == 17


def test_density_weighted_centre_of_an_offset_gas_clump():
    # DM halo at the origin, gas in a Plummer sphere centred at x0: the Eq.-6 centre (SSPH densities,
    # 128 neighbours) of a symmetric clump is x0; sampling noise is ~a / sqrt(N) ~ 1 kpc, tolerance 0.05 a.
    rng = np.random.default_rng(23)
    snap, _, _ = nfw_snapshot(15000, seed=23, with_gas=False)
    x0 = np.array([150.0, -80.0, 60.0])
    a = 100.0
    pos, vel = sample_plummer(15000, 1e14, a, rng, r_max=8 * a, velocity_scale=0.0)
    gas = dict(positions=pos + x0, velocities=vel, masses=np.full(15000, 1e14 / 15000),
               internal_energy=np.full(15000, 1e5))
    dm = dict(positions=snap.dm.positions, velocities=snap.dm.velocities, masses=snap.dm.masses)
    info = find_cluster(make_snapshot(gas, dm))
    assert np.linalg.norm(info.density_weighted_centre - x0) < 0.05 * a
    assert np.linalg.norm(info.profile_centre - x0) < 0.05 * a


@pytest.mark.filterwarnings("ignore:snapshot .* has no gas")
def test_r200_undefined_gives_nan_with_warning():
    rng = np.random.default_rng(24)
    n = 4000
    # a uniform sphere at 20x the background: never reaches 200x
    radius = (3 * 1e15 / (4 * math.pi * 20 * 69.38)) ** (1 / 3)
    v = rng.normal(size=(n, 3))
    pos = radius * rng.random(n)[:, None] ** (1 / 3) * v / np.linalg.norm(v, axis=1)[:, None]
    dm = dict(positions=pos, velocities=np.zeros((n, 3)), masses=np.full(n, 1e15 / n))
    with pytest.warns(AnalysisWarning, match="never reaches"):
        info = find_cluster(make_snapshot(None, dm))
    assert math.isnan(info.r200) and math.isnan(info.m200)
    # everything packed in 10 kpc: denser than 200x out to the last particle
    dm["positions"] = pos * (10.0 / radius)
    with pytest.warns(AnalysisWarning, match="outermost"):
        info = find_cluster(make_snapshot(None, dm))
    assert math.isnan(info.r200)


def test_shrinking_sphere_centre_finds_the_heavier_of_two_clumps():
    from disph.analysis.halo import shrinking_sphere_centre

    rng = np.random.default_rng(7)
    heavy = rng.normal(0.0, 50.0, (3000, 3)) + [400.0, 0.0, 0.0]  # kpc
    light = rng.normal(0.0, 50.0, (1000, 3)) + [-400.0, 0.0, 0.0]
    background = rng.uniform(-3000.0, 3000.0, (2000, 3))
    x = np.vstack([heavy, light, background])
    centre = shrinking_sphere_centre(x, np.ones(len(x)))
    # the last sphere holds ~200 points of the clump (sd 50 kpc): their mean is within a few kpc
    # of its centre; the background and the light clump pull only the first, large spheres
    assert np.linalg.norm(centre - [400.0, 0.0, 0.0]) < 10.0
    # equal masses at the light clump's particles weighed 4x: it becomes the heavier one
    weights = np.r_[np.ones(3000), 4.0 * np.ones(1000), np.ones(2000)]
    assert np.linalg.norm(shrinking_sphere_centre(x, weights) - [-400.0, 0.0, 0.0]) < 10.0
