"""The SPH neighbour loops, generic over the hydro scheme (theory.md §2–5).

Two loops, both gathers over the leaf interaction lists of :mod:`disph.tree`,
``prange`` over the leaves holding active particles, writing only particle i (no races, no
atomics); the leaves come in the order of :func:`disph.tree.balanced_rows`, so that a block
step's clustered active particles are shared by every thread.  Each leaf's
candidates are narrowed once more for each run of ``GROUP_SIZE`` particles
(:func:`disph.neighbours.narrow_candidates`; the force pass then keeps only the candidates
that pair with one of the group's particles); the pair arithmetic runs over contiguous
tables (vectorised) and the sums follow in neighbour order, so the results do not
depend on the grouping, the thread count or the numba cache state.  Candidates are
stored at their image nearest to the leaf centre; in a periodic box where a support plus
half the leaf reaches half the box that need not be each particle's nearest image, and such
leaves run in groups of one particle with the images taken about it
(:func:`disph.neighbours.leaf_candidates`, ``wide``).

1. **density** (j with r_ij < H_i): rho, number density n, their H derivatives,
   div v, |curl v|, |grad u|, and the scheme's extra sums; then the scheme's
   ``density_finish`` gives pressure and the force state.
2. **force** (j with r_ij < max(H_i, H_j)): the scheme's pair coefficients in
   the generic equations documented in :mod:`disph.hydro.schemes`, plus the
   artificial viscosity and (optionally) conductivity hooks.

Loops are specialised by closure constants (the scheme's key, its state width,
kernel, dimension, the Balsara switch) so unused branches vanish and compiled code is
cached (periodicity and conductivity are run-time switches); they take three
structures of arrays (:class:`NeighbourLists`, :class:`HydroArrays`, :class:`HydroConstants`)
built by one function each (docs/schemes.md).
The loops expect particle arrays in the tree's order (``tree.order`` = identity);
:class:`HydroSolver` takes care of that by reordering the particle set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numba as nb
import numpy as np
from numba import types
from numba.extending import intrinsic
from numba.np.unsafe.ndarray import to_fixed_tuple

from ..kernels import DEFAULT_KERNEL, kernel_dw_over_q, kernel_id, kernel_w
from ..neighbours import (
    GROUP_SIZE,
    NeighbourSettings,
    compact_within,
    count_h_from_group,
    fill_distances,
    group_box,
    leaf_candidates,
    leaf_has_flagged,
    narrow_candidates,
    nearest_image_distances,
    smoothing_length_from_tree,
    solve_smoothing_lengths,
)
from ..particles import ParticleSet, check_finite
from ..tree import (
    SERIAL_LIST_LEAVES,
    balanced_rows,
    build_octree,
    identity_order,
    interaction_lists,
    leaf_hmax,
    leaves_with,
    octree_from_structure,
    octree_structure,
    refresh_octree,
    update_node_hmax,
)
from . import schemes
from .conductivity import ConductivityParams, conductivity_pair, conductivity_switch
from .viscosity import ViscosityParams, balsara_factor, viscosity_pair

_LOOP_CACHE: dict = {}

TREE_MARGIN = 0.5
"""How far (in cell sides, on each side) a leaf box of a kept tree may grow past its cell before
:meth:`HydroSolver.compute` builds a new tree (see :func:`disph.tree.refresh_octree`; BENCHMARKS.md)."""

TREE_STRAY_FRACTION = 1e-3
"""The kept tree is refreshed, not rebuilt, while the leaves past ``TREE_MARGIN`` hold at most this
fraction of the particles and none is past twice the margin: in a cluster's core a few leaves
leave their cells every few block steps, and a new tree costs a pass over every particle."""


class NeighbourLists(NamedTuple):
    """The tree and interaction lists one loop pass runs over (:mod:`disph.tree`): the
    ``active`` mask, the leaves with their candidate nodes ``nodes[offsets[l]:offsets[l+1]]``,
    the positions ``rows`` (in ``leaves``) of the leaves holding active particles, in the order
    of :func:`disph.tree.balanced_rows`, and the nodes' particle ranges, bounding boxes and largest
    supports (``node_hmax``, as :func:`disph.tree.update_node_hmax` left it for the lists)."""

    active: np.ndarray
    rows: np.ndarray
    leaves: np.ndarray
    offsets: np.ndarray
    nodes: np.ndarray
    node_start: np.ndarray
    node_count: np.ndarray
    bbox_min: np.ndarray
    bbox_max: np.ndarray
    node_hmax: np.ndarray


class HydroArrays(NamedTuple):
    """The particle fields the loops read and write (structure of arrays, tree order).

    Inputs: ``x v mass u h alpha_visc``; density pass: ``rho number_density div_v curl_v
    grad_u pressure density_scheme state soundspeed balsara alpha_cond neighbour_count``
    (``state`` is the scheme's (N, len(STATE)) force state); force pass: ``acceleration
    du_dt signal_velocity``."""

    x: np.ndarray
    v: np.ndarray
    mass: np.ndarray
    u: np.ndarray
    h: np.ndarray
    alpha_visc: np.ndarray
    rho: np.ndarray
    number_density: np.ndarray
    div_v: np.ndarray
    curl_v: np.ndarray
    grad_u: np.ndarray
    pressure: np.ndarray
    density_scheme: np.ndarray
    state: np.ndarray
    soundspeed: np.ndarray
    balsara: np.ndarray
    alpha_cond: np.ndarray
    neighbour_count: np.ndarray
    acceleration: np.ndarray
    du_dt: np.ndarray
    signal_velocity: np.ndarray


class HydroConstants(NamedTuple):
    """Run constants of the loops: ``box_size`` (3,) and whether the box is ``periodic`` (a run-time
    switch of the loops), ``gamma``, the conductivity's ``alpha_cond_max`` and ``cond_prefactor``
    and whether it is on (``conductivity``, a run-time switch of the force loop), the viscosity's
    ``beta``, and the scheme's parameters as a tuple of floats
    (:func:`disph.hydro.schemes.parameters`), and the density pass's count-mode solve."""

    box_size: np.ndarray
    periodic: bool
    gamma: float
    alpha_cond_max: float
    cond_prefactor: float
    conductivity: bool
    beta: float
    scheme: tuple
    count_target: float
    """Neighbour-count target of the density pass's own H solve (theory.md §1.4), 0 for none
    (smoothed neighbour numbers); with ``count_tolerance``, the window."""
    count_tolerance: float
    position_slack: float
    """Bound on the round-off of a distance between the loops' and the solver's coordinates, set
    at each compute (see :func:`disph.neighbours.count_h_from_group`)."""


def neighbour_lists(tree, offsets, nodes, active, rows=None) -> NeighbourLists:
    """The lists of one loop pass over ``active`` particles; ``rows``: :func:`disph.tree.balanced_rows`
    of the leaves holding them (found here when not given)."""
    if rows is None:
        rows = balanced_rows(leaves_with(tree.order, tree.leaves, tree.node_start, tree.node_count, active),
                             nb.get_num_threads())
    return NeighbourLists(active, rows, tree.leaves, offsets, nodes, tree.node_start, tree.node_count,
                          tree.node_bbox_min, tree.node_bbox_max, tree.node_hmax)


def hydro_arrays(gas: ParticleSet, number_density: np.ndarray, grad_u: np.ndarray) -> HydroArrays:
    """The loops' view of ``gas`` (no copies); ``number_density`` and ``grad_u`` are scratch."""
    return HydroArrays(
        gas.positions, gas.velocities, gas.masses, gas.internal_energy, gas.smoothing_length, gas.alpha_visc,
        gas.density, number_density, gas.div_v, gas.curl_v, grad_u, gas.pressure, gas.density_scheme,
        gas.force_state, gas.soundspeed, gas.balsara, gas.alpha_cond, gas.neighbour_count,
        gas.acceleration_hydro, gas.du_dt, gas.signal_velocity)


def _make_predict_loop(scheme_key, n_state):
    @nb.njit(cache=True, parallel=True)
    def predict_inactive(dim, gamma, params, active, time, div_v, density_time, density_ref, h_ref, state_ref,
                         u_ref, u, density, h, state, pressure, density_scheme, soundspeed):
        """Drift the hydro state of inactive particles to ``time`` (theory.md §7.1): rho and H
        follow div v (d ln rho/dt = -div v, H ~ rho^(-1/D)), the scheme state follows rho and
        the predicted u.  Active particles get only the predicted H, as the first guess of the
        smoothing-length solve (most then need no iteration, e.g. in a Hubble flow)."""
        for i in nb.prange(active.size):
            if h_ref[i] <= 0.0:
                continue  # never evaluated: nothing to drift from
            x = -div_v[i] * (time - density_time[i])
            x = min(max(x, -0.7), 0.7)  # at most a factor 2 between density evaluations
            ratio = math.exp(x)
            h[i] = h_ref[i] * ratio ** (-1.0 / dim)
            if active[i]:
                continue
            density[i] = density_ref[i] * ratio
            energy_ratio = u[i] / u_ref[i]
            s, p, rho_s = schemes.predict_state(scheme_key, to_fixed_tuple(state_ref[i], n_state), density[i],
                                                u[i], ratio, energy_ratio, gamma, params)
            for k in range(n_state):
                state[i, k] = s[k]
            pressure[i] = p
            density_scheme[i] = rho_s
            soundspeed[i] = schemes.soundspeed(scheme_key, rho_s, u[i], gamma, params)

    return predict_inactive


@nb.njit(inline="always", cache=True)
def _finish_kinematics(use_balsara, dim, h_i, u_i, rho_i, hd2, dvx, cx, cy, cz, gx, gy, gz, c_i, alpha_cond_max):
    """div v, |curl v|, |grad u| from the raw sums (theory.md §4.3, §5), the Balsara factor and
    the conductivity switch."""
    div_v = -dvx * hd2 / rho_i
    curl = math.sqrt(cx * cx + cy * cy + cz * cz) * hd2 / rho_i
    gnorm = math.sqrt(gx * gx + gy * gy + gz * gz) * hd2 / rho_i
    balsara = balsara_factor(div_v, curl, c_i, h_i) if use_balsara else 1.0
    return div_v, curl, gnorm, balsara, conductivity_switch(h_i, gnorm, u_i, alpha_cond_max)


@intrinsic
def _column_tuple(typingctx, table, row, col, length):
    """``(table[row, col], table[row + 1, col], ...)``, ``length`` (a compile-time constant)
    entries of one column of a 2D array as a tuple: unlike ``to_fixed_tuple`` of a column view
    it leaves the loop around it vectorisable."""
    if not isinstance(length, types.IntegerLiteral):
        return None
    n = length.literal_value
    signature = types.UniTuple(table.dtype, n)(table, row, col, length)

    def codegen(context, builder, sig, args):
        def get(tab, r, c):
            return tab[r, c]

        first = context.cast(builder, args[1], sig.args[1], types.intp)
        column = context.cast(builder, args[2], sig.args[2], types.intp)
        items = []
        for k in range(n):
            r = builder.add(first, context.get_constant(types.intp, k))
            items.append(context.compile_internal(builder, get, table.dtype(table, types.intp, types.intp),
                                                  (args[0], r, column)))
        return context.make_tuple(builder, sig.return_type, items)

    return signature, codegen


@nb.njit(inline="always", cache=True)
def _leaf_candidates(dim, periodic, box_size, x, h, flag, leaf, li, offsets, nodes, node_start, node_count, bbox_min,
                     bbox_max, node_hmax, symmetric):
    """:func:`disph.neighbours.leaf_candidates` with ``periodic`` a run-time switch: each branch
    calls it with a constant, so both compiled versions are the ones a constant would give and
    one compiled pair loop serves periodic and open boxes."""
    if periodic:
        return leaf_candidates(dim, True, box_size, x, h, flag, leaf, li, offsets, nodes, node_start, node_count,
                               bbox_min, bbox_max, node_hmax, symmetric)
    return leaf_candidates(dim, False, box_size, x, h, flag, leaf, li, offsets, nodes, node_start, node_count,
                           bbox_min, bbox_max, node_hmax, symmetric)


# Rows of the density pass's pair table (column t = neighbour t of particle i): r^2, dx (3), m_j,
# u_j, v_j (3).  Gathered once, the pair arithmetic then reads one contiguous table and writes
# another, which the compiler vectorises (with more separate arrays it gives up).
_R2, _DX, _MASS, _U, _V = 0, 1, 4, 5, 6


@nb.njit(inline="always", cache=True)
def _gather_pairs(dim, xi0, xi1, xi2, r2_buf, within, count, group_x, group_y, group_z, group_index, mass, u, v,
                  pairs):
    """Fill the rows r^2 ... v_j of ``pairs[:, :count]`` for the group's neighbours ``within[:count]``."""
    for t in range(count):
        s = within[t]
        j = group_index[s]
        pairs[_R2, t] = r2_buf[s]
        pairs[_DX, t] = xi0 - group_x[s]
        pairs[_DX + 1, t] = xi1 - group_y[s] if dim > 1 else 0.0
        pairs[_DX + 2, t] = xi2 - group_z[s] if dim > 2 else 0.0
        pairs[_MASS, t] = mass[j]
        pairs[_U, t] = u[j]
        pairs[_V, t] = v[j, 0]
        pairs[_V + 1, t] = v[j, 1]
        pairs[_V + 2, t] = v[j, 2]


@nb.njit(inline="always", cache=True)
def _density_pair_terms(kid, dim, vi0, vi1, vi2, u_i, hinv, pairs, count, terms):
    """Per-pair terms of particle i's density sums, one column per neighbour t (no sums here:
    branch-free and vectorisable; the caller adds them up in neighbour order).  Rows: w,
    D w + q w', then (F = m_j w'(q)/q, grad W without its H power) v_ij.dx F, the three
    components of (v_ij x dx) F and of (u_j - u_i) F dx."""
    for t in range(count):
        dx0 = pairs[_DX, t]
        dx1 = pairs[_DX + 1, t]
        dx2 = pairs[_DX + 2, t]
        q = math.sqrt(pairs[_R2, t]) * hinv
        w = kernel_w(kid, dim, q)
        w_over_q = kernel_dw_over_q(kid, dim, q)
        m_j = pairs[_MASS, t]
        terms[0, t] = w
        terms[1, t] = dim * w + q * q * w_over_q
        # grad W = dx w'(q)/(q H^(D+2)); the self pair has dx = 0 and adds nothing
        f = m_j * w_over_q
        vx = vi0 - pairs[_V, t]
        vy = vi1 - pairs[_V + 1, t]
        vz = vi2 - pairs[_V + 2, t]
        terms[2, t] = f * (vx * dx0 + vy * dx1 + vz * dx2)
        if dim > 1:
            terms[3, t] = f * (vy * dx2 - vz * dx1)
            terms[4, t] = f * (vz * dx0 - vx * dx2)
            terms[5, t] = f * (vx * dx1 - vy * dx0)
        du = f * (pairs[_U, t] - u_i)
        terms[6, t] = du * dx0
        terms[7, t] = du * dx1
        terms[8, t] = du * dx2


_DENSITY_TERMS = 9


def _make_density_loop(scheme_key, n_state, kid, dim, use_balsara):
    # The scheme's calls stay in this body: they resolve the closure's scheme key at compile
    # time, which a module-level helper would not see (and a closure helper would defeat the cache).
    # Per leaf: one gather of candidates; per group of GROUP_SIZE particles: the candidates
    # narrowed to the group; per particle: distances, the neighbours, their terms (vectorised),
    # then the sums in neighbour order.  error_model="numpy": no zero-division branches.
    @nb.njit(cache=True, parallel=True, error_model="numpy")
    def density_loop(lists, arrays, constants):
        active, leaves, offsets, nodes = lists.active, lists.leaves, lists.offsets, lists.nodes
        node_start, node_count, bbox_min, bbox_max = lists.node_start, lists.node_count, lists.bbox_min, lists.bbox_max
        x, v, mass, u, h = arrays.x, arrays.v, arrays.mass, arrays.u, arrays.h
        rho, number_density, state = arrays.rho, arrays.number_density, arrays.state
        div_v, curl_v, grad_u, balsara, alpha_cond = (arrays.div_v, arrays.curl_v, arrays.grad_u, arrays.balsara,
                                                      arrays.alpha_cond)
        pressure, density_scheme, soundspeed = arrays.pressure, arrays.density_scheme, arrays.soundspeed
        neighbour_count = arrays.neighbour_count
        box_size, periodic, gamma, params, alpha_cond_max = (constants.box_size, constants.periodic, constants.gamma,
                                                             constants.scheme, constants.alpha_cond_max)
        target, tolerance, slack = constants.count_target, constants.count_tolerance, constants.position_slack
        rows = lists.rows
        for k in nb.prange(rows.size):  # the leaves holding active particles, spread over the threads
            li = rows[k]
            leaf = leaves[li]
            if not leaf_has_flagged(active, leaf, node_start, node_count):
                continue  # before any buffer is allocated
            m, centre, rel_x, rel_y, rel_z, index, wide = _leaf_candidates(
                dim, periodic, box_size, x, h, active, leaf, np.int64(li), offsets, nodes, node_start, node_count,
                bbox_min, bbox_max, lists.node_hmax, False)
            if m < 0:
                continue
            group_size = 1 if wide else GROUP_SIZE  # wide: nearest images per particle
            r2_buf = np.empty(m)
            within = np.empty(m, dtype=np.int64)
            group_x, group_y, group_z = np.empty(m), np.empty(m), np.empty(m)
            group_index = np.empty(m, dtype=np.int64)
            pairs = np.empty((_V + 3, m))  # rows written before they are read
            terms = np.empty((_DENSITY_TERMS, m))
            solve = np.empty((5, m if target > 0.0 else 0))  # the count-mode solve's scratch
            leaf_reach = -1.0  # the largest H of the leaf's active particles: its candidates' reach
            for i in range(node_start[leaf], node_start[leaf] + node_count[leaf]):
                leaf_reach = max(leaf_reach, h[i]) if active[i] else leaf_reach
            for lo in range(node_start[leaf], node_start[leaf] + node_count[leaf], group_size):
                hi = min(lo + group_size, node_start[leaf] + node_count[leaf])
                box = group_box(dim, x, centre, h, active, lo, hi)
                if box[6] < 0.0:
                    continue  # no active particle in the group
                mg = narrow_candidates(dim, box, h, False, wide, box_size, rel_x, rel_y, rel_z, index, m, r2_buf,
                                       within, group_x, group_y, group_z, group_index)
                for i in range(lo, hi):
                    if not active[i]:
                        continue
                    h_i = h[i]
                    hinv = 1.0 / h_i
                    xi0 = x[i, 0] - centre[0]
                    xi1 = x[i, 1] - centre[1]
                    xi2 = x[i, 2] - centre[2]
                    fill_distances(dim, xi0, xi1, xi2, group_x, group_y, group_z, mg, r2_buf)
                    count = compact_within(r2_buf, mg, h_i * h_i, within)
                    near_r2, near_x, near_y, near_z, near_index = r2_buf, group_x, group_y, group_z, group_index
                    near_count = mg
                    if target > 0.0 and (count < target - tolerance or count > target + tolerance):
                        # theory.md §1.4: outside the window, H from the group's candidates, else from
                        # the leaf's wider ones, where they suffice (bitwise the solver's H; the
                        # neighbours in the order a later pass would take them); the solver takes the rest
                        h_new = count_h_from_group(dim, periodic, box_size, x, i, h_i, box[6], slack, r2_buf, mg,
                                                   group_index, target, tolerance, solve[0], solve[1], solve[2],
                                                   solve[3])
                        if h_new < 0.0 and not wide and leaf_reach > box[6]:
                            fill_distances(dim, xi0, xi1, xi2, rel_x, rel_y, rel_z, m, solve[4])
                            h_new = count_h_from_group(dim, periodic, box_size, x, i, h_i, leaf_reach, slack,
                                                       solve[4], m, index, target, tolerance, solve[0], solve[1],
                                                       solve[2], solve[3])
                            if h_new > 0.0:
                                near_r2, near_x, near_y, near_z, near_index = solve[4], rel_x, rel_y, rel_z, index
                                near_count = m
                        if h_new > 0.0:
                            h_i = h_new
                            h[i] = h_new
                            hinv = 1.0 / h_i
                            count = compact_within(near_r2, near_count, h_i * h_i, within)
                    _gather_pairs(dim, xi0, xi1, xi2, near_r2, within, count, near_x, near_y, near_z, near_index,
                                  mass, u, v, pairs)
                    _density_pair_terms(kid, dim, v[i, 0], v[i, 1], v[i, 2], u[i], hinv, pairs, count, terms)
                    rho_i = 0.0
                    n_i = 0.0
                    drho = 0.0
                    dn = 0.0
                    acc = schemes.density_init(scheme_key)
                    dvx = 0.0  # sum m_j v_ij . dx F  (F = dW/dr / r without H power)
                    cx = 0.0
                    cy = 0.0
                    cz = 0.0
                    gx = 0.0
                    gy = 0.0
                    gz = 0.0
                    for t in range(count):  # the sums, in neighbour order
                        m_j = pairs[_MASS, t]
                        w = terms[0, t]
                        dwh = terms[1, t]
                        rho_i += m_j * w
                        n_i += w
                        drho += m_j * dwh
                        dn += dwh
                        acc = schemes.density_pair(scheme_key, acc, m_j, pairs[_U, t], w, dwh, params)
                        dvx += terms[2, t]
                        if dim > 1:
                            cx += terms[3, t]
                            cy += terms[4, t]
                            cz += terms[5, t]
                        gx += terms[6, t]
                        gy += terms[7, t]
                        gz += terms[8, t]
                    hd = hinv ** dim
                    hd1 = hd * hinv
                    rho_i *= hd
                    n_i *= hd
                    rho[i] = rho_i
                    number_density[i] = n_i
                    neighbour_count[i] = count
                    # theory.md §2: d rho/dH = -(1/H^(D+1)) sum m_j [D w + q w']
                    local = schemes.DensityLocal(h_i, dim, mass[i], u[i], rho_i, n_i, -drho * hd1, -dn * hd1, hd,
                                                 hd1)
                    p_i, dens_i, s_i = schemes.density_finish(scheme_key, acc, local, gamma, params)
                    pressure[i] = p_i
                    density_scheme[i] = dens_i
                    for s in range(n_state):
                        state[i, s] = s_i[s]
                    c_i = schemes.soundspeed(scheme_key, dens_i, u[i], gamma, params)
                    soundspeed[i] = c_i
                    div_i, curl_i, grad_u_i, balsara_i, alpha_cond_i = _finish_kinematics(
                        use_balsara, dim, h_i, u[i], rho_i, hd1 * hinv, dvx, cx, cy, cz, gx, gy, gz, c_i,
                        alpha_cond_max)
                    div_v[i] = div_i
                    curl_v[i] = curl_i
                    grad_u[i] = grad_u_i
                    balsara[i] = balsara_i
                    alpha_cond[i] = alpha_cond_i

    return density_loop


_FORCE_TERMS = 6

# Rows of the force pass's group table (column s = candidate s of the group): position relative
# to the leaf centre (3), r^2 to the current particle, H_j^2, 1/H_j, H_j^-(D+2), m_j, u_j, v_j (3),
# c_j, rho_j, alpha_j, Balsara_j, alpha_cond_j, P_j, then the scheme state of j.
_GX, _GR2, _GH2, _GHINV, _GHPOW, _GMASS, _GU, _GV = 0, 3, 4, 5, 6, 7, 8, 9
_GC, _GRHO, _GALPHA, _GBALSARA, _GALPHA_COND, _GP, _GSTATE = 12, 13, 14, 15, 16, 17, 18


@nb.njit(inline="always", cache=True)
def _force_group_table(dim, n_state, use_conductivity, x, h, flag, centre, lo, hi, wrap, box_size, rel_x, rel_y,
                       rel_z, index, m, scratch, keep, group_index, mass, u, v, soundspeed, rho, alpha_visc, balsara,
                       alpha_cond, pressure, state, table):
    """The group ``lo:hi``'s candidates (symmetric reach; ``wrap``: see :func:`narrow_candidates`) and
    their fields in ``table[:, :count]`` (rows above); returns count, -1 when no particle of the
    group is flagged."""
    box = group_box(dim, x, centre, h, flag, lo, hi)
    if box[6] < 0.0:
        return -1
    count = narrow_candidates(dim, box, h, True, wrap, box_size, rel_x, rel_y, rel_z, index, m, scratch, keep,
                              table[_GX], table[_GX + 1], table[_GX + 2], group_index)
    for s in range(count):
        h_j = h[group_index[s]]
        table[_GH2, s] = h_j * h_j
    count = _keep_group_pairs(dim, x, centre, h, flag, lo, hi, table, group_index, count, scratch, keep)
    for s in range(count):
        j = group_index[s]
        h_j = h[j]
        table[_GHINV, s] = 1.0 / h_j
        table[_GHPOW, s] = table[_GHINV, s] ** (dim + 2)
        table[_GMASS, s] = mass[j]
        table[_GU, s] = u[j]
        table[_GV, s] = v[j, 0]
        table[_GV + 1, s] = v[j, 1]
        table[_GV + 2, s] = v[j, 2]
        table[_GC, s] = soundspeed[j]
        table[_GRHO, s] = rho[j]
        table[_GALPHA, s] = alpha_visc[j]
        table[_GBALSARA, s] = balsara[j]
        if use_conductivity:
            table[_GALPHA_COND, s] = alpha_cond[j]
            table[_GP, s] = pressure[j]
        for c in range(n_state):
            table[_GSTATE + c, s] = state[j, c]
    return count


@nb.njit(inline="always", cache=True)
def _keep_group_pairs(dim, x, centre, h, flag, lo, hi, table, group_index, count, hit, keep):
    """Keep, in their order, the candidates ``table[:, :count]`` (positions and H_j^2; and
    ``group_index``) that pair with a flagged particle of the group ``lo:hi`` (r < max(H_i, H_j),
    with the distances the force loop computes, so that no pair is lost); returns their number.

    The group's box widened by its supports holds 1.4 (Evrard ICs) to 2 times (the collapsed
    sphere) the candidates that pair with one of its particles (BENCHMARKS.md, "The force
    pass's group tables cut to the group's pairs"), and the force loop computes the terms of
    every candidate of the table for each particle."""
    for s in range(count):
        hit[s] = 0.0
    for i in range(lo, hi):
        if not flag[i]:
            continue
        h2_i = h[i] * h[i]
        fill_distances(dim, x[i, 0] - centre[0], x[i, 1] - centre[1], x[i, 2] - centre[2], table[_GX],
                       table[_GX + 1], table[_GX + 2], count, table[_GR2])
        for s in range(count):  # branch-free, vectorisable
            hit[s] = max(hit[s], 1.0 if table[_GR2, s] < max(h2_i, table[_GH2, s]) else 0.0)
    kept = 0
    for s in range(count):
        keep[kept] = s
        kept += 1 if hit[s] > 0.0 else 0
    for t in range(kept):  # in place: keep[t] >= t
        s = keep[t]
        table[_GX, t] = table[_GX, s]
        table[_GX + 1, t] = table[_GX + 1, s]
        table[_GX + 2, t] = table[_GX + 2, s]
        table[_GH2, t] = table[_GH2, s]
        group_index[t] = group_index[s]
    return kept


@nb.njit(inline="always", cache=True)
def _force_pair_terms(kid, dim, s, coef_a, coef_b, particle, table, terms, beta):
    """Write the pair terms of particle i (``particle``: the tuple made in the force loop) and
    candidate s of the group table into ``terms[:, s]``: the acceleration (3), du/dt, the mean
    kernel gradient factor g_bar (for :func:`_conductivity_terms`), the signal velocity; exact
    zeros when s is not a pair (g_bar excepted).  Branch-free and vectorisable."""
    xi0, xi1, xi2, h2_i, hi_inv, hi_d2, c_i, m_i, u_i, rho_i, p_i, av_i, bal_i, ac_i, vi0, vi1, vi2 = particle
    r2 = table[_GR2, s]
    # pairs: 0 < r < max(H_i, H_j); a particle itself (or one at the same place)
    # has a zero kernel gradient
    pair = (r2 < max(h2_i, table[_GH2, s])) & (r2 > 0.0)
    dx0 = xi0 - table[_GX, s]
    dx1 = xi1 - table[_GX + 1, s] if dim > 1 else 0.0
    dx2 = xi2 - table[_GX + 2, s] if dim > 2 else 0.0
    r = math.sqrt(r2)
    # grad_i W(H) = dx * g with g = w'(q) / (q H^(D+2))
    g_i = kernel_dw_over_q(kid, dim, r * hi_inv) * hi_d2
    g_j = kernel_dw_over_q(kid, dim, r * table[_GHINV, s]) * table[_GHPOW, s]
    m_j = table[_GMASS, s]
    vx = vi0 - table[_GV, s]
    vy = vi1 - table[_GV + 1, s]
    vz = vi2 - table[_GV + 2, s]
    vdotr = vx * dx0 + vy * dx1 + vz * dx2
    g_bar = 0.5 * (g_i + g_j)
    w_ij = vdotr * (1.0 / r)
    c_j = table[_GC, s]
    visc = viscosity_pair(w_ij, c_i, c_j, rho_i, table[_GRHO, s], av_i, table[_GALPHA, s], bal_i,
                          table[_GBALSARA, s], beta)
    scalar = m_j * (coef_a * g_i + coef_b * g_j + visc * g_bar)
    terms[0, s] = scalar * dx0 if pair else 0.0
    terms[1, s] = scalar * dx1 if pair else 0.0
    terms[2, s] = scalar * dx2 if pair else 0.0
    terms[3, s] = m_j * (coef_a * g_i + 0.5 * visc * g_bar) * vdotr if pair else 0.0
    terms[4, s] = g_bar
    terms[5, s] = c_i + c_j - beta * min(w_ij, 0.0) if pair else 0.0


@nb.njit(inline="always", cache=True)
def _conductivity_terms(particle, table, terms, count, prefactor):
    """Replace g_bar in ``terms[4, :count]`` (:func:`_force_pair_terms`) by each pair's
    conductivity du/dt (theory.md §5; r_hat . grad_bar W = g_bar r), exact zeros for non-pairs:
    a loop of its own, so that the force loop without conductivity has none of it compiled in."""
    xi0, xi1, xi2, h2_i, hi_inv, hi_d2, c_i, m_i, u_i, rho_i, p_i, av_i, bal_i, ac_i, vi0, vi1, vi2 = particle
    for s in range(count):
        r2 = table[_GR2, s]
        pair = (r2 < max(h2_i, table[_GH2, s])) & (r2 > 0.0)
        cond = table[_GMASS, s] * conductivity_pair(ac_i, table[_GALPHA_COND, s], p_i, table[_GP, s], rho_i,
                                                    table[_GRHO, s], u_i, table[_GU, s], prefactor) \
            * terms[4, s] * math.sqrt(r2)
        terms[4, s] = cond if pair else 0.0


@nb.njit(inline="always", cache=True)
def _force_sums(with_conductivity, terms, count, vsig_max):
    """The sums of ``terms[:, :count]`` in candidate order: acceleration (3), du/dt and the
    largest signal velocity (from ``vsig_max``); ``with_conductivity``: a constant at each call."""
    ax = 0.0
    ay = 0.0
    az = 0.0
    dudt = 0.0
    for s in range(count):
        ax -= terms[0, s]
        ay -= terms[1, s]
        az -= terms[2, s]
        dudt += terms[3, s]
        if with_conductivity:
            dudt += terms[4, s]
        vsig_max = max(vsig_max, terms[5, s])
    return ax, ay, az, dudt, vsig_max


def _make_force_loop(scheme_key, n_state, kid, dim):
    # Long for the same reason as the density loop (the scheme's pair call needs the closure key).
    # Per leaf: one gather of candidates; per group of GROUP_SIZE particles: a table of the narrowed
    # candidates and their fields; per particle: the pair terms of every candidate of the table
    # (contiguous, branch-free, vectorised; non-pairs give exact zeros), then the sums in candidate
    # order, which add the pairs in the order of a neighbour list (x + 0 = x).  Conductivity is a
    # run-time switch (constants.conductivity) tested once per particle, outside the term loop:
    # its terms come in a loop of their own, so one compiled loop serves runs with and without
    # it at the cost of one compile of the conductivity terms (BENCHMARKS.md, "Test suite time").
    @nb.njit(cache=True, parallel=True, error_model="numpy")
    def force_loop(lists, arrays, constants):
        active, leaves, offsets, nodes = lists.active, lists.leaves, lists.offsets, lists.nodes
        node_start, node_count, bbox_min, bbox_max = lists.node_start, lists.node_count, lists.bbox_min, lists.bbox_max
        x, v, mass, u, h, rho = arrays.x, arrays.v, arrays.mass, arrays.u, arrays.h, arrays.rho
        pressure, state, soundspeed = arrays.pressure, arrays.state, arrays.soundspeed
        balsara, alpha_visc, alpha_cond = arrays.balsara, arrays.alpha_visc, arrays.alpha_cond
        acceleration, du_dt, signal_velocity = arrays.acceleration, arrays.du_dt, arrays.signal_velocity
        box_size, periodic, gamma, params = constants.box_size, constants.periodic, constants.gamma, constants.scheme
        beta, cond_prefactor, use_conductivity = constants.beta, constants.cond_prefactor, constants.conductivity
        rows = lists.rows
        for k in nb.prange(rows.size):  # the leaves holding active particles, spread over the threads
            li = rows[k]
            leaf = leaves[li]
            if not leaf_has_flagged(active, leaf, node_start, node_count):
                continue  # before any buffer is allocated
            m, centre, rel_x, rel_y, rel_z, index, wide = _leaf_candidates(
                dim, periodic, box_size, x, h, active, leaf, np.int64(li), offsets, nodes, node_start, node_count,
                bbox_min, bbox_max, lists.node_hmax, True)
            if m < 0:
                continue
            group_size = 1 if wide else GROUP_SIZE  # wide: nearest images per particle
            scratch = np.empty(m)
            keep = np.empty(m, dtype=np.int64)
            group_index = np.empty(m, dtype=np.int64)
            table = np.empty((_GSTATE + n_state, m))  # rows written before they are read
            terms = np.empty((_FORCE_TERMS, m))
            for lo in range(node_start[leaf], node_start[leaf] + node_count[leaf], group_size):
                hi = min(lo + group_size, node_start[leaf] + node_count[leaf])
                mg = _force_group_table(dim, n_state, use_conductivity, x, h, active, centre, lo, hi, wide, box_size,
                                        rel_x, rel_y, rel_z, index, m, scratch, keep, group_index, mass, u, v,
                                        soundspeed, rho, alpha_visc, balsara, alpha_cond, pressure, state, table)
                if mg < 0:
                    continue
                for i in range(lo, hi):
                    if not active[i]:
                        continue
                    h_i = h[i]
                    hi_inv = 1.0 / h_i
                    state_i = to_fixed_tuple(state[i], n_state)
                    m_i, u_i = mass[i], u[i]
                    xi0 = x[i, 0] - centre[0]
                    xi1 = x[i, 1] - centre[1]
                    xi2 = x[i, 2] - centre[2]
                    particle = (xi0, xi1, xi2, h_i * h_i, hi_inv, hi_inv ** (dim + 2), soundspeed[i], m_i, u_i,
                                rho[i], pressure[i], alpha_visc[i], balsara[i], alpha_cond[i], v[i, 0], v[i, 1],
                                v[i, 2])
                    fill_distances(dim, xi0, xi1, xi2, table[_GX], table[_GX + 1], table[_GX + 2], mg, table[_GR2])
                    for s in range(mg):  # the pair terms: branch-free, vectorisable
                        coef_a, coef_b = schemes.force_pair(scheme_key, state_i,
                                                            _column_tuple(table, _GSTATE, s, n_state),
                                                            m_i, table[_GMASS, s], u_i, table[_GU, s], gamma, params)
                        _force_pair_terms(kid, dim, s, coef_a, coef_b, particle, table, terms, beta)
                    if use_conductivity:
                        _conductivity_terms(particle, table, terms, mg, cond_prefactor)
                        sums = _force_sums(True, terms, mg, 2.0 * soundspeed[i])  # v_sig: theory.md §4.4
                    else:
                        sums = _force_sums(False, terms, mg, 2.0 * soundspeed[i])
                    acceleration[i, 0] = sums[0]
                    acceleration[i, 1] = sums[1]
                    acceleration[i, 2] = sums[2]
                    du_dt[i] = sums[3]
                    signal_velocity[i] = sums[4]

    return force_loop


def _loop(make, *key):
    """``make(*key)``, made once per process (each closure is a separate compile)."""
    if (make, key) not in _LOOP_CACHE:
        _LOOP_CACHE[make, key] = make(*key)
    return _LOOP_CACHE[make, key]


def _loops(scheme_key, n_state, kid, dim, use_balsara):
    """(density loop, force loop, predictor) for one configuration; periodicity and conductivity
    are run-time switches (:class:`HydroConstants`)."""
    return (_loop(_make_density_loop, scheme_key, n_state, kid, dim, use_balsara),
            _loop(_make_force_loop, scheme_key, n_state, kid, dim),
            _loop(_make_predict_loop, scheme_key, n_state))


@dataclass(frozen=True)
class HydroConfig:
    """Everything that defines the hydrodynamics of a run.

    ``scheme``: a registered scheme name (:func:`disph.hydro.schemes.names`: ``"ssph"``,
    ``"disph"``, ...); ``scheme_parameters``: a mapping (stored as sorted pairs) overriding
    that scheme's ``Params``; ``kernel``: ``"wendland_c4"`` or ``"cubic_spline"``;
    ``dim``: 1, 2 or 3; ``gamma``: adiabatic index;
    ``periodic``/``box_size``: periodic box lengths (per dimension) or an open box.
    ``leaf_size``: most particles per tree leaf, the unit of the neighbour loops
    (default 16/32/64 in 1/2/3D: larger leaves share one candidate list among more
    particles, smaller ones scan fewer candidates; 64 is the fastest measured in 3D,
    see BENCHMARKS.md).
    """

    scheme: str = schemes.DEFAULT_SCHEME
    scheme_parameters: tuple = ()
    kernel: str = DEFAULT_KERNEL
    dim: int = 3
    gamma: float = 5.0 / 3.0
    periodic: bool = False
    box_size: tuple = (0.0, 0.0, 0.0)
    neighbours: NeighbourSettings | None = None
    viscosity: ViscosityParams = field(default_factory=ViscosityParams)
    conductivity: ConductivityParams = field(default_factory=ConductivityParams)
    leaf_size: int | None = None

    def __post_init__(self):
        scheme = schemes.get(self.scheme)
        given = dict(self.scheme_parameters)
        schemes.parameters(scheme, given)
        object.__setattr__(self, "scheme_parameters", tuple(sorted(given.items())))
        kernel_id(self.kernel)
        if self.dim not in (1, 2, 3):
            raise ValueError(f"dim must be 1, 2 or 3, got {self.dim}")
        if not (np.isfinite(self.gamma) and self.gamma > 1.0):
            raise ValueError(f"gamma must be > 1, got {self.gamma}")
        if self.leaf_size is None:
            object.__setattr__(self, "leaf_size", {1: 16, 2: 32, 3: 64}[self.dim])
        if int(self.leaf_size) < 1:
            raise ValueError(f"leaf_size must be >= 1, got {self.leaf_size}")
        if self.neighbours is None:
            object.__setattr__(self, "neighbours",
                               NeighbourSettings.for_dimension(self.dim, kernel=self.kernel))
        box = tuple(float(b) for b in np.broadcast_to(np.asarray(self.box_size, dtype=float), (3,))) \
            if np.ndim(self.box_size) == 0 \
            else tuple(float(b) for b in self.box_size) + (0.0,) * (3 - len(self.box_size))
        object.__setattr__(self, "box_size", box)
        if self.periodic and any(b <= 0 for b in box[: self.dim]):
            raise ValueError(f"a periodic box needs positive box_size in {self.dim} dimensions, got {box}")


class HydroSolver:
    """Computes hydro accelerations and du/dt of a gas :class:`ParticleSet`.

    :meth:`compute` reads ``positions``, ``velocities`` (predicted),
    ``internal_energy`` (predicted), ``masses``, ``alpha_visc`` and a first guess of
    ``smoothing_length``, and writes, for the active particles, ``smoothing_length``,
    ``density`` (smoothed SSPH), ``density_scheme``, ``pressure``, ``soundspeed``,
    ``div_v``, ``curl_v``, ``balsara``, ``alpha_cond``, ``force_state``,
    ``neighbour_count``, ``acceleration_hydro``, ``du_dt``, ``signal_velocity``.
    Inactive neighbours contribute with their stored state.

    The particle set is **reordered** into the tree's Morton order (all fields
    together) whenever :meth:`compute` builds a tree: at every call with all particles
    active, and otherwise when the kept tree has degraded (a leaf box grew more than
    ``TREE_MARGIN`` cell sides past its cell, see :func:`disph.tree.refresh_octree`).
    In between, the tree of the last build is kept for the same particle set and only its
    boxes are refreshed at the current positions; :meth:`tree_state` holds what a
    checkpoint needs to continue bit for bit.
    """

    keep_tree: bool = True
    """False: build a new tree (and reorder) at every compute, as the distributed solver does."""

    def __init__(self, config: HydroConfig):
        self.config = config
        self.scheme = schemes.get(config.scheme)
        self._kid = kernel_id(config.kernel)
        self._box = np.asarray(config.box_size, dtype=np.float64)
        self._n_state = len(self.scheme.STATE)
        self._constants = HydroConstants(self._box, bool(config.periodic), float(config.gamma),
                                         float(config.conductivity.alpha_max), float(config.conductivity.prefactor),
                                         bool(config.conductivity.enabled), float(config.viscosity.beta),
                                         schemes.parameters(self.scheme, dict(config.scheme_parameters)),
                                         float(config.neighbours.target) if config.neighbours.mode == "count" else 0.0,
                                         float(config.neighbours.tolerance), 0.0)
        self._tree = None  # the kept tree (identity order) and the particle set it was built for
        self._tree_owner = None
        self._density_loop, self._force_loop, self._predict_loop = _loops(
            schemes.key(self.scheme), self._n_state, self._kid, config.dim, config.viscosity.balsara and config.dim > 1,
        )
        self._scratch = (np.empty(0), np.empty(0))

    def declare_fields(self, gas: ParticleSet) -> None:
        """Give ``gas`` the scheme's force state: ``force_state`` and ``force_state_reference``
        with one column per ``STATE`` slot.  A wider state keeps its leading columns (a
        checkpoint of the earlier two-slot layout, whose SSPH slot 0 is today's); a narrower
        one becomes zeros."""
        for name in ("force_state", "force_state_reference"):
            old = gas.arrays[name]
            gas.declare(name, (self._n_state,), np.float64)
            if old.ndim == 2 and old.shape[1] > self._n_state:
                gas.arrays[name][:] = old[:, : self._n_state]

    def _arrays(self, gas: ParticleSet) -> HydroArrays:
        n = len(gas)
        if self._scratch[0].size != n:
            self._scratch = (np.empty(n), np.empty(n))
        self._number_density = self._scratch[0]
        return hydro_arrays(gas, *self._scratch)

    def validate(self, gas: ParticleSet) -> None:
        """Raise ValueError naming the field and particle of any unusable input."""
        dim = self.config.dim
        check_finite("positions", gas.positions)
        check_finite("velocities", gas.velocities)
        check_finite("masses", gas.masses, positive=True)
        check_finite("internal_energy", gas.internal_energy, positive=True)
        if self.config.periodic:
            x = gas.positions[:, :dim]
            outside = ((x < 0) | (x >= self._box[:dim])).any(axis=1)
            if outside.any():
                i = int(np.flatnonzero(outside)[0])
                raise ValueError(
                    f"gas particle {i}: position {gas.positions[i, :dim]} lies outside the periodic box "
                    f"[0, {self._box[:dim]}); wrap positions into the box (x % box_size)"
                )
        if dim < 3 and np.any(gas.positions[:, dim:] != 0):
            raise ValueError(f"a {dim}D run needs the unused position components to be zero")

    def _lists(self, tree, h, active):
        """Symmetric interaction lists for the leaves holding active particles, and those leaves'
        :func:`~disph.tree.balanced_rows`."""
        update_node_hmax(tree, h)
        search = tree.node_hmax[tree.leaves]  # each leaf's largest H, just set
        mask = leaves_with(tree.order, tree.leaves, tree.node_start, tree.node_count, active)
        offsets, nodes = interaction_lists(tree, search, symmetric=True, leaf_mask=mask)
        return offsets, nodes, balanced_rows(mask, nb.get_num_threads())

    def _run_density(self, tree, offsets, nodes, gas, active, rows=None):
        self._density_loop(neighbour_lists(tree, offsets, nodes, active, rows), self._arrays(gas),
                           self._constants)

    def _converged(self, gas, index: np.ndarray) -> np.ndarray:
        """Whether the particles ``index`` have their neighbour target (a bool per index)."""
        settings = self.config.neighbours
        if settings.mode == "count":
            count = gas.neighbour_count[index]
            return (count >= settings.target - settings.tolerance) & (count <= settings.target + settings.tolerance)
        from ..kernels import VOLUME_UNIT_SPHERE

        nsph = (VOLUME_UNIT_SPHERE[self.config.dim - 1] * gas.smoothing_length[index] ** self.config.dim
                * self._number_density[index])
        return np.abs(nsph - settings.target) <= settings.tolerance

    def limited_bins(self, gas: ParticleSet, time_bin: np.ndarray, limit: int,
                     flag: np.ndarray | None = None) -> np.ndarray:
        """``min(time_bin_i, limit + min_j time_bin_j)`` over each flagged particle's neighbours j
        (r < max(H_i, H_j)); unflagged particles keep ``time_bin``.

        The time-step limiter (theory.md §7.4): no particle's step may exceed 2^limit times a
        neighbour's.  Valid right after :meth:`compute`, before particles move (it reuses that
        call's tree and interaction lists).
        """
        return _limited_bins(self, gas, time_bin, int(limit), flag)

    def wake_candidates(self, gas: ParticleSet, time_bin: np.ndarray, limit: int) -> np.ndarray:
        """Inactive particles that may neighbour an active particle of the last :meth:`compute`
        more than ``limit`` bins below their own (a superset of those the limiter must wake)."""
        tree, offsets, nodes, active = self._last_lists
        bins = np.ascontiguousarray(time_bin, dtype=np.int64)
        active_min = _leaf_min_bins(tree.leaves, tree.node_start, tree.node_count, bins, active, tree.node_start.size)
        return _wake_candidates(tree.leaves, offsets, nodes, tree.node_start, tree.node_count, active, active_min,
                                bins, int(limit), tree.node_start.size)

    def restore_lists(self, gas: ParticleSet) -> None:
        """Rebuild the tree and interaction lists of a :meth:`compute` over every particle at the
        current positions and supports, computing nothing else: a run restored from a checkpoint
        at a synchronised time calls :meth:`limited_bins` before its first compute."""
        active = np.ones(len(gas), dtype=np.bool_)
        tree, active = self._tree_for(gas, active)
        offsets, nodes, _rows = self._lists(tree, gas.smoothing_length, active)
        self._last_lists = (tree, offsets, nodes, active)

    def tree_state(self) -> dict[str, np.ndarray] | None:
        """The kept tree's structure (:func:`disph.tree.octree_structure`), None if there is none:
        with the particle arrays in their current order it is all :meth:`restore_tree_state` needs."""
        return None if self._tree is None else octree_structure(self._tree)

    def restore_tree_state(self, gas: ParticleSet, state: dict[str, np.ndarray]) -> None:
        """Keep the tree of :meth:`tree_state` for ``gas`` (its arrays in the order they had then)."""
        cfg = self.config
        tree = octree_from_structure(cfg.dim, cfg.periodic, self._box[: cfg.dim], state)
        if tree.num_particles != len(gas):
            raise ValueError(f"stored hydro tree holds {tree.num_particles} particles, the gas {len(gas)}")
        self._tree, self._tree_owner = tree, gas

    def _tree_for(self, gas: ParticleSet, active: np.ndarray | None):
        """The tree of this compute (identity order) and ``active`` in its order.

        All particles active, a new particle set, or a kept tree that degraded: a new tree, the gas
        reordered along it.  Otherwise the kept tree with its boxes refreshed at the current positions.
        """
        cfg = self.config
        tree = self._tree
        if self.keep_tree and active is not None and tree is not None and self._tree_owner is gas \
                and tree.num_particles == len(gas) and not active.all():
            reach = float(gas.smoothing_length.max()) if cfg.periodic else 0.0
            if refresh_octree(tree, gas.positions, TREE_MARGIN, reach, TREE_STRAY_FRACTION):
                return tree, np.ascontiguousarray(active, dtype=np.bool_)
        tree = build_octree(gas.positions, cfg.dim, cfg.periodic, self._box[: cfg.dim], cfg.leaf_size)
        gas.reorder(tree.order)
        if active is not None:
            active = np.ascontiguousarray(np.asarray(active, dtype=np.bool_)[tree.order])
        tree = identity_order(tree)
        self._tree, self._tree_owner = tree, gas
        return tree, active

    def compute(self, gas: ParticleSet, active: np.ndarray | None = None, validate: bool = True,
                time: float | None = None) -> None:
        """Solve smoothing lengths, run the density and force loops (see class docstring).

        ``time``: current time; when given, inactive particles' density, smoothing length and
        force state are first drifted from their last evaluation to it (block time steps)."""
        cfg = self.config
        if validate:
            self.validate(gas)
        self.declare_fields(gas)
        tree, active = self._tree_for(gas, None if active is None else np.asarray(active, dtype=np.bool_))
        if active is None:
            active = np.ones(len(gas), dtype=np.bool_)
        h = gas.smoothing_length
        if time is not None:
            self._predict_loop(cfg.dim, cfg.gamma, self._constants.scheme, active, float(time), gas.div_v,
                               gas.density_time, gas.density_reference, gas.smoothing_length_reference,
                               gas.force_state_reference, gas.internal_energy_reference, gas.internal_energy,
                               gas.density, h, gas.force_state, gas.pressure, gas.density_scheme, gas.soundspeed)
        # index arrays, not masks, below: a block step's few active particles cost O(active) here
        index = np.flatnonzero(active)
        unset_index = index[~(h[index] > 0)]
        if unset_index.size:
            unset = np.zeros(len(gas), dtype=np.bool_)
            unset[unset_index] = True
            # No previous support: start from the number density of each particle's leaf;
            # the solver finds the rest (usually in one pass).
            smoothing_length_from_tree(tree, cfg.neighbours.target, h, unset)
            solve_smoothing_lengths(tree, gas.positions, h, cfg.neighbours, unset)
        offsets, nodes, rows = self._lists(tree, h, active)
        # the density pass sets the count-mode H of most particles outside the window itself;
        # this bounds the round-off between its distances and the solver's (as the solver's own)
        extent = max(float(np.abs(tree.node_bbox_min[0]).max()), float(np.abs(tree.node_bbox_max[0]).max()),
                     float(self._box.max()))
        self._constants = self._constants._replace(position_slack=1e-10 * extent)
        self._run_density(tree, offsets, nodes, gas, active, rows)
        # theory.md §1.4–1.5: only particles whose support still misses the neighbour target go
        # through the solver (in count mode the density loop above settled most of the others).
        unconverged_index = index[~self._converged(gas, index)]
        if unconverged_index.size:
            unconverged = np.zeros(len(gas), dtype=np.bool_)
            unconverged[unconverged_index] = True
            searched = tree.node_hmax[tree.leaves]  # the lists' leaf supports (set by _lists)
            solve_smoothing_lengths(tree, gas.positions, h, cfg.neighbours, unconverged)
            grown = leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, h) > searched
            if grown.any():  # lists built for smaller supports miss pairs: rebuild
                offsets, nodes, rows = self._lists(tree, h, active)
            self._run_density(tree, offsets, nodes, gas, unconverged)
        self._force_loop(neighbour_lists(tree, offsets, nodes, active, rows), self._arrays(gas), self._constants)
        self._last_lists = (tree, offsets, nodes, active)
        if time is not None:
            gas.density_time[index] = time
            gas.density_reference[index] = gas.density[index]
            gas.smoothing_length_reference[index] = h[index]
            gas.force_state_reference[index] = gas.force_state[index]
            gas.internal_energy_reference[index] = gas.internal_energy[index]
        bad = index[~(np.isfinite(gas.du_dt[index]) & np.isfinite(gas.acceleration_hydro[index]).all(axis=1))]
        if bad.size:
            i = int(bad[0])
            raise FloatingPointError(
                f"non-finite hydro force on gas particle {i} (id {gas.ids[i]}): "
                f"h={h[i]:g}, rho={gas.density[i]:g}, u={gas.internal_energy[i]:g}"
            )


