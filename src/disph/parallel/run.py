"""The run loop across ranks (hydro only for now): one timeline for all ranks.

:class:`DistributedSimulation` is a :class:`~disph.simulation.Simulation` whose gas is this
rank's share.  It keeps the single-process integrator, step selection and limiter and
replaces what must see every rank:

* the hydro solver (:class:`~disph.parallel.hydro.DistributedHydroSolver`: ghosts);
* the next sync time: the global minimum over ranks of the particles' step ends, so every
  rank takes the same steps; one global step in non-individual mode (global minimum);
* the decomposition: after each drift, particles move to the rank owning their Morton key,
  and the key ranges are re-balanced by cost when the imbalance passes the threshold;
* diagnostics (energies, active counts) summed over ranks.

The segment loop below is the single-process loop less gravity, dark matter and FAST,
with the global reductions added; a hook for the next sync time in
:class:`~disph.simulation.Simulation` would let this class drop its copy.
"""

from __future__ import annotations

import time as _time
import zlib
from dataclasses import dataclass, field

import numpy as np

from ..hydro.viscosity import update_alpha
from ..simulation import Simulation, StepRecord
from ..timestepping.integrator import drift, finish_step, start_step
from ..timestepping.timeline import MAX_BIN, step_ticks
from .comm import SerialCommunicator, world
from .domain import Decomposition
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
    """A hydro-only :class:`~disph.simulation.Simulation` over all ranks of ``comm``; ``gas``
    holds this rank's particles (any split: the first step re-distributes them)."""

    comm: SerialCommunicator = field(default_factory=world)

    def __post_init__(self):
        if self.gravity is not None or self.dm is not None:
            raise NotImplementedError("gravity and dark matter are not distributed across ranks yet: "
                                      "run them in one process")
        self.solver = DistributedHydroSolver(self.hydro, self.comm)
        self.decomposition = Decomposition(self.comm, self.hydro.dim, self.hydro.periodic, self.hydro.box_size)
        self._initialised = False

    def initialise(self) -> None:
        """Check parameters and IDs, distribute by Morton key, then forces at the start time (collective)."""
        check_same_parameters(self.comm, self.hydro, self.timestep, self.time)
        self.total_gas = check_unique_ids(self.gas.ids, self.comm)
        if self.total_gas == 0:
            raise ValueError("the run has no gas particles")
        self.solver.validate(self.gas)
        self.decomposition.update(self.gas, force=True)
        self.solver.compute(self.gas, None, validate=False, time=self.time)
        self._initialised = True
        self.history.append(self._record(0.0, 0.0, len(self.gas), 0))

    def _wanted_steps(self, species, is_gas, part="all"):
        dt = super()._wanted_steps(species, is_gas, part)
        if not self.timestep.individual:  # one global step: the smallest on any rank
            dt[:] = self.comm.allreduce(np.array([dt.min() if dt.size else np.inf]), "min")[0]
        return dt

    def _global_next_tick(self) -> int:
        gas = self.gas
        local = (gas.ti_begin + step_ticks(gas.time_bin)).min() if len(gas) else np.iinfo(np.int64).max
        return int(self.comm.allreduce(np.array([local], dtype=np.int64), "min")[0])

    def _run_segment(self, t_stop: float, on_step, max_steps) -> bool:
        if self.segment is None or self.segment["t_stop"] != t_stop:
            self._begin_segment(t_stop)
        seg = self.segment
        t0, tick, top_bin = seg["t_begin"], seg["tick"], seg["top_bin"]
        ti_end = 1 << MAX_BIN
        while seg["ti_now"] < ti_end:
            if max_steps is not None and self.step_count >= max_steps:
                return False
            wall = _time.perf_counter()
            ti_next = self._global_next_tick()
            t_new = t0 + ti_next * tick if ti_next < ti_end else t_stop
            drift(self.gas, t_new - self.time, t_new)
            if self.hydro.periodic:
                box = np.asarray(self.hydro.box_size)[: self.hydro.dim]
                self.gas.positions[:, : self.hydro.dim] %= box
            self.decomposition.update(self.gas)
            gas = self.gas
            gas_active = gas.ti_begin + step_ticks(gas.time_bin) == ti_next
            self.solver.compute(gas, gas_active, validate=False, time=t_new)
            gas_active = gas.ti_begin + step_ticks(gas.time_bin) == ti_next  # the solver reordered the gas
            finish_step(gas, gas_active)
            update_alpha(gas.alpha_visc, gas.div_v, gas.soundspeed, gas.smoothing_length, gas.time_step,
                         self.hydro.viscosity, gas_active)
            dt = t_new - self.time
            self.time = t_new
            seg["ti_now"] = ti_next
            self.step_count += 1
            n_active = int(gas_active.sum())
            if ti_next < ti_end:
                woken = self._choose_bins(ti_next, tick, top_bin, gas_active, None)
                gas_start = gas_active | woken
                gas.ti_begin[gas_start] = ti_next
                start_step(gas, t_new, step_ticks(gas.time_bin) * tick, gas_start)
            self.history.append(self._record(dt, _time.perf_counter() - wall, n_active, 0))
            if ti_next >= ti_end:
                self.time = t_stop
                self.segment = None
            if on_step:
                on_step(self)
        self.segment = None
        return True

    def energies(self) -> tuple[float, float, float]:
        """(kinetic, thermal, potential) energy summed over ranks (collective)."""
        return tuple(float(e) for e in self.comm.allreduce(np.array(super().energies())))

    def _record(self, dt: float, wall: float, n_gas: int, n_dm: int) -> StepRecord:
        kin, therm, pot = self.energies()
        n_gas = int(self.comm.allreduce(np.array([n_gas], dtype=np.int64))[0])
        wall = float(self.comm.allreduce(np.array([wall]), "max")[0])
        return StepRecord(self.step_count, self.time, dt, kin, therm, pot, wall, n_gas, 0)
