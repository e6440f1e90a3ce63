"""Gravity across domains: a locally essential tree (theory.md §6.2).

One :meth:`DistributedTreeGravity.compute` (all ranks together):

1. every rank tells every other the tight bounding box of its gravity targets (the active
   particles of both species);
2. each rank builds the tree of its own particles (:func:`disph.gravity.build_gravity_tree`)
   and walks it once for every other rank's box with the walk's own traversal and opening
   criterion (theta, the softening criterion and the 10 % containment guard of theory.md
   §6.2, judged against the whole box): the leaves it opens go to that rank as particles
   (x, y, z, m, eps^2), the cells it accepts as their monopole + raw second moment
   (centre of mass, M, <eps^2>, 3 S, 3 tr S / 2: the walk's interaction-list rows);
3. each rank builds one tree of its own particles plus the particles received, walks its
   targets over it (:func:`disph.gravity.tree_accelerations`) and adds the received cells
   to every target, with the same symmetrised Plummer softening (eps_i^2 + eps_j^2) and the
   same cell term.

A cell accepted against a rank's whole box is accepted by each of that rank's walk groups
(their boxes lie inside it), so every remote contribution is at least as finely resolved as
in one process.  The forces differ from one process only through the other trees (each rank's
tree is the octree of its own particles in their own bounding cube), hence other opening
decisions and another summation order: tests/parallel/test_gravity_ranks.py measures how much.
"""

from __future__ import annotations

import dataclasses
import inspect

import numba as nb
import numpy as np

from ..gravity import build_gravity_tree, tree_accelerations
from ..gravity._checks import active_indices, check_finite_output
from ..gravity.solver import TreeGravity, _species_arrays
from ..gravity.tree_gravity import _SMALL_CELL
from ..gravity.walk import _interaction_lists, _particle_term, _quadrupole_term, pack_nodes, sorted_particle_arrays
from .comm import SerialCommunicator
from .hydro import agree_on_failure

THETA_SOFTENING = inspect.signature(tree_accelerations).parameters["theta_softening"].default
"""The softening opening criterion of the one-process walk (its default), used for the export too."""

_PARTICLE_ROW = 5  # x, y, z, m, eps^2
_CELL_ROW = 12  # centre of mass xyz, M, <eps^2>, 3 S (xx, xy, xz, yy, yz, zz), 3 tr(S) / 2


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _add_cells(tx, ty, tz, te2, cells, quadrupole, G, acc, pot):
    """acc[t], pot[t] += G x (the terms of every cell row of ``cells`` (n, 12)) at target t, in row order."""
    for t in nb.prange(tx.size):
        ax = 0.0
        ay = 0.0
        az = 0.0
        ap = 0.0
        for j in range(cells.shape[0]):
            dx = tx[t] - cells[j, 0]
            dy = ty[t] - cells[j, 1]
            dz = tz[t] - cells[j, 2]
            rinv = 1.0 / np.sqrt(dx * dx + dy * dy + dz * dz + (te2[t] + cells[j, 4]))
            if quadrupole:
                fx, fy, fz, phi = _quadrupole_term(dx, dy, dz, rinv, cells[j, 3], cells[j, 5], cells[j, 6],
                                                   cells[j, 7], cells[j, 8], cells[j, 9], cells[j, 10], cells[j, 11])
            else:  # monopoles, as the walk sums cells without quadrupoles
                fx, fy, fz, phi = _particle_term(dx, dy, dz, rinv, cells[j, 3])
            ax += fx
            ay += fy
            az += fz
            ap += phi
        acc[t, 0] += G * ax
        acc[t, 1] += G * ay
        acc[t, 2] += G * az
        pot[t] += G * ap


def export_for_box(tree, moments, sorted_arrays, box: np.ndarray, theta: float) -> tuple[np.ndarray, np.ndarray]:
    """The part of a rank's tree that targets inside ``box`` (x0, y0, z0, x1, y1, z1) need:
    (particles (n, 5), cells (m, 12)) as the walk's interaction lists for that box."""
    xs, ys, zs, ms, e2s = sorted_arrays
    nodes = pack_nodes(tree, moments, theta, THETA_SOFTENING, False)
    pcap, ccap = 4096, 2048
    stack = np.empty(1024, dtype=np.int64)
    while True:
        plist = np.empty((_PARTICLE_ROW, pcap))
        clist = np.empty((_CELL_ROW, ccap))
        npart, ncell = _interaction_lists(*(float(b) for b in box), xs, ys, zs, ms, e2s, tree.node_first_child,
                                          tree.node_num_children, tree.node_start, tree.node_count, nodes,
                                          _SMALL_CELL, plist, clist, stack)
        if npart >= 0:
            return np.ascontiguousarray(plist[:, :npart].T), np.ascontiguousarray(clist[:, :ncell].T)
        pcap, ccap = 2 * pcap, 2 * ccap