_NO_BIN = 1 << 30


@nb.njit(cache=True, parallel=True)
def _leaf_min_bins(leaves, node_start, node_count, time_bin, mask, num_nodes):
    """Smallest time bin of the masked particles in each leaf, indexed by node (_NO_BIN if none)."""
    out = np.full(num_nodes, _NO_BIN, dtype=np.int64)
    for li in nb.prange(leaves.size):
        node = leaves[li]
        best = _NO_BIN
        for k in range(node_start[node], node_start[node] + node_count[node]):
            if mask[k]:
                best = min(best, time_bin[k])
        out[node] = best
    return out


@nb.njit(cache=True)
def _wake_candidates(leaves, offsets, nodes, node_start, node_count, active, active_min, time_bin, limit, num_nodes):
    # smallest active bin that can reach each leaf (active_min: per leaf node), through the active
    # leaves' interaction lists
    reach_min = np.full(num_nodes, _NO_BIN, dtype=np.int64)
    for li in range(leaves.size):
        best = active_min[leaves[li]]
        if best == _NO_BIN:
            continue
        for c in range(offsets[li], offsets[li + 1]):
            reach_min[nodes[c]] = min(reach_min[nodes[c]], best)
    flag = np.zeros(active.size, dtype=np.bool_)
    for li in range(leaves.size):
        leaf = leaves[li]
        if reach_min[leaf] == _NO_BIN:
            continue
        for k in range(node_start[leaf], node_start[leaf] + node_count[leaf]):
            flag[k] = (not active[k]) and time_bin[k] > reach_min[leaf] + limit
    return flag


