"""Tree gravity for the run loop: gas and collisionless particles in one tree, kept between steps.

:class:`TreeGravity` fills ``acceleration_gravity`` and ``potential`` of the active particles of
both species (any object with ``positions``, ``masses``, ``softening``, ``acceleration_gravity`` and
``potential`` arrays will do, e.g. :class:`disph.particles.ParticleSet`; with unique ``ids`` the
tree is kept between calls).
Units are those of the run; G is given in them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..tree import Octree
from .moments import compute_moments_unchecked, enclosing_cubes
from .tree_gravity import DEFAULT_GROUP_SIZE, DEFAULT_LEAF_SIZE, build_gravity_tree, tree_accelerations

# Arrays of the kept tree that a checkpoint stores (the rest is recomputed from the positions).
_TOPOLOGY = ("order", "node_start", "node_count", "node_first_child", "node_num_children", "node_level",
             "node_centre", "node_half_size", "node_bbox_min", "node_bbox_max", "node_hmax", "leaves")


def _species_arrays(name, species):
    softening = np.asarray(species.softening, dtype=np.float64)
    bad = ~np.isfinite(softening) | (softening <= 0.0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name} softening[{i}] = {softening[i]!r}: every particle needs a finite softening > 0 "
                         "for self-gravity (set it in the initial conditions)")
    return np.asarray(species.positions), np.asarray(species.masses), softening


def _index_of_ids(ids_then: np.ndarray, ids_now: np.ndarray) -> np.ndarray | None:
    """``index[k]``: where the particle that had ``ids_then[k]`` is now, or None when the ids are
    not a unique, compact set (then the particles cannot be followed)."""
    if ids_then.shape != ids_now.shape:
        return None
    if np.array_equal(ids_then, ids_now):
        return np.arange(ids_now.size)
    lowest = int(ids_now.min())
    span = int(ids_now.max()) - lowest + 1
    if span > 4 * ids_now.size + 1024:
        return None
    slot = np.full(span, -1, dtype=np.int64)
    slot[ids_now - lowest] = np.arange(ids_now.size)
    if np.count_nonzero(slot >= 0) != ids_now.size:
        return None  # repeated ids
    then = ids_then - lowest
    if then.min() < 0 or then.max() >= span:
        return None
    index = slot[then]
    return index if (index >= 0).all() else None


class GravityTree:
    """The gravity octree of all particles, rebuilt or refreshed at each :meth:`update`.

    A refresh keeps the tree's topology (which particles are in which node) and recomputes, from
    the current positions, every node's moments and the cube enclosing both its cell and its
    particles, which is what the opening criterion then uses (theory.md §6.2): forces stay as
    accurate as on a fresh tree, only more cells get opened as the particles spread.  A refresh
    costs a few passes over the particles instead of the Morton sort of a build.

    The tree is rebuilt when there is none, when the particles cannot be followed (their number
    or ids changed), when more than ``rebuild_fraction`` of all particles are targets (the walk
    then dominates and a tight tree pays) and after ``max_refreshes`` refreshes in a row.  The
    particles are followed through reorderings by their ids (unique within each species).
    """

    def __init__(self, leaf_size: int, rebuild_fraction: float, max_refreshes: int):
        self.leaf_size = leaf_size
        self.rebuild_fraction = rebuild_fraction
        self.max_refreshes = max_refreshes
        self.tree = None
        self.ids = None  # per species: the ids in the order that tree.order refers to
        self.refreshes = 0

    def _follow(self, ids: list[np.ndarray]) -> bool:
        """Re-point the kept tree's order at the species' current order; False if impossible."""
        if self.tree is None or len(ids) != len(self.ids) or any(i is None for i in ids):
            return False
        if all(then.shape == now.shape and np.array_equal(then, now) for then, now in zip(self.ids, ids)):
            return True  # the species kept their order (most block steps): nothing to re-point
        order = self.tree.order
        new_order = np.empty_like(order)
        offset = 0
        for then, now in zip(self.ids, ids):
            index = _index_of_ids(then, now)
            if index is None:
                return False
            mine = (order >= offset) & (order < offset + now.size)
            new_order[mine] = index[order[mine] - offset] + offset
            offset += now.size
        if offset != order.size:
            return False
        self.tree = self.tree._replace(order=new_order)
        self.ids = [np.array(now) for now in ids]
        return True

    def update(self, positions, masses, softening, ids: list[np.ndarray], num_targets: int):
        """(tree, moments) of the particles (concatenated species) for a walk of ``num_targets``."""
        n = positions.shape[0]
        rebuild = (num_targets > self.rebuild_fraction * n or self.refreshes >= self.max_refreshes
                   or not self._follow(ids))
        if rebuild:
            tree, moments = build_gravity_tree(positions, masses, softening, leaf_size=self.leaf_size)
            self.tree = tree
            self.ids = [None if i is None else np.array(i) for i in ids]
            self.refreshes = 0
            return tree, moments
        self.refreshes += 1
        centre, half = enclosing_cubes(self.tree, positions)
        tree = self.tree._replace(node_centre=centre, node_half_size=half)
        return tree, compute_moments_unchecked(tree, positions, masses, softening)

    def state(self, ids: list[np.ndarray]) -> dict[str, np.ndarray]:
        """The kept tree (pointed at the species' order given by ``ids``) as arrays, for a
        checkpoint; empty when there is none to keep."""
        if not self._follow(ids):
            return {}
        arrays = {name: getattr(self.tree, name) for name in _TOPOLOGY}
        arrays["box_size"] = self.tree.box_size
        arrays["refreshes"] = np.array(self.refreshes)
        return arrays

    def restore(self, arrays: dict[str, np.ndarray], ids: list[np.ndarray]) -> None:
        """Take back a tree written by :meth:`state` for particles with ``ids`` (their current order)."""
        self.tree = Octree(dim=3, periodic=False, **{name: np.asarray(arrays[name]) for name in (*_TOPOLOGY,
                                                                                                  "box_size")})
        self.ids = [np.array(i) for i in ids]
        self.refreshes = int(arrays["refreshes"])


@dataclass
class TreeGravity:
    """Barnes–Hut gravity (theory.md §6) of gas + DM with the symmetrised Plummer softening.

    ``G``: gravitational constant in run units; ``theta``: opening angle; ``quadrupole``: use
    second moments; ``leaf_size`` / ``group_size``: tree leaves and walk groups (particles);
    ``rebuild_fraction`` / ``max_refreshes``: when the kept tree is rebuilt rather than
    refreshed (see :class:`GravityTree`; ``max_refreshes = 0`` rebuilds at every call).
    """

    G: float
    theta: float = 0.5
    quadrupole: bool = True
    leaf_size: int = DEFAULT_LEAF_SIZE
    group_size: int = DEFAULT_GROUP_SIZE
    rebuild_fraction: float = 0.25
    max_refreshes: int = 8

    def __post_init__(self):
        if not 0.0 <= self.rebuild_fraction <= 1.0:
            raise ValueError(f"rebuild_fraction = {self.rebuild_fraction!r} must lie in [0, 1]")
        if self.max_refreshes < 0:
            raise ValueError(f"max_refreshes = {self.max_refreshes!r} must be >= 0")
        self._kept = GravityTree(self.leaf_size, self.rebuild_fraction, self.max_refreshes)

    @staticmethod
    def _species(gas, dm):
        return [(name, s) for name, s in (("gas", gas), ("dm", dm)) if s is not None and len(s) > 0]

    @staticmethod
    def _ids(species) -> list[np.ndarray | None]:
        """Particle ids per species (None where a species has none: its tree is rebuilt every call)."""
        return [None if getattr(s, "ids", None) is None else np.asarray(s.ids) for _, s in species]

    def tree_state(self, gas, dm) -> dict[str, np.ndarray]:
        """The kept tree as arrays for a checkpoint of ``gas`` and ``dm`` in their current order."""
        return self._kept.state(self._ids(self._species(gas, dm)))

    def restore_tree_state(self, arrays: dict[str, np.ndarray], gas, dm) -> None:
        """Take back the kept tree of :meth:`tree_state` (same particles, same order)."""
        self._kept.restore(arrays, self._ids(self._species(gas, dm)))

    def compute(self, gas, dm, gas_active=None, dm_active=None) -> None:
        """Set ``acceleration_gravity`` and ``potential`` of the active gas and DM particles
        (``*_active``: bool masks or index arrays; None = all of that species)."""
        species = self._species(gas, dm)
        if not species:
            return
        offsets = np.cumsum([0] + [len(s) for _, s in species])
        targets = []
        for (name, s), offset in zip(species, offsets[:-1]):
            active = gas_active if name == "gas" else dm_active
            if active is None:
                local = np.arange(len(s))
            else:
                active = np.asarray(active)
                local = np.flatnonzero(active) if active.dtype == np.bool_ else active.astype(np.int64)
            targets.append(local + offset)
        targets = np.concatenate(targets)
        if targets.size == 0:  # a block step without gravity targets: touch nothing (O(N) below)
            return
        arrays = [_species_arrays(name, s) for name, s in species]
        positions = np.concatenate([a[0] for a in arrays])
        masses = np.concatenate([a[1] for a in arrays])
        softening = np.concatenate([a[2] for a in arrays])
        tree, moments = self._kept.update(positions, masses, softening, self._ids(species), targets.size)
        acc, pot = tree_accelerations(tree, moments, positions, masses, softening, active=targets, theta=self.theta,
                                      G=self.G, quadrupole=self.quadrupole, group_size=self.group_size)
        for (_, s), lo, hi in zip(species, offsets[:-1], offsets[1:]):
            mine = (targets >= lo) & (targets < hi)
            rows = targets[mine] - lo
            s.acceleration_gravity[rows] = acc[mine]
            s.potential[rows] = pot[mine]
