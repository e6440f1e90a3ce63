"""Run by tests/parallel/test_gravity_ranks.py under ``mpirun -n R``: the same particles on
every rank, each keeping every R-th one; Morton domains; gravity of every particle ("all"), of
every third gas particle and all DM ("block") or of rank 0's particles only ("rank0") with the
locally essential tree; rank 0 saves the results sorted by ID (``.npz``)."""

import sys

import numpy as np

from disph.cosmological_ranks import gather_by_id
from disph.gravity import TreeGravity
from disph.parallel.comm import world
from disph.parallel.domain import Decomposition
from disph.parallel.gravity import DistributedTreeGravity
from disph.parallel.rows import subset
from disph.particles import make_dark_matter, make_gas


def clustered_particles(n: int = 3000, seed: int = 1):
    """A Plummer sphere (scale 1, cut at r = 10) with a uniform 10^3 background (a fifth of the
    particles); half gas (eps 0.02), half DM (eps 0.05): unequal softenings in every pair kind."""
    rng = np.random.default_rng(seed)
    r = np.minimum(1.0 / np.sqrt(rng.uniform(0.0, 1.0, n) ** (-2.0 / 3.0) - 1.0), 10.0)
    direction = rng.normal(size=(n, 3))
    x = r[:, None] * direction / np.linalg.norm(direction, axis=1)[:, None]
    x[: n // 5] = rng.uniform(-5.0, 5.0, (n // 5, 3))
    v, m, half = np.zeros((n, 3)), np.full(n, 1.0 / n), n // 2
    gas = make_gas(x[:half], v[:half], m[:half], np.ones(half), ids=np.arange(half) + 1,
                   softening=np.full(half, 0.02))
    dm = make_dark_matter(x[half:], v[half:], m[half:], np.full(n - half, 0.05), ids=np.arange(half, n) + 1)
    return gas, dm


def main(out: str, targets: str) -> None:
    comm = world()
    gas, dm = (subset(s, np.flatnonzero(np.arange(len(s)) % comm.size == comm.rank)) for s in clustered_particles())
    Decomposition(comm, 3, False, None).update(gas, force=True, dm=dm)
    gravity = DistributedTreeGravity(TreeGravity(G=1.0), comm)
    if targets == "rank0":  # every particle of rank 0, none elsewhere: a rank without targets
        mine = comm.rank == 0
        gravity.compute(gas, dm, np.full(len(gas), mine), np.full(len(dm), mine))
    else:
        gravity.compute(gas, dm, (gas.ids % 3 == 0) if targets == "block" else None, None)
    fields = ("ids", "acceleration_gravity", "potential")
    results = [gather_by_id(s, fields, comm) for s in (gas, dm)]
    received = comm.allreduce(np.eye(comm.size)[comm.rank] * np.array(gravity.exchanged[-1]).sum())
    counts = comm.allreduce(np.eye(comm.size)[comm.rank] * (len(gas) + len(dm)))
    if comm.rank == 0:
        np.savez(out, **{f"{name}_{k}": v for name, r in zip(("gas", "dm"), results) for k, v in r.items()},
                 received=received, counts=counts)


if __name__ == "__main__":
    main(*sys.argv[1:])