@nb.njit(inline="always", cache=True)
def _limit_leaf(li, dim, periodic, flag, need, leaves, offsets, nodes, node_start, node_count, bbox_min, bbox_max,
                node_hmax, x, h, box_size, time_bin, leaf_min_bin, limit, out):
    """``out[i]`` for the flagged particles of leaf position ``li`` that a listed leaf can limit
    (``need[i]``, scratch written for this leaf's particles only).  Only the listed leaves holding a
    particle with bin + limit below the largest such bin are gathered: the others cannot lower
    ``min(bin_i, limit + min_j bin_j)``, so the result is that of all candidates."""
    leaf = leaves[li]
    reach = _NO_BIN  # the smallest bin of any listed leaf
    for c in range(offsets[li], offsets[li + 1]):
        reach = min(reach, leaf_min_bin[nodes[c]])
    top = -1  # the largest bin that a listed leaf can limit
    for i in range(node_start[leaf], node_start[leaf] + node_count[leaf]):
        need[i] = flag[i] and time_bin[i] > reach + limit
        if need[i]:
            top = max(top, time_bin[i])
    if top < 0:
        return  # no listed leaf can limit one of them (the common case)
    useful = np.empty(offsets[li + 1] - offsets[li], dtype=np.int64)
    count = 0
    for c in range(offsets[li], offsets[li + 1]):
        useful[count] = nodes[c]
        count += 1 if leaf_min_bin[nodes[c]] + limit < top else 0
    bounds = np.zeros(2, dtype=np.int64)
    bounds[1] = count
    m, centre, rel_x, rel_y, rel_z, index, wide = leaf_candidates(
        dim, periodic, box_size, x, h, need, leaf, np.int64(0), bounds, useful, node_start, node_count, bbox_min,
        bbox_max, node_hmax, True)
    r2_buf = np.empty(m)
    h2_buf = np.empty(m)
    bin_buf = np.empty(m, dtype=np.int64)
    first = node_start[leaf]
    last = first + node_count[leaf]
    if wide:  # nearest images per pair (see leaf_candidates), over all the leaf's candidates
        for k in range(m):
            h2_buf[k] = h[index[k]] * h[index[k]]
            bin_buf[k] = time_bin[index[k]]
        for i in range(first, last):
            if need[i]:
                nearest_image_distances(dim, True, box_size, x[i, 0] - centre[0], x[i, 1] - centre[1],
                                        x[i, 2] - centre[2], rel_x, rel_y, rel_z, m, r2_buf)
                out[i] = _limited_bin(time_bin[i], h[i] * h[i], r2_buf, h2_buf, bin_buf, m, limit)
        return
    # per run of GROUP_SIZE particles, the candidates narrowed to the group's box (exact for pairs
    # r < max(H_i, H_j): see narrow_candidates); the minimum does not depend on their order
    keep = np.empty(m, dtype=np.int64)
    group_x, group_y, group_z = np.empty(m), np.empty(m), np.empty(m)
    group_index = np.empty(m, dtype=np.int64)
    for lo in range(first, last, GROUP_SIZE):
        hi = min(lo + GROUP_SIZE, last)
        box = group_box(dim, x, centre, h, need, lo, hi)
        if box[6] < 0.0:
            continue
        mg = narrow_candidates(dim, box, h, True, False, box_size, rel_x, rel_y, rel_z, index, m, r2_buf, keep,
                               group_x, group_y, group_z, group_index)
        for k in range(mg):
            h2_buf[k] = h[group_index[k]] * h[group_index[k]]
            bin_buf[k] = time_bin[group_index[k]]
        for i in range(lo, hi):
            if need[i]:
                fill_distances(dim, x[i, 0] - centre[0], x[i, 1] - centre[1], x[i, 2] - centre[2], group_x, group_y,
                               group_z, mg, r2_buf)
                out[i] = _limited_bin(time_bin[i], h[i] * h[i], r2_buf, h2_buf, bin_buf, mg, limit)


