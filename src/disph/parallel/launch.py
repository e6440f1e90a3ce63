"""How a ``disph`` command learns that ``mpirun`` started it, and how its ranks stop together.

:func:`launched_ranks` reads the process count the launcher puts in the environment
(MPICH/Hydra and Intel MPI: ``PMI_SIZE``; Open MPI: ``OMPI_COMM_WORLD_SIZE``; PMIx
launchers: ``PMIX_SIZE``; see :data:`SIZE_VARIABLES`) without importing mpi4py, so a
plain ``disph run`` never loads MPI.  :func:`run_communicator` returns MPI's world only
when more than one rank was launched; ``mpirun -n 1`` runs exactly as one process.

:func:`distribute` turns the one-process :class:`~disph.simulation.Simulation` that every
rank built (the same initial conditions or the same checkpoint) into this rank's
:class:`~disph.parallel.DistributedSimulation`: each rank keeps one contiguous slice of
each species, and the first step re-distributes the particles by the domain decomposition.
"""

from __future__ import annotations

import os
import sys
import time
import traceback

import numpy as np

from ..hydro.engine import HydroConfig
from ..neighbours import smoothing_length_from_tree
from ..particles import ParticleSet
from ..simulation import Simulation
from ..tree import build_octree
from .comm import SerialCommunicator, mpi_available
from .rows import subset
from .run import DistributedSimulation

SIZE_VARIABLES = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "MV2_COMM_WORLD_SIZE")
"""Environment variables in which launchers give the number of processes started (first found wins).
``srun`` sets ``PMI_SIZE`` or ``PMIX_SIZE``; ``SLURM_NTASKS`` is not read, since a batch job's own
shell has it too, where a plain ``disph run`` is one process."""


def launched_ranks(environ=None) -> int:
    """The number of processes the MPI launcher started (1 when none did or the value is unusable)."""
    environ = os.environ if environ is None else environ
    for name in SIZE_VARIABLES:
        value = environ.get(name)
        if value is None:
            continue
        try:
            return max(int(value), 1)
        except ValueError:
            return 1
    return 1


def run_communicator(environ=None):
    """MPI's world communicator when ``mpirun`` started more than one rank, else None (one process,
    mpi4py not imported).  Raises ValueError when ranks were launched but mpi4py is missing, or
    when MPI sees another process count than the launcher announced."""
    size = launched_ranks(environ)
    if size == 1:
        return None
    if not mpi_available():
        raise ValueError(f"started as one of {size} MPI ranks, but mpi4py is not installed: install the [mpi] extra "
                         "(pip install 'disph[mpi]'), or run without mpirun")
    from .comm import Communicator

    comm = Communicator()
    if comm.size != size:
        raise ValueError(f"the launcher started {size} processes but MPI's world has {comm.size}: mpirun and "
                         "mpi4py come from different MPI libraries (use the [mpi] extra's mpirun)")
    return comm


def first_guess_of_one_process(gas: ParticleSet, config: HydroConfig) -> None:
    """Give the particles without a smoothing length (H <= 0) the first guess one process takes:
    the number density of their leaf in the tree of all particles
    (:func:`~disph.neighbours.smoothing_length_from_tree`).  Each rank would otherwise guess from
    the leaves of its own particles, which differ near domain edges, and its solve would end
    within the solver's tolerance of one process's, not on the same H."""
    unset = ~(gas.smoothing_length > 0)
    if not unset.any():
        return
    box = np.asarray(config.box_size, dtype=np.float64)[: config.dim]
    tree = build_octree(gas.positions, config.dim, config.periodic, box, config.leaf_size)
    smoothing_length_from_tree(tree, config.neighbours.target, gas.smoothing_length, unset)


def distribute(sim: Simulation, comm: SerialCommunicator) -> DistributedSimulation:
    """This rank's share of ``sim`` (built identically on every rank) as a DistributedSimulation:
    a contiguous slice of each species and every scalar of the run state (time, steps, the
    current timeline segment, the history; collective for a run restored from a checkpoint,
    see :meth:`DistributedSimulation.resume`).  Raises ValueError for what is not distributed yet."""

    def mine(species):
        if species is None:
            return None
        bounds = np.linspace(0, len(species), comm.size + 1).astype(np.int64)
        return subset(species, np.arange(bounds[comm.rank], bounds[comm.rank + 1]))

    if not sim._initialised:
        first_guess_of_one_process(sim.gas, sim.hydro)
    try:
        distributed = DistributedSimulation(mine(sim.gas), sim.hydro, time=sim.time, dm=mine(sim.dm),
                                            gravity=sim.gravity, timestep=sim.timestep, history=list(sim.history),
                                            step_count=sim.step_count, output_index=sim.output_index,
                                            segment=None if sim.segment is None else dict(sim.segment), comm=comm)
    except NotImplementedError as err:
        raise ValueError(f"this run cannot be split over {comm.size} MPI ranks yet ({err}); run it without mpirun") \
            from None
    distributed.wakeups = sim.wakeups if comm.rank == 0 else 0  # a sum over ranks
    if sim._initialised:  # restored from a checkpoint: its forces are kept
        distributed._initialised = True
        distributed.resume()
    return distributed


ABORT_GRACE_SECONDS = 1.0
"""Seconds a failing rank waits between printing its error and MPI_Abort."""


def abort_on_error(comm: SerialCommunicator, command: str, error: BaseException) -> None:
    """Print ``error`` named by this rank, then stop every rank (MPI_Abort): a rank never waits
    for one that stopped.  Errors all ranks raised together are printed by each of them."""
    message = " ".join(str(error).split()) or type(error).__name__
    if not isinstance(error, (ValueError, OSError)):
        traceback.print_exception(error, file=sys.stderr)
    print(f"disph {command}: rank {comm.rank} of {comm.size}: error: {message}", file=sys.stderr, flush=True)
    # the launcher forwards a rank's output asynchronously and drops what it has not read when
    # MPI_Abort ends the job: give it a moment to pass the message on
    time.sleep(ABORT_GRACE_SECONDS)
    comm.abort(2)
    os._exit(2)  # MPI_Abort may return before the launcher ends this process: never go on
