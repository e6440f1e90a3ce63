"""Domain decomposition along the Morton curve of the tree, balanced by measured cost.

Each rank owns one segment ``[splitters[r-1], splitters[r])`` of the Morton keys of the
global box (:func:`disph.tree._morton_keys`, the curve the octree sorts by), so a domain
is a union of tree cells and its particles stay contiguous in the tree's order.

Splitters put equal **cost** on each rank: a particle's weight is its interaction
count of the last density pass (``neighbour_count``) times how often it is active
(1 / its step in ticks), i.e. the neighbour work it brings per unit time; particles
never evaluated weigh 1 per tick of their step (a count fallback).  The splitters come
from an exact weighted bisection on the key (63 reductions of R - 1 numbers), so after
a re-balance ranks differ by at most one particle's weight.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..particles import ParticleSet
from ..timestepping.timeline import step_ticks
from ..tree import _bits_per_dim, _morton_keys
from .comm import SerialCommunicator
from .rows import migrate

REBALANCE_THRESHOLD = 0.1
"""Re-balance when the most loaded rank carries more than 1.1 x the mean cost.

The step of every rank waits for the slowest, so an imbalance e wastes e / (1 + e) of the
machine each step; a re-balance moves about a fraction e of the particles once (one
migration, cheaper than a step's ghost exchanges).  Below ~5 % the measured weights
themselves (neighbour counts, bins changing from step to step) drift by that much, so a
smaller threshold would re-balance nearly every step; 10 % caps the waste at 9 %."""

_TOP_KEY = (1 << 63) - 1


def global_key_frame(positions: np.ndarray, dim: int, periodic: bool, box_size, comm: SerialCommunicator):
    """(origin (3,), side) of the Morton cube shared by all ranks: [0, max L) for a periodic
    box (as the tree), else the padded bounding cube of all ranks' particles."""
    origin = np.zeros(3)
    if periodic:
        return origin, float(np.max(np.asarray(box_size, dtype=np.float64)[:dim]))
    lo = positions[:, :dim].min(axis=0) if len(positions) else np.full(dim, np.inf)
    hi = positions[:, :dim].max(axis=0) if len(positions) else np.full(dim, -np.inf)
    lo = comm.allreduce(lo, "min")
    hi = comm.allreduce(hi, "max")
    side = float((hi - lo).max())
    side = side * (1.0 + 1e-6) if side > 0 else 1.0
    origin[:dim] = lo - 1e-7 * side
    return origin, side * (1.0 + 2e-7)


def morton_keys(positions: np.ndarray, dim: int, origin: np.ndarray, side: float) -> np.ndarray:
    """int64 Morton keys of ``positions`` in the cube [origin, origin + side)."""
    if len(positions) == 0:
        return np.zeros(0, dtype=np.int64)
    return _morton_keys(np.ascontiguousarray(positions, dtype=np.float64), dim, origin, side, _bits_per_dim(dim))


def particle_cost(gas: ParticleSet) -> np.ndarray:
    """Measured neighbour work per tick of each particle (see the module docstring)."""
    count = np.maximum(gas.neighbour_count.astype(np.float64), 1.0)
    return count / step_ticks(gas.time_bin).astype(np.float64)


def dark_matter_cost(dm: ParticleSet, gas: ParticleSet, comm: SerialCommunicator) -> np.ndarray:
    """Work per tick of each collisionless particle: the mean per-step weight of the gas on all
    ranks (its neighbour count; 1 before any density pass) per tick of the particle's step.

    An estimate, not a measurement: a dark-matter particle's gravity walk is taken to cost what
    an average gas particle's hydro passes cost (both are a list of a few hundred terms in the
    Santa Barbara run); it only moves the splitters, never a result."""
    count = np.maximum(gas.neighbour_count.astype(np.float64), 1.0)
    totals = comm.allreduce(np.array([float(count.sum()), float(len(gas))]))
    mean = totals[0] / totals[1] if totals[1] > 0 else 1.0
    return mean / step_ticks(dm.time_bin).astype(np.float64)


def weighted_splitters(keys: np.ndarray, weights: np.ndarray, comm: SerialCommunicator) -> np.ndarray:
    """R - 1 keys s_r, the smallest with (global weight of keys < s_r) >= (r + 1) / R of the total."""
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    cumulative = np.concatenate([[0.0], np.cumsum(weights[order])])
    total = float(comm.allreduce(np.array([cumulative[-1]]))[0])
    targets = total * np.arange(1, comm.size) / comm.size
    lo = np.zeros(comm.size - 1, dtype=np.int64)
    hi = np.full(comm.size - 1, _TOP_KEY, dtype=np.int64)
    for _ in range(64):  # bisection on the 63-bit key: one reduction per bit
        if np.all(lo >= hi):
            break
        mid = lo + (hi - lo) // 2
        below = cumulative[np.searchsorted(sorted_keys, mid, side="left")]
        below = comm.allreduce(below)
        enough = below >= targets
        hi = np.where(enough, mid, hi)
        lo = np.where(enough, lo, mid + 1)
    return hi


@dataclass
class Decomposition:
    """The current split of the key range among ranks, and how it is kept balanced.

    ``threshold``: re-balance when max rank cost / mean rank cost - 1 exceeds it."""

    comm: SerialCommunicator
    dim: int
    periodic: bool
    box_size: tuple
    threshold: float = REBALANCE_THRESHOLD
    splitters: np.ndarray | None = None
    frame: tuple | None = None
    rebalances: int = 0
    history: list = field(default_factory=list)

    def owner(self, keys: np.ndarray) -> np.ndarray:
        """The rank owning each key."""
        return np.searchsorted(self.splitters, keys, side="right").astype(np.int64)

    def imbalance(self, cost: np.ndarray) -> float:
        """max over ranks of the rank's cost / mean cost - 1."""
        local = np.array([float(cost.sum())])
        top = float(self.comm.allreduce(local, "max")[0])
        mean = float(self.comm.allreduce(local, "sum")[0]) / self.comm.size
        return top / mean - 1.0 if mean > 0 else 0.0

    def update(self, gas: ParticleSet, force: bool = False, dm: ParticleSet | None = None) -> float:
        """Re-balance if needed (or ``force``), then move every particle (gas, and ``dm`` when
        given: one key range per rank for both) to the rank owning its key.  Returns the
        imbalance measured before (collective)."""
        cost = particle_cost(gas)
        if dm is not None:
            cost = np.concatenate([cost, dark_matter_cost(dm, gas, self.comm)])
        imbalance = self.imbalance(cost)
        self.history.append(imbalance)
        if self.comm.size == 1:
            return imbalance
        rebalance = force or self.splitters is None or imbalance > self.threshold
        positions = gas.positions if dm is None else np.concatenate([gas.positions, dm.positions])
        if rebalance:
            # the key frame is fixed at each re-balance (particles leaving it clamp to its faces)
            self.frame = global_key_frame(positions, self.dim, self.periodic, self.box_size, self.comm)
        keys = morton_keys(positions, self.dim, *self.frame)
        if rebalance:
            self.splitters = weighted_splitters(keys, cost, self.comm)
            self.rebalances += 1
        owner = self.owner(keys)
        n_gas = len(gas)
        migrate(gas, owner[:n_gas], self.comm)
        if dm is not None:
            migrate(dm, owner[n_gas:], self.comm)
        return imbalance