@nb.njit(inline="always", cache=True)
def _limited_bin(bin_i, h2_i, r2_buf, h2_buf, bin_buf, m, limit):
    """min(bin_i, limit + the smallest bin of the pairs r < max(H_i, H_j) among ``m`` candidates)."""
    best = bin_i
    for k in range(m):  # branch-free minimum
        candidate = bin_buf[k] if r2_buf[k] < max(h2_i, h2_buf[k]) else best
        best = min(best, candidate)
    return min(bin_i, best + limit)


@nb.njit(cache=True, parallel=True)
def _limited_bins_loop(dim, periodic, flag, need, rows, leaves, offsets, nodes, node_start, node_count, bbox_min,
                       bbox_max, node_hmax, x, h, box_size, time_bin, leaf_min_bin, limit, out):
    """The limiter over the leaves ``rows`` (:func:`disph.tree.balanced_rows` of the flagged ones)."""
    for k in nb.prange(rows.size):
        _limit_leaf(rows[k], dim, periodic, flag, need, leaves, offsets, nodes, node_start, node_count, bbox_min,
                    bbox_max, node_hmax, x, h, box_size, time_bin, leaf_min_bin, limit, out)


@nb.njit(cache=True)
def _limited_bins_loop_serial(dim, periodic, flag, need, rows, leaves, offsets, nodes, node_start, node_count,
                              bbox_min, bbox_max, node_hmax, x, h, box_size, time_bin, leaf_min_bin, limit, out):
    """:func:`_limited_bins_loop` on one thread, for a few flagged leaves."""
    for k in range(rows.size):
        _limit_leaf(rows[k], dim, periodic, flag, need, leaves, offsets, nodes, node_start, node_count, bbox_min,
                    bbox_max, node_hmax, x, h, box_size, time_bin, leaf_min_bin, limit, out)


