"""The resident memory a run will need, projected from its particle count and checked before it starts.

The model is the measured one of BENCHMARKS.md ("Memory of a run"): a process holds about
:data:`BASE_BYTES` (interpreter, NumPy, numba and the compiled kernels) plus
:data:`BYTES_PER_PARTICLE` for each particle it owns (particle fields, both trees, neighbour and
interaction lists, the checkpoint's copies); across MPI ranks, rank 0 also holds every particle's
snapshot fields while it writes (:data:`GATHER_BYTES_PER_PARTICLE`, docs/parallel.md).  A run
whose projection exceeds the memory the machine has available stops with a message saying so,
instead of being killed by the kernel hours later.
"""

from __future__ import annotations

import os

BASE_BYTES = 0.25e9
"""Resident size of a small run (2 x 16^3): Python, NumPy, h5py, numba and the loaded kernels [bytes]."""

BYTES_PER_PARTICLE = 2.2e3
"""Peak resident size per particle of the 2 x 64^3 Santa Barbara runs to z = 0 (0.82 GB for 276,212
particles, less :data:`BASE_BYTES`) [bytes]; the largest per-particle figure measured."""

GATHER_BYTES_PER_PARTICLE = 442.0
"""What rank 0 holds per particle of the other ranks while it writes a snapshot or checkpoint [bytes]."""

LOCAL_SIZE_VARIABLES = ("MPI_LOCALNRANKS", "OMPI_COMM_WORLD_LOCAL_SIZE")
"""Environment variables in which MPICH's and Open MPI's launchers give the ranks on this machine."""


class InsufficientMemory(ValueError):
    """The run's projected resident memory exceeds what the machine has available."""


def available_bytes() -> float | None:
    """Memory available for new work on this machine [bytes] (Linux ``MemAvailable``), None if unknown."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def ranks_on_this_machine(environ=None) -> int:
    """How many ranks the launcher started on this machine (1 without a launcher)."""
    environ = os.environ if environ is None else environ
    for name in LOCAL_SIZE_VARIABLES:
        try:
            return max(int(environ[name]), 1)
        except (KeyError, ValueError):
            continue
    return 1


def projected_bytes(local_particles: int, total_particles: int | None = None, gathers: bool = False) -> float:
    """Projected peak resident size of one process owning ``local_particles`` [bytes]; ``gathers``:
    it is the rank that gathers all ``total_particles`` for the snapshots."""
    gathered = GATHER_BYTES_PER_PARTICLE * max((total_particles or 0) - local_particles, 0) if gathers else 0.0
    return BASE_BYTES + BYTES_PER_PARTICLE * local_particles + gathered


def memory_shortfall(local_particles: int, total_particles: int, gathers: bool, ranks_here: int = 1,
                     available: float | None = None) -> str | None:
    """Why a process owning ``local_particles`` of ``total_particles`` will not fit, or None when it
    fits (or the machine's memory is unknown).  The machine's available memory is shared by the
    ``ranks_here`` ranks that run on it."""
    available = available_bytes() if available is None else available
    if available is None:
        return None
    need = projected_bytes(local_particles, total_particles, gathers)
    share = available / max(ranks_here, 1)
    if need <= share:
        return None
    where = f"one of {ranks_here} ranks on this machine" if ranks_here > 1 else "this run"
    return (f"{where} needs about {need / 1e9:.1f} GB ({local_particles:,} particles x "
            f"{BYTES_PER_PARTICLE / 1e3:.1f} kB + {BASE_BYTES / 1e9:.2f} GB"
            + (f" + the snapshot gather of {total_particles - local_particles:,} particles" if gathers and
               total_particles > local_particles else "")
            + f"; BENCHMARKS.md, 'Memory of a run'), but only {share / 1e9:.1f} GB is available"
            + (" per rank" if ranks_here > 1 else "")
            + ": run it on more machines (mpirun -n R across nodes) or at a smaller grid size; "
            "--no-memory-check starts it anyway")
