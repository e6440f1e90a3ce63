"""Grouped Barnes–Hut tree walk with the symmetrised Plummer softening (theory.md §6.1–6.2).

One traversal per *group* of targets (Makino 1991b "tree with GRAPE"): a group is the set of
targets inside one small tree node, and the opening criterion is evaluated against the tight
bounding box of those targets, so each target's interaction list is a refinement of the one its
own per-particle walk would give (never a coarser cell).  The traversal fills two structure-of-arrays
lists (particles, accepted cells); the forces are then summed entry by entry over the lists, each
entry for all the group's targets at once (the targets are the vector lanes, so every target adds
its terms in list order).  A group of one target is the per-particle walk.

Everything here works in the tree's sorted (Morton) order; :mod:`disph.gravity` maps to and
from the caller's order.  Units: any consistent set, G is applied by the caller's wrapper.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# Columns of the packed per-node array used by the walk (one row = two cache lines).
_NODE_COLUMNS = 16
_BOX_ENLARGEMENT = 1.1  # theory.md §6.2: never accept a cell whose box, enlarged by 10 %, meets the targets


@nb.njit(cache=True, parallel=True)
def _pack_nodes(com, mass, eps2_mean, eps2_min, eps2_max, second_moment, half, centre, theta, theta_softening,
                com_offset, packed):
    for node in nb.prange(mass.size):
        for d in range(3):
            packed[node, d] = com[node, d]
            packed[node, 13 + d] = centre[node, d]
        packed[node, 3] = mass[node]
        packed[node, 4] = eps2_mean[node]
        for c in range(6):
            packed[node, 5 + c] = 3.0 * second_moment[node, c]
        open_distance = 2.0 * half[node] / theta
        if com_offset:
            offset2 = 0.0
            for d in range(3):
                offset2 += (com[node, d] - centre[node, d]) ** 2
            open_distance += np.sqrt(offset2)
        spread = max(eps2_max[node] - eps2_min[node], 0.0)
        packed[node, 11] = max(open_distance * open_distance, spread / (theta_softening * theta_softening))
        packed[node, 12] = _BOX_ENLARGEMENT * half[node]


def pack_nodes(tree, moments, theta: float, theta_softening: float, com_offset: bool) -> np.ndarray:
    """(M, 16) node table for the walk: com xyz, mass, <eps^2>, 3 S (6), the squared opening distance,
    the guard half-size (1.1 half side) and the geometric centre xyz.

    A cell is accepted by targets at distance d (from its centre of mass) when d^2 exceeds column 11:
    d > l / theta (Barnes & Hut; with ``com_offset`` d > l / theta + |x_com - x_centre|, Barnes 1994)
    and d > (eps_max^2 - eps_min^2)^(1/2) / theta_softening (theory.md §6.2).
    """
    packed = np.empty((tree.num_nodes, _NODE_COLUMNS))
    _pack_nodes(moments.centre_of_mass, moments.mass, moments.eps2_mean, moments.eps2_min, moments.eps2_max,
                moments.second_moment, tree.node_half_size, tree.node_centre, float(theta), float(theta_softening),
                bool(com_offset), packed)
    return packed


@nb.njit(cache=True, parallel=True)
def sorted_particle_arrays(positions, masses, softening, order):
    """x, y, z, m, eps^2 in the tree's sorted order, and the rank of each particle in that order."""
    n = order.size
    xs = np.empty(n)
    ys = np.empty(n)
    zs = np.empty(n)
    ms = np.empty(n)
    e2s = np.empty(n)
    rank = np.empty(n, dtype=np.int64)
    for k in nb.prange(n):
        p = order[k]
        xs[k] = positions[p, 0]
        ys[k] = positions[p, 1]
        zs[k] = positions[p, 2]
        ms[k] = masses[p]
        e2s[k] = softening[p] * softening[p]
        rank[p] = k
    return xs, ys, zs, ms, e2s, rank


@nb.njit(cache=True, parallel=True)
def scatter_rows(values, rows, out):
    """out[rows[k]] = values[k] for (K, 3) values."""
    for k in nb.prange(rows.size):
        for d in range(3):
            out[rows[k], d] = values[k, d]