def _limited_bins(solver: HydroSolver, gas: ParticleSet, time_bin: np.ndarray, limit: int,
                  flag: np.ndarray | None) -> np.ndarray:
    cfg = solver.config
    tree, offsets, nodes, last_active = solver._last_lists
    h = gas.smoothing_length
    flags = np.ones(len(gas), dtype=np.bool_) if flag is None else np.ascontiguousarray(flag, dtype=np.bool_)
    mask = leaves_with(tree.order, tree.leaves, tree.node_start, tree.node_count, flags)
    if (flags & ~last_active).any():  # lists of the last compute do not cover every flagged leaf
        search = leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, h)
        offsets, nodes = interaction_lists(tree, search, symmetric=True, leaf_mask=mask)
    bins = np.ascontiguousarray(time_bin, dtype=np.int64)
    out = bins.copy()
    leaf_min = _leaf_min_bins(tree.leaves, tree.node_start, tree.node_count, bins, np.ones(bins.size, dtype=np.bool_),
                              tree.node_start.size)
    serial = np.count_nonzero(mask) < SERIAL_LIST_LEAVES
    loop = _limited_bins_loop_serial if serial else _limited_bins_loop
    rows = balanced_rows(mask, 1 if serial else nb.get_num_threads())
    need = np.zeros(len(gas), dtype=np.bool_)
    loop(cfg.dim, cfg.periodic, flags, need, rows, tree.leaves, offsets, nodes, tree.node_start, tree.node_count,
         tree.node_bbox_min, tree.node_bbox_max, tree.node_hmax, gas.positions, h, solver._box, bins, leaf_min, limit,
         out)
    return out
