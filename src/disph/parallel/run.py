"""The run loop across ranks (gas, and dark matter with gravity): one timeline for all ranks.

:class:`DistributedSimulation` is a :class:`~disph.simulation.Simulation` whose gas is this
rank's share.  It keeps the single-process integrator, step selection and limiter and
replaces what must see every rank:

* the hydro solver (:class:`~disph.parallel.hydro.DistributedHydroSolver`: ghosts);
* gravity (:class:`~disph.parallel.gravity.DistributedTreeGravity`: a locally essential tree),
  for the targets the one-process loop picks: the particles ending a gravity step (with FAST
  the gas's gravity steps are separate from its hydro steps, theory.md §7.5);
* the next sync time: the global minimum over ranks of the particles' step ends (both
  species), so every rank takes the same steps; one global step in non-individual mode
  (global minimum, over both species as in one process);
* the decomposition: after each drift, gas and dark matter move to the rank owning their
  Morton key (one key range per rank for both), and the key ranges are re-balanced by cost
  when the imbalance passes the threshold;
* diagnostics (energies, active counts) summed over ranks.

The segment loop is the single-process one; this class overrides its hooks for the next
sync time, the drift (followed by the migration) and the bins of one global step.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np

from ..gravity import TreeGravity
from ..simulation import Simulation, StepRecord
from ..timestepping.timeline import step_ticks
from .comm import SerialCommunicator, world
from .domain import Decomposition
from .gravity import DistributedTreeGravity
from .hydro import DistributedHydroSolver, agree_on_failure


def check_same_parameters(comm: SerialCommunicator, *settings) -> None:
    """Raise on every rank unless every rank was given equal ``settings`` (compared by repr)."""
    digest = np.zeros(comm.size, dtype=np.int64)
    digest[comm.rank] = zlib.crc32(repr(settings).encode())
    digest = comm.allreduce(digest)
    differ = np.flatnonzero(digest != digest[0])
    if differ.size:
        raise ValueError(f"rank(s) {', '.join(str(r) for r in differ)} were given other hydro/time settings "
                         f"or start time than rank 0; every rank must run with the same parameters")


def check_unique_ids(ids: np.ndarray, comm: SerialCommunicator, what: str = "gas") -> int:
    """Total particle count; raises (on every rank) if an ID is on two ranks or twice on one."""
    error = None
    local = np.sort(ids)
    if local.size > 1 and (local[1:] == local[:-1]).any():
        error = ValueError(f"{what} particle id {int(local[1:][local[1:] == local[:-1]][0])} appears twice")
    agree_on_failure(comm, error)
    everything, _counts = comm.allgatherv(local)
    everything.sort()
    if everything.size > 1 and (everything[1:] == everything[:-1]).any():
        dup = int(everything[1:][everything[1:] == everything[:-1]][0])
        raise ValueError(f"{what} particle id {dup} is held by more than one rank")
    return int(everything.size)


@dataclass
class DistributedSimulation(Simulation):
    """A :class:`~disph.simulation.Simulation` over all ranks of ``comm``; ``gas`` and ``dm``
    hold this rank's particles (any split: the first step re-distributes them; a rank without
    dark matter passes an empty set when others have some).  ``gravity``: a
    :class:`~disph.gravity.TreeGravity` (its settings are used across ranks) or None."""

    comm: SerialCommunicator = field(default_factory=world)

    def __post_init__(self):
        if self.dm is not None and self.gravity is None:
            raise ValueError("dark matter needs gravity: give the run a TreeGravity")
        if self.gravity is not None:
            if not isinstance(self.gravity, TreeGravity):
                raise TypeError(f"gravity across ranks needs a TreeGravity, got {type(self.gravity).__name__}")
            self.gravity = DistributedTreeGravity(self.gravity, self.comm)
        self.solver = DistributedHydroSolver(self.hydro, self.comm)
        self.decomposition = Decomposition(self.comm, self.hydro.dim, self.hydro.periodic, self.hydro.box_size)
        self._initialised = False

    def _gravity_settings(self):
        return None if self.gravity is None else self.gravity.settings

    def initialise(self) -> None:
        """Check parameters and IDs, distribute by Morton key, then forces at the start time (collective)."""
        check_same_parameters(self.comm, self.hydro, self.timestep, self.time, self._gravity_settings(),
                              self.dm is None)
        self.total_gas = check_unique_ids(self.gas.ids, self.comm)
        if self.total_gas == 0:
            raise ValueError("the run has no gas particles")
        self.total_dm = check_unique_ids(self.dm.ids, self.comm, "dark-matter") if self.dm is not None else 0
        self.solver.validate(self.gas)
        self.decomposition.update(self.gas, force=True, dm=self.dm)
        self._compute_forces(None, None)
        self._initialised = True
        self.history.append(self._record(0.0, 0.0, len(self.gas), len(self.dm) if self.dm is not None else 0))

    def _choose_bins(self, ti_now, tick, top_bin, active):
        woken = super()._choose_bins(ti_now, tick, top_bin, active)
        if not self.timestep.individual and self.dm is not None and not self._fast:
            # one global step for both species, the smallest on any rank (a rank may lack one species)
            gas, dm = self.gas, self.dm
            local = min([int(b.min()) for b in (gas.time_bin[active.gas_index], dm.time_bin[active.dm_index])
                         if b.size] or [np.iinfo(np.int64).max])
            common = self.comm.allreduce(np.array([local], dtype=np.int64), "min")[0]
            gas.time_bin[active.gas_index] = common
            dm.time_bin[active.dm_index] = common
        return woken

    def resume(self) -> None:
        """Continue from a checkpoint, each rank given any share of the saved particles (collective):
        check parameters and IDs, distribute by Morton key and, when saved between timeline
        segments, rebuild the limiter's neighbour lists (as one process does on a restart).
        The saved forces and densities are kept: nothing is recomputed."""
        check_same_parameters(self.comm, self.hydro, self.timestep, self.time, self.step_count, self.segment,
                              self._gravity_settings(), self.dm is None)
        self.total_gas = check_unique_ids(self.gas.ids, self.comm)
        self.total_dm = check_unique_ids(self.dm.ids, self.comm, "dark-matter") if self.dm is not None else 0
        self.decomposition.update(self.gas, force=True, dm=self.dm)
        if self.segment is None:
            self.solver.restore_lists(self.gas)

    def _new_bins(self, species, index, is_gas, part, tick, top_bin, ti_now, old_bins):
        bins = super()._new_bins(species, index, is_gas, part, tick, top_bin, ti_now, old_bins)
        if not self.timestep.individual:  # one global step: the smallest on any rank
            local = bins.min() if bins.size else np.iinfo(np.int64).max
            bins[:] = self.comm.allreduce(np.array([local], dtype=np.int64), "min")[0]
        return bins

    def _next_tick(self) -> int:
        """The next sync point: the global minimum over ranks of the particles' step ends (collective)."""
        local = np.iinfo(np.int64).max
        for s in (self.gas, self.dm):
            if s is not None and len(s):
                local = min(local, int((s.ti_begin + step_ticks(s.time_bin)).min()))
        return int(self.comm.allreduce(np.array([local], dtype=np.int64), "min")[0])

    def _drift_to(self, t_new: float) -> None:
        """Drift this rank's particles, then move them to the ranks owning their keys (collective)."""
        super()._drift_to(t_new)
        self.decomposition.update(self.gas, dm=self.dm)

    def energies(self) -> tuple[float, float, float]:
        """(kinetic, thermal, potential) energy summed over ranks (collective)."""
        return tuple(float(e) for e in self.comm.allreduce(np.array(super().energies())))

    def _record(self, dt: float, wall: float, n_gas: int, n_dm: int) -> StepRecord:
        kin, therm, pot = self.energies()
        n_gas, n_dm = (int(n) for n in self.comm.allreduce(np.array([n_gas, n_dm], dtype=np.int64)))
        wall = float(self.comm.allreduce(np.array([wall]), "max")[0])
        return StepRecord(self.step_count, self.time, dt, kin, therm, pot, wall, n_gas, n_dm)
