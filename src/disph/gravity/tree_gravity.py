"""Tree gravity: building the tree with its moments and walking it for the active particles
(theory.md §6.2); see :mod:`disph.gravity` for the choices made."""

from __future__ import annotations

import numba as nb
import numpy as np

from ..tree import Octree, build_octree, chunk_schedule
from ._checks import (
    active_indices,
    check_finite_output,
    check_masses,
    check_positions,
    check_scalar,
    check_softening,
)
from .moments import GravityMoments, compute_moments_unchecked
from .walk import (
    group_nodes,
    pack_nodes,
    scatter_rows,
    single_precision_units,
    sorted_particle_arrays,
    walk_groups,
)

DEFAULT_LEAF_SIZE = 8
DEFAULT_GROUP_SIZE = 256
# Accepted cells with at most this many particles are summed particle by particle: exact and no
# more expensive than a quadrupole term.
_SMALL_CELL = 2


def _check_particles(positions, masses, softening):
    positions = check_positions(positions)
    n = positions.shape[0]
    return positions, check_masses(masses, n), check_softening(softening, n)


def compute_moments(tree: Octree, positions, masses, softening) -> GravityMoments:
    """Cell moments (mass, centre of mass, <eps^2>, eps^2 range, raw second moment) on an existing
    3-D open-boundary tree of ``positions``, e.g. one shared with the neighbour search.

    ``positions`` (N, 3) [length], ``masses`` (N,) [mass], ``softening`` scalar or (N,) Plummer
    eps [length].  The tree must have been built from these positions.
    """
    positions, masses, softening = _check_particles(positions, masses, softening)
    _check_tree(tree, positions.shape[0])
    return compute_moments_unchecked(tree, positions, masses, softening)


def build_gravity_tree(positions, masses, softening, leaf_size: int = DEFAULT_LEAF_SIZE):
    """Build the octree of ``positions`` and its gravity moments.

    Parameters
    ----------
    positions : (N, 3) array [length].
    masses : (N,) array [mass], finite and >= 0.
    softening : scalar or (N,) array of Plummer softenings eps_i [length], finite and > 0.
    leaf_size : largest number of particles in a leaf.

    Returns
    -------
    (tree, moments) : the :class:`~disph.tree.Octree` and its :class:`GravityMoments`.
    """
    positions, masses, softening = _check_particles(positions, masses, softening)
    tree = build_octree(positions, dim=3, periodic=False, leaf_size=leaf_size)
    return tree, compute_moments_unchecked(tree, positions, masses, softening)


def _check_tree(tree: Octree, n: int) -> None:
    if tree.dim != 3 or tree.periodic:
        raise ValueError("tree gravity needs a 3-D tree with an open boundary (dim=3, periodic=False)")
    if tree.num_particles != n:
        raise ValueError(f"the tree holds {tree.num_particles} particles but {n} positions were given")


# The walk's float32 pair terms hold 1/R^3 for R down to sqrt(2) eps_min in units of the tree's size
# L (walk.single_precision_units); eps_min / L >= 1e-12 keeps them below 1e36, inside float32's range.
_SMALLEST_SOFTENING = 1e-12


def _single_precision_units(tree: Octree, moments: GravityMoments, softening: np.ndarray) -> tuple[float, float]:
    length, mass = single_precision_units(2.0 * float(tree.node_half_size[0]), float(moments.mass[0]))
    eps_min = float(softening.min())
    if eps_min < _SMALLEST_SOFTENING * length:
        raise ValueError(f"tree gravity: the smallest softening {eps_min:.6g} is below {_SMALLEST_SOFTENING:g} of "
                         f"the tree's size {length:.6g}; the walk's single-precision pair terms need "
                         "softening / size >= 1e-12 (theory.md §6.2, Precision)")
    return length, mass


def _groups(tree: Octree, sorted_targets: np.ndarray, grouped: bool, group_size: int) -> np.ndarray:
    """CSR offsets into ``sorted_targets`` (ascending sorted indices), one group per walk."""
    if not grouped:
        return np.arange(sorted_targets.size + 1, dtype=np.int64)
    nodes = group_nodes(tree.node_first_child, tree.node_num_children, tree.node_count, group_size)
    # Group ranges tile [0, N) increasingly; a group without targets repeats an offset (dropped).
    first_target = np.searchsorted(sorted_targets, tree.node_start[nodes])
    return np.unique(np.append(first_target, sorted_targets.size)).astype(np.int64)


