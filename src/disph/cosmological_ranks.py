"""The Santa Barbara run (theory.md §8) across MPI ranks: the one-process run's initial
conditions, softening schedule and synchronisation points, with gas and dark matter split
over the ranks of ``comm`` (:class:`~disph.parallel.DistributedSimulation`: SPH ghosts, a
locally essential gravity tree, one timeline).

    mpirun -n 2 python -m disph.cosmological_ranks --grid-size 16 --z-end 0 --out sb_r2.npz

runs 2 x 16^3 to z = 0 and writes (rank 0, atomically) the final particles of both species
sorted by ID, the energy history and the step count, for comparison with one process.
Snapshots are the caller's: :func:`run_santa_barbara_ranks` calls ``on_snapshot(sim, k)`` on
every rank at the k-th output redshift.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
from collections.abc import Callable

import numpy as np

from .analysis import GasParticles, ParticleSpecies, Snapshot, find_cluster
from .analysis.halo import background_density, shrinking_sphere_centre, spherical_overdensity
from .cosmological_run import SantaBarbaraConfig, initial_conditions_for, santa_barbara_plan, simulation_from_ics
from .cosmology import redshift_of_time
from .ics.santa_barbara import SB_DEFAULTS
from .parallel import DistributedSimulation, world
from .parallel.comm import SerialCommunicator
from .parallel.gravity import GatheredTreeGravity
from .parallel.io import gather_arrays_by_id
from .parallel.launch import distribute
from .parallel.run import check_unique_ids

SPECIES_FIELDS = ("ids", "masses", "positions", "velocities", "potential", "softening", "time_bin")
GAS_FIELDS = (*SPECIES_FIELDS, "internal_energy", "density", "smoothing_length")
"""The fields :func:`gather_by_id` returns (the analysis' inputs: R200, M200, f_gas, energies)."""


GRAVITY_KINDS = ("tree", "gathered")
"""``tree``: the locally essential tree (the run's); ``gathered``: the one-process tree gravity
of all particles on every rank (:class:`~disph.parallel.gravity.GatheredTreeGravity`, a check)."""


def santa_barbara_ranks(config: SantaBarbaraConfig, comm: SerialCommunicator | None = None, gravity: str = "tree"):
    """(the :class:`DistributedSimulation` of this rank, ``config`` made consistent with its ICs).

    Every rank makes (or reads) the same initial conditions, gives the gas the first guess of
    its smoothing lengths that one process takes (the ICs have none) and keeps a slice of each
    species (:func:`~disph.parallel.launch.distribute`, as ``disph santa-barbara`` under
    ``mpirun``); the first step re-distributes them along the Morton curve.  ``gravity``: one
    of :data:`GRAVITY_KINDS`."""
    if gravity not in GRAVITY_KINDS:
        raise ValueError(f"gravity = {gravity!r}: choose one of {GRAVITY_KINDS}")
    comm = world() if comm is None else comm
    ics, config = initial_conditions_for(config)
    sim = distribute(simulation_from_ics(ics, config), comm)
    if gravity == "gathered":
        sim.gravity = GatheredTreeGravity(sim.gravity.settings, comm)
    return sim, config


def run_santa_barbara_ranks(config: SantaBarbaraConfig, comm: SerialCommunicator | None = None,
                            on_snapshot: Callable[[DistributedSimulation, int], None] | None = None,
                            max_steps: int | None = None,
                            on_step: Callable[[DistributedSimulation], None] | None = None,
                            gravity: str = "tree") -> DistributedSimulation:
    """Run one Santa Barbara simulation across the ranks of ``comm`` (default: MPI's world) to
    ``config.z_end`` (collective).  At every synchronisation point of the one-process plan
    (:func:`~disph.cosmological_run.santa_barbara_plan`) the softenings follow the schedule;
    at the k-th output redshift ``on_snapshot(sim, k)`` is called on every rank (the writer
    gathers or writes collectively); ``on_step(sim)`` after every step; ``gravity``: see
    :func:`santa_barbara_ranks`.  Returns this rank's simulation."""
    sim, config = santa_barbara_ranks(config, comm, gravity)
    plan = santa_barbara_plan(config)
    times = sorted(set(float(t) for t in plan.output_times) | set(float(t) for t in plan.sync_times))
    snapshot_index = {float(t): k for k, t in enumerate(plan.output_times)}

    def on_output(s: DistributedSimulation, index: int) -> None:  # as the one-process driver's
        plan.on_sync(s)
        k = snapshot_index.get(times[index])
        if k is not None and on_snapshot is not None:
            on_snapshot(s, k)

    sim.run(plan.t_end, times, on_output=on_output, on_step=on_step, max_steps=max_steps)
    return sim


def gather_by_id(species, fields, comm: SerialCommunicator | None = None) -> dict[str, np.ndarray] | None:
    """Rank 0: ``fields`` of every rank's particles of one species, sorted by ID (None elsewhere;
    without ``comm``, this process's particles)."""
    return gather_arrays_by_id(species, SerialCommunicator() if comm is None else comm, fields)


def cluster_summary(gas: dict[str, np.ndarray], dm: dict[str, np.ndarray], redshift: float,
                    centre: str = "minimum-energy") -> dict[str, float]:
    """R200 [kpc], M200 [Msun] and f_gas (seed §3.3, :func:`disph.analysis.find_cluster`) of the
    particles ``gas`` and ``dm`` (the fields of :data:`GAS_FIELDS` / :data:`SPECIES_FIELDS`),
    about the centre the seed takes, the lowest 1/2 v^2 + phi of the stored potentials
    (``centre="minimum-energy"``), or about the shrinking-sphere centre of all particles
    (``"shrinking-sphere"``, :func:`disph.analysis.halo.shrinking_sphere_centre`: a mean over
    many particles, which does not jump between the cores of a merger as one particle can)."""
    def species(cls, arrays, **extra):
        return cls(positions=arrays["positions"], velocities=arrays["velocities"], masses=arrays["masses"],
                   particle_ids=arrays["ids"], potential=arrays["potential"], softening=arrays["softening"], **extra)

    snap = Snapshot(gas=species(GasParticles, gas, internal_energy=gas["internal_energy"],
                                      density=gas["density"]), dm=species(ParticleSpecies, dm),
                    redshift=float(redshift), scale_factor=1.0 / (1.0 + float(redshift)))
    if centre == "minimum-energy":
        cluster = find_cluster(snap)
        return {"r200": float(cluster.r200), "m200": float(cluster.m200), "gas_fraction": float(cluster.gas_fraction)}
    if centre != "shrinking-sphere":
        raise ValueError(f"cluster_summary: centre {centre!r} is not 'minimum-energy' or 'shrinking-sphere'")
    combined = snap.combined()
    x, m = combined["positions"], combined["masses"]
    distances = np.sqrt(((x - shrinking_sphere_centre(x, m)) ** 2).sum(axis=1))
    r200, m200, _ = spherical_overdensity(distances, m, 200.0 * background_density(snap.redshift, snap.h,
                                                                                   snap.omega_matter))
    return {"r200": r200, "m200": m200, "gas_fraction": float(m[combined["is_gas"] & (distances < r200)].sum() / m200)}


def _write_result(path: str, sim: DistributedSimulation, comm: SerialCommunicator, id_checks: int) -> None:
    gas = gather_by_id(sim.gas, GAS_FIELDS, comm)
    dm = gather_by_id(sim.dm, SPECIES_FIELDS, comm)
    counts = comm.allreduce(np.eye(comm.size, dtype=np.int64)[comm.rank] * (len(sim.gas) + len(sim.dm)))
    wakeups = int(comm.allreduce(np.array([sim.wakeups], dtype=np.int64))[0])
    mean_received = np.mean(sim.gravity.exchanged, axis=0) if sim.gravity.exchanged else np.zeros(2)
    received = comm.allreduce(np.eye(comm.size)[comm.rank][:, None] * mean_received)  # (rank, particles / cells)
    if comm.rank != 0:
        return
    result = {f"gas_{k}": v for k, v in gas.items()} | {f"dm_{k}": v for k, v in dm.items()}
    result |= {"energy": np.array([r.total_energy for r in sim.history]), "time": np.array(sim.time),
               "steps": np.array(sim.step_count), "ranks": np.array(comm.size), "local_counts": counts,
               "rebalances": np.array(sim.decomposition.rebalances), "wakeups": np.array(wakeups),
               "id_checks": np.array(id_checks), "gravity_received": received}
    tmp = f"{path}.tmp.npz"
    np.savez(tmp, **result)
    os.replace(tmp, path)


def plan_redshift(t: float) -> float:
    """The redshift of cosmic time ``t`` (run units) in the Santa Barbara cosmology."""
    return max(0.0, float(redshift_of_time(t, SB_DEFAULTS.h)))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grid-size", type=int, default=16)
    parser.add_argument("--scheme", default="disph")
    parser.add_argument("--z-end", type=float, default=0.0)
    parser.add_argument("--theta", type=float, default=0.5)
    parser.add_argument("--no-fast", dest="fast", action="store_false",
                        help="one step per particle for gravity and hydro (default: FAST, as the run's default)")
    parser.add_argument("--max-steps", type=int, default=None)
    parser.add_argument("--gravity", choices=GRAVITY_KINDS, default="tree",
                        help="tree: the locally essential tree; gathered: one process's tree gravity of all "
                             "particles on every rank (a check of everything else)")
    parser.add_argument("--check-redshifts", type=float, nargs="*", default=[],
                        help="further output redshifts at which the IDs are checked across ranks")
    parser.add_argument("--progress", action="store_true", help="rank 0 reports every 100th step")
    parser.add_argument("--out", required=True, help="result file (.npz), written by rank 0")
    args = parser.parse_args(argv)
    comm = world()
    try:
        redshifts = sorted({*args.check_redshifts, args.z_end}, reverse=True)
        config = SantaBarbaraConfig(grid_size=args.grid_size, scheme=args.scheme, z_end=args.z_end, theta=args.theta,
                                    fast=args.fast, output_redshifts=redshifts, output=os.devnull)
        checked = []

        def check_ids(s: DistributedSimulation, k: int) -> None:  # never lost, never duplicated
            counts = (check_unique_ids(s.gas.ids, comm), check_unique_ids(s.dm.ids, comm, "dark-matter"))
            if checked and counts != checked[0]:
                raise RuntimeError(f"snapshot {k}: {counts} gas and DM particles, {checked[0]} at the first")
            checked.append(counts)

        def progress(s: DistributedSimulation) -> None:
            if comm.rank == 0 and s.step_count % 100 == 0:
                print(f"step {s.step_count}: z = {plan_redshift(s.time):.3f}", file=sys.stderr, flush=True)

        sim = run_santa_barbara_ranks(config, comm, on_snapshot=check_ids, max_steps=args.max_steps,
                                      on_step=progress if args.progress else None, gravity=args.gravity)
        _write_result(args.out, sim, comm, len(checked))
    except Exception:  # noqa: BLE001 (any failure must stop every rank, never leave one waiting)
        print(f"rank {comm.rank}: {traceback.format_exc()}", file=sys.stderr, flush=True)
        comm.abort(1)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
