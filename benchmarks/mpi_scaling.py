"""Strong scaling of a built-in problem over MPI ranks: wall and CPU time per step, bytes and
collective calls per step and rank (the counters of :mod:`disph.parallel.comm`).

    NUMBA_NUM_THREADS=1 python benchmarks/mpi_scaling.py --problem pulse --resolution 64 --steps 4
    NUMBA_NUM_THREADS=1 mpirun -n 2 python benchmarks/mpi_scaling.py --problem pulse --resolution 64 --steps 4

The run is the one of ``disph run PROBLEM --resolution N`` (its parameters, ICs and settings).
One process (no launcher, or one rank) runs :class:`~disph.simulation.Simulation`; R ranks run
its distributed form (:func:`disph.parallel.launch.distribute`).  The first force evaluation
(smoothing lengths from no guess, density, forces) is timed apart from the steps.  Rank 0
prints one JSON record (and writes it to ``--out``): per step the wall time (slowest rank),
the CPU time of each rank, and each rank's bytes sent and received and collective calls.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from disph.config import RunParameters
from disph.parallel.comm import SerialCommunicator
from disph.parallel.launch import distribute, run_communicator
from disph.runner import make_problem, simulation_for_problem


def _per_rank(comm, values) -> list:
    """``values`` (a 1D float array, equal length on every rank) of every rank, by rank."""
    table = np.zeros((comm.size, len(values)))
    table[comm.rank] = values
    return comm.allreduce(table).tolist()


def measure(problem: str, resolution: int, steps: int) -> dict | None:
    """The record of rank 0 (None on the other ranks; collective)."""
    comm = run_communicator() or SerialCommunicator()
    params = RunParameters()
    params.problem.name, params.problem.resolution = problem, resolution
    built = make_problem(params)
    sim = simulation_for_problem(built, params)
    if comm.size > 1:
        sim = distribute(sim, comm)
    n_total = len(built.gas)
    start, cpu = time.perf_counter(), time.process_time()
    sim.initialise()
    first = [time.perf_counter() - start, time.process_time() - cpu]
    records = []
    mark = {"wall": time.perf_counter(), "cpu": time.process_time(), **comm.counters()}

    def on_step(_s) -> None:
        now = {"wall": time.perf_counter(), "cpu": time.process_time(), **comm.counters()}
        records.append({k: now[k] - mark[k] for k in now})
        mark.update(now)

    sim.run(built.t_end, on_step=on_step, max_steps=steps)
    keys = [k for k in records[0] if k != "wall"]
    per_rank = {k: _per_rank(comm, np.array([r[k] for r in records], dtype=np.float64)) for k in keys}
    wall = comm.allreduce(np.array([r["wall"] for r in records]), "max").tolist()
    local = comm.allreduce(np.eye(comm.size)[comm.rank] * len(sim.gas)).astype(int).tolist()
    first_wall = float(comm.allreduce(np.array([first[0]]), "max")[0])
    first_cpu = _per_rank(comm, np.array([first[1]]))
    if comm.rank != 0:
        return None
    return {
        "problem": problem, "resolution": resolution, "particles": n_total, "ranks": comm.size,
        "threads": int(os.environ.get("NUMBA_NUM_THREADS", "0")), "load_average": list(os.getloadavg()),
        "first_force": {"wall": first_wall, "cpu_per_rank": first_cpu},
        "steps": len(records), "step_wall": wall, "median_step_wall": float(np.median(wall)),
        "local_particles": local,
        "per_step_and_rank": per_rank,
        "median_step_cpu_all_ranks": float(np.median(np.sum(per_rank["cpu"], axis=0))),
        "ghosts_per_compute": [list(g) for g in getattr(sim.solver, "ghost_counts", [])],
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", default="pulse")
    parser.add_argument("--resolution", type=int, default=64)
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--out", help="JSON file written by rank 0")
    args = parser.parse_args(argv)
    result = measure(args.problem, args.resolution, args.steps)
    if result is not None:
        text = json.dumps(result, indent=1)
        print(text)
        if args.out:
            with open(args.out, "w") as handle:
                handle.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
