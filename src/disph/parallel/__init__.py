"""Runs across processes with MPI (mpi4py, the ``[mpi]`` extra): domain decomposition along
the Morton curve, ghost particles for SPH.

Without mpi4py everything here still works on one rank (:class:`SerialCommunicator`).
"""

from .comm import Communicator, SerialCommunicator, mpi_available, world
from .domain import Decomposition

__all__ = ["Communicator", "Decomposition", "SerialCommunicator", "mpi_available", "world"]
