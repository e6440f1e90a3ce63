"""Smoothing-length solver and neighbour bookkeeping (theory.md §1.3–1.5).

Two ways to choose the support radius H_i of each gas particle:

* ``"count"`` (the paper's fiducial method, §1.4): the number of particles with
  r_ij < H_i (i itself included) lies in ``[target - tolerance, target + tolerance]``
  (128 ± 8 in 3D).  A particle already inside the window keeps its H; otherwise H
  is set exactly between the ``target``-th and ``target+1``-th nearest distances,
  which needs no iteration once the candidates are known.
* ``"smoothed"`` (Springel & Hernquist 2002, §1.5): N_sph(H) = V_D H^D sum_j W(r_ij, H)
  equals ``target`` to a relative ``tolerance``; Newton–Raphson in ln H with a
  bisection fallback inside a bracket.

Candidates come from the leaf interaction lists of :mod:`disph.tree`, narrowed per run of
``GROUP_SIZE`` particles as in the density loop; a particle whose H would leave its leaf's
search radius is retried with a larger one, and only unconverged particles are processed
again, all together in one pass over their leaves.  From the tree's first guess
(:func:`smoothing_length_from_tree`) a lattice settles in one pass costing about one density
loop (BENCHMARKS.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from .kernels import DEFAULT_KERNEL, VOLUME_UNIT_SPHERE, kernel_dw, kernel_w
from .tree import (
    SERIAL_LIST_LEAVES,
    Octree,
    balanced_rows,
    identity_order,
    interaction_lists,
    leaf_hmax,
    leaves_with,
)

COUNT = 0
SMOOTHED = 1
_MODES = {"count": COUNT, "smoothed": SMOOTHED}

DEFAULT_NEIGHBOURS = {1: (8.0, 1.0), 2: (32.0, 2.0), 3: (128.0, 8.0)}
"""Default (target, tolerance) of the neighbour number per dimension (theory.md §1.3)."""


@dataclass(frozen=True)
class NeighbourSettings:
    """How smoothing lengths are chosen.

    ``mode``: ``"count"`` (integer neighbour count in ``target ± tolerance``) or
    ``"smoothed"`` (N_sph = target with relative tolerance ``tolerance / target``).
    ``kernel``: kernel name (used by the smoothed mode).
    """

    target: float = 128.0
    tolerance: float = 8.0
    mode: str = "count"
    kernel: str = DEFAULT_KERNEL
    max_iterations: int = 60

    def __post_init__(self):
        if self.mode not in _MODES:
            raise ValueError(f"neighbour mode must be one of {sorted(_MODES)}, got {self.mode!r}")
        if not (self.target >= 1.0):
            raise ValueError(f"neighbour target must be >= 1, got {self.target}")
        if not (0.0 <= self.tolerance < self.target):
            raise ValueError(f"neighbour tolerance must be in [0, target), got {self.tolerance}")

    @classmethod
    def for_dimension(cls, dim: int, **overrides) -> NeighbourSettings:
        target, tolerance = DEFAULT_NEIGHBOURS[dim]
        values = {"target": target, "tolerance": tolerance}
        if dim < 3:
            values["mode"] = "smoothed"  # theory.md §1.3 [choice]
            values["tolerance"] = 1e-3 * target
        values.update(overrides)
        return cls(**values)


@nb.njit(cache=True)
def _insertion_select(values, k):
    """Return the k-th smallest (0-based) of ``values`` (modifies order)."""
    lo = 0
    hi = values.size - 1
    while hi > lo:
        pivot = values[(lo + hi) >> 1]
        a = lo
        b = hi
        while a <= b:
            while values[a] < pivot:
                a += 1
            while values[b] > pivot:
                b -= 1
            if a <= b:
                tmp = values[a]
                values[a] = values[b]
                values[b] = tmp
                a += 1
                b -= 1
        if k <= b:
            hi = b
        elif k >= a:
            lo = a
        else:
            return values[k]
    return values[k]


@nb.njit(inline="always", cache=True)
def nearest_image_distances(dim, periodic, box_size, xi0, xi1, xi2, cand_x, cand_y, cand_z, m, r2_buf):
    """r2_buf[k] = |x_i - x_k|^2 for the first m candidates at positions ``cand_*`` (absolute, or
    all relative to one point as ``x_i`` is).

    Periodic: per dimension s = x_i - x_k, minus the box length L if s > L/2, plus L if
    s < -L/2 (the nearest image), written with selects instead of branches so that the loop
    vectorises; r^2 sums s^2 in dimension order."""
    if periodic:
        l0 = box_size[0]
        l1 = box_size[1] if dim > 1 else 0.0
        l2 = box_size[2] if dim > 2 else 0.0
        for k in range(m):
            s0 = xi0 - cand_x[k]
            s0 = s0 - l0 if s0 > 0.5 * l0 else (s0 + l0 if s0 < -0.5 * l0 else s0)
            r2 = s0 * s0
            if dim > 1:
                s1 = xi1 - cand_y[k]
                s1 = s1 - l1 if s1 > 0.5 * l1 else (s1 + l1 if s1 < -0.5 * l1 else s1)
                r2 += s1 * s1
            if dim > 2:
                s2 = xi2 - cand_z[k]
                s2 = s2 - l2 if s2 > 0.5 * l2 else (s2 + l2 if s2 < -0.5 * l2 else s2)
                r2 += s2 * s2
            r2_buf[k] = r2
    else:
        fill_distances(dim, xi0, xi1, xi2, cand_x, cand_y, cand_z, m, r2_buf)


@nb.njit(inline="always", cache=True)
def _count_below(r2_buf, m, limit2):
    """How many of ``r2_buf[:m]`` are below ``limit2`` (branch-free)."""
    count = 0
    for k in range(m):
        count += 1 if r2_buf[k] < limit2 else 0
    return count


@nb.njit(inline="always", cache=True)
def _compact_below(r2_buf, m, limit2, out):
    """Copy the values of ``r2_buf[:m]`` below ``limit2`` to ``out``, in their order; returns their number."""
    count = 0
    for k in range(m):
        out[count] = r2_buf[k]
        count += 1 if r2_buf[k] < limit2 else 0
    return count


@nb.njit(inline="always", cache=True)
def _count_mode_h(h, cnt, buf, m, rmax, target, tolerance):
    """theory.md §1.4: keep H inside the window, else jump to the exact count.  ``buf[:m]`` holds
    squared distances (reordered here).  Returns (H, count), or (-1, 0) when the candidates within
    ``rmax`` do not suffice."""
    if cnt >= target - tolerance and cnt <= target + tolerance and h <= rmax:
        return h, cnt
    ntarget = int(target + 0.5)
    if m <= ntarget:
        return -1.0, 0
    h, _r_out = exact_count_h(buf, m, ntarget)
    if h >= rmax:
        return -1.0, 0
    return h, _count_below(buf, m, h * h)


@nb.njit(inline="always", cache=True)
def exact_count_h(buf, m, ntarget):
    """theory.md §1.4: H halfway between the ``ntarget``-th and the next smallest distance of the
    squared distances ``buf[:m]`` (m > ntarget; reordered here), and that next distance.  Both
    depend only on the values, not on their order."""
    r_in = math.sqrt(_insertion_select(buf[:m], ntarget - 1))
    # the selection leaves buf partitioned about position ntarget - 1: the next distance is the
    # smallest of the rest
    r2_out = buf[ntarget]
    for a in range(ntarget + 1, m):
        r2_out = min(r2_out, buf[a])
    r_out = math.sqrt(r2_out)
    if r_out > r_in:
        return 0.5 * (r_in + r_out), r_out
    return r_in * (1.0 + 1e-10) + 1e-300, r_out  # degenerate distances: include the tie


@nb.njit(inline="always", cache=True)
def count_h_from_group(dim, periodic, box_size, x, i, h_i, reach, slack, r2_rel, mg, group_index, target,
                       tolerance, cand_x, cand_y, cand_z, buf):
    """The count-mode H (theory.md §1.4) of particle ``i`` from a pair loop's group candidates,
    bitwise what :func:`solve_smoothing_lengths` would give it, or -1 when these candidates cannot
    show that (the solver then takes the particle).

    ``r2_rel[:mg]``: the squared distances of the group's candidates ``group_index[:mg]`` as the
    loop computed them (relative to a leaf centre), complete below ``reach`` (the group's largest
    H).  The solver's distances are taken from absolute positions (:func:`nearest_image_distances`),
    which differ from these by at most ``slack``; so the answer is used only where every particle
    it depends on lies more than ``slack`` inside ``reach``.  -1 also when i's count with these
    distances is inside the window after all (the solver decides those)."""
    if h_i >= reach - slack:
        return -1.0
    reach2 = reach * reach
    n = 0
    for k in range(mg):  # the candidates known to be complete, with their absolute positions
        j = group_index[k]
        cand_x[n] = x[j, 0]
        cand_y[n] = x[j, 1] if dim > 1 else 0.0
        cand_z[n] = x[j, 2] if dim > 2 else 0.0
        n += 1 if r2_rel[k] < reach2 else 0
    xi1 = x[i, 1] if dim > 1 else 0.0
    xi2 = x[i, 2] if dim > 2 else 0.0
    nearest_image_distances(dim, periodic, box_size, x[i, 0], xi1, xi2, cand_x, cand_y, cand_z, n, buf)
    count = _count_below(buf, n, h_i * h_i)
    if count >= target - tolerance and count <= target + tolerance:
        return -1.0
    ntarget = int(target + 0.5)
    if n <= ntarget:
        return -1.0
    h, r_out = exact_count_h(buf, n, ntarget)
    if max(h, r_out) >= reach - slack:
        return -1.0  # a particle beyond the complete candidates could be nearer than r_out
    return h


@nb.njit(inline="always", cache=True)
def _smoothed_mode_h(kernel_id, dim, h, buf, m, rmax, target, tolerance, volume_unit, max_iterations):
    """theory.md §1.5: Newton–Raphson on F(H) = N_sph(H) - target in ln H, with a bracket.  ``buf[:m]``
    holds squared distances (overwritten by distances).  Returns (H, count); H < 0 when the candidates
    within ``rmax`` do not reach the target."""
    for a in range(m):
        buf[a] = math.sqrt(buf[a])
    nsph_max, _d, cnt = _nsph(kernel_id, dim, buf, m, rmax, volume_unit)
    if nsph_max - target < -tolerance:
        return -1.0, cnt
    lo = 0.0
    hi = rmax
    if h > rmax:
        h = rmax
    for _ in range(max_iterations):
        nsph, dfdlnh, cnt = _nsph(kernel_id, dim, buf, m, h, volume_unit)
        f = nsph - target
        if abs(f) <= tolerance or (hi - lo) < 1e-12 * h:
            break
        if f < 0.0:
            lo = h
        else:
            hi = h
        hnew = h * math.exp(-f / dfdlnh) if dfdlnh > 0.0 else 2.0 * h
        if not (lo < hnew < hi):
            hnew = 0.5 * (lo + hi) if lo > 0.0 else 0.5 * h
        h = hnew
    return h, cnt


@nb.njit(inline="always", cache=True)
def _solve_particle(i, mode, kernel_id, dim, periodic, box_size, x, smoothing_length, cand_x, cand_y, cand_z, mg,
                    rmax, target, tolerance, volume_unit, max_iterations, r2_buf, buf, neighbour_count, pending,
                    needs_more):
    """H of pending particle ``i`` from the ``mg`` candidates at ``cand_*`` (a superset of those
    within ``rmax``).  Sets ``needs_more[i]`` when the candidates within ``rmax`` do not suffice."""
    h = smoothing_length[i]
    xi1 = x[i, 1] if dim > 1 else 0.0
    xi2 = x[i, 2] if dim > 2 else 0.0
    nearest_image_distances(dim, periodic, box_size, x[i, 0], xi1, xi2, cand_x, cand_y, cand_z, mg, r2_buf)
    rmax2 = rmax * rmax
    m = _compact_below(r2_buf, mg, rmax2, buf)  # the candidates within rmax, in list order
    if mode == COUNT:
        cnt = _count_below(buf, m, h * h)
        h, cnt = _count_mode_h(h, cnt, buf, m, rmax, target, tolerance)
    else:
        h, cnt = _smoothed_mode_h(kernel_id, dim, h, buf, m, rmax, target, tolerance, volume_unit, max_iterations)
        if h < 0.0:
            smoothing_length[i] = rmax
    needs_more[i] = h < 0.0
    if h >= 0.0:
        smoothing_length[i] = h
        neighbour_count[i] = cnt
        pending[i] = False


@nb.njit(inline="always", cache=True)
def leaf_has_flagged(flag, leaf, node_start, node_count):
    """True if a particle of ``leaf`` (arrays in tree order) has ``flag`` set: the loops' test before
    they allocate a leaf's buffers, so a block step's few active leaves cost O(active) there."""
    for k in range(node_start[leaf], node_start[leaf] + node_count[leaf]):
        if flag[k]:
            return True
    return False


@nb.njit(cache=True, error_model="numpy")
def _solve_leaf(
    li, mode, kernel_id, dim, periodic, box_size, x, smoothing_length, pending, leaves, node_start, node_count,
    bbox_min, bbox_max, offsets, nodes, search_radius, slack, target, tolerance, volume_unit, max_iterations,
    neighbour_count, needs_more,
):
    """The pending particles of leaf position ``li`` (arrays in tree order).

    The candidates of the leaf's list closer than its search radius to its box are gathered
    once; per run of ``GROUP_SIZE`` particles they are narrowed to the group's box (as in the
    density loop), and each particle's distances are computed over that short contiguous table.
    Both filters are widened by ``slack`` (a bound on the round-off of the differences) and
    dropped where the search radius comes close to half a periodic box, so the particle's own
    test ``r_ij < rmax`` sees exactly the candidates, in the order, that a scan of the whole
    list would: H is bitwise independent of the narrowing.

    Compiled on its own (not inlined into :func:`_solve_pass`): the parallel pass around it
    then compiles in a fraction of the time."""
    leaf = leaves[li]
    if not leaf_has_flagged(pending, leaf, node_start, node_count):
        return  # no pending particle in the leaf
    first = node_start[leaf]
    last = first + node_count[leaf]
    centre, box_lo, box_hi = np.zeros(3), np.zeros(3), np.zeros(3)
    leaf_centre_box(dim, bbox_min, bbox_max, leaf, centre, box_lo, box_hi)
    pending_lo, pending_hi = np.zeros(3), np.zeros(3)
    if flagged_box(dim, x, centre, smoothing_length, pending, first, last, pending_lo, pending_hi) < 0.0:
        return  # no pending particle in the leaf
    total = count_leaf_candidates(li, offsets, nodes, node_count)
    rel_x, rel_y, rel_z = np.empty(total), np.empty(total), np.empty(total)
    index = np.empty(total, dtype=np.int64)
    rmax = search_radius[li]
    reach = rmax * (1.0 + 1e-10) + slack
    if periodic and not images_about_centre_suffice(dim, box_size, bbox_min, bbox_max, leaf, reach):
        reach = np.inf  # the images about the centre may not be the nearest ones: no filters
    if reach < np.inf:  # gather about the pending particles only (their groups' boxes lie inside)
        box_lo, box_hi = pending_lo, pending_hi
    m = gather_leaf_candidates(dim, periodic, box_size, x, smoothing_length, li, offsets, nodes, node_start,
                               node_count, bbox_min, bbox_max, np.empty(0), centre, box_lo, box_hi, reach, False,
                               rel_x, rel_y, rel_z, index)
    r2_buf, buf = np.empty(m), np.empty(m)
    keep = np.empty(m, dtype=np.int64)
    group_x, group_y, group_z = np.empty(m), np.empty(m), np.empty(m)
    group_index = np.empty(m, dtype=np.int64)
    cand_x, cand_y, cand_z = np.zeros(m), np.zeros(m), np.zeros(m)
    for lo in range(first, last, GROUP_SIZE):
        hi = min(lo + GROUP_SIZE, last)
        box = group_box(dim, x, centre, smoothing_length, pending, lo, hi)
        if box[6] < 0.0:
            continue  # no pending particle in the group
        box = (box[0], box[1], box[2], box[3], box[4], box[5], reach)
        mg = narrow_candidates(dim, box, smoothing_length, False, False, box_size, rel_x, rel_y, rel_z, index, m,
                               r2_buf, keep, group_x, group_y, group_z, group_index)
        for t in range(mg):
            j = group_index[t]
            cand_x[t] = x[j, 0]
            if dim > 1:
                cand_y[t] = x[j, 1]
            if dim > 2:
                cand_z[t] = x[j, 2]
        for i in range(lo, hi):
            if pending[i]:
                _solve_particle(i, mode, kernel_id, dim, periodic, box_size, x, smoothing_length, cand_x, cand_y,
                                cand_z, mg, rmax, target, tolerance, volume_unit, max_iterations, r2_buf, buf,
                                neighbour_count, pending, needs_more)


@nb.njit(cache=True, parallel=True)
def _solve_pass(
    mode, kernel_id, dim, periodic, box_size, x, smoothing_length, pending, rows, leaves, node_start, node_count,
    bbox_min, bbox_max, offsets, nodes, search_radius, slack, target, tolerance, volume_unit, max_iterations,
    neighbour_count, needs_more,
):
    """One pass over the leaves ``rows`` holding pending particles (:func:`_solve_leaf`;
    :func:`disph.tree.balanced_rows`).  Sets ``needs_more[i]`` when the candidates within the
    leaf's search radius were too few for i.  The caller runs it on one thread for a few leaves
    (``numba.set_num_threads``)."""
    for k in nb.prange(rows.size):
        _solve_leaf(rows[k], mode, kernel_id, dim, periodic, box_size, x, smoothing_length, pending, leaves,
                    node_start, node_count, bbox_min, bbox_max, offsets, nodes, search_radius, slack, target,
                    tolerance, volume_unit, max_iterations, neighbour_count, needs_more)


@nb.njit(inline="always", cache=True)
def _nsph(kernel_id, dim, buf, m, h, volume_unit):
    """N_sph(H), H dN_sph/dH (theory.md §1.5) and the integer count for distances ``buf[:m]``."""
    wsum = 0.0
    dsum = 0.0
    cnt = 0
    for a in range(m):
        q = buf[a] / h
        if q < 1.0:
            wsum += kernel_w(kernel_id, dim, q)
            dsum += -q * kernel_dw(kernel_id, dim, q)
            cnt += 1
    return volume_unit * wsum, volume_unit * dsum, cnt


def solve_smoothing_lengths(
    tree: Octree,
    positions: np.ndarray,
    smoothing_length: np.ndarray,
    settings: NeighbourSettings,
    active: np.ndarray | None = None,
    return_passes: bool = False,
):
    """Update ``smoothing_length`` in place for the active particles; return neighbour counts
    (and, with ``return_passes``, the number of passes over the pending particles' leaves).

    ``positions`` (N, 3) and ``smoothing_length`` (N,) are indexed like the tree's
    particles.  ``smoothing_length`` must hold a positive first guess (any scale:
    the solver grows or shrinks the search radius as needed).  All unconverged particles
    are iterated together, one pass over their leaves per round.  Raises ValueError
    if there are fewer particles than the neighbour target, or if a particle would
    need a support larger than half the periodic box.
    """
    n = positions.shape[0]
    if n < settings.target + (settings.tolerance if settings.mode == "count" else 0.0):
        raise ValueError(
            f"{n} gas particles cannot reach the neighbour target {settings.target:g}; "
            "use more particles or lower the neighbour target"
        )
    bad = np.flatnonzero(~(smoothing_length > 0) | ~np.isfinite(smoothing_length))
    if bad.size:
        raise ValueError(f"smoothing_length[{bad[0]}] = {smoothing_length[bad[0]]!r}: the first guess must be positive")
    pending = np.ones(n, dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_).copy()
    # the passes run in tree order (contiguous leaves); the engine's tree already is
    order = tree.order
    reordered = not np.array_equal(order, np.arange(n))
    x = np.ascontiguousarray(positions[order] if reordered else positions, dtype=np.float64)
    h = smoothing_length[order] if reordered else smoothing_length
    sorted_tree = identity_order(tree) if reordered else tree
    try:
        counts, passes = _solve_in_tree_order(sorted_tree, x, h, pending[order] if reordered else pending, settings,
                                              order)
    finally:
        if reordered:
            smoothing_length[order] = h
    if reordered:
        counts[order] = counts.copy()
    return (counts, passes) if return_passes else counts


def _solve_in_tree_order(tree: Octree, x: np.ndarray, h: np.ndarray, pending: np.ndarray,
                         settings: NeighbourSettings, caller_index: np.ndarray) -> tuple[np.ndarray, int]:
    """:func:`solve_smoothing_lengths` for arrays in the order of ``tree`` (identity order);
    errors name particles by ``caller_index`` (their index in the caller's arrays).
    Returns (neighbour counts, passes)."""
    from .kernels import kernel_id

    n = x.shape[0]
    dim = tree.dim
    counts = np.zeros(n, dtype=np.int64)
    needs_more = np.zeros(n, dtype=np.bool_)
    kid = kernel_id(settings.kernel)
    mode = _MODES[settings.mode]
    volume_unit = VOLUME_UNIT_SPHERE[dim - 1]
    half_box = 0.5 * tree.box_size[:dim].min() if tree.periodic else np.inf
    # bound on the round-off of a coordinate difference: widens the candidate filters (see _solve_leaf)
    slack = 1e-10 * max(float(x[:, :dim].max()), -float(x[:, :dim].min()), float(tree.box_size[:dim].max()))
    grow = np.ones(tree.leaves.size)
    # Count mode (theory.md §1.4: H from the count, whatever radius holds its candidates): a guess far
    # above the leaf's number-density H would scan (guess / H)^3 times the candidates needed, so the
    # first radius is capped; a leaf whose radius was too small retries with at least 1.26 times that
    # H instead of creeping up from a guess far below it.
    density_h = _leaf_density_h(tree, settings.target) if mode == COUNT else np.full(tree.leaves.size, np.inf)
    floor = np.zeros(tree.leaves.size)
    threads = nb.get_num_threads()
    for passes in range(1, 201):
        base = np.minimum(leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, h) * 1.26,
                          FIRST_SEARCH_CAP * density_h)
        search = np.maximum(base * grow, floor)
        if tree.periodic:
            search = np.minimum(search, half_box)
        mask = leaves_with(tree.order, tree.leaves, tree.node_start, tree.node_count, pending)
        offsets, nodes = interaction_lists(tree, search, symmetric=False, leaf_mask=mask)
        # a few leaves: one thread (waking the others costs more than the work)
        pass_threads = 1 if np.count_nonzero(mask) < SERIAL_LIST_LEAVES else threads
        nb.set_num_threads(pass_threads)
        try:
            _solve_pass(mode, kid, dim, tree.periodic, tree.box_size, x, h, pending,
                        balanced_rows(mask, pass_threads), tree.leaves, tree.node_start,
                        tree.node_count, tree.node_bbox_min, tree.node_bbox_max, offsets, nodes, search, slack,
                        float(settings.target), float(settings.tolerance), volume_unit, settings.max_iterations,
                        counts, needs_more)
        finally:
            nb.set_num_threads(threads)
        if not pending.any():
            return counts, passes
        grown = np.flatnonzero(needs_more)
        if grown.size:
            leaf_of = _leaf_index_of_particles(tree)
            # more is needed than the half box searched (smoothed mode: or than its grown H would search)
            over = needs_more & (search[leaf_of] >= half_box)
            if mode != COUNT:
                over |= needs_more & (h * 1.26 >= half_box)
            if tree.periodic and over.any():
                i = int(caller_index[np.flatnonzero(over)[0]])
                raise ValueError(
                    f"particle {i} needs a smoothing length above half the periodic box "
                    f"({half_box:g}); use more particles or a smaller neighbour target"
                )
            failed = np.unique(leaf_of[grown])
            np.multiply.at(grow, failed, 2.0)
            if mode == COUNT:
                floor[failed] = np.maximum(floor[failed], 1.26 * density_h[failed])
    k = int(np.flatnonzero(pending)[0])
    raise RuntimeError(f"smoothing length of particle {int(caller_index[k])} did not converge (H = {h[k]:g})")


FIRST_SEARCH_CAP = 2.0 * 1.26
"""Count mode: the search radius never starts above this many times the leaf's number-density H
(:func:`smoothing_length_from_tree`); it grows from there where the candidates are too few.
Above twice that H a guess cannot be in the neighbour window unless the leaf's density misleads."""


def _leaf_density_h(tree: Octree, target: float) -> np.ndarray:
    """H of ``target`` neighbours at each leaf's number density (count / cell volume), per leaf."""
    side = np.broadcast_to(2.0 * tree.node_half_size[tree.leaves, None], (tree.leaves.size, tree.dim))
    if tree.periodic:
        side = np.minimum(side, tree.box_size[: tree.dim])  # a cell of a long box may reach past its short sides
    density = tree.node_count[tree.leaves] / side.prod(axis=1)
    return (target / (VOLUME_UNIT_SPHERE[tree.dim - 1] * density)) ** (1.0 / tree.dim)


def _leaf_index_of_particles(tree: Octree) -> np.ndarray:
    """Position in ``tree.leaves`` of each particle's leaf."""
    return _leaf_positions(tree.num_particles, tree.order, tree.leaves, tree.node_start, tree.node_count)


@nb.njit(cache=True)
def _leaf_positions(n, order, leaves, node_start, node_count):
    leaf_of = np.empty(n, dtype=np.int64)
    for li in range(leaves.size):
        for k in range(node_start[leaves[li]], node_start[leaves[li]] + node_count[leaves[li]]):
            leaf_of[order[k]] = li
    return leaf_of


@nb.njit(cache=True)
def _leaf_number_density_guess(dim, periodic, box_size, order, leaves, node_start, node_count, node_half_size,
                               target, volume_unit, flag, smoothing_length):
    for li in range(leaves.size):
        leaf = leaves[li]
        volume = 1.0
        for d in range(dim):
            side = 2.0 * node_half_size[leaf]
            if periodic:
                side = min(side, box_size[d])  # a cell of a long box may reach past its short sides
            volume *= side
        density = node_count[leaf] / volume
        h = (target / (volume_unit * density)) ** (1.0 / dim)
        for k in range(node_start[leaf], node_start[leaf] + node_count[leaf]):
            if flag[order[k]]:
                smoothing_length[order[k]] = h


def smoothing_length_from_tree(tree: Octree, target: float, smoothing_length: np.ndarray,
                               flag: np.ndarray | None = None) -> None:
    """First guess of H for the flagged particles (all if None), in place, from the number
    density of their tree leaf: H = (target / (V_D n_leaf))^(1/D), n_leaf = particles / cell
    volume (theory.md §1.4 step 1 with the local density of the leaf instead of a global one).
    On a lattice a leaf holds whole lattice cells, so the guess is within a few per cent."""
    flags = np.ones(tree.num_particles, dtype=np.bool_) if flag is None else np.ascontiguousarray(flag, dtype=np.bool_)
    _leaf_number_density_guess(tree.dim, tree.periodic, tree.box_size, tree.order, tree.leaves, tree.node_start,
                               tree.node_count, tree.node_half_size, float(target), VOLUME_UNIT_SPHERE[tree.dim - 1],
                               flags, smoothing_length)


def initial_smoothing_length(masses: np.ndarray, density: float | np.ndarray, target: float, dim: int) -> np.ndarray:
    """First guess H = (target m / (V_D rho))^(1/D) (theory.md §1.4 step 1)."""
    return (target * np.asarray(masses) / (VOLUME_UNIT_SPHERE[dim - 1] * np.asarray(density))) ** (1.0 / dim)


@nb.njit(cache=True)
def count_leaf_candidates(li, offsets, nodes, node_count):
    """Number of particles in the interaction list of leaf position ``li``."""
    total = 0
    for c in range(offsets[li], offsets[li + 1]):
        total += node_count[nodes[c]]
    return total


@nb.njit(inline="always", cache=True)
def leaf_centre_box(dim, bbox_min, bbox_max, leaf, centre, box_lo, box_hi):
    """The centre of a leaf's bounding box into ``centre``, the box relative to it into ``box_lo``,
    ``box_hi`` (+-half its extent)."""
    for d in range(dim):
        centre[d] = 0.5 * (bbox_min[leaf, d] + bbox_max[leaf, d])
        box_hi[d] = 0.5 * (bbox_max[leaf, d] - bbox_min[leaf, d])
        box_lo[d] = -box_hi[d]


@nb.njit(inline="always", cache=True)
def flagged_box(dim, x, centre, h, flag, first, last, box_lo, box_hi):
    """:func:`group_box` of the flagged particles of ``first:last`` written into ``box_lo``,
    ``box_hi`` (it holds every group's box); returns their largest ``h``, -1 if none is flagged."""
    box = group_box(dim, x, centre, h, flag, first, last)
    for d in range(dim):
        box_lo[d] = box[d]
        box_hi[d] = box[3 + d]
    return box[6]


@nb.njit(inline="always", cache=True)
def _node_gap2(dim, periodic, box_size, bbox_min, bbox_max, node, centre, box_lo, box_hi):
    """Squared gap between the box ``box_lo:box_hi`` (relative to ``centre``) and a node's box taken
    relative to ``centre`` as :func:`gather_leaf_candidates` takes its particles (at the image nearest
    to ``centre``): a lower bound of every particle's gap there, exactly (the same rounded
    differences, monotone).  An axis along which the node straddles the wrap point gives no gap."""
    gap2 = 0.0
    for d in range(dim):
        lo = bbox_min[node, d] - centre[d]
        hi = bbox_max[node, d] - centre[d]
        if periodic:
            length = box_size[d]
            if lo > 0.5 * length:
                lo -= length
                hi -= length
            elif hi < -0.5 * length:
                lo += length
                hi += length
            elif hi > 0.5 * length or lo < -0.5 * length:
                continue
        g = max(max(box_lo[d] - hi, lo - box_hi[d]), 0.0)
        gap2 += g * g
    return gap2


@nb.njit(cache=True)
def gather_leaf_candidates(dim, periodic, box_size, x, h, li, offsets, nodes, node_start, node_count, bbox_min,
                           bbox_max, node_hmax, centre, box_lo, box_hi, reach, symmetric, rel_x, rel_y, rel_z,
                           index):
    """Copy the candidates of one leaf (its interaction list) into contiguous buffers, relative to
    ``centre``.

    Keeps particle j if the distance from its position relative to ``centre`` (at the image nearest
    to it) to the box ``box_lo:box_hi`` (relative to ``centre``: the leaf's box, or the box of the
    particles a pass computes) is below ``reach`` (or ``max(reach, h[j])`` when ``symmetric``,
    with ``node_hmax`` bounding h[j] per node, as :func:`disph.tree.update_node_hmax` leaves it);
    a listed node whose box is that far skips its particles unread.  Positions are stored as
    x_j - centre with the periodic image applied, so the pair loops need no wrapping:
    dx_ij = (x_i - centre) - rel_j.  Returns the count kept.
    """
    m = 0
    for c in range(offsets[li], offsets[li + 1]):
        node = nodes[c]
        first = node_start[node]
        last = first + node_count[node]
        node_gap2 = _node_gap2(dim, periodic, box_size, bbox_min, bbox_max, node, centre, box_lo, box_hi)
        node_reach = max(reach, node_hmax[node]) if symmetric else reach
        if node_gap2 >= node_reach * node_reach:
            continue
        for j in range(first, last):
            gap2 = 0.0
            r0 = 0.0
            r1 = 0.0
            r2 = 0.0
            for d in range(dim):
                s = x[j, d] - centre[d]
                if periodic:
                    length = box_size[d]
                    if s > 0.5 * length:
                        s -= length
                    elif s < -0.5 * length:
                        s += length
                if d == 0:
                    r0 = s
                elif d == 1:
                    r1 = s
                else:
                    r2 = s
                g = max(max(box_lo[d] - s, s - box_hi[d]), 0.0)
                gap2 += g * g
            limit = reach
            if symmetric and h[j] > limit:
                limit = h[j]
            if gap2 < limit * limit:
                rel_x[m] = r0
                rel_y[m] = r1
                rel_z[m] = r2
                index[m] = j
                m += 1
    return m


@nb.njit(cache=True)
def leaf_candidates(dim, periodic, box_size, x, h, flag, leaf, li, offsets, nodes, node_start, node_count, bbox_min,
                    bbox_max, node_hmax, symmetric):
    """Candidate buffers of one leaf for the neighbour loops (see :func:`gather_leaf_candidates`):
    the candidates within the largest support of the leaf's flagged particles of the box of those
    particles (``max(H, h_j)`` when ``symmetric``), so that a leaf with few flagged particles
    gathers few.

    Returns ``(m, centre, rel_x, rel_y, rel_z, index, wide)``; ``m = -1`` when no particle of the
    leaf is flagged.  ``wide`` (periodic boxes only): the images about the leaf centre may not be
    the nearest ones about each particle (:func:`images_about_centre_suffice`), so the loops take
    them per particle (:func:`narrow_candidates` with ``wrap``); such a leaf gathers about its
    whole box (centred on ``centre``, where the image nearest to the centre is nearest to the box).
    Callers in a ``prange`` pass ``np.int64(li)`` (the index is uint64 there: a second compiled copy).
    """
    centre = np.zeros(3)
    box_lo = np.zeros(3)
    box_hi = np.zeros(3)
    leaf_centre_box(dim, bbox_min, bbox_max, leaf, centre, box_lo, box_hi)
    flagged_lo = np.zeros(3)
    flagged_hi = np.zeros(3)
    reach = flagged_box(dim, x, centre, h, flag, node_start[leaf], node_start[leaf] + node_count[leaf], flagged_lo,
                        flagged_hi)
    if reach < 0.0:
        return -1, centre, np.empty(0), np.empty(0), np.empty(0), np.empty(0, dtype=np.int64), False
    wide = False
    if periodic:
        pair_reach = reach
        if symmetric and images_about_centre_suffice(dim, box_size, bbox_min, bbox_max, leaf, reach):
            for c in range(offsets[li], offsets[li + 1]):  # pairs reach max(H_i, H_j)
                pair_reach = max(pair_reach, node_hmax[nodes[c]])
        wide = not images_about_centre_suffice(dim, box_size, bbox_min, bbox_max, leaf, pair_reach)
    if not wide:
        box_lo, box_hi = flagged_lo, flagged_hi
    total = count_leaf_candidates(li, offsets, nodes, node_count)
    rel_x = np.empty(total)
    rel_y = np.empty(total)
    rel_z = np.empty(total)
    index = np.empty(total, dtype=np.int64)
    m = gather_leaf_candidates(dim, periodic, box_size, x, h, li, offsets, nodes, node_start, node_count, bbox_min,
                               bbox_max, node_hmax, centre, box_lo, box_hi, reach, symmetric, rel_x, rel_y, rel_z,
                               index)
    return m, centre, rel_x, rel_y, rel_z, index, wide


@nb.njit(inline="always", cache=True)
def images_about_centre_suffice(dim, box_size, bbox_min, bbox_max, leaf, pair_reach):
    """Whether the image of each candidate nearest to the leaf centre is its nearest image about
    every particle of the leaf, for pairs closer than ``pair_reach``: true when, along every axis,
    ``pair_reach`` + half the leaf box stays below half the periodic box (then any other image is
    more than half a box from the centre).  With a margin of 1e-10 relative for round-off."""
    for d in range(dim):
        if pair_reach * (1.0 + 1e-10) + 0.5 * (bbox_max[leaf, d] - bbox_min[leaf, d]) >= 0.5 * box_size[d]:
            return False
    return True


@nb.njit(inline="always", cache=True)
def fill_distances(dim, xi0, xi1, xi2, rel_x, rel_y, rel_z, m, r2_buf):
    """r2_buf[k] = |x_i - centre - rel_k|^2 for the first m candidates (branch-free, vectorisable)."""
    for k in range(m):
        d0 = xi0 - rel_x[k]
        r2 = d0 * d0
        if dim > 1:
            d1 = xi1 - rel_y[k]
            r2 += d1 * d1
        if dim > 2:
            d2 = xi2 - rel_z[k]
            r2 += d2 * d2
        r2_buf[k] = r2


@nb.njit(inline="always", cache=True)
def compact_within(r2_buf, m, h2, out):
    """Write the k < m with r2_buf[k] < h2 to ``out``; returns their number.

    Branch-free (the store always happens, the counter advances by the test), so the
    CPU does not mispredict on the ~1 in 4 candidates that are neighbours."""
    count = 0
    for k in range(m):
        out[count] = k
        count += 1 if r2_buf[k] < h2 else 0
    return count


GROUP_SIZE = 8
"""Consecutive particles of a leaf that share one narrowed candidate list in the pair loops
(:func:`narrow_candidates`): on a lattice a Morton-ordered run of 8 is a 2^3 cube."""


@nb.njit(inline="always", cache=True)
def group_box(dim, x, centre, h, flag, lo, hi):
    """Bounding box (relative to the leaf ``centre``) and largest support of the flagged particles
    in ``lo:hi``: ``(box_lo0, box_lo1, box_lo2, box_hi0, box_hi1, box_hi2, reach)``; reach < 0 if none."""
    b_lo0 = np.inf
    b_lo1 = np.inf
    b_lo2 = np.inf
    b_hi0 = -np.inf
    b_hi1 = -np.inf
    b_hi2 = -np.inf
    reach = -1.0
    for i in range(lo, hi):
        if not flag[i]:
            continue
        # the same differences as the pair loops' x_i - centre, so the box bounds them exactly
        xi0 = x[i, 0] - centre[0]
        xi1 = x[i, 1] - centre[1] if dim > 1 else 0.0
        xi2 = x[i, 2] - centre[2] if dim > 2 else 0.0
        b_lo0 = min(b_lo0, xi0)
        b_lo1 = min(b_lo1, xi1)
        b_lo2 = min(b_lo2, xi2)
        b_hi0 = max(b_hi0, xi0)
        b_hi1 = max(b_hi1, xi1)
        b_hi2 = max(b_hi2, xi2)
        reach = max(reach, h[i])
    return b_lo0, b_lo1, b_lo2, b_hi0, b_hi1, b_hi2, reach


@nb.njit(inline="always", cache=True)
def _nearest_image(s, centre, length):
    """The image of coordinate ``s`` (within a box length of ``centre``) nearest to ``centre``;
    ``s`` itself, bit for bit, when that is it."""
    return s - length if s - centre > 0.5 * length else (s + length if s - centre < -0.5 * length else s)


@nb.njit(inline="always", cache=True)
def narrow_candidates(dim, box, h, symmetric, wrap, box_size, rel_x, rel_y, rel_z, index, m, gap2_buf, keep, out_x,
                      out_y, out_z, out_index):
    """The leaf candidates ``0:m`` closer than the group's reach (``max(reach, h_j)`` when
    ``symmetric``) to the group ``box`` of :func:`group_box`, copied in their order to
    ``out_*``; returns their number.

    Exact, not approximate: per dimension the gap to the box is at most |x_i - x_j| for every i
    in the box, with the same rounded differences the pair loops use, so every pair those loops
    accept survives, and in the same order (the loops' sums are unchanged).

    ``wrap`` (a periodic box of lengths ``box_size``, a group of one particle): each candidate is
    first moved to its image nearest to the particle (theory.md §1.2, minimum image), for leaves
    whose images about the centre may be the wrong ones (:func:`leaf_candidates`' ``wide``)."""
    b_lo0, b_lo1, b_lo2, b_hi0, b_hi1, b_hi2, reach = box
    reach2 = reach * reach
    src_x, src_y, src_z = rel_x, rel_y, rel_z
    if wrap:
        for k in range(m):
            out_x[k] = _nearest_image(rel_x[k], b_lo0, box_size[0])
            out_y[k] = _nearest_image(rel_y[k], b_lo1, box_size[1]) if dim > 1 else rel_y[k]
            out_z[k] = _nearest_image(rel_z[k], b_lo2, box_size[2]) if dim > 2 else rel_z[k]
        src_x, src_y, src_z = out_x, out_y, out_z
    for k in range(m):  # branch-free, vectorisable
        g0 = max(max(b_lo0 - src_x[k], src_x[k] - b_hi0), 0.0)
        gap2 = g0 * g0
        if dim > 1:
            g1 = max(max(b_lo1 - src_y[k], src_y[k] - b_hi1), 0.0)
            gap2 += g1 * g1
        if dim > 2:
            g2 = max(max(b_lo2 - src_z[k], src_z[k] - b_hi2), 0.0)
            gap2 += g2 * g2
        gap2_buf[k] = gap2
    count = 0
    if symmetric:
        for k in range(m):
            h_k = h[index[k]]
            keep[count] = k
            count += 1 if gap2_buf[k] < max(reach2, h_k * h_k) else 0
    else:
        count = compact_within(gap2_buf, m, reach2, keep)
    for t in range(count):  # in place when wrapped: keep[t] >= t
        k = keep[t]
        out_x[t] = src_x[k]
        out_y[t] = src_y[k]
        out_z[t] = src_z[k]
        out_index[t] = index[k]
    return count