@nb.njit(cache=True)
def group_nodes(first_child, num_children, count, group_size):
    """Nodes that become walk groups: the largest nodes holding at most ``group_size`` particles
    (or leaves holding more), in curve order, so their particle ranges tile [0, N) increasingly."""
    out = np.empty(count.size, dtype=np.int64)
    stack = np.empty(1024, dtype=np.int64)
    stack[0] = 0
    top = 1
    n = 0
    while top > 0:
        top -= 1
        node = stack[top]
        if count[node] <= group_size or first_child[node] < 0:
            out[n] = node
            n += 1
        else:
            for c in range(first_child[node] + num_children[node] - 1, first_child[node] - 1, -1):
                stack[top] = c
                top += 1
    return out[:n]


_HALF = np.float32(0.5)
_THREE = np.float32(3.0)
_FIVE_HALVES = np.float32(2.5)


@nb.njit(inline="always", fastmath={"nnan", "ninf", "nsz", "arcp", "afn", "contract"}, error_model="numpy")
def _particle_term(dx, dy, dz, rinv, m):
    """Symmetrised Plummer pair term (theory.md §6.1), G omitted: (a_x, a_y, a_z, phi)."""
    mr = m * rinv
    mr3 = mr * rinv * rinv
    return -mr3 * dx, -mr3 * dy, -mr3 * dz, -mr


@nb.njit(inline="always", fastmath={"nnan", "ninf", "nsz", "arcp", "afn", "contract"}, error_model="numpy")
def _quadrupole_term(dx, dy, dz, rinv, m, txx, txy, txz, tyy, tyz, tzz, tau):
    """Cell term of theory.md §6.2, G omitted: (a_x, a_y, a_z, phi).

    With R^2 = d^2 + eps_i^2 + <eps^2>, T = 3 S (S the raw second moment) and tau = tr(S) * 3/2:
    phi = -[M/R + (d.T.d / (2 R^2) - tau / 3) / R^3],
    a   = [(tau - 5 d.T.d / (2 R^2)) / R^5 - M / R^3] d + T.d / R^5.
    """
    rinv2 = rinv * rinv
    rinv3 = rinv * rinv2
    rinv5 = rinv3 * rinv2
    ux = txx * dx + txy * dy + txz * dz
    uy = txy * dx + tyy * dy + tyz * dz
    uz = txz * dx + tyz * dy + tzz * dz
    x = (dx * ux + dy * uy + dz * uz) * rinv2
    # float32 constants (exact), so that float32 terms stay float32; float64 terms promote them
    phi = -(m * rinv + (_HALF * x - tau / _THREE) * rinv3)
    radial = (tau - _FIVE_HALVES * x) * rinv5 - m * rinv3
    return radial * dx + rinv5 * ux, radial * dy + rinv5 * uy, radial * dz + rinv5 * uz, phi


# The pair terms are evaluated in single precision (theory.md §6.2, "Precision"): positions relative
# to the group's centre and all quantities in units of powers of two (exact), so that float32's
# range holds them; a term is ~1e-7 relative, four orders below the tree's truncation error.  The
# sums are float32 over blocks of _BLOCK list entries, added into float64 accumulators, so the
# rounding of a whole list stays ~_BLOCK float32 ulps however long the list.
_BLOCK = 64
_ONE = np.float32(1.0)

# Fast-math flags without "reassoc": a reassociating compiler may sum in a different order
# in a fresh compile and in code loaded from the numba cache (measured: the walk's results then
# differ at round-off between the two).  Instead the loops run over the group's TARGETS for one
# list entry at a time: every target adds its terms in list order (a fixed order, whatever the
# vector width), and the targets are independent lanes, which vectorises without reassociation.
# "afn" lets 1/sqrt in float32 be the hardware estimate refined by a Newton step.
_FASTMATH = {"nnan", "ninf", "nsz", "arcp", "afn", "contract"}


@nb.njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
def _particle_block(nt, tx, ty, tz, te2, block, j0, j1, entries):
    """Add the particle terms of list entries j0..j1-1 (rows x, y, z, m, eps^2 of the float32
    ``entries``) to the float32 block sums of targets 0..nt-1."""
    for j in range(j0, j1):
        sx = entries[0, j]
        sy = entries[1, j]
        sz = entries[2, j]
        sm = entries[3, j]
        se2 = entries[4, j]
        for t in range(nt):
            dx = tx[t] - sx
            dy = ty[t] - sy
            dz = tz[t] - sz
            rinv = _ONE / np.sqrt(dx * dx + dy * dy + dz * dz + (te2[t] + se2))
            fx, fy, fz, phi = _particle_term(dx, dy, dz, rinv, sm)
            block[0, t] += fx
            block[1, t] += fy
            block[2, t] += fz
            block[3, t] += phi


