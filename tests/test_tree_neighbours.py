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
    for li in rng.choice(tree.leaves.size, 40, replace=False):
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
