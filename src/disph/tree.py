"""Morton-ordered octree (binary tree in 1D, quadtree in 2D) shared by the SPH
neighbour search and by tree gravity.

The tree is built from particles sorted along a Morton (Z-order) curve. Each
node covers a contiguous range ``[node_start, node_start + node_count)`` of the
sorted index ``order`` (``order[k]`` is the particle index of the k-th particle
along the curve).  Callers that reorder their particle arrays by ``order`` make
every node a contiguous slice of memory (see :func:`identity_order`), which is
what the neighbour loops are tuned for; correctness never depends on it.

Children of a node are stored contiguously (``node_first_child``,
``node_num_children``); every child has a larger index than its parent, so a
reverse sweep over nodes is a bottom-up pass.

Boxes: *open* (vacuum) boxes take a bounding cube around the particles;
*periodic* boxes are ``[0, L_d)`` in each dimension d (L may differ per
dimension, e.g. a shock tube) and distances use the nearest image.

Units: whatever the positions are in; nothing here is physics.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np


class Octree(NamedTuple):
    """Flat-array octree.  All arrays are read-only once built, except ``node_hmax``, which
    :func:`update_node_hmax` refreshes, and the boxes, which :func:`refresh_octree` refreshes."""

    dim: int
    periodic: bool
    box_size: np.ndarray  # (3,) periodic lengths (unused entries 0)
    order: np.ndarray  # (N,) int64, particle index of k-th sorted particle
    node_start: np.ndarray  # (M,) int64, first sorted index of the node's particles
    node_count: np.ndarray  # (M,) int64
    node_first_child: np.ndarray  # (M,) int64, -1 for leaves
    node_num_children: np.ndarray  # (M,) int64
    node_level: np.ndarray  # (M,) int64, root = 0
    node_centre: np.ndarray  # (M, 3) geometric centre of the cell
    node_half_size: np.ndarray  # (M,) half the cell side
    node_bbox_min: np.ndarray  # (M, 3) tight bounding box of the particles
    node_bbox_max: np.ndarray  # (M, 3)
    node_hmax: np.ndarray  # (M,) largest smoothing length below the node (0 if never set)
    leaves: np.ndarray  # (L,) int64, node indices of the leaves in curve order

    @property
    def num_nodes(self) -> int:
        return self.node_start.size

    @property
    def num_particles(self) -> int:
        return self.order.size


def _bits_per_dim(dim: int) -> int:
    return {1: 62, 2: 31, 3: 21}[dim]


@nb.njit(cache=True, parallel=True)
def _morton_keys(positions, dim, origin, side, bits):
    n = positions.shape[0]
    keys = np.empty(n, dtype=np.int64)
    scale = (1 << bits) / side
    top = (1 << bits) - 1
    for i in nb.prange(n):
        key = 0
        coords = np.empty(3, dtype=np.int64)
        for d in range(dim):
            c = int((positions[i, d] - origin[d]) * scale)
            if c < 0:
                c = 0
            elif c > top:
                c = top
            coords[d] = c
        for b in range(bits - 1, -1, -1):
            for d in range(dim):
                key = (key << 1) | ((coords[d] >> b) & 1)
        keys[i] = key
    return keys


@nb.njit(cache=True)
def _lower_bound(keys, lo, hi, value):
    while lo < hi:
        mid = (lo + hi) >> 1
        if keys[mid] < value:
            lo = mid + 1
        else:
            hi = mid
    return lo


@nb.njit(cache=True)
def _build_nodes(sorted_keys, dim, bits, leaf_size, origin, side, capacity):
    """Top-down build.  Returns the number of nodes, or -1 if ``capacity`` was too small."""
    n = sorted_keys.size
    start = np.empty(capacity, dtype=np.int64)
    count = np.empty(capacity, dtype=np.int64)
    first_child = np.full(capacity, -1, dtype=np.int64)
    num_children = np.zeros(capacity, dtype=np.int64)
    level = np.empty(capacity, dtype=np.int64)
    centre = np.zeros((capacity, 3))
    half = np.empty(capacity)
    start[0] = 0
    count[0] = n
    level[0] = 0
    for d in range(dim):
        centre[0, d] = origin[d] + 0.5 * side
    half[0] = 0.5 * side
    num_nodes = 1
    nsub = 1 << dim
    stack = np.empty(64 * nsub + 16, dtype=np.int64)
    top = 0
    stack[0] = 0
    top = 1
    while top > 0:
        top -= 1
        node = stack[top]
        if count[node] <= leaf_size or level[node] >= bits:
            continue
        shift = (bits - level[node] - 1) * dim
        prefix = (sorted_keys[start[node]] >> (shift + dim)) << (shift + dim)
        lo = start[node]
        end = start[node] + count[node]
        first = num_nodes
        nch = 0
        for octant in range(nsub):
            if octant == nsub - 1:
                hi = end  # (octant + 1) << shift may overflow int64 at the root
            else:
                hi = _lower_bound(sorted_keys, lo, end, prefix + ((octant + 1) << shift))
            if hi > lo:
                if num_nodes >= capacity:
                    return -1, start, count, first_child, num_children, level, centre, half
                child = num_nodes
                num_nodes += 1
                start[child] = lo
                count[child] = hi - lo
                level[child] = level[node] + 1
                half[child] = 0.5 * half[node]
                for d in range(dim):
                    bit = (octant >> (dim - 1 - d)) & 1
                    centre[child, d] = centre[node, d] + (bit - 0.5) * half[node]
                nch += 1
                stack[top] = child
                top += 1
            lo = hi
        first_child[node] = first
        num_children[node] = nch
    return num_nodes, start, count, first_child, num_children, level, centre, half


@nb.njit(inline="always", cache=True)
def _leaf_bbox(positions, order, dim, node, start, count, bbox_min, bbox_max):
    for d in range(3):
        bbox_min[node, d] = 0.0
        bbox_max[node, d] = 0.0
    for d in range(dim):
        lo = np.inf
        hi = -np.inf
        for k in range(start[node], start[node] + count[node]):
            x = positions[order[k], d]
            if x < lo:
                lo = x
            if x > hi:
                hi = x
        bbox_min[node, d] = lo
        bbox_max[node, d] = hi


@nb.njit(cache=True, parallel=True)
def _leaf_bboxes(positions, order, dim, leaves, start, count, bbox_min, bbox_max):
    for li in nb.prange(leaves.size):
        _leaf_bbox(positions, order, dim, leaves[li], start, count, bbox_min, bbox_max)


@nb.njit(cache=True)
def _leaf_bboxes_serial(positions, order, dim, leaves, start, count, bbox_min, bbox_max):
    # memory-bound and a few microseconds per thousand particles: cheaper than a parallel region
    for li in range(leaves.size):
        _leaf_bbox(positions, order, dim, leaves[li], start, count, bbox_min, bbox_max)


@nb.njit(cache=True)
def _merge_up_bboxes(dim, first_child, num_children, bbox_min, bbox_max):
    for node in range(first_child.size - 1, -1, -1):
        if first_child[node] < 0:
            continue
        for d in range(dim):
            lo = np.inf
            hi = -np.inf
            for c in range(first_child[node], first_child[node] + num_children[node]):
                if bbox_min[c, d] < lo:
                    lo = bbox_min[c, d]
                if bbox_max[c, d] > hi:
                    hi = bbox_max[c, d]
            bbox_min[node, d] = lo
            bbox_max[node, d] = hi


def build_octree(
    positions: np.ndarray,
    dim: int = 3,
    periodic: bool = False,
    box_size=None,
    leaf_size: int = 16,
) -> Octree:
    """Build the tree of ``positions`` (N, 3) (only the first ``dim`` columns are used).

    ``box_size``: periodic lengths per dimension (scalar or sequence of ``dim``);
    required when ``periodic`` is true, ignored otherwise.  ``leaf_size``: the
    largest number of particles a leaf may hold (leaves at the finest Morton level
    may hold more when particles coincide).
    """
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {positions.shape}")
    if dim not in (1, 2, 3):
        raise ValueError(f"dim must be 1, 2 or 3, got {dim}")
    n = positions.shape[0]
    if n == 0:
        raise ValueError("cannot build a tree of zero particles")
    if leaf_size < 1:
        raise ValueError(f"leaf_size must be >= 1, got {leaf_size}")
    lengths = np.zeros(3)
    if periodic:
        if box_size is None:
            raise ValueError("a periodic tree needs box_size")
        lengths[:dim] = np.broadcast_to(np.asarray(box_size, dtype=np.float64), (dim,))
        if np.any(lengths[:dim] <= 0):
            raise ValueError(f"box_size must be positive, got {lengths[:dim]}")
        origin = np.zeros(3)
        side = float(lengths[:dim].max())
    else:
        lo = positions[:, :dim].min(axis=0)
        hi = positions[:, :dim].max(axis=0)
        side = float((hi - lo).max())
        side = side * (1.0 + 1e-6) if side > 0 else 1.0
        pad = 1e-7 * side
        origin = np.zeros(3)
        origin[:dim] = lo - pad
        side += 2 * pad
    bits = _bits_per_dim(dim)
    keys = _morton_keys(positions, dim, origin, side, bits)
    order = np.argsort(keys, kind="stable").astype(np.int64)
    sorted_keys = keys[order]
    capacity = max(64, 3 * n // max(1, leaf_size) + 64)
    while True:
        result = _build_nodes(sorted_keys, dim, bits, leaf_size, origin, side, capacity)
        if result[0] >= 0:
            break
        capacity *= 2
    num_nodes = result[0]
    start, count, first_child, num_children, level, centre, half = (a[:num_nodes].copy() for a in result[1:])
    leaves = np.flatnonzero(first_child < 0)
    # Leaves in curve order (their particle ranges are increasing).
    leaves = leaves[np.argsort(start[leaves], kind="stable")].astype(np.int64)
    bbox_min = np.zeros((num_nodes, 3))
    bbox_max = np.zeros((num_nodes, 3))
    _leaf_bboxes(positions, order, dim, leaves, start, count, bbox_min, bbox_max)
    _merge_up_bboxes(dim, first_child, num_children, bbox_min, bbox_max)
    return Octree(
        dim=dim,
        periodic=bool(periodic),
        box_size=lengths,
        order=order,
        node_start=start,
        node_count=count,
        node_first_child=first_child,
        node_num_children=num_children,
        node_level=level,
        node_centre=centre,
        node_half_size=half,
        node_bbox_min=bbox_min,
        node_bbox_max=bbox_max,
        node_hmax=np.zeros(num_nodes),
        leaves=leaves,
    )


@nb.njit(cache=True)
def _particles_in_stray_leaves(dim, periodic, box_size, leaves, count, centre, half, bbox_min, bbox_max, margin,
                               reach):
    """The number of particles in leaves whose box leaves its cell widened by ``margin`` cell sides
    on each side; -1 if a box leaves it widened by twice that or, in a periodic box, spans half the
    box less ``reach`` (see :func:`refresh_octree`)."""
    stray = 0
    for li in range(leaves.size):
        node = leaves[li]
        bound = (1.0 + 2.0 * margin) * half[node]
        hard = (1.0 + 4.0 * margin) * half[node]
        out = False
        for d in range(dim):
            if bbox_min[node, d] < centre[node, d] - hard or bbox_max[node, d] > centre[node, d] + hard:
                return -1
            if periodic and 0.5 * (bbox_max[node, d] - bbox_min[node, d]) + reach >= 0.5 * box_size[d]:
                return -1
            if bbox_min[node, d] < centre[node, d] - bound or bbox_max[node, d] > centre[node, d] + bound:
                out = True
        if out:
            stray += count[node]
    return stray


def refresh_octree(tree: Octree, positions: np.ndarray, margin: float, reach: float = 0.0,
                   stray_fraction: float = 0.0) -> bool:
    """Recompute the bounding boxes of ``tree`` at ``positions`` in place (the particles keep their
    nodes); return False, leaving the boxes unusable, when the tree has degraded and must be rebuilt.

    The refreshed tree is a valid tree for every search here however far particles moved: each
    node's box holds its particles' current positions, only looser than a new tree's.  It counts as
    degraded when the leaves whose box leaves its cell widened by ``margin`` cell sides on each side
    hold more than ``stray_fraction`` of the particles, or when any leaf box leaves its cell widened
    by ``2 margin`` (the candidate sets grow with the boxes; a few stray leaves cost their
    neighbours a few candidates, a new tree costs a pass over every particle), or, in a periodic
    box, when half a leaf box plus ``reach`` (the largest support that pairs may have) reaches half
    the box: a particle that wrapped around the box stretches its leaf across it, and the loops'
    nearest-image separations relative to the leaf centre need |x_i - centre| + r_ij < L/2.
    """
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    if positions.shape != (tree.num_particles, 3):
        raise ValueError(f"positions must have shape ({tree.num_particles}, 3), got {positions.shape}")
    # memory-bound: one thread up to ~10^5 particles (a parallel region costs more there)
    boxes = _leaf_bboxes if tree.num_particles > PARALLEL_REFRESH_PARTICLES else _leaf_bboxes_serial
    boxes(positions, tree.order, tree.dim, tree.leaves, tree.node_start, tree.node_count, tree.node_bbox_min,
          tree.node_bbox_max)
    stray = _particles_in_stray_leaves(tree.dim, tree.periodic, tree.box_size, tree.leaves, tree.node_count,
                                       tree.node_centre, tree.node_half_size, tree.node_bbox_min,
                                       tree.node_bbox_max, float(margin), float(reach))
    if stray < 0 or stray > stray_fraction * tree.num_particles:
        return False
    _merge_up_bboxes(tree.dim, tree.node_first_child, tree.node_num_children, tree.node_bbox_min, tree.node_bbox_max)
    return True


_STRUCTURE_FIELDS = ("node_start", "node_count", "node_first_child", "node_num_children", "node_level", "node_centre",
                     "node_half_size", "leaves")


PARALLEL_REFRESH_PARTICLES = 100_000
"""From this many particles :func:`refresh_octree` finds the leaf boxes on every thread."""


def octree_structure(tree: Octree) -> dict[str, np.ndarray]:
    """The arrays that define which particles each node holds (not the boxes or ``node_hmax``,
    which :func:`refresh_octree` and :func:`update_node_hmax` recompute): enough to store a tree
    of identity order and rebuild it with :func:`octree_from_structure`."""
    return {name: getattr(tree, name) for name in _STRUCTURE_FIELDS}


def octree_from_structure(dim: int, periodic: bool, box_size, structure: dict) -> Octree:
    """A tree of identity order from :func:`octree_structure`; its boxes are zero until
    :func:`refresh_octree`."""
    missing = sorted(set(_STRUCTURE_FIELDS) - set(structure))
    if missing:
        raise ValueError(f"tree structure lacks {missing}")
    arrays = {name: np.ascontiguousarray(structure[name]) for name in _STRUCTURE_FIELDS}
    num_nodes = arrays["node_start"].size
    if arrays["node_centre"].shape != (num_nodes, 3) or any(
            arrays[name].shape != (num_nodes,) for name in _STRUCTURE_FIELDS if name not in ("node_centre", "leaves")):
        raise ValueError(f"tree structure arrays disagree on the number of nodes ({num_nodes})")
    lengths = np.zeros(3)
    if periodic:
        lengths[:dim] = np.broadcast_to(np.asarray(box_size, dtype=np.float64), (dim,))
    root_count = int(arrays["node_count"][0]) if num_nodes else 0
    return Octree(dim=dim, periodic=bool(periodic), box_size=lengths, order=np.arange(root_count, dtype=np.int64),
                  node_bbox_min=np.zeros((num_nodes, 3)), node_bbox_max=np.zeros((num_nodes, 3)),
                  node_hmax=np.zeros(num_nodes), **arrays)


def identity_order(tree: Octree) -> Octree:
    """The same tree for particle arrays already reordered with ``array[tree.order]``."""
    return tree._replace(order=np.arange(tree.num_particles, dtype=np.int64))


@nb.njit(cache=True)
def _hmax_up(first_child, num_children, node_hmax):
    for node in range(first_child.size - 1, -1, -1):
        if first_child[node] < 0:
            continue
        hm = 0.0
        for c in range(first_child[node], first_child[node] + num_children[node]):
            if node_hmax[c] > hm:
                hm = node_hmax[c]
        node_hmax[node] = hm


def update_node_hmax(tree: Octree, smoothing_length: np.ndarray) -> None:
    """Refresh ``tree.node_hmax`` with the largest smoothing length under each node."""
    tree.node_hmax[tree.leaves] = leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, smoothing_length)
    _hmax_up(tree.node_first_child, tree.node_num_children, tree.node_hmax)


@nb.njit(inline="always", cache=True)
def box_distance2(dim, periodic, box_size, amin, amax, bmin, bmax):
    """Squared distance between two axis-aligned boxes (0 if they overlap), nearest image if periodic."""
    d2 = 0.0
    for d in range(dim):
        ca = 0.5 * (amin[d] + amax[d])
        cb = 0.5 * (bmin[d] + bmax[d])
        sep = ca - cb
        if periodic:
            length = box_size[d]
            if sep > 0.5 * length:
                sep -= length
            elif sep < -0.5 * length:
                sep += length
        gap = abs(sep) - 0.5 * (amax[d] - amin[d]) - 0.5 * (bmax[d] - bmin[d])
        if gap > 0.0:
            d2 += gap * gap
    return d2


@nb.njit(inline="always", cache=True)
def _walk_leaf(dim, periodic, box_size, leaf, radius_leaf, first_child, num_children, bbox_min, bbox_max, node_hmax,
               symmetric, stack, out, write):
    """Depth-first walk for one leaf: the leaves closer than the search radius to its box.  Writes
    them to ``out[write:]`` unless ``out`` is empty (a counting pass); returns their number, or -1
    when ``out`` has no room left."""
    top = 1
    stack[0] = 0
    found = 0
    store = out.size > 0
    while top > 0:
        top -= 1
        node = stack[top]
        radius = radius_leaf
        if symmetric and node_hmax[node] > radius:
            radius = node_hmax[node]
        d2 = box_distance2(dim, periodic, box_size, bbox_min[leaf], bbox_max[leaf], bbox_min[node], bbox_max[node])
        if d2 >= radius * radius:
            continue
        if first_child[node] < 0:
            if store:
                if write + found >= out.size:
                    return -1  # out of room (serial pass): the caller grows ``out`` and walks again
                out[write + found] = node
            found += 1
        else:
            for c in range(first_child[node], first_child[node] + num_children[node]):
                stack[top] = c
                top += 1
    return found


@nb.njit(cache=True, parallel=True)
def _interaction_list_rows(
    dim, periodic, box_size, leaves, first_child, num_children, bbox_min, bbox_max, node_hmax,
    search_radius, symmetric, rows, slots,
):
    """Walk the leaves ``rows`` (positions in ``leaves``) in parallel, leaf ``rows[k]``'s list into
    ``slots[k]``; returns their lengths, -1 where a list overflowed its row."""
    found = np.empty(rows.size, dtype=np.int64)
    for k in nb.prange(rows.size):
        li = rows[k]
        stack = np.empty(4096, dtype=np.int64)
        found[k] = _walk_leaf(dim, periodic, box_size, leaves[li], search_radius[li], first_child, num_children,
                              bbox_min, bbox_max, node_hmax, symmetric, stack, slots[k], 0)
    return found


@nb.njit(cache=True)
def _gather_rows(rows, found, slots, offsets, out):
    """Copy the walked lists ``slots[k, :found[k]]`` of leaves ``rows[k]`` to their CSR places."""
    for k in range(rows.size):
        if found[k] >= 0:
            start = offsets[rows[k]]
            for q in range(found[k]):
                out[start + q] = slots[k, q]


@nb.njit(cache=True)
def _interaction_lists_serial(
    dim, periodic, box_size, leaves, first_child, num_children, bbox_min, bbox_max, node_hmax,
    search_radius, symmetric, leaf_mask, offsets, capacity,
):
    """One pass, one thread: for a few masked leaves, where a parallel region costs more than the walks."""
    out = np.empty(max(capacity, 16), dtype=np.int64)
    stack = np.empty(4096, dtype=np.int64)
    offsets[0] = 0
    for li in range(leaves.size):
        found = 0
        if leaf_mask[li]:
            found = _walk_leaf(dim, periodic, box_size, leaves[li], search_radius[li], first_child, num_children,
                               bbox_min, bbox_max, node_hmax, symmetric, stack, out, offsets[li])
            while found < 0:
                grown = np.empty(2 * out.size, dtype=np.int64)
                grown[: out.size] = out
                out = grown
                found = _walk_leaf(dim, periodic, box_size, leaves[li], search_radius[li], first_child,
                                   num_children, bbox_min, bbox_max, node_hmax, symmetric, stack, out, offsets[li])
        offsets[li + 1] = offsets[li] + found
    return out[: offsets[leaves.size]].copy()


SERIAL_LIST_LEAVES = 32
"""Masks of fewer leaves get their interaction lists from one serial pass (block steps with few
active particles); more leaves are walked in parallel, each into its own row of a table."""

LIST_ROW_WIDTH = 64
"""First width of those rows (leaves); lists that overflow it are walked again in rows four times as wide."""


def interaction_lists(tree: Octree, search_radius: np.ndarray, symmetric: bool, leaf_mask: np.ndarray | None = None):
    """Leaves whose particles may interact with each leaf of the tree.

    For leaf ``l`` (position ``li`` in ``tree.leaves``) the list holds every leaf
    whose bounding box comes closer than ``search_radius[li]`` (gather) or than
    ``max(search_radius[li], node_hmax)`` (``symmetric``: j may also reach i with
    its own support) to leaf l's bounding box.  Returns CSR ``(offsets, nodes)``:
    the neighbour leaves of ``tree.leaves[li]`` are ``nodes[offsets[li]:offsets[li+1]]``.
    ``symmetric`` needs :func:`update_node_hmax` first.  ``leaf_mask`` (bool per
    leaf): build lists only for these leaves (the others get empty lists).
    """
    search_radius = np.ascontiguousarray(search_radius, dtype=np.float64)
    if leaf_mask is None:
        leaf_mask = np.ones(tree.leaves.size, dtype=np.bool_)
    leaf_mask = np.ascontiguousarray(leaf_mask, dtype=np.bool_)
    args = (
        tree.dim, tree.periodic, tree.box_size, tree.leaves, tree.node_first_child, tree.node_num_children,
        tree.node_bbox_min, tree.node_bbox_max, tree.node_hmax, search_radius, symmetric,
    )
    offsets = np.zeros(tree.leaves.size + 1, dtype=np.int64)
    masked = int(np.count_nonzero(leaf_mask))
    if masked < SERIAL_LIST_LEAVES:
        nodes = _interaction_lists_serial(*args, leaf_mask, offsets, 64 * masked)
        return offsets, nodes
    # One walk per leaf (no counting pass): each list goes into its own row, and the few that do
    # not fit are walked again in wider rows.
    walked = []
    rows = np.flatnonzero(leaf_mask).astype(np.int64)
    width = LIST_ROW_WIDTH
    while rows.size:
        slots = np.empty((rows.size, width), dtype=np.int64)
        found = _interaction_list_rows(*args, rows, slots)
        walked.append((rows, found, slots))
        offsets[rows + 1] = np.maximum(found, 0)
        rows = rows[found < 0]
        width *= 4
    np.cumsum(offsets[1:], out=offsets[1:])
    nodes = np.empty(offsets[-1], dtype=np.int64)
    for rows, found, slots in walked:
        _gather_rows(rows, found, slots, offsets, nodes)
    return offsets, nodes


PARALLEL_LEAF_PASS = 8192
"""From this many leaves the per-leaf passes (:func:`leaf_hmax`, :func:`leaves_with`) run on every
thread; below it they are memory-bound passes that one thread finishes before the others start."""


@nb.njit(inline="always", cache=True)
def _leaf_max(order, node, start, count, values):
    hm = 0.0
    for k in range(start[node], start[node] + count[node]):
        v = values[order[k]]
        if v > hm:
            hm = v
    return hm


@nb.njit(inline="always", cache=True)
def _leaf_any(order, node, start, count, flag):
    for k in range(start[node], start[node] + count[node]):
        if flag[order[k]]:
            return True
    return False


@nb.njit(cache=True)
def _leaf_hmax_serial(order, leaves, start, count, smoothing_length, out):
    for li in range(leaves.size):
        out[li] = _leaf_max(order, leaves[li], start, count, smoothing_length)


@nb.njit(cache=True, parallel=True)
def _leaf_hmax_parallel(order, leaves, start, count, smoothing_length, out):
    for li in nb.prange(leaves.size):
        out[li] = _leaf_max(order, leaves[li], start, count, smoothing_length)


@nb.njit(cache=True)
def _leaves_with_serial(order, leaves, start, count, flag, out):
    for li in range(leaves.size):
        out[li] = _leaf_any(order, leaves[li], start, count, flag)


@nb.njit(cache=True, parallel=True)
def _leaves_with_parallel(order, leaves, start, count, flag, out):
    for li in nb.prange(leaves.size):
        out[li] = _leaf_any(order, leaves[li], start, count, flag)


def _per_leaf(serial, parallel, order, leaves, start, count, values, dtype) -> np.ndarray:
    out = np.empty(leaves.size, dtype=dtype)
    (parallel if leaves.size >= PARALLEL_LEAF_PASS else serial)(order, leaves, start, count, values, out)
    return out


def leaf_hmax(order, leaves, start, count, smoothing_length) -> np.ndarray:
    """Largest smoothing length in each leaf (indexed like ``tree.leaves``)."""
    return _per_leaf(_leaf_hmax_serial, _leaf_hmax_parallel, order, leaves, start, count, smoothing_length,
                     np.float64)


def leaves_with(order, leaves, start, count, flag) -> np.ndarray:
    """True for each leaf holding at least one particle with ``flag`` set."""
    return _per_leaf(_leaves_with_serial, _leaves_with_parallel, order, leaves, start, count, flag, np.bool_)


def chunk_schedule(num_items: int, num_threads: int, chunks_per_thread: int = 16):
    """Split ``num_items`` loop iterations into contiguous chunks and order them so that each thread's
    block of iterations (numba hands each thread one contiguous range of a ``prange``) samples chunks
    from the whole curve: neighbouring regions of unequal cost, e.g. the clustered active particles
    of a block step, are spread over the threads.  Returns (chunk bounds, chunk order)."""
    nchunks = max(1, min(num_items, num_threads * chunks_per_thread))
    bounds = np.linspace(0, num_items, nchunks + 1).round().astype(np.int64)
    per_thread = -(-nchunks // num_threads)
    order = np.arange(per_thread * num_threads).reshape(per_thread, num_threads).T.ravel()
    return bounds, order[order < nchunks].astype(np.int64)


def balanced_rows(leaf_mask: np.ndarray, num_threads: int) -> np.ndarray:
    """Positions (in ``tree.leaves``) of the leaves with ``leaf_mask`` set, in the order in which a
    ``prange`` over them gives every thread a share of the whole curve (:func:`chunk_schedule`):
    each leaf's work is independent, so the order changes no result."""
    rows = np.flatnonzero(leaf_mask).astype(np.int64)
    if num_threads <= 1 or rows.size <= num_threads:
        return rows
    bounds, order = chunk_schedule(rows.size, num_threads)
    return np.concatenate([rows[bounds[c]:bounds[c + 1]] for c in order])
