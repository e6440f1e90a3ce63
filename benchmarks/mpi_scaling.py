"""Strong scaling of a built-in problem over MPI ranks: wall and CPU time per step, bytes and
collective calls per step and rank (the counters of :mod:`disph.parallel.comm`).

    NUMBA_NUM_THREADS=1 python benchmarks/mpi_scaling.py --problem pulse --resolution 64 --steps 4
    NUMBA_NUM_THREADS=1 mpirun -n 2 python benchmarks/mpi_scaling.py --problem pulse --resolution 64 --steps 4

    python benchmarks/mpi_scaling.py --resolution 128 --ghost-geometry 16 64 256

    NUMBA_NUM_THREADS=1 python benchmarks/mpi_scaling.py --santa-barbara 32 --one-process
    NUMBA_NUM_THREADS=1 mpirun -n 2 python benchmarks/mpi_scaling.py --santa-barbara 32

``--santa-barbara N`` runs the 2 x N^3 Santa Barbara job (DISPH, FAST, its defaults) to ``--z-end``
instead, on R ranks with :func:`disph.cosmological_ranks.santa_barbara_ranks` (with one rank and
``--one-process``: the one-process :class:`~disph.simulation.Simulation` of the same ICs), with
the job's synchronisation points; no snapshots are written.  The record then sums the steps
(a whole run's steps are far from alike: fully active early, a few active particles late).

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


def measure_santa_barbara(grid: int, z_end: float, max_steps: int | None, one_process: bool) -> dict | None:
    """The record of rank 0 for the Santa Barbara job (None on the other ranks; collective)."""
    from disph.cosmological_ranks import santa_barbara_ranks
    from disph.cosmological_run import (
        SantaBarbaraConfig,
        initial_conditions_for,
        santa_barbara_plan,
        simulation_from_ics,
    )

    comm = run_communicator() or SerialCommunicator()
    config = SantaBarbaraConfig(grid_size=grid, scheme="disph", z_end=z_end, output=os.devnull)
    start, cpu = time.perf_counter(), time.process_time()
    if one_process and comm.size == 1:
        ics, config = initial_conditions_for(config)
        sim = simulation_from_ics(ics, config)
    else:
        sim, config = santa_barbara_ranks(config, comm)
    plan = santa_barbara_plan(config)
    times = sorted({float(t) for t in plan.output_times} | {float(t) for t in plan.sync_times})
    setup = [time.perf_counter() - start, time.process_time() - cpu]
    begin = {"cpu": time.process_time(), **comm.counters()}
    sim.run(plan.t_end, times, on_output=lambda s, _k: plan.on_sync(s), max_steps=max_steps)
    wall = time.perf_counter() - start - setup[0]
    end = {"cpu": time.process_time(), **comm.counters()}
    totals = {k: _per_rank(comm, np.array([end[k] - begin[k]], dtype=np.float64)) for k in end}
    wall_max = float(comm.allreduce(np.array([wall]), "max")[0])
    local = comm.allreduce(np.eye(comm.size)[comm.rank] * (len(sim.gas) + len(sim.dm))).astype(int).tolist()
    steps = int(sim.step_count)
    if comm.rank != 0:
        return None
    per_step = {k: [v[0] / max(steps, 1) for v in values] for k, values in totals.items() if k != "cpu"}
    return {
        "problem": f"santa-barbara 2 x {grid}^3 DISPH", "z_end": z_end, "ranks": comm.size,
        "one_process": bool(one_process and comm.size == 1),
        "threads": int(os.environ.get("NUMBA_NUM_THREADS", "0")), "load_average": list(os.getloadavg()),
        "setup": {"wall": setup[0], "cpu": setup[1]}, "steps": steps, "run_wall": wall_max,
        "run_cpu_per_rank": [v[0] for v in totals["cpu"]], "local_particles_at_end": local,
        "per_step_and_rank": per_step,
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }


def morton_ghost_layers(grid: int, ranks: int, width: float) -> dict:
    """Both ghost layers of equal-count Morton domains of a periodic ``grid``^3 lattice: per rank,
    the lattice points of other ranks within ``width`` spacings of its own (layer 1, the
    neighbour ghosts) and within ``width`` of those (layer 2, their neighbours).  Returns the
    mean and largest of each layer over ranks, in units of the rank's own count."""
    from disph.tree import _bits_per_dim, _morton_keys

    axis = np.arange(grid)
    cells = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    keys = _morton_keys((cells + 0.5) / grid, 3, np.zeros(3), 1.0, _bits_per_dim(3))
    owner = np.empty(len(cells), dtype=np.int64)
    owner[np.argsort(keys, kind="stable")] = np.arange(len(cells)) * ranks // len(cells)
    span = int(np.ceil(width))
    d = np.arange(-span, span + 1)
    offsets = np.stack(np.meshgrid(d, d, d, indexing="ij"), axis=-1).reshape(-1, 3)
    offsets = offsets[(offsets**2).sum(axis=1) <= width**2]

    def dilate(mask: np.ndarray) -> np.ndarray:
        points = cells[mask]
        out = np.zeros(len(cells), dtype=np.bool_)
        for offset in offsets:
            shifted = (points + offset) % grid
            out[(shifted[:, 0] * grid + shifted[:, 1]) * grid + shifted[:, 2]] = True
        return out

    first, second = [], []
    for r in range(ranks):
        own = owner == r
        layer1 = dilate(own) & ~own
        layer2 = dilate(layer1) & ~own & ~layer1
        first.append(layer1.sum() / own.sum())
        second.append(layer2.sum() / own.sum())
    return {"grid": grid, "ranks": ranks, "per_rank": len(cells) // ranks, "width": width,
            "layer1_mean": float(np.mean(first)), "layer1_max": float(np.max(first)),
            "layer2_mean": float(np.mean(second)), "layer2_max": float(np.max(second))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", default="pulse")
    parser.add_argument("--resolution", type=int, default=64)
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--out", help="JSON file written by rank 0")
    parser.add_argument("--santa-barbara", type=int, metavar="N",
                        help="run the 2 x N^3 Santa Barbara job instead of --problem (whole run to --z-end)")
    parser.add_argument("--z-end", type=float, default=0.0)
    parser.add_argument("--max-steps", type=int, default=None)
    parser.add_argument("--one-process", action="store_true",
                        help="with --santa-barbara on one rank: the one-process Simulation, not the distributed one")
    parser.add_argument("--ghost-geometry", type=int, nargs="+", metavar="R",
                        help="no run: the ghost layers of R equal-count Morton domains of a --resolution^3 lattice "
                             "(width 1.5 H, H of 128 neighbours), for each R given")
    args = parser.parse_args(argv)
    if args.ghost_geometry:
        width = 1.5 * (128.0 * 3.0 / (4.0 * np.pi)) ** (1.0 / 3.0)  # spacings
        for ranks in args.ghost_geometry:
            print(json.dumps(morton_ghost_layers(args.resolution, ranks, width)), flush=True)
        return 0
    if args.santa_barbara:
        result = measure_santa_barbara(args.santa_barbara, args.z_end, args.max_steps, args.one_process)
    else:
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
