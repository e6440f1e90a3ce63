"""Octree neighbour candidates and the smoothing-length solver (theory.md §1.3–1.5)."""

import numpy as np
import pytest

from disph.kernels import kernel_value
from disph.neighbours import NeighbourSettings, solve_smoothing_lengths
from disph.tree import build_octree, interaction_lists, leaf_hmax, update_node_hmax


def brute_counts(x, h, box=None):
    dx = x[:, None, :] - x[None, :, :]
    if box is not None:
        dx -= box * np.round(dx / box)
    r = np.sqrt((dx**2).sum(-1))
    return (r < h[:, None]).sum(1), r


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("periodic", [True, False])
def test_interaction_lists_contain_every_neighbour(dim, periodic):
    rng = np.random.default_rng(dim)
    n = 3000
    x = np.zeros((n, 3))
    x[:, :dim] = rng.random((n, dim))
    h = rng.uniform(0.02, 0.12, n) if dim > 1 else rng.uniform(0.001, 0.01, n)
    tree = build_octree(x, dim, periodic, 1.0 if periodic else None, leaf_size=8)
    assert np.array_equal(np.sort(tree.order), np.arange(n))
    update_node_hmax(tree, h)
    offsets, nodes = interaction_lists(tree, leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, h),
                                       symmetric=True)
    _, r = brute_counts(x[:, :dim], h, 1.0 if periodic else None)
    reach = r < np.maximum(h[:, None], h[None, :])
    assert_lists_cover(tree, offsets, nodes, reach, rng.choice(tree.leaves.size, 40, replace=False))


def assert_lists_cover(tree, offsets, nodes, reach, leaf_positions):
    """Every j with reach[i, j] lies in the interaction list of i's leaf."""
    for li in leaf_positions:
        leaf = tree.leaves[li]
        members = tree.order[tree.node_start[leaf]:tree.node_start[leaf] + tree.node_count[leaf]]
        candidates = set()
        for node in nodes[offsets[li]:offsets[li + 1]]:
            candidates.update(tree.order[tree.node_start[node]:tree.node_start[node] + tree.node_count[node]].tolist())
        for i in members:
            assert set(np.flatnonzero(reach[i])) <= candidates


def test_count_mode_converges_on_a_million_fold_density_contrast():
    rng = np.random.default_rng(3)
    sparse = rng.random((1500, 3))
    dense = 0.5 + 0.01 * rng.random((1500, 3))  # number density 1.5e9 vs 1.5e3
    x = np.vstack([sparse, dense])
    tree = build_octree(x, 3, False)
    h = np.full(len(x), 0.05)  # poor first guess for both populations
    settings = NeighbourSettings(target=128, tolerance=8)
    solve_smoothing_lengths(tree, x, h, settings)
    counts, _ = brute_counts(x, h)
    assert counts.min() >= 120 and counts.max() <= 136
    assert h[:1500].mean() / h[1500:].mean() > 50  # ~ (1e6)^(1/3) = 100 apart


def test_smoothed_mode_hits_target_and_handles_coincident_pair():
    rng = np.random.default_rng(4)
    x = rng.random((2000, 3))
    x[7] = x[8]  # two particles on top of each other
    tree = build_octree(x, 3, True, 1.0)
    h = np.full(len(x), 0.1)
    settings = NeighbourSettings(target=128, tolerance=0.01, mode="smoothed")
    solve_smoothing_lengths(tree, x, h, settings)
    _, r = brute_counts(x, h, 1.0)
    nsph = 4 * np.pi / 3 * h**3 * kernel_value(r, h[:, None], 3).sum(1)
    assert np.abs(nsph - 128).max() <= 0.011
    assert h[7] == pytest.approx(h[8], rel=1e-6)


def test_too_few_particles_raise():
    x = np.random.default_rng(0).random((50, 3))
    tree = build_octree(x, 3, False)
    with pytest.raises(ValueError, match="50 gas particles cannot reach the neighbour target 128"):
        solve_smoothing_lengths(tree, x, np.full(50, 0.1), NeighbourSettings())


