"""Tree gravity against direct summation (theory.md §6.2).

Measured on these sets (N = 5e4 Plummer, N = 1e5 two-halo, two softening species, 2000 targets),
relative force error |a_tree - a_direct| / |a_direct| at theta = 0.5:

| set | walk | moments | median | 99 % |
|---|---|---|---|---|
| Plummer | grouped | quadrupole | 1.1e-4 | 3.8e-4 |
| two-halo | grouped | quadrupole | 1.0e-4 | 5.8e-4 |
| Plummer | per particle | quadrupole | 3.7e-4 | 1.7e-3 |
| two-halo | per particle | quadrupole | 3.5e-4 | 1.7e-3 |
| Plummer | grouped | monopole | 4.0e-4 | 1.7e-3 |
| two-halo | grouped | monopole | 3.8e-4 | 2.3e-3 |

The thresholds below leave about 2x over those numbers (sampling noise of a 99th percentile from
2000 targets, other platforms) and are never looser than the acceptance of theory.md §6.2
(median < 5e-4, 99 % < 3e-3 with quadrupoles; monopoles within ~4x).
"""

import numba as nb
import numpy as np
import pytest

from disph.gravity import (
    build_gravity_tree,
    compute_moments,
    direct_accelerations,
    potential_energy,
    tree_accelerations,
)
from disph.tree import build_octree


@pytest.fixture(scope="module")
def trees(plummer_set, two_halo_set):
    built = {}
    for name, s in (("plummer", plummer_set), ("two_halo", two_halo_set)):
        built[name] = (s, *build_gravity_tree(s.x, s.m, s.eps))
    return built


def errors_at(data, theta, force_errors, **kwargs):
    s, tree, moments = data
    acc, pot = tree_accelerations(tree, moments, s.x, s.m, s.eps, theta=theta, **kwargs)
    return force_errors(acc[s.sample], s.acc), np.abs(pot[s.sample] / s.pot - 1.0)


@pytest.mark.parametrize("name", ["plummer", "two_halo"])
def test_quadrupole_accuracy_at_theta_half(trees, force_errors, name):
    err, pot_err = errors_at(trees[name], 0.5, force_errors)
    assert np.median(err) < 2.5e-4, np.median(err)  # measured 1.1e-4 / 1.0e-4
    assert np.percentile(err, 99) < 1.2e-3, np.percentile(err, 99)  # measured 3.8e-4 / 5.8e-4
    # The potential converges faster than the force (one derivative less): measured median 1e-5.
    assert np.median(pot_err) < 5e-5


@pytest.mark.parametrize("name", ["plummer", "two_halo"])
def test_per_particle_walk_meets_the_acceptance_of_physics_md(trees, force_errors, name):
    err, _ = errors_at(trees[name], 0.5, force_errors, grouped=False)
    # theory.md §6.2 acceptance for the plain per-particle criterion; measured 3.6e-4 / 1.7e-3.
    assert np.median(err) < 5e-4
    assert np.percentile(err, 99) < 3e-3


@pytest.mark.parametrize("name", ["plummer", "two_halo"])
def test_monopole_is_worse_but_within_four_times(trees, force_errors, name):
    quad, _ = errors_at(trees[name], 0.5, force_errors)
    mono, _ = errors_at(trees[name], 0.5, force_errors, quadrupole=False)
    assert np.median(mono) < 4 * 2.5e-4 and np.percentile(mono, 99) < 4 * 1.2e-3
    # The quadrupole term removes the leading (l/d)^2 error: measured median ratio 3.6.
    assert np.median(mono) > 2.0 * np.median(quad)


def test_errors_shrink_as_theta_falls(trees, force_errors):
    medians, p99s = [], []
    for theta in (0.8, 0.6, 0.4, 0.3):
        err, _ = errors_at(trees["plummer"], theta, force_errors)
        medians.append(np.median(err))
        p99s.append(np.percentile(err, 99))
    assert np.all(np.diff(medians) < 0) and np.all(np.diff(p99s) < 0), (medians, p99s)
    # With quadrupoles the error falls roughly as theta^4 (measured factor 36 from 0.8 to 0.3).
    assert medians[-1] < medians[0] / 15


