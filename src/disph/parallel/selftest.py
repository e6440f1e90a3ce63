"""A small 3D Sod tube (or Sedov blast) on every rank of ``mpirun``, gathered to rank 0 and saved for comparison.

    mpirun -n 2 python -m disph.parallel.selftest --resolution 16 --t-end 0.02 --out sod_r2.npz

Each rank builds the same initial conditions and keeps every R-th particle; the first step
re-distributes them along the Morton curve.  Rank 0 writes (atomically) an ``.npz`` with the
final particles sorted by ID, the energy history, the step count, the wall and CPU time
of the steps and the bytes each rank sent during them.  Any rank failing stops all of them (MPI abort), never a hang.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import traceback

import numpy as np

from ..hydro.engine import HydroConfig
from ..ics.problems import sedov_3d, sod_tube_3d
from ..kernels import VOLUME_UNIT_SPHERE
from ..neighbours import initial_smoothing_length
from ..simulation import TimeSettings
from .comm import world
from .launch import ABORT_GRACE_SECONDS
from .rows import pack_rows, send_rows, subset, unpack_rows
from .run import DistributedSimulation, check_unique_ids

RESULT_FIELDS = ("ids", "masses", "positions", "velocities", "internal_energy", "density", "pressure",
                 "smoothing_length", "time_bin")


def sod_problem(resolution: int, cross_section_cells: int):
    """The Sod tube of the benchmarks with H set for 128 neighbours on each side's lattice, and
    its hydro and time settings (individual steps with the limiter)."""
    problem = sod_tube_3d(resolution, cross_section_cells=cross_section_cells)
    gas = problem.gas
    n = np.where(gas.positions[:, 0] < 1.0, float(resolution) ** 3, (resolution / 2.0) ** 3)
    gas.smoothing_length[:] = (128.0 / (VOLUME_UNIT_SPHERE[2] * n)) ** (1.0 / 3.0)
    config = HydroConfig(scheme="disph", dim=3, gamma=problem.gamma, periodic=True, box_size=problem.box_size)
    return problem, config, TimeSettings(courant=0.2, individual=True)


def sedov_problem(resolution: int, with_h: bool = True):
    """The Sedov blast of the limiter tests, H set from the mean density (``with_h``) or not;
    its centre lies on the two-rank domain boundary, so the limiter wakes particles across
    ranks."""
    problem = sedov_3d(resolution)
    config = HydroConfig(scheme="disph", dim=3, gamma=problem.gamma, periodic=True, box_size=problem.box_size)
    if with_h:  # H of the neighbour target at the mean density 1
        problem.gas.smoothing_length[:] = initial_smoothing_length(problem.gas.masses, 1.0,
                                                                   config.neighbours.target, 3)
    return problem, config, TimeSettings(individual=True)


PROBLEMS = {"sod": sod_problem, "sedov": lambda resolution, _cross: sedov_problem(resolution),
            "sedov_noh": lambda resolution, _cross: sedov_problem(resolution, with_h=False)}


def gather_to_root(comm, gas, fields=RESULT_FIELDS) -> dict[str, np.ndarray]:
    """The ``fields`` of every rank's particles on rank 0, sorted by ID (empty elsewhere)."""
    rows = send_rows(comm, pack_rows(gas, np.arange(len(gas)), fields), np.zeros(len(gas), dtype=np.int64))
    arrays = unpack_rows(gas.schema, rows, fields)
    order = np.argsort(arrays["ids"], kind="stable")
    return {k: v[order] for k, v in arrays.items()}


FAULTS = ("nan-energy", "unequal-courant")
"""Faults the failure tests inject on the last rank: a non-finite internal energy in its
share of the initial conditions, or another Courant factor than the other ranks."""