def test_smoothing_lengths_from_no_guess_take_one_pass_on_the_sod_ics():
    """Sod ICs without H (theory.md §11.1): the leaf number-density guess is good enough that
    the solver settles every particle in one pass over its leaves (the cost of about one
    density loop), with the exact neighbour counts."""
    from disph.ics.problems import sod_tube_3d
    from disph.neighbours import smoothing_length_from_tree

    problem = sod_tube_3d(32)
    x = problem.gas.positions
    box = np.asarray(problem.box_size)
    tree = build_octree(x, 3, True, box, leaf_size=64)
    h = np.zeros(len(x))
    smoothing_length_from_tree(tree, 128.0, h)
    assert (h > 0).all()
    counts, passes = solve_smoothing_lengths(tree, x, h, NeighbourSettings(), return_passes=True)
    assert passes == 1
    sample = np.random.default_rng(0).choice(len(x), 400, replace=False)
    dx = x[sample, None, :] - x[None, :, :]
    dx -= box * np.round(dx / box)
    brute = (np.sqrt((dx**2).sum(-1)) < h[sample, None]).sum(1)
    assert np.array_equal(brute, counts[sample])
    # never below the window; above it only where a lattice shell of equal distances straddles
    # the 128th neighbour (the solver then includes the whole shell)
    assert brute.min() >= 120


def nearest_image_r2(x, i, box):
    """r_ij^2 from particle i to every particle with the solver's operations: per dimension
    s = x_i - x_j, minus L if s > L/2, plus L if s < -L/2; r^2 = s_0^2 + s_1^2 + s_2^2 in that order."""
    s = x[i] - x
    for d in range(3):
        s[:, d] = np.where(s[:, d] > 0.5 * box[d], s[:, d] - box[d],
                           np.where(s[:, d] < -0.5 * box[d], s[:, d] + box[d], s[:, d]))
    return s[:, 0] * s[:, 0] + s[:, 1] * s[:, 1] + s[:, 2] * s[:, 2]


@pytest.mark.parametrize("guess_factor", [10.0, 0.1])
def test_a_bad_guess_lands_exactly_between_the_128th_and_129th_neighbour(guess_factor):
    """theory.md §1.4: from a first guess 10x too large (the first search radius is capped at
    FIRST_SEARCH_CAP leaf number-density H) or 10x too small (the second pass searches at least
    1.26 times that H), every H is the midpoint of the 128th and 129th nearest distances of a
    brute-force scan, to the bit: narrowing the candidates per particle group drops none of them,
    and the radius that holds them does not matter.  The box is long and thin (0.4 across,
    H ~ 0.1), so some leaves search too close to half the box for the narrowing and scan their
    whole list; the result does not depend on the tree order."""
    from disph.tree import identity_order

    rng = np.random.default_rng(21)
    box = np.array([1.0, 0.4, 0.4])
    n = 4000
    x = rng.random((n, 3)) * box
    tree = build_octree(x, 3, True, box, leaf_size=64)
    spacing_h = (128.0 / (4.0 / 3.0 * np.pi * n / box.prod())) ** (1.0 / 3.0)
    h = np.full(n, guess_factor * spacing_h)
    counts, passes = solve_smoothing_lengths(tree, x, h, NeighbourSettings(), return_passes=True)
    assert (counts == 128).all() and passes <= (1 if guess_factor > 1 else 3)
    for i in np.random.default_rng(1).choice(n, 300, replace=False):
        r2 = np.sort(nearest_image_r2(x, i, box))  # i itself (r = 0) is its first neighbour
        assert h[i] == 0.5 * (np.sqrt(r2[127]) + np.sqrt(r2[128]))
    # the same particles in tree order, the same bits
    x_sorted = np.ascontiguousarray(x[tree.order])
    h_sorted = np.full(n, guess_factor * spacing_h)
    solve_smoothing_lengths(identity_order(tree), x_sorted, h_sorted, NeighbourSettings())
    assert np.array_equal(h_sorted, h[tree.order])


def test_a_few_pending_particles_get_the_h_of_a_full_solve():
    """Fewer than SERIAL_LIST_LEAVES leaves pending run the pass on one thread: the same H, bit for
    bit, as the same particles solved with everyone; the others keep their guess."""
    rng = np.random.default_rng(22)
    x = rng.random((5000, 3))
    tree = build_octree(x, 3, True, 1.0, leaf_size=64)
    everyone = np.full(len(x), 0.5 * (128.0 / (4.0 / 3.0 * np.pi * len(x))) ** (1.0 / 3.0))
    full = everyone.copy()
    solve_smoothing_lengths(tree, x, full, NeighbourSettings())
    few = np.zeros(len(x), dtype=bool)
    few[rng.choice(len(x), 12, replace=False)] = True
    partial = everyone.copy()
    counts = solve_smoothing_lengths(tree, x, partial, NeighbourSettings(), active=few)
    assert np.array_equal(partial[few], full[few]) and (counts[few] == 128).all()
    assert np.array_equal(partial[~few], everyone[~few]) and (counts[~few] == 0).all()


