"""Leaf interaction lists walked in rows (one walk per leaf, wider rows for the lists that overflow)."""

import numpy as np
import pytest

from disph import tree as tree_module
from disph.tree import balanced_rows, box_distance2, build_octree, interaction_lists, leaf_hmax, update_node_hmax


def reference_lists(tree, search, symmetric):
    """Every leaf's list by testing it against every leaf: the leaves closer than max(search, hmax)."""
    lists = []
    for li, leaf in enumerate(tree.leaves):
        found = []
        for other in tree.leaves:
            radius = max(search[li], tree.node_hmax[other]) if symmetric else search[li]
            d2 = box_distance2(tree.dim, tree.periodic, tree.box_size, tree.node_bbox_min[leaf],
                               tree.node_bbox_max[leaf], tree.node_bbox_min[other], tree.node_bbox_max[other])
            if d2 < radius * radius:
                found.append(other)
        lists.append(sorted(found))
    return lists


@pytest.mark.parametrize("width", [1, 3, 64])
@pytest.mark.parametrize("periodic", [False, True])
def test_lists_in_rows_equal_the_serial_walk_and_the_all_pairs_reference(monkeypatch, width, periodic):
    """Rows of 1 or 3 entries overflow for nearly every leaf (walked again in rows 4x wider until
    they fit); the lists come out the same as the one-pass serial walk's, in the same order, and
    hold exactly the leaves an all-pairs box test finds."""
    monkeypatch.setattr(tree_module, "LIST_ROW_WIDTH", width)
    rng = np.random.default_rng(5)
    x = rng.random((1500, 3))
    h = rng.uniform(0.02, 0.2, len(x))
    tree = build_octree(x, 3, periodic, 1.0 if periodic else None, leaf_size=8)
    update_node_hmax(tree, h)
    search = leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, h)
    mask = rng.random(tree.leaves.size) < 0.6
    assert mask.sum() >= tree_module.SERIAL_LIST_LEAVES  # the row walk, not the serial one
    for symmetric in (False, True):
        offsets, nodes = interaction_lists(tree, search, symmetric=symmetric, leaf_mask=mask)
        serial_offsets = np.zeros_like(offsets)
        args = (tree.dim, tree.periodic, tree.box_size, tree.leaves, tree.node_first_child, tree.node_num_children,
                tree.node_bbox_min, tree.node_bbox_max, tree.node_hmax, search, symmetric, mask)
        serial = tree_module._interaction_lists_serial(*args, serial_offsets, 16)
        assert np.array_equal(offsets, serial_offsets)
        assert np.array_equal(nodes, serial)
        expected = reference_lists(tree, search, symmetric)
        for li in range(tree.leaves.size):
            got = nodes[offsets[li]:offsets[li + 1]]
            assert sorted(got) == (expected[li] if mask[li] else [])


@pytest.mark.parametrize("threads", [1, 2, 3, 8])
def test_balanced_rows_cover_the_flagged_leaves_once_and_spread_them_over_the_threads(threads):
    # Flagged leaves clustered at the start of the curve (a block step's inner bins): each is listed
    # exactly once, and numba's even split of the rows into per-thread ranges gives every thread
    # some of the first and some of the last flagged leaves.
    mask = np.zeros(5000, dtype=bool)
    mask[:1200] = True
    mask[4000:4010] = True
    rows = balanced_rows(mask, threads)
    assert rows.dtype == np.int64
    assert np.array_equal(np.sort(rows), np.flatnonzero(mask))
    if threads > 1:
        flagged = np.flatnonzero(mask)
        for part in np.array_split(rows, threads):
            assert part.min() < flagged[flagged.size // 4] and part.max() > flagged[3 * flagged.size // 4]
    else:
        assert np.array_equal(rows, np.flatnonzero(mask))
    assert balanced_rows(np.zeros(10, dtype=bool), threads).size == 0