def test_potential_energy_matches_direct_summation():
    rng = np.random.default_rng(11)
    n = 20_000
    x = np.concatenate([rng.normal(size=(n // 2, 3)), 0.3 * rng.normal(size=(n // 2, 3)) + [3.0, 1.0, 0.0]])
    m = rng.uniform(0.5, 1.5, n) / n
    eps = np.where(rng.random(n) < 0.5, 0.02, 0.01)
    _, pot_direct = direct_accelerations(x, m, eps, G=1.0)
    tree, moments = build_gravity_tree(x, m, eps)
    _, pot = tree_accelerations(tree, moments, x, m, eps, G=1.0)
    e_direct = potential_energy(m, pot_direct)
    e_tree = potential_energy(m, pot)
    # Per-particle potential errors are ~1e-5 (median) and of both signs: the sum is closer still.
    assert abs(e_tree / e_direct - 1.0) < 2e-5, (e_tree, e_direct)


def test_tiny_theta_opens_everything_and_equals_direct_summation():
    # With theta -> 0 no cell is accepted: the walk is the direct sum, in another order, with the
    # pair terms in single precision (theory.md §6.2, Precision); unequal softenings and coincident
    # particles included.  A float32 term is good to a few units of 6e-8 and a block of 64 of them
    # adds at most a few dozen more, so every component lies within 4e-6 of the largest
    # acceleration (measured 4e-7); the potential has no cancellation: 1e-6 relative (measured 1e-7).
    rng = np.random.default_rng(5)
    n = 3000
    x = rng.normal(size=(n, 3))
    x[100:140] = x[99]  # 41 coincident particles
    m = rng.uniform(0.5, 2.0, n)
    eps = rng.uniform(0.005, 0.05, n)
    acc_d, pot_d = direct_accelerations(x, m, eps, G=3.0)
    tree, moments = build_gravity_tree(x, m, eps)
    for grouped in (True, False):
        acc, pot = tree_accelerations(tree, moments, x, m, eps, theta=1e-8, G=3.0, grouped=grouped)
        np.testing.assert_allclose(acc, acc_d, rtol=1e-6, atol=4e-6 * np.abs(acc_d).max())
        np.testing.assert_allclose(pot, pot_d, rtol=1e-6)


def test_symmetrised_softening_gives_equal_and_opposite_pair_forces():
    # Two particles with very unequal softening through the tree walk (their leaf is opened).
    x = np.array([[0.0, 0.0, 0.0], [0.05, 0.02, -0.01]])
    m = np.array([1.0, 7.0])
    eps = np.array([0.001, 0.3])
    tree, moments = build_gravity_tree(x, m, eps)
    acc, _ = tree_accelerations(tree, moments, x, m, eps)
    # One float32 pair term each (a few units of 6e-8; measured 6e-8): 5e-7.
    np.testing.assert_allclose(m[0] * acc[0], -m[1] * acc[1], rtol=5e-7)
    r = x[0] - x[1]
    np.testing.assert_allclose(acc[0], -m[1] * r / (r @ r + eps[0] ** 2 + eps[1] ** 2) ** 1.5, rtol=5e-7)
    # Many particles, every pair summed exactly: the total momentum change vanishes to the rounding
    # of the float32 terms, which cancels as a random sum (measured 8e-10 of the gross sum).
    rng = np.random.default_rng(8)
    x = rng.normal(size=(500, 3))
    m = rng.uniform(1.0, 3.0, 500)
    eps = rng.choice([0.01, 0.3], 500)
    tree, moments = build_gravity_tree(x, m, eps)
    acc, _ = tree_accelerations(tree, moments, x, m, eps, theta=1e-8)
    assert np.abs((m[:, None] * acc).sum(0)).max() < 1e-8 * (m[:, None] * np.abs(acc)).sum()


def test_huge_coordinates_take_the_exact_square_root_path_and_scale():
    # Positions and softenings x 2^60 put r^2 far outside float32's range; the walk's pair terms are
    # in units of a power of two near the tree's size, so gravity scales as a(lambda x) = a(x) / lambda^2,
    # phi / lambda, here bit for bit (lambda is a power of two: every moment and term scales exactly).
    rng = np.random.default_rng(12)
    n = 5000
    x = rng.normal(size=(n, 3))
    m = np.ones(n) / n
    eps = rng.choice([0.01, 0.02], n)
    tree, moments = build_gravity_tree(x, m, eps)
    acc, pot = tree_accelerations(tree, moments, x, m, eps)
    scale = 2.0**60  # exact in binary: the same tree and the same interaction lists
    tree, moments = build_gravity_tree(scale * x, m, scale * eps)
    acc_big, pot_big = tree_accelerations(tree, moments, scale * x, m, scale * eps)
    np.testing.assert_array_equal(acc_big * scale**2, acc)
    np.testing.assert_array_equal(pot_big * scale, pot)


def test_a_softening_too_small_for_single_precision_terms_is_refused():
    # 1/R^3 at R = sqrt(2) eps would leave float32's range below eps / size = 1e-12: a clear error
    # naming the softening and the tree's size, not infinities.
    rng = np.random.default_rng(13)
    x = rng.normal(size=(200, 3))
    m = np.ones(200)
    eps = np.full(200, 0.01)
    eps[17] = 1e-13
    tree, moments = build_gravity_tree(x, m, eps)
    with pytest.raises(ValueError, match=r"smallest softening 1e-13 .* tree's size"):
        tree_accelerations(tree, moments, x, m, eps)
    eps[17] = 1e-10  # above the limit: finite
    tree, moments = build_gravity_tree(x, m, eps)
    acc, pot = tree_accelerations(tree, moments, x, m, eps)
    assert np.all(np.isfinite(acc)) and np.all(np.isfinite(pot))


def test_coincident_particles_inside_a_big_set(plummer_set, force_errors):
    s = plummer_set
    x = s.x.copy()
    x[:64] = x[64]  # 65 particles at one point: one leaf holds them all (finest level)
    tree, moments = build_gravity_tree(x, s.m, s.eps)
    acc, pot = tree_accelerations(tree, moments, x, s.m, s.eps)
    assert np.all(np.isfinite(acc)) and np.all(np.isfinite(pot))
    check = np.arange(65)
    ref, _ = direct_accelerations(x, s.m, s.eps, targets=check)
    assert np.percentile(force_errors(acc[check], ref), 99) < 1.2e-3


def test_active_subsets(trees, force_errors):
    s, tree, moments = trees["two_halo"]
    rng = np.random.default_rng(1)
    active = rng.permutation(s.sample)[:500]  # unsorted on purpose
    # Per-particle walks do not depend on which other particles are active: bitwise equal.
    full, full_pot = tree_accelerations(tree, moments, s.x, s.m, s.eps, grouped=False)
    part, part_pot = tree_accelerations(tree, moments, s.x, s.m, s.eps, active=active, grouped=False)
    np.testing.assert_array_equal(part, full[active])
    np.testing.assert_array_equal(part_pot, full_pot[active])
    # Grouped walks over sparse actives: as accurate as the full grouped walk (thresholds above).
    grouped, _ = tree_accelerations(tree, moments, s.x, s.m, s.eps, active=active)
    order = np.searchsorted(s.sample, active)
    err = force_errors(grouped, s.acc[order])
    assert np.median(err) < 5e-4 and np.percentile(err, 99) < 3e-3
    # A boolean mask selects the same particles, returned in index order.
    mask = np.zeros(s.x.shape[0], dtype=bool)
    mask[active] = True
    by_mask, _ = tree_accelerations(tree, moments, s.x, s.m, s.eps, active=mask)
    by_index, _ = tree_accelerations(tree, moments, s.x, s.m, s.eps, active=np.sort(active))
    np.testing.assert_array_equal(by_mask, by_index)
    single, _ = tree_accelerations(tree, moments, s.x, s.m, s.eps, active=[int(active[0])])
    assert single.shape == (1, 3)


def test_result_independent_of_thread_count(plummer_set):
    s = plummer_set
    tree, moments = build_gravity_tree(s.x, s.m, s.eps)
    previous = nb.get_num_threads()
    try:
        nb.set_num_threads(1)
        one, one_pot = tree_accelerations(tree, moments, s.x, s.m, s.eps)
        nb.set_num_threads(min(2, nb.config.NUMBA_NUM_THREADS))
        two, two_pot = tree_accelerations(tree, moments, s.x, s.m, s.eps)
    finally:
        nb.set_num_threads(previous)
    # Every target is computed by one thread from the same lists: identical bits.
    np.testing.assert_array_equal(one, two)
    np.testing.assert_array_equal(one_pot, two_pot)


def test_moments_on_a_shared_tree_and_potential_flag(plummer_set):
    # A tree built elsewhere (e.g. for the neighbour search, other leaf size) serves gravity too.
    s = plummer_set
    tree = build_octree(s.x, dim=3, periodic=False, leaf_size=16)
    moments = compute_moments(tree, s.x, s.m, s.eps)
    acc, pot = tree_accelerations(tree, moments, s.x, s.m, s.eps, compute_potential=False)
    assert pot is None
    err = np.linalg.norm(acc[s.sample] - s.acc, axis=1) / np.linalg.norm(s.acc, axis=1)
    assert np.median(err) < 2.5e-4 and np.percentile(err, 99) < 1.2e-3