@nb.njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
def _cell_block(nt, tx, ty, tz, te2, block, j0, j1, entries):
    """As :func:`_particle_block` for the quadrupole terms of accepted cells (the cell list's rows)."""
    for j in range(j0, j1):
        sx = entries[0, j]
        sy = entries[1, j]
        sz = entries[2, j]
        sm = entries[3, j]
        se2 = entries[4, j]
        txx = entries[5, j]
        txy = entries[6, j]
        txz = entries[7, j]
        tyy = entries[8, j]
        tyz = entries[9, j]
        tzz = entries[10, j]
        tau = entries[11, j]
        for t in range(nt):
            dx = tx[t] - sx
            dy = ty[t] - sy
            dz = tz[t] - sz
            rinv = _ONE / np.sqrt(dx * dx + dy * dy + dz * dz + (te2[t] + se2))
            fx, fy, fz, phi = _quadrupole_term(dx, dy, dz, rinv, sm, txx, txy, txz, tyy, tyz, tzz, tau)
            block[0, t] += fx
            block[1, t] += fy
            block[2, t] += fz
            block[3, t] += phi


@nb.njit(cache=True)
def _add_in_blocks(nt, tile, acc, block, n, entries, quadrupole):
    """Add the terms of list entries 0..n-1 (particles, or quadrupole cells) to the float64
    accumulators ``acc[0:4, :nt]`` of targets 0..nt-1, through float32 sums over blocks of _BLOCK."""
    for b0 in range(0, n, _BLOCK):
        b1 = min(b0 + _BLOCK, n)
        for c in range(4):
            for t in range(nt):
                block[c, t] = 0.0
        if quadrupole:
            _cell_block(nt, tile[0], tile[1], tile[2], tile[3], block, b0, b1, entries)
        else:
            _particle_block(nt, tile[0], tile[1], tile[2], tile[3], block, b0, b1, entries)
        for c in range(4):
            for t in range(nt):
                acc[c, t] += np.float64(block[c, t])


# Groups with fewer active targets than this (e.g. the few active particles of a block step)
# are summed target by target instead: the pair terms go into a work array along the list
# (vectorised), which is then summed in a fixed order (four interleaved partial sums).
_LANE_MIN = 12


@nb.njit(inline="always", error_model="numpy")
def _sum_row(w, n):
    """Sum of the float32 w[:n] in float64, as four interleaved partial sums combined in a fixed order."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    n4 = n - n % 4
    for j in range(0, n4, 4):
        s0 += np.float64(w[j])
        s1 += np.float64(w[j + 1])
        s2 += np.float64(w[j + 2])
        s3 += np.float64(w[j + 3])
    for j in range(n4, n):
        s0 += np.float64(w[j])
    return (s0 + s1) + (s2 + s3)


@nb.njit(inline="always", error_model="numpy")
def _sum_terms(wx, wy, wz, wp, n):
    return _sum_row(wx, n), _sum_row(wy, n), _sum_row(wz, n), _sum_row(wp, n)


@nb.njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
def _sum_particles(xi, yi, zi, e2i, n, px, py, pz, pm, pe2, work):
    """One target's particle terms (float32, into the float32 ``work`` rows), summed in float64."""
    wx = work[0]
    wy = work[1]
    wz = work[2]
    wp = work[3]
    for j in range(n):
        dx = xi - px[j]
        dy = yi - py[j]
        dz = zi - pz[j]
        rinv = _ONE / np.sqrt(dx * dx + dy * dy + dz * dz + (e2i + pe2[j]))
        wx[j], wy[j], wz[j], wp[j] = _particle_term(dx, dy, dz, rinv, pm[j])
    return _sum_terms(wx, wy, wz, wp, n)


@nb.njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
def _sum_cells_quadrupole(xi, yi, zi, e2i, n, cx, cy, cz, cm, ce2, txx, txy, txz, tyy, tyz, tzz, tau, work):
    wx = work[0]
    wy = work[1]
    wz = work[2]
    wp = work[3]
    for j in range(n):
        dx = xi - cx[j]
        dy = yi - cy[j]
        dz = zi - cz[j]
        rinv = _ONE / np.sqrt(dx * dx + dy * dy + dz * dz + (e2i + ce2[j]))
        wx[j], wy[j], wz[j], wp[j] = _quadrupole_term(
            dx, dy, dz, rinv, cm[j], txx[j], txy[j], txz[j], tyy[j], tyz[j], tzz[j], tau[j])
    return _sum_terms(wx, wy, wz, wp, n)