def test_a_particle_that_cannot_reach_the_target_is_named_by_its_own_index():
    """A lone particle far from a clump of 300 in a periodic box would need H above half the box:
    the error names its index in the caller's arrays (not its position in the tree)."""
    rng = np.random.default_rng(23)
    x = 0.5 + 0.02 * rng.random((301, 3))
    x[137] = (0.01, 0.01, 0.01)  # 0.85 from the clump: every image is farther than half the box
    tree = build_octree(x, 3, True, 1.0, leaf_size=64)
    assert tree.order[137] != 137
    with pytest.raises(ValueError, match=r"particle 137 needs a smoothing length above half the periodic box"):
        solve_smoothing_lengths(tree, x, np.full(len(x), 0.01), NeighbourSettings())


@pytest.mark.parametrize("periodic", [True, False])
def test_refreshed_tree_still_finds_every_neighbour(periodic):
    """A kept tree whose boxes are refreshed after the particles moved is a valid (looser) tree:
    the interaction lists still hold every pair r < max(H_i, H_j) (theory.md §1.3)."""
    from disph.tree import refresh_octree

    rng = np.random.default_rng(11)
    n = 3000
    x = 0.1 + 0.8 * rng.random((n, 3))
    h = rng.uniform(0.04, 0.1, n)
    tree = build_octree(x, 3, periodic, 1.0 if periodic else None, leaf_size=16)
    spacing = n ** (-1.0 / 3.0)
    x = x + rng.normal(0.0, 0.15 * spacing, x.shape)  # particles keep their nodes
    assert refresh_octree(tree, x, margin=0.5, reach=h.max())
    update_node_hmax(tree, h)
    offsets, nodes = interaction_lists(tree, leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, h),
                                       symmetric=True)
    _, r = brute_counts(x, h, 1.0 if periodic else None)
    reach = r < np.maximum(h[:, None], h[None, :])
    for leaf in tree.leaves:
        members = tree.order[tree.node_start[leaf]:tree.node_start[leaf] + tree.node_count[leaf]]
        assert (x[members] >= tree.node_bbox_min[leaf]).all() and (x[members] <= tree.node_bbox_max[leaf]).all()
    assert_lists_cover(tree, offsets, nodes, reach, range(tree.leaves.size))


def test_refresh_reports_a_degraded_tree():
    """A particle that leaves its leaf's cell by more than the margin, or one that wraps around a
    periodic box (its leaf would span the box), makes the refresh ask for a new tree."""
    from disph.tree import refresh_octree

    rng = np.random.default_rng(12)
    x = rng.random((2000, 3))
    tree = build_octree(x, 3, True, 1.0, leaf_size=16)
    assert refresh_octree(tree, x, margin=0.5)
    wrapped = x.copy()
    i = int(np.argmin(x[:, 0]))
    wrapped[i, 0] = (x[i, 0] - 2.0 * x[i, 0] - 1e-3) % 1.0  # crosses x = 0 to the far side
    assert not refresh_octree(tree, wrapped, margin=0.5)
    far = x.copy()
    leaf = tree.leaves[0]
    j = tree.order[tree.node_start[leaf]]
    far[j] = tree.node_centre[leaf] + 2.5 * tree.node_half_size[leaf]  # 0.75 cell sides past the cell
    assert not refresh_octree(tree, far, margin=0.5)
    assert refresh_octree(tree, far, margin=1.0)
    # a few stray leaves are kept up to ``stray_fraction`` of the particles (this leaf holds
    # count / 2000 of them), never one past twice the margin, never a wrapped one
    share = tree.node_count[leaf] / len(x)
    assert refresh_octree(tree, far, margin=0.5, stray_fraction=1.01 * share)
    assert not refresh_octree(tree, far, margin=0.5, stray_fraction=0.99 * share)
    farther = x.copy()
    farther[j] = tree.node_centre[leaf] + 3.5 * tree.node_half_size[leaf]  # 1.25 cell sides past: > 2 margins
    assert not refresh_octree(tree, farther, margin=0.5, stray_fraction=0.5)
    assert refresh_octree(tree, farther, margin=0.75, stray_fraction=1.01 * share)
    assert not refresh_octree(tree, wrapped, margin=0.5, stray_fraction=0.5)


