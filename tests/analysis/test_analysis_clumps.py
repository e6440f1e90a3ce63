"""Clump finder (seed Appendix D): bound Plummer clumps found with their masses, a hot one dropped."""

import math

import numpy as np
import pytest

from disph.analysis import (
    AnalysisWarning,
    cumulative_mass_function,
    find_clumps,
    stack_gas_mass_distance,
    substructure_mass_functions,
    track_clump,
)
from disph.analysis.sph import gas_density
from disph.analysis.synthetic import G, make_snapshot, random_directions, sample_plummer
from disph.constants import KPC3_PER_MPC3
from disph.thermo import temperature

M_DM, M_GAS = 9.0e9, 1.0e9
BACKGROUND_RADIUS = 600.0
BACKGROUND_SIGMA = 3000.0
# (centre kpc, pairs of particles, Plummer scale kpc, bulk velocity km/s); truncated at 3 scale radii
CLUMPS = [((350.0, 0.0, 0.0), 1500, 30.0, (30.0, 0.0, 0.0)),
          ((-250.0, 250.0, 0.0), 800, 25.0, (0.0, -20.0, 10.0)),
          ((0.0, -250.0, 200.0), 500, 20.0, (-10.0, 10.0, 0.0))]
HOT = ((-200.0, -200.0, -200.0), 1000, 25.0)


def _entropy_u(s, rho):
    return np.exp(s) * (rho * KPC3_PER_MPC3) ** (2.0 / 3.0) / float(temperature(1.0))


def _scene(background_sigma=BACKGROUND_SIGMA, seed=41, with_clumps=True):
    """Smooth background sphere (1e14 Msun, 2 x 10^4 particles) + Plummer clumps + one hot clump, as arrays.

    Clumps: central densities ~1e8 Msun/kpc^3, truncated at 3 a where they are still 4x denser than
    the background (1.1e5), so each is a separate density peak.  The background is hot (3D dispersion
    3000 km/s, twice its escape speed of 1470 km/s) as in a cluster, where the host's dispersion exceeds
    the clumps' escape speeds at the ~H = 140 kpc reach of the 128-neighbour smoothing; the expected
    background contamination of a clump's bound set is ~2 %.
    """
    rng = np.random.default_rng(seed)
    n_bg = 10000
    out = {"dm": [], "gas": []}
    for species in ("dm", "gas"):
        r = BACKGROUND_RADIUS * rng.random(n_bg) ** (1 / 3)
        pos = r[:, None] * random_directions(n_bg, rng)
        vel = rng.normal(scale=background_sigma / math.sqrt(3), size=(n_bg, 3))
        out[species].append((pos, vel, np.full(n_bg, -2.0)))
        if not with_clumps:
            continue
        for centre, pairs, scale, bulk in CLUMPS:
            # DF velocities (x0.8 for DM, x0.3 for cold gas): every member bound in the truncated potential
            pos, vel = sample_plummer(pairs, pairs * (M_DM + M_GAS), scale, rng, r_max=3 * scale,
                                      velocity_scale=0.8 if species == "dm" else 0.3)
            out[species].append((pos + centre, vel + bulk, np.full(pairs, -7.0)))
        centre, pairs, scale = HOT
        pos, _ = sample_plummer(pairs, pairs * (M_DM + M_GAS), scale, rng, r_max=3 * scale, velocity_scale=0.0)
        v_esc = math.sqrt(2 * G * pairs * (M_DM + M_GAS) / scale)
        vel = rng.normal(scale=3 * v_esc / math.sqrt(3), size=(pairs, 3))  # 3x the central escape speed
        out[species].append((pos + centre, vel, np.full(pairs, -1.0)))
    arrays = {}
    for species, mass in (("dm", M_DM), ("gas", M_GAS)):
        pos = np.concatenate([p for p, _, _ in out[species]])
        vel = np.concatenate([v for _, v, _ in out[species]])
        s = np.concatenate([e for _, _, e in out[species]])
        arrays[species] = dict(positions=pos, velocities=vel, masses=np.full(len(pos), mass),
                               particle_ids=np.arange(len(pos)) + (0 if species == "gas" else 10**6))
        if species == "gas":
            arrays[species]["internal_energy"] = np.ones(len(pos))
            entropy_target = s
    # u from the SSPH densities (128 neighbours) so that every gas particle has the prescribed entropy
    rho = gas_density(make_snapshot(arrays["gas"], None))
    arrays["gas"].update(density=rho, internal_energy=_entropy_u(entropy_target, rho))
    return arrays