@nb.njit(cache=True)
def _interaction_lists(bx0, by0, bz0, bx1, by1, bz1, xs, ys, zs, ms, e2s, first_child, num_children,
                       node_start, node_count, nodes, small_cell, plist, clist, stack):
    """Walk the tree for targets in the box [b*0, b*1]; fill ``plist`` (particles: x, y, z, m, eps^2)
    and ``clist`` (accepted cells: com xyz, M, <eps^2>, 3 S, 3 tr(S) / 2), as they are.  Returns
    (n_particles, n_cells), or (-1, -1) if a list would overflow its buffer (the caller grows them,
    walks again)."""
    return _scaled_interaction_lists(bx0, by0, bz0, bx1, by1, bz1, xs, ys, zs, ms, e2s, first_child, num_children,
                                     node_start, node_count, nodes, small_cell, 0.0, 0.0, 0.0, 1.0, 1.0, plist,
                                     clist, stack)


@nb.njit(cache=True)
def _scaled_interaction_lists(bx0, by0, bz0, bx1, by1, bz1, xs, ys, zs, ms, e2s, first_child, num_children,
                              node_start, node_count, nodes, small_cell, ox, oy, oz, inv_length, inv_mass, plist,
                              clist, stack):
    """:func:`_interaction_lists` writing positions relative to (ox, oy, oz), lengths x ``inv_length``
    and masses x ``inv_mass`` into lists of any float type (the walk's float32 lists)."""
    inv_area = inv_length * inv_length
    inv_moment = inv_mass * inv_area
    pcap = plist.shape[1]
    ccap = clist.shape[1]
    npart = 0
    ncell = 0
    stack[0] = 0
    top = 1
    while top > 0:
        top -= 1
        node = stack[top]
        cx = nodes[node, 0]
        cy = nodes[node, 1]
        cz = nodes[node, 2]
        # Distance from the cell's centre of mass to the targets' bounding box.
        gx = max(0.0, max(bx0 - cx, cx - bx1))
        gy = max(0.0, max(by0 - cy, cy - by1))
        gz = max(0.0, max(bz0 - cz, cz - bz1))
        d2 = gx * gx + gy * gy + gz * gz
        # Opening angle and softening criteria folded into one critical distance (see pack_nodes).
        accept = d2 > nodes[node, 11]
        if accept:
            # Containment guard: the cell box enlarged by 10 % must not meet the targets' box.
            big = nodes[node, 12]
            gcx = nodes[node, 13]
            gcy = nodes[node, 14]
            gcz = nodes[node, 15]
            if (bx0 <= gcx + big and bx1 >= gcx - big and by0 <= gcy + big and by1 >= gcy - big
                    and bz0 <= gcz + big and bz1 >= gcz - big):
                accept = False
        cnt = node_count[node]
        if accept and cnt > small_cell:
            if ncell >= ccap:
                return -1, -1
            clist[0, ncell] = (cx - ox) * inv_length
            clist[1, ncell] = (cy - oy) * inv_length
            clist[2, ncell] = (cz - oz) * inv_length
            clist[3, ncell] = nodes[node, 3] * inv_mass
            clist[4, ncell] = nodes[node, 4] * inv_area
            for c in range(5, 11):
                clist[c, ncell] = nodes[node, c] * inv_moment
            clist[11, ncell] = 0.5 * (nodes[node, 5] + nodes[node, 8] + nodes[node, 10]) * inv_moment
            ncell += 1
        elif accept or first_child[node] < 0:
            # An opened leaf, or an accepted cell so small that its particles are cheaper and exact.
            if npart + cnt > pcap:
                return -1, -1
            s = node_start[node]
            for q in range(cnt):
                plist[0, npart + q] = (xs[s + q] - ox) * inv_length
                plist[1, npart + q] = (ys[s + q] - oy) * inv_length
                plist[2, npart + q] = (zs[s + q] - oz) * inv_length
                plist[3, npart + q] = ms[s + q] * inv_mass
                plist[4, npart + q] = e2s[s + q] * inv_area
            npart += cnt
        else:
            for c in range(first_child[node], first_child[node] + num_children[node]):
                stack[top] = c
                top += 1
    return npart, ncell


