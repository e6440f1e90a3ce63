"""What the run driver needs to write one file whatever the number of ranks.

:class:`RunRanks` is the driver's view of the ranks of a run: which rank writes files
(rank 0), decisions every rank must take together (:meth:`RunRanks.largest`: a checkpoint is due, a stop
signal arrived on some rank) and errors of the writing rank made every rank's error.
:meth:`RunRanks.gathered` builds, on rank 0, a one-process
:class:`~disph.simulation.Simulation` holding every rank's particles with all their fields,
**in particle-ID order**, and the run's state; snapshot writers and the checkpoint writer
take it as they take a one-process run.  For one process (:class:`SerialCommunicator`)
every method is the identity: nothing is copied, reordered or communicated.
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from ..particles import ParticleSet
from ..simulation import Simulation
from .comm import SerialCommunicator
from .hydro import agree_on_failure
from .rows import pack_rows, send_rows, unpack_rows


def gather_arrays_by_id(particles: ParticleSet, comm: SerialCommunicator, fields=None) -> dict[str, np.ndarray] | None:
    """The ``fields`` (default all) of every rank's ``particles`` on rank 0, sorted by ID; None on
    the other ranks (collective)."""
    rows = send_rows(comm, pack_rows(particles, np.arange(len(particles)), fields),
                     np.zeros(len(particles), dtype=np.int64))
    if comm.rank != 0:
        return None
    arrays = unpack_rows(particles.schema, rows, fields)
    order = np.argsort(arrays["ids"], kind="stable")
    return {k: np.ascontiguousarray(v[order]) for k, v in arrays.items()}


def gather_by_id(particles: ParticleSet, comm: SerialCommunicator) -> ParticleSet | None:
    """Every rank's ``particles`` (all fields) on rank 0, sorted by ID; None on the other ranks (collective)."""
    arrays = gather_arrays_by_id(particles, comm)
    return None if arrays is None else ParticleSet(schema=particles.schema, arrays=arrays)


class RunRanks:
    """The ranks of one run as the driver sees them (``comm``: the run's communicator)."""

    def __init__(self, comm: SerialCommunicator | None = None):
        self.comm = SerialCommunicator() if comm is None else comm
        self.serial = self.comm.size == 1

    @property
    def writes_files(self) -> bool:
        """True on the rank that writes snapshots, checkpoints and run.json (rank 0)."""
        return self.comm.rank == 0

    def check_same(self, what: str, value) -> None:
        """Raise on every rank unless every rank holds an equal ``value`` (compared by its repr;
        collective).  The message names the ranks that differ from rank 0."""
        if self.serial:
            return
        digest = np.zeros(self.comm.size, dtype=np.int64)
        digest[self.comm.rank] = zlib.crc32(repr(value).encode())
        digest = self.comm.allreduce(digest)
        differ = np.flatnonzero(digest != digest[0])
        if differ.size:
            raise ValueError(f"rank(s) {', '.join(str(r) for r in differ)} were given other {what} than rank 0; "
                             "every rank must run with the same parameters")

    def largest(self, *values: int) -> tuple[int, ...]:
        """The largest of each of ``values`` over ranks (collective: one reduction for all)."""
        if self.serial:
            return tuple(int(v) for v in values)
        return tuple(int(v) for v in self.comm.allreduce(np.array(values, dtype=np.int64), "max"))

    def agree(self, error: Exception | None) -> None:
        """Raise on every rank if any rank failed (collective); see :func:`~disph.parallel.hydro.agree_on_failure`."""
        if self.serial:
            if error is not None:
                raise error
            return
        agree_on_failure(self.comm, error)

    def total(self, count: int) -> int:
        """``count`` summed over ranks (collective)."""
        if self.serial:
            return int(count)
        return int(self.comm.allreduce(np.array([int(count)], dtype=np.int64))[0])

    def gathered(self, sim: Simulation) -> Simulation | None:
        """``sim`` itself for one process; else, on rank 0, a one-process Simulation of every rank's
        particles in ID order with the run's state (time, steps, summed wake-ups, output index,
        timeline segment, history), and None elsewhere (collective)."""
        if self.serial:
            return sim
        gas = gather_by_id(sim.gas, self.comm)
        dm = gather_by_id(sim.dm, self.comm) if sim.dm is not None else None
        wakeups = self.total(sim.wakeups)
        if not self.writes_files:
            return None
        # the settings only (a gravity solver's kept tree belongs to this rank's particles)
        gravity = getattr(sim.gravity, "settings", sim.gravity)
        gravity = dataclasses.replace(gravity) if gravity is not None else None
        whole = Simulation(gas, sim.hydro, time=sim.time, dm=dm, gravity=gravity, timestep=sim.timestep,
                           history=list(sim.history), step_count=sim.step_count, wakeups=wakeups,
                           output_index=sim.output_index,
                           segment=None if sim.segment is None else dict(sim.segment))
        whole._initialised = sim._initialised
        return whole