@pytest.fixture(scope="module")
def scene():
    arrays = _scene()
    snap = make_snapshot(arrays["gas"], arrays["dm"])
    return arrays, snap, find_clumps(snap, np.zeros(3), 1.2 * BACKGROUND_RADIUS)


def test_finder_returns_bound_plummer_clumps_with_their_masses_and_drops_the_hot_one(scene):
    """Seed Appendix D: local particles and densities of one species, so each Plummer clump is found
    twice, as a dark-matter clump and as a gas clump held by its own gravity (cold: 0.3 x the DF speeds)."""
    arrays, _, catalogue = scene
    sub = catalogue.substructure()
    assert not np.any(catalogue.is_host)  # the hot background is unbound: no host
    assert len(sub) == 2 * len(CLUMPS)
    single_species = (catalogue.n_gas == 0) | (catalogue.n_gas == catalogue.n_particles)
    assert np.all(single_species)
    first_id = 10000  # background ids come first, then the clumps in order
    for centre, pairs, scale, _ in CLUMPS:
        members = slice(first_id, first_id + pairs)
        first_id += pairs
        for gas, mass, species in ((False, M_DM, "dm"), (True, M_GAS, "gas")):
            of_species = sub[(catalogue.n_gas[sub] > 0) == gas]
            d = np.linalg.norm(catalogue.position[of_species] - centre, axis=1)
            k = of_species[np.argmin(d)]
            assert d.min() < 0.5 * scale
            # true mass = all sampled particles of the clump; the bound set adds ~2 % of background
            # inside it and may lose a few marginal members: 10 % (the requirement)
            assert catalogue.mass[k] == pytest.approx(pairs * mass, rel=0.10)
            assert catalogue.gas_mass[k] == (catalogue.mass[k] if gas else 0.0)
            # mean velocity of the clump's own particles; ~2 % of hot background members (3000 km/s)
            # shift it by ~10 km/s, far below the clump's internal dispersion (~600 km/s)
            v_true = arrays[species]["velocities"][members].mean(axis=0)
            np.testing.assert_allclose(catalogue.velocity[k], v_true, atol=30.0)
            assert catalogue.distance[k] == pytest.approx(np.linalg.norm(centre), abs=0.5 * scale)
    hot_distance = np.linalg.norm(catalogue.position[sub] - HOT[0], axis=1)
    assert np.all(hot_distance > 5 * HOT[2])


def test_mass_functions_and_stacking(scene):
    _, _, catalogue = scene
    (m_all, n_all), (m_gas, _) = substructure_mass_functions(catalogue)
    assert list(n_all) == [1, 2, 3, 4, 5, 6] and np.all(np.diff(m_all) < 0)
    assert m_gas[0] == pytest.approx(1500 * M_GAS, rel=0.10)
    m, n = cumulative_mass_function([3.0, 1.0, 2.0, 0.0])
    assert list(m) == [3.0, 2.0, 1.0] and list(n) == [1, 2, 3]
    d, g = stack_gas_mass_distance([catalogue, catalogue], r200s=[340.0, math.inf])
    # first catalogue: only the clump at 320 kpc is inside 340 kpc (the others are at 354), second: all three
    assert d.size == 4 and np.all(g > 0)


def test_tracking_a_clump_by_particle_ids(scene):
    arrays, snap, _ = scene
    # the particles of the 1500-pair clump at (350, 0, 0): ids 10000..11499 (+10^6 for dm)
    gas_ids = np.arange(10000, 11500)
    dm_ids = gas_ids + 10**6
    # second epoch: the clump's particles moved 100 kpc towards the centre
    moved = {s: dict(v) for s, v in arrays.items()}
    for species, ids in (("gas", gas_ids), ("dm", dm_ids)):
        sel = np.isin(moved[species]["particle_ids"], ids)
        moved[species]["positions"] = moved[species]["positions"].copy()
        moved[species]["positions"][sel] -= np.array([100.0, 0.0, 0.0])
    later = make_snapshot(moved["gas"], moved["dm"], redshift=0.0, time=14.0)
    track = track_clump([snap, later], [np.zeros(3), np.zeros(3)], gas_ids, dm_ids)
    assert track.distance[0] == pytest.approx(350.0, abs=10.0)
    assert track.distance[1] - track.distance[0] == pytest.approx(-100.0, abs=0.1)  # moved along x
    # half-mass radius of a Plummer sphere truncated at 3a: x^3/(1+x^2)^1.5 = 0.854/2 -> 1.144 a;
    # 3000 sampled particles give it to ~3 %
    assert track.radius_50[0] == pytest.approx(1.144 * 30.0, rel=0.06)
    assert track.radius_25[0] < track.radius_50[0] < track.radius_75[0]
    # gas entropy prescribed as -7 in every clump: mean and 10/90 % spread are -7 to round-off
    assert track.entropy_mean[0] == pytest.approx(-7.0, abs=1e-9)
    assert track.entropy_p10[1] == pytest.approx(-7.0, abs=1e-9)
    assert track.entropy_p90[1] == pytest.approx(-7.0, abs=1e-9)
    assert list(track.n_found) == [gas_ids.size + dm_ids.size] * 2