@nb.njit(cache=True)
def _group_box(targets, t0, t1, xs, ys, zs):
    """Tight bounding box (x0, y0, z0, x1, y1, z1) of the targets ``targets[t0:t1]``."""
    bx0 = np.inf
    by0 = np.inf
    bz0 = np.inf
    bx1 = -np.inf
    by1 = -np.inf
    bz1 = -np.inf
    for t in range(t0, t1):
        k = targets[t]
        bx0 = min(bx0, xs[k])
        by0 = min(by0, ys[k])
        bz0 = min(bz0, zs[k])
        bx1 = max(bx1, xs[k])
        by1 = max(by1, ys[k])
        bz1 = max(bz1, zs[k])
    return bx0, by0, bz0, bx1, by1, bz1


# The lane loops run LANE_MULTIPLE targets per vector iteration; a group's last few targets would
# otherwise go through the loops' scalar remainder, which costs about as much per target as a whole
# vector iteration.  Lane groups are padded up to a multiple with copies of their last target
# (computed, never written back).
LANE_MULTIPLE = 8


@nb.njit(inline="always")
def _padded_lanes(nt):
    return nt if nt < _LANE_MIN else (nt + LANE_MULTIPLE - 1) // LANE_MULTIPLE * LANE_MULTIPLE


@nb.njit(cache=True)
def _load_targets(targets, t0, t1, lanes, xs, ys, zs, e2s, origin, inv_length, tile, acc_tile):
    """Copy the group's targets into the float32 ``tile`` (rows x, y, z relative to ``origin``,
    eps^2, in units of ``1 / inv_length``), lanes past the last target ``t1 - t0 .. lanes - 1``
    repeating the last one, and zero the float64 ``acc_tile``."""
    inv_area = inv_length * inv_length
    for t in range(lanes):
        k = targets[min(t0 + t, t1 - 1)]
        tile[0, t] = (xs[k] - origin[0]) * inv_length
        tile[1, t] = (ys[k] - origin[1]) * inv_length
        tile[2, t] = (zs[k] - origin[2]) * inv_length
        tile[3, t] = e2s[k] * inv_area
        for c in range(4):
            acc_tile[c, t] = 0.0


@nb.njit(cache=True)
def _sum_group_lanes(nt, tile, acc_tile, block, npart, plist, ncell, clist, quadrupole):
    """Accumulate the group's particle list, then its cell list (float32), into ``acc_tile`` (no G)."""
    _add_in_blocks(nt, tile, acc_tile, block, npart, plist, False)
    _add_in_blocks(nt, tile, acc_tile, block, ncell, clist, quadrupole)  # monopole cells: rows 0-4


@nb.njit(cache=True)
def _sum_group_one_by_one(nt, tile, acc_tile, npart, plist, ncell, clist, quadrupole, work):
    """As :func:`_sum_group_lanes`, target by target through the work array."""
    for t in range(nt):
        xi = tile[0, t]
        yi = tile[1, t]
        zi = tile[2, t]
        e2i = tile[3, t]
        ax, ay, az, phi = _sum_particles(xi, yi, zi, e2i, npart, plist[0], plist[1], plist[2], plist[3], plist[4],
                                         work)
        if quadrupole:
            bx, by, bz, bphi = _sum_cells_quadrupole(xi, yi, zi, e2i, ncell, clist[0], clist[1], clist[2], clist[3],
                                                     clist[4], clist[5], clist[6], clist[7], clist[8], clist[9],
                                                     clist[10], clist[11], work)
        else:
            bx, by, bz, bphi = _sum_particles(xi, yi, zi, e2i, ncell, clist[0], clist[1], clist[2], clist[3],
                                              clist[4], work)
        acc_tile[0, t] = ax + bx
        acc_tile[1, t] = ay + by
        acc_tile[2, t] = az + bz
        acc_tile[3, t] = phi + bphi