def test_serial_lists_of_a_few_leaves_equal_the_parallel_ones():
    """Below SERIAL_LIST_LEAVES masked leaves the lists come from one serial pass: the same lists."""
    from disph.tree import SERIAL_LIST_LEAVES

    rng = np.random.default_rng(13)
    x = rng.random((4000, 3))
    h = rng.uniform(0.03, 0.3, len(x))  # some supports reach most of the box: long lists
    tree = build_octree(x, 3, False, leaf_size=8)
    update_node_hmax(tree, h)
    search = leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, h)
    few = np.zeros(tree.leaves.size, dtype=bool)
    few[rng.choice(tree.leaves.size, SERIAL_LIST_LEAVES - 1, replace=False)] = True
    offsets, nodes = interaction_lists(tree, search, symmetric=True, leaf_mask=few)
    all_offsets, all_nodes = interaction_lists(tree, search, symmetric=True)
    for li in range(tree.leaves.size):
        expected = all_nodes[all_offsets[li]:all_offsets[li + 1]] if few[li] else []
        assert np.array_equal(nodes[offsets[li]:offsets[li + 1]], expected)
    assert offsets[-1] > 64 * (SERIAL_LIST_LEAVES - 1)  # the serial pass grew its first buffer


@pytest.mark.parametrize("symmetric", [False, True])
def test_narrowed_group_candidates_keep_every_pair_in_order(symmetric):
    """A group's narrowed list is the subsequence of the leaf candidates that any pair of the
    group can need (r < H_i, or r < max(H_i, H_j) when symmetric), exactly, in the leaf's order."""
    from disph.neighbours import group_box, narrow_candidates

    rng = np.random.default_rng(7)
    m = 400
    rel = rng.uniform(-1.0, 1.0, (m, 3))
    h = rng.uniform(0.05, 0.4, m + 8)
    index = rng.permutation(m).astype(np.int64)  # candidate k is particle index[k]
    x = np.vstack([np.zeros((m, 3)), rng.uniform(-0.1, 0.1, (8, 3))])  # the group: particles m..m+7
    flag = np.zeros(m + 8, dtype=np.bool_)
    flag[m:] = True
    flag[m + 3] = False  # an unflagged member neither widens the box nor the reach
    x[m + 3] = (0.9, 0.9, 0.9)
    box = group_box(3, x, np.zeros(3), h, flag, m, m + 8)
    outs = [np.empty(m) for _ in range(3)] + [np.empty(m, dtype=np.int64)]
    count = narrow_candidates(3, box, h, symmetric, False, np.zeros(3), rel[:, 0].copy(), rel[:, 1].copy(),
                              rel[:, 2].copy(), index, m, np.empty(m), np.empty(m, dtype=np.int64), *outs)
    kept = list(outs[3][:count])
    needed = []
    for k in range(m):
        j = index[k]
        r2 = ((x[m:][flag[m:]] - rel[k]) ** 2).sum(axis=1)
        reach2 = np.maximum(h[m:][flag[m:]], h[j] if symmetric else 0.0) ** 2
        if np.any(r2 < reach2):
            needed.append(j)
    assert set(needed) <= set(kept)
    order = {j: k for k, j in enumerate(index)}
    assert [order[j] for j in kept] == sorted(order[j] for j in kept)
    assert count < m // 2  # and it narrows: most of the leaf's candidates are out of the group's reach


def test_per_leaf_passes_on_every_thread_equal_the_serial_ones():
    """From PARALLEL_LEAF_PASS leaves the per-leaf maxima and flags run in parallel: the same values
    as the serial pass, and both those of a brute-force pass over each leaf's particles."""
    from disph import tree as tree_module

    rng = np.random.default_rng(14)
    x = rng.random((40_000, 3))
    h = rng.uniform(0.01, 0.05, len(x))
    flag = rng.random(len(x)) < 0.01
    tree = build_octree(x, 3, False, leaf_size=4)
    assert tree.leaves.size >= tree_module.PARALLEL_LEAF_PASS  # the parallel variants are the ones called
    args = (tree.order, tree.leaves, tree.node_start, tree.node_count)
    members = [tree.order[tree.node_start[leaf]:tree.node_start[leaf] + tree.node_count[leaf]] for leaf in tree.leaves]
    expected_h = np.array([h[m].max() for m in members])
    expected_flag = np.array([flag[m].any() for m in members])
    serial_h, serial_flag = np.empty(tree.leaves.size), np.empty(tree.leaves.size, dtype=bool)
    tree_module._leaf_hmax_serial(*args, h, serial_h)
    tree_module._leaves_with_serial(*args, flag, serial_flag)
    assert np.array_equal(tree_module.leaf_hmax(*args, h), expected_h) and np.array_equal(serial_h, expected_h)
    assert np.array_equal(tree_module.leaves_with(*args, flag), expected_flag)
    assert np.array_equal(serial_flag, expected_flag) and 0 < expected_flag.sum() < tree.leaves.size