def test_no_clumps_gives_an_empty_catalogue_with_warning():
    # a background hot enough to be unbound everywhere (1/2 sigma^2 > |phi| = 6.5e5 (km/s)^2), no clumps
    arrays = _scene(background_sigma=2500.0, with_clumps=False, seed=44)
    with pytest.warns(AnalysisWarning, match="no self-bound clump"):
        catalogue = find_clumps(make_snapshot(arrays["gas"], arrays["dm"]), np.zeros(3), BACKGROUND_RADIUS)
    assert len(catalogue) == 0 and catalogue.n_candidates >= 1
    assert substructure_mass_functions(catalogue)[0][0].size == 0
    with pytest.warns(AnalysisWarning, match="undefined"):
        assert len(find_clumps(make_snapshot(arrays["gas"], arrays["dm"]), np.zeros(3), math.nan)) == 0


def test_species_linking_splits_what_any_species_linking_merges(scene):
    """The two linking choices on the same scene: any-species links over the summed density (the
    earlier variant) find three mixed clumps of gas + DM; the seed's same-species local particles
    find each clump once per species (the previous test)."""
    arrays, snap, paper = scene
    mixed = find_clumps(snap, np.zeros(3), 1.2 * BACKGROUND_RADIUS, linking="all", saddle="smaller", n_link=32)
    sub = mixed.substructure()
    assert len(sub) == len(CLUMPS) and len(paper.substructure()) == 2 * len(CLUMPS)
    for centre, pairs, _, _ in CLUMPS:
        k = sub[np.argmin(np.linalg.norm(mixed.position[sub] - centre, axis=1))]
        assert mixed.mass[k] == pytest.approx(pairs * (M_DM + M_GAS), rel=0.10)
        assert mixed.gas_mass[k] == pytest.approx(pairs * M_GAS, rel=0.10)
    with pytest.raises(ValueError, match="linking"):
        find_clumps(snap, np.zeros(3), 100.0, linking="gas")


def test_saddle_registers_both_groups_or_only_the_smaller():
    """A line of 41 particles, each linked to its two neighbours, density with a peak at x = 10
    (group 0..20, the larger) and one at x = 31 (group 22..40) and a saddle at x = 21.  Seed
    Appendix D registers both groups at the saddle; the smaller-only rule never registers the
    larger group on its own (only the whole line at the end)."""
    from disph.analysis.clumps import _sweep

    x = np.arange(41)
    density = np.where(x <= 20, 10.0 - 0.3 * np.abs(x - 10), 9.0 - 0.3 * np.abs(x - 31))
    density[21] = 1.0
    order = np.argsort(-density, kind="stable")
    rank = np.empty(x.size, np.int64)
    rank[order] = np.arange(x.size)
    neighbours = np.stack([x - 1, x + 1], axis=1)
    neighbours[(neighbours < 0) | (neighbours >= x.size)] = -1

    def candidates(register_both):
        heads, lengths, chain, position = _sweep(order, rank, neighbours, 3, register_both)
        return sorted((int(x[chain[position[h]:position[h] + n]].min()), int(n)) for h, n in zip(heads, lengths))

    assert candidates(True) == [(0, 21), (0, 41), (22, 19)]  # (first particle, length)
    assert candidates(False) == [(0, 41), (22, 19)]


def test_the_host_is_flagged_once_per_species_with_species_linking(scene):
    """Centred on the largest Plummer clump, that clump is the host twice: its dark matter and, linked
    on its own, its gas; neither may enter the substructure mass functions."""
    _, snap, _ = scene
    centre = np.array(CLUMPS[0][0])
    catalogue = find_clumps(snap, centre, 1.2 * BACKGROUND_RADIUS)
    hosts = np.flatnonzero(catalogue.is_host)
    assert sorted(catalogue.n_gas[hosts] > 0) == [False, True]
    assert np.all(np.linalg.norm(catalogue.position[hosts] - centre, axis=1) < 0.5 * CLUMPS[0][2])
    assert catalogue.mass[hosts].sum() == pytest.approx(CLUMPS[0][1] * (M_DM + M_GAS), rel=0.10)