def _check_walk_inputs(tree: Octree, moments: GravityMoments, n: int, group_size: int) -> None:
    _check_tree(tree, n)
    if moments.mass.shape != (tree.num_nodes,):
        raise ValueError("moments do not belong to this tree (node counts differ)")
    if group_size < 1:
        raise ValueError(f"group_size must be >= 1, got {group_size}")


def _sorted_targets(tree: Octree, rank: np.ndarray, idx: np.ndarray | None):
    """The targets as ascending tree slots, and where each slot's result goes in the output:
    slot t belongs to particle ``tree.order[t]`` (all particles) or to active entry ``perm[t]``."""
    if idx is None:
        return np.arange(tree.num_particles, dtype=np.int64), tree.order
    target_rank = rank[idx]
    perm = np.argsort(target_rank, kind="stable")
    return target_rank[perm], perm


def tree_accelerations(
    tree: Octree,
    moments: GravityMoments,
    positions,
    masses,
    softening,
    active=None,
    theta: float = 0.5,
    G: float = 1.0,
    quadrupole: bool = True,
    compute_potential: bool = True,
    theta_softening: float = 0.5,
    grouped: bool = True,
    group_size: int = DEFAULT_GROUP_SIZE,
    com_offset: bool = False,
):
    """Gravitational accelerations (and potentials) by the tree walk.

    Parameters
    ----------
    tree, moments : from :func:`build_gravity_tree` (or :func:`compute_moments`) for these positions.
    positions, masses, softening : as for :func:`build_gravity_tree`.
    active : None (all particles), an index array or an (N,) bool mask of the targets.
    theta : Barnes–Hut opening angle: a cell of side l at distance d from the targets is used
        whole only if l/d < theta (0.5 is the paper's value).
    G : gravitational constant in the caller's units.
    quadrupole : include the second moment of accepted cells (else monopole only).
    compute_potential : also return the potential (it is computed in the same pass anyway).
    theta_softening : open a cell if (eps_max^2 - eps_min^2)^(1/2) / d exceeds this (theory.md §6.2).
    grouped : walk once per small tree node (<= ``group_size`` particles) for all its targets,
        judging cells against the targets' bounding box (fast for many targets); False walks
        once per target.
    group_size : see ``grouped``.
    com_offset : use d > l/theta + |x_com - x_centre| (Barnes 1994) instead of d > l/theta; more
        accurate and slower at a given theta.  The default is the plain criterion of theory.md §6.2.

    The tree and moments must describe these positions (rebuild or recompute after a drift).

    Returns
    -------
    acc : (N, 3), or (n_active, 3) aligned with ``active`` [length / time^2].
    pot : matching (N,) or (n_active,) potentials without the self term [length^2 / time^2],
        or None when ``compute_potential`` is false.
    """
    positions, masses, softening = _check_particles(positions, masses, softening)
    n = positions.shape[0]
    _check_walk_inputs(tree, moments, n, group_size)
    theta = check_scalar("theta", theta)
    theta_softening = check_scalar("theta_softening", theta_softening)
    G = check_scalar("G", G)
    idx = active_indices(active, n)

    xs, ys, zs, ms, e2s, rank = sorted_particle_arrays(positions, masses, softening, tree.order)
    sorted_targets, destination = _sorted_targets(tree, rank, idx)
    offsets = _groups(tree, sorted_targets, grouped, group_size)
    acc_sorted = np.empty((sorted_targets.size, 3))
    pot_sorted = np.empty(sorted_targets.size)
    list_sizes = np.empty((offsets.size - 1, 2), dtype=np.int64)
    chunk_bounds, chunk_order = chunk_schedule(offsets.size - 1, nb.get_num_threads())
    nodes = pack_nodes(tree, moments, theta, theta_softening, com_offset)
    length_unit, mass_unit = _single_precision_units(tree, moments, softening)
    walk_groups(xs, ys, zs, ms, e2s, sorted_targets, offsets, tree.node_first_child, tree.node_num_children,
                tree.node_start, tree.node_count, nodes, bool(quadrupole), length_unit, mass_unit, _SMALL_CELL,
                chunk_bounds,
                chunk_order, acc_sorted, pot_sorted, list_sizes)
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported below, per particle
        acc_sorted *= G
        pot_sorted *= G
    acc = np.empty_like(acc_sorted)
    pot = np.empty_like(pot_sorted)
    scatter_rows(acc_sorted, destination, acc)
    pot[destination] = pot_sorted
    particle = np.arange(n) if idx is None else idx
    check_finite_output("acceleration", acc, particle)
    if compute_potential:
        check_finite_output("potential", pot, particle)
        return acc, pot
    return acc, None