def run(resolution: int, cross_section_cells: int, t_end: float, out: str | None,
        check_every_step: bool = False, problem_name: str = "sod", max_steps: int | None = None,
        fault: str | None = None) -> dict:
    comm = world()
    problem, config, settings = PROBLEMS[problem_name](resolution, cross_section_cells)
    mine = np.flatnonzero(np.arange(len(problem.gas)) % comm.size == comm.rank)
    if fault is not None and comm.rank == comm.size - 1:
        if fault == "nan-energy":
            problem.gas.internal_energy[mine[0]] = np.nan
        elif fault == "unequal-courant":
            settings = TimeSettings(courant=settings.courant * 1.25, individual=settings.individual)
    sim = DistributedSimulation(subset(problem.gas, mine), config, timestep=settings, comm=comm)
    total = len(problem.gas)

    def check_ids(s: DistributedSimulation) -> None:  # never lost, never duplicated
        if check_unique_ids(s.gas.ids, comm) != total:
            raise RuntimeError(f"step {s.step_count}: {total} particles expected across ranks")

    sim.initialise()  # distribution and first forces: not part of the step timings below
    bytes_at_start = comm.bytes_sent
    start, cpu = time.perf_counter(), time.process_time()
    sim.run(t_end, on_step=check_ids if check_every_step else None, max_steps=max_steps)
    wall = time.perf_counter() - start
    cpu = comm.allreduce(np.array([time.process_time() - cpu]))[0]  # CPU seconds of all ranks
    result = gather_to_root(comm, sim.gas)
    sent = comm.allreduce(np.eye(comm.size)[comm.rank] * (comm.bytes_sent - bytes_at_start))
    steps = sim.step_count
    result.update(cpu_seconds=np.array(cpu), energy=np.array([r.total_energy for r in sim.history]),
                  steps=np.array(steps),
                  step_wall=np.array([r.wall_seconds for r in sim.history[1:]]),
                  wall_seconds=np.array(wall), bytes_sent=sent, ranks=np.array(comm.size),
                  rebalances=np.array(sim.decomposition.rebalances), wakeups=comm.allreduce(np.array([sim.wakeups]))[0],
                  imbalance=np.array(sim.decomposition.history), local_counts=comm.allgatherv(
                      np.array([len(sim.gas)], dtype=np.int64))[0],
                  attempts=np.array(sim.solver.attempts),
                  ghost_counts=comm.allreduce(np.array(sim.solver.ghost_counts, dtype=np.int64), "max"))
    if comm.rank == 0 and out:
        tmp = f"{out}.tmp-{os.getpid()}.npz"
        np.savez(tmp, **result)
        os.replace(tmp, out)
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", choices=sorted(PROBLEMS), default="sod")
    parser.add_argument("--max-steps", type=int, default=None, help="stop after this many steps")
    parser.add_argument("--resolution", type=int, default=16, help="left-state cells per unit length")
    parser.add_argument("--cross-section", type=int, default=4, help="right-state cells across the tube")
    parser.add_argument("--t-end", type=float, default=0.02)
    parser.add_argument("--out", default=None, help=".npz written by rank 0")
    parser.add_argument("--check-ids", action="store_true", help="check particle IDs across ranks every step")
    parser.add_argument("--inject", choices=FAULTS, default=None, help="a fault on the last rank (failure tests)")
    args = parser.parse_args(argv)
    comm = world()
    try:
        result = run(args.resolution, args.cross_section, args.t_end, args.out, args.check_ids, args.problem,
                     args.max_steps, args.inject)
    except Exception:
        traceback.print_exc()
        sys.stderr.flush()
        # the launcher drops output it has not yet forwarded when MPI_Abort ends the job
        time.sleep(ABORT_GRACE_SECONDS)
        comm.abort(1)
        return 1
    if comm.rank == 0:
        print(f"ranks {comm.size}: {int(result['steps'])} steps, {result['wall_seconds']:.2f} s "
              f"({float(result['cpu_seconds']):.2f} CPU s over all ranks), "
              f"bytes sent per rank and step {[int(b) // max(int(result['steps']), 1) for b in result['bytes_sent']]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