def _targets(species, gas_active, dm_active) -> np.ndarray:
    """Indices of the targets in the concatenated species (``*_active``: None = all)."""
    targets, offset = [np.zeros(0, dtype=np.int64)], 0
    for name, s in species:
        chosen = active_indices(gas_active if name == "gas" else dm_active, len(s))
        targets.append((np.arange(len(s)) if chosen is None else chosen) + offset)
        offset += len(s)
    return np.concatenate(targets)


class DistributedTreeGravity:
    """The interface of :class:`~disph.gravity.TreeGravity` (``compute(gas, dm, gas_active,
    dm_active)``) for one rank's share of the particles, with its G, theta, quadrupole, leaf
    and group sizes (collective).

    ``exchanged``: per compute, the (particles, cells) this rank received."""

    def __init__(self, settings: TreeGravity, comm: SerialCommunicator):
        self.settings = settings
        self.comm = comm
        self.exchanged: list[tuple[int, int]] = []

    def _target_boxes(self, positions: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """(R, 7): each rank's target box (x0, y0, z0, x1, y1, z1) and target count."""
        boxes = np.zeros((self.comm.size, 7))
        if targets.size:
            boxes[self.comm.rank, :3] = positions[targets].min(axis=0)
            boxes[self.comm.rank, 3:6] = positions[targets].max(axis=0)
            boxes[self.comm.rank, 6] = targets.size
        return self.comm.allreduce(boxes)

    def _exchange(self, positions, masses, softening, boxes) -> tuple[np.ndarray, np.ndarray]:
        """Steps 2-3: the rows this rank sends every other rank; returns those it received."""
        s = self.settings
        empty_p, empty_c = np.zeros((0, _PARTICLE_ROW)), np.zeros((0, _CELL_ROW))
        parts, cells = [empty_p] * self.comm.size, [empty_c] * self.comm.size
        wanted = [r for r in range(self.comm.size) if r != self.comm.rank and boxes[r, 6] > 0]
        if wanted and len(masses):
            tree, moments = build_gravity_tree(positions, masses, softening, leaf_size=s.leaf_size)
            arrays = sorted_particle_arrays(positions, masses, softening, tree.order)[:5]
            for r in wanted:
                parts[r], cells[r] = export_for_box(tree, moments, arrays, boxes[r, :6], s.theta)
        counts = np.array([len(p) for p in parts], dtype=np.int64)
        received_particles = self.comm.alltoallv(np.concatenate(parts), counts)
        counts = np.array([len(c) for c in cells], dtype=np.int64)
        received_cells = self.comm.alltoallv(np.concatenate(cells), counts)
        return received_particles, received_cells

    def compute(self, gas, dm, gas_active=None, dm_active=None) -> None:
        """Set ``acceleration_gravity`` and ``potential`` of the active gas and DM particles of
        this rank (``*_active``: bool masks or index arrays; None = all of that species)."""
        species = TreeGravity._species(gas, dm)
        error, arrays, targets = None, [], None
        try:
            arrays = [_species_arrays(name, s) for name, s in species]
            targets = _targets(species, gas_active, dm_active)
        except ValueError as exc:
            error = ValueError(f"{exc} (rank {self.comm.rank})")
        agree_on_failure(self.comm, error)
        positions = np.concatenate([a[0] for a in arrays]) if arrays else np.zeros((0, 3))
        masses = np.concatenate([a[1] for a in arrays]) if arrays else np.zeros(0)
        softening = np.concatenate([a[2] for a in arrays]) if arrays else np.zeros(0)
        boxes = self._target_boxes(positions, targets)
        if not boxes[:, 6].any():
            return  # no rank has a target
        received_particles, received_cells = self._exchange(positions, masses, softening, boxes)
        self.exchanged.append((len(received_particles), len(received_cells)))
        acc, pot = np.zeros((0, 3)), np.zeros(0)
        try:
            if targets.size:  # a rank without targets still joins the collective check below
                acc, pot = self._walk(positions, masses, softening, targets, received_particles, received_cells)
        except (ValueError, FloatingPointError) as exc:
            error = type(exc)(f"{exc} (rank {self.comm.rank})")
        agree_on_failure(self.comm, error)
        offsets = np.cumsum([0] + [len(s) for _, s in species])
        for (_, s), lo, hi in zip(species, offsets[:-1], offsets[1:]):
            mine = (targets >= lo) & (targets < hi)
            rows = targets[mine] - lo
            s.acceleration_gravity[rows] = acc[mine]
            s.potential[rows] = pot[mine]

    def _walk(self, positions, masses, softening, targets, received_particles, received_cells):
        """Step 3: the targets' accelerations and potentials from the local + received particles'
        tree and the received cells."""
        s = self.settings
        all_positions = np.concatenate([positions, received_particles[:, :3]])
        all_masses = np.concatenate([masses, received_particles[:, 3]])
        all_softening = np.concatenate([softening, np.sqrt(received_particles[:, 4])])
        tree, moments = build_gravity_tree(all_positions, all_masses, all_softening, leaf_size=s.leaf_size)
        acc, pot = tree_accelerations(tree, moments, all_positions, all_masses, all_softening, active=targets,
                                      theta=s.theta, G=s.G, quadrupole=s.quadrupole, group_size=s.group_size)
        if len(received_cells):
            x = positions[targets]
            _add_cells(np.ascontiguousarray(x[:, 0]), np.ascontiguousarray(x[:, 1]), np.ascontiguousarray(x[:, 2]),
                       softening[targets] ** 2, np.ascontiguousarray(received_cells), bool(s.quadrupole), float(s.G),
                       acc, pot)
            check_finite_output("acceleration", acc, targets)
            check_finite_output("potential", pot, targets)
        return acc, pot

    def tree_state(self, gas, dm) -> dict[str, np.ndarray]:
        """Nothing is kept between calls (each call builds its trees): an empty state."""
        return {}

    def restore_tree_state(self, arrays: dict[str, np.ndarray], gas, dm) -> None:
        """Nothing to restore (see :meth:`tree_state`)."""


class _Arrays:
    """The gravity inputs and outputs of one species of all ranks (what TreeGravity reads and writes)."""

    def __init__(self, ids, positions, masses, softening):
        self.ids, self.positions, self.masses, self.softening = ids, positions, masses, softening
        self.acceleration_gravity = np.zeros((ids.size, 3))
        self.potential = np.zeros(ids.size)

    def __len__(self) -> int:
        return int(self.ids.size)


class GatheredTreeGravity:
    """The one-process gravity on every rank, for checks: each call gathers every rank's particles
    (ID order within each species) and runs one :class:`~disph.gravity.TreeGravity`, kept tree
    included, on all of them, then keeps this rank's targets' results.  Its forces are those of
    one process (the tree is built from the Morton keys, whatever the input order), so a run
    across ranks with it differs from one process only through the SPH and the timeline.
    Every rank holds and walks all particles: a diagnostic, not a way to run large problems."""

    def __init__(self, settings: TreeGravity, comm: SerialCommunicator):
        self.settings = settings
        self.comm = comm
        self.exchanged: list[tuple[int, int]] = []
        self._inner = dataclasses.replace(settings)  # the same settings, a kept tree of its own

    def _gathered(self, species, active) -> tuple[_Arrays, np.ndarray, np.ndarray]:
        """(all ranks' particles of ``species`` in ID order, their target flags, where this rank's are)."""
        n = len(species)
        mask = np.zeros(n, dtype=np.bool_)
        chosen = active_indices(active, n)
        mask[np.arange(n) if chosen is None else chosen] = True
        rows = np.column_stack([species.ids.astype(np.float64), species.positions, species.masses,
                                species.softening, mask]) if n else np.zeros((0, 7))
        rows, _counts = self.comm.allgatherv(np.ascontiguousarray(rows, dtype=np.float64))
        ids = rows[:, 0].astype(np.int64)  # IDs below 2^53 are exact in float64
        order = np.argsort(ids, kind="stable")
        rows, ids = rows[order], ids[order]
        everyone = _Arrays(ids, np.ascontiguousarray(rows[:, 1:4]), rows[:, 4].copy(), rows[:, 5].copy())
        return everyone, rows[:, 6] > 0, np.searchsorted(ids, species.ids)

    def compute(self, gas, dm, gas_active=None, dm_active=None) -> None:
        """As :meth:`DistributedTreeGravity.compute` (collective)."""
        species = [(s, a) for s, a in ((gas, gas_active), (dm, dm_active)) if s is not None]
        gathered = [self._gathered(s, a) for s, a in species]
        self._inner.compute(gathered[0][0], gathered[1][0] if len(gathered) > 1 else None,
                            *(g[1] for g in gathered))
        for (s, active), (everyone, _flags, mine) in zip(species, gathered):
            rows = active_indices(active, len(s))
            rows = np.arange(len(s)) if rows is None else rows
            s.acceleration_gravity[rows] = everyone.acceleration_gravity[mine[rows]]
            s.potential[rows] = everyone.potential[mine[rows]]
        self.exchanged.append((sum(len(g[0]) for g in gathered), 0))

    def tree_state(self, gas, dm) -> dict[str, np.ndarray]:
        """Nothing for a checkpoint (its kept tree follows the gathered order, not this rank's)."""
        return {}

    def restore_tree_state(self, arrays: dict[str, np.ndarray], gas, dm) -> None:
        """Nothing to restore (see :meth:`tree_state`)."""
