"""Multipole moments of the octree cells for tree gravity (theory.md §6.2).

Each cell carries its mass M, centre of mass x_c, the mass-weighted mean squared
softening <eps^2> = sum m_j eps_j^2 / M (which cancels the first-order softening
error of the symmetrised Plummer expansion, Saitoh & Makino 2012), the extrema of
eps^2 over its particles (for the softening opening criterion) and the RAW second
moment S_kl = sum m_j dx_k dx_l about x_c (not the traceless quadrupole: with
softening the trace term survives).

Units: whatever the inputs are in (mass, length, length^2, mass*length^2).
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from ..tree import Octree

# Order of the six independent components of the second moment in ``second_moment[:, k]``.
SECOND_MOMENT_COMPONENTS = ("xx", "xy", "xz", "yy", "yz", "zz")


class GravityMoments(NamedTuple):
    """Per-node moments, indexed like the nodes of the :class:`~disph.tree.Octree` they were built on."""

    mass: np.ndarray  # (M,) total mass
    centre_of_mass: np.ndarray  # (M, 3); the geometric cell centre for a massless cell
    eps2_mean: np.ndarray  # (M,) mass-weighted <eps^2> (plain mean for a massless cell)
    eps2_min: np.ndarray  # (M,) smallest eps^2 in the cell
    eps2_max: np.ndarray  # (M,) largest eps^2 in the cell
    second_moment: np.ndarray  # (M, 6) raw S about the centre of mass, see SECOND_MOMENT_COMPONENTS


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _leaf_moments(positions, masses, eps2, order, leaves, start, count, centre,
                  mass, com, e2mean, e2min, e2max, smom):
    for li in nb.prange(leaves.size):
        node = leaves[li]
        lo = start[node]
        hi = lo + count[node]
        m_sum = 0.0
        mx = 0.0
        my = 0.0
        mz = 0.0
        me2 = 0.0
        e2_sum = 0.0
        e2lo = np.inf
        e2hi = 0.0
        for k in range(lo, hi):
            p = order[k]
            m = masses[p]
            m_sum += m
            mx += m * positions[p, 0]
            my += m * positions[p, 1]
            mz += m * positions[p, 2]
            e2 = eps2[p]
            me2 += m * e2
            e2_sum += e2
            e2lo = min(e2lo, e2)
            e2hi = max(e2hi, e2)
        if m_sum > 0.0:
            cx = mx / m_sum
            cy = my / m_sum
            cz = mz / m_sum
            e2m = me2 / m_sum
        else:
            cx = centre[node, 0]
            cy = centre[node, 1]
            cz = centre[node, 2]
            e2m = e2_sum / (hi - lo)
        sxx = 0.0
        sxy = 0.0
        sxz = 0.0
        syy = 0.0
        syz = 0.0
        szz = 0.0
        for k in range(lo, hi):
            p = order[k]
            m = masses[p]
            dx = positions[p, 0] - cx
            dy = positions[p, 1] - cy
            dz = positions[p, 2] - cz
            sxx += m * dx * dx
            sxy += m * dx * dy
            sxz += m * dx * dz
            syy += m * dy * dy
            syz += m * dy * dz
            szz += m * dz * dz
        mass[node] = m_sum
        com[node, 0] = cx
        com[node, 1] = cy
        com[node, 2] = cz
        e2mean[node] = e2m
        e2min[node] = e2lo
        e2max[node] = e2hi
        smom[node, 0] = sxx
        smom[node, 1] = sxy
        smom[node, 2] = sxz
        smom[node, 3] = syy
        smom[node, 4] = syz
        smom[node, 5] = szz


@nb.njit(cache=True)
def _combine_up(first_child, num_children, count, centre, mass, com, e2mean, e2min, e2max, smom):
    # Children have larger indices than parents: a reverse sweep is bottom-up.
    for node in range(first_child.size - 1, -1, -1):
        c0 = first_child[node]
        if c0 < 0:
            continue
        c1 = c0 + num_children[node]
        m_sum = 0.0
        mx = 0.0
        my = 0.0
        mz = 0.0
        me2 = 0.0
        e2_sum = 0.0
        e2lo = np.inf
        e2hi = 0.0
        for c in range(c0, c1):
            m = mass[c]
            m_sum += m
            mx += m * com[c, 0]
            my += m * com[c, 1]
            mz += m * com[c, 2]
            me2 += m * e2mean[c]
            e2_sum += e2mean[c] * count[c]
            e2lo = min(e2lo, e2min[c])
            e2hi = max(e2hi, e2max[c])
        if m_sum > 0.0:
            cx = mx / m_sum
            cy = my / m_sum
            cz = mz / m_sum
            e2m = me2 / m_sum
        else:
            cx = centre[node, 0]
            cy = centre[node, 1]
            cz = centre[node, 2]
            e2m = e2_sum / count[node]
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        s4 = 0.0
        s5 = 0.0
        for c in range(c0, c1):
            # Parallel-axis theorem: shift each child's raw moment to the parent's centre of mass.
            m = mass[c]
            dx = com[c, 0] - cx
            dy = com[c, 1] - cy
            dz = com[c, 2] - cz
            s0 += smom[c, 0] + m * dx * dx
            s1 += smom[c, 1] + m * dx * dy
            s2 += smom[c, 2] + m * dx * dz
            s3 += smom[c, 3] + m * dy * dy
            s4 += smom[c, 4] + m * dy * dz
            s5 += smom[c, 5] + m * dz * dz
        mass[node] = m_sum
        com[node, 0] = cx
        com[node, 1] = cy
        com[node, 2] = cz
        e2mean[node] = e2m
        e2min[node] = e2lo
        e2max[node] = e2hi
        smom[node, 0] = s0
        smom[node, 1] = s1
        smom[node, 2] = s2
        smom[node, 3] = s3
        smom[node, 4] = s4
        smom[node, 5] = s5


def compute_moments_unchecked(tree: Octree, positions: np.ndarray, masses: np.ndarray,
                              softening: np.ndarray) -> GravityMoments:
    """:func:`disph.gravity.compute_moments` without input validation (arrays already float64, checked)."""
    m = tree.num_nodes
    mass = np.empty(m)
    com = np.empty((m, 3))
    e2mean = np.empty(m)
    e2min = np.empty(m)
    e2max = np.empty(m)
    smom = np.empty((m, 6))
    eps2 = softening * softening
    _leaf_moments(positions, masses, eps2, tree.order, tree.leaves, tree.node_start, tree.node_count,
                  tree.node_centre, mass, com, e2mean, e2min, e2max, smom)
    _combine_up(tree.node_first_child, tree.node_num_children, tree.node_count, tree.node_centre,
                mass, com, e2mean, e2min, e2max, smom)
    return GravityMoments(mass, com, e2mean, e2min, e2max, smom)


@nb.njit(cache=True, parallel=True)
def _leaf_extents(positions, order, leaves, start, count, lo, hi):
    for li in nb.prange(leaves.size):
        node = leaves[li]
        for d in range(3):
            lo[node, d] = np.inf
            hi[node, d] = -np.inf
        for k in range(start[node], start[node] + count[node]):
            p = order[k]
            for d in range(3):
                lo[node, d] = min(lo[node, d], positions[p, d])
                hi[node, d] = max(hi[node, d], positions[p, d])


@nb.njit(cache=True)
def _enclosing_cubes(first_child, num_children, cell_centre, cell_half, lo, hi, centre, half):
    # Children have larger indices than parents: a reverse sweep is bottom-up.
    for node in range(first_child.size - 1, -1, -1):
        c0 = first_child[node]
        if c0 >= 0:
            for d in range(3):
                lo[node, d] = np.inf
                hi[node, d] = -np.inf
            for c in range(c0, c0 + num_children[node]):
                for d in range(3):
                    lo[node, d] = min(lo[node, d], lo[c, d])
                    hi[node, d] = max(hi[node, d], hi[c, d])
        h = 0.0
        for d in range(3):
            a = min(lo[node, d], cell_centre[node, d] - cell_half[node])
            b = max(hi[node, d], cell_centre[node, d] + cell_half[node])
            centre[node, d] = 0.5 * (a + b)
            h = max(h, 0.5 * (b - a))
        half[node] = h


def enclosing_cubes(tree: Octree, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres (M, 3) and half sides (M,) of cubes that contain both each node's cell of ``tree``
    and the node's particles at ``positions`` [length].

    For a tree built from these positions the cubes are the cells (to round-off); after a drift they
    grow with the particles that left their cell, so an opening criterion that uses them (side
    over distance, theory.md §6.2) stays valid for the drifted tree."""
    m = tree.num_nodes
    lo = np.empty((m, 3))
    hi = np.empty((m, 3))
    centre = np.empty((m, 3))
    half = np.empty(m)
    _leaf_extents(positions, tree.order, tree.leaves, tree.node_start, tree.node_count, lo, hi)
    _enclosing_cubes(tree.node_first_child, tree.node_num_children, tree.node_centre, tree.node_half_size, lo, hi,
                     centre, half)
    return centre, half