@nb.njit(cache=True, parallel=True, error_model="numpy")
def walk_groups(xs, ys, zs, ms, e2s, targets, group_offsets, first_child, num_children, node_start,
                node_count, nodes, quadrupole, length_unit, mass_unit, small_cell, chunk_bounds, chunk_order,
                acc, pot, list_sizes):
    """Tree walk for the groups ``targets[group_offsets[g]:group_offsets[g+1]]`` (sorted indices).

    ``nodes`` is the table of :func:`pack_nodes`.  Parallel task t handles the groups of chunk
    c = ``chunk_order[t]``, i.e. ``chunk_bounds[c]:chunk_bounds[c+1]``.  ``length_unit`` and
    ``mass_unit`` (powers of two, see :func:`single_precision_units`) are the units of the float32
    pair terms.
    Writes ``acc[t]``, ``pot[t]`` (without G; the self term removed) for each target slot t and
    ``list_sizes[g] = (particles, cells)`` of group g's interaction lists.
    """
    inv_length = 1.0 / length_unit
    inv_mass = 1.0 / mass_unit
    acc_unit = mass_unit * inv_length * inv_length
    pot_unit = mass_unit * inv_length
    for task in nb.prange(chunk_order.size):
        pcap = 4096
        ccap = 2048
        plist = np.empty((5, pcap), dtype=np.float32)
        clist = np.empty((12, ccap), dtype=np.float32)
        work = np.empty((4, max(pcap, ccap)), dtype=np.float32)
        tile = np.empty((4, 256), dtype=np.float32)
        acc_tile = np.empty((4, 256))
        block = np.empty((4, 256), dtype=np.float32)
        origin = np.empty(3)
        stack = np.empty(1024, dtype=np.int64)  # depth <= 21 levels x 7 siblings waiting
        chunk = chunk_order[task]
        for g in range(chunk_bounds[chunk], chunk_bounds[chunk + 1]):
            t0 = group_offsets[g]
            t1 = group_offsets[g + 1]
            bx0, by0, bz0, bx1, by1, bz1 = _group_box(targets, t0, t1, xs, ys, zs)
            origin[0] = 0.5 * (bx0 + bx1)
            origin[1] = 0.5 * (by0 + by1)
            origin[2] = 0.5 * (bz0 + bz1)
            while True:
                npart, ncell = _scaled_interaction_lists(bx0, by0, bz0, bx1, by1, bz1, xs, ys, zs, ms, e2s,
                                                         first_child, num_children, node_start, node_count, nodes,
                                                         small_cell, origin[0], origin[1], origin[2], inv_length,
                                                         inv_mass, plist, clist, stack)
                if npart >= 0:
                    break
                pcap *= 2
                ccap *= 2
                plist = np.empty((5, pcap), dtype=np.float32)
                clist = np.empty((12, ccap), dtype=np.float32)
                work = np.empty((4, max(pcap, ccap)), dtype=np.float32)
            list_sizes[g, 0] = npart
            list_sizes[g, 1] = ncell
            lanes = _padded_lanes(t1 - t0)
            if lanes > tile.shape[1]:
                tile = np.empty((4, lanes), dtype=np.float32)
                acc_tile = np.empty((4, lanes))
                block = np.empty((4, lanes), dtype=np.float32)
            _load_targets(targets, t0, t1, lanes, xs, ys, zs, e2s, origin, inv_length, tile, acc_tile)
            if t1 - t0 >= _LANE_MIN:
                _sum_group_lanes(lanes, tile, acc_tile, block, npart, plist, ncell, clist, quadrupole)
            else:
                _sum_group_one_by_one(t1 - t0, tile, acc_tile, npart, plist, ncell, clist, quadrupole, work)
            for t in range(t1 - t0):
                acc[t0 + t, 0] = acc_tile[0, t] * acc_unit
                acc[t0 + t, 1] = acc_tile[1, t] * acc_unit
                acc[t0 + t, 2] = acc_tile[2, t] * acc_unit
                # The target itself is in its own (always opened) leaf: remove -m_i / sqrt(2 eps_i^2).
                k = targets[t0 + t]
                pot[t0 + t] = acc_tile[3, t] * pot_unit + ms[k] / np.sqrt(2.0 * e2s[k])


def single_precision_units(root_side: float, total_mass: float) -> tuple[float, float]:
    """Length and mass units (powers of two, so scaling by them is exact) of the walk's float32 pair
    terms: the smallest power of two >= the root cell's side, and the power of two nearest the
    total mass (1 for a massless set)."""
    length = math.ldexp(1.0, math.frexp(root_side)[1]) if root_side > 0.0 else 1.0
    mass = math.ldexp(1.0, math.frexp(total_mass)[1]) if total_mass > 0.0 else 1.0
    return length, mass
