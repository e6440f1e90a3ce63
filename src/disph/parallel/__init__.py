"""Runs across processes with MPI (mpi4py, the ``[mpi]`` extra): domain decomposition along
the Morton curve, ghost particles for SPH, a locally essential tree for gravity, one timeline
for all ranks.

Without mpi4py everything here still works on one rank (:class:`SerialCommunicator`).
"""

from .comm import Communicator, SerialCommunicator, mpi_available, world
from .domain import Decomposition
from .gravity import DistributedTreeGravity
from .hydro import DistributedHydroSolver
from .run import DistributedSimulation

__all__ = ["Communicator", "Decomposition", "DistributedHydroSolver", "DistributedSimulation",
           "DistributedTreeGravity", "SerialCommunicator", "mpi_available", "world"]
