"""Candidates per particle in the force pass's group tables against the pairs they hold, on the
20k Evrard ICs or on a snapshot of the Evrard example (brute force in NumPy; a minute).

    python3 benchmarks/force_candidates.py [SNAPSHOT]

SNAPSHOT: a snapshot of ``disph run --params examples/Gravity/EvrardCollapse_3D/params.toml``
(e.g. ``snapshot_0020.hdf5``, t = 1.07, the collapsed sphere); its gas positions, velocities,
masses, internal energies and smoothing lengths replace the ICs' (matched by particle ID).

A group is a run of ``neighbours.GROUP_SIZE`` particles of a hydro leaf, as the force loop forms
them. Its box holds every particle closer to the group's bounding box than max(largest H of
the group, its own H); its table keeps those that pair with one of the group's particles (the
union of the group's pairs). A pair of particle i is a j with 0 < r_ij < max(H_i, H_j).
"""

import sys

import numpy as np

from disph.hydro.engine import HydroConfig, HydroSolver
from disph.ics.problems import evrard_collapse
from disph.neighbours import GROUP_SIZE


def _load_snapshot(gas, path: str) -> None:
    import h5py

    with h5py.File(path, "r") as f:
        part = f["PartType0"]
        order = np.argsort(part["ParticleIDs"][()])
        slots = np.argsort(gas.ids)
        for field, dataset in (("positions", "Coordinates"), ("velocities", "Velocities"), ("masses", "Masses"),
                               ("internal_energy", "InternalEnergies"), ("smoothing_length", "SmoothingLengths")):
            getattr(gas, field)[slots] = part[dataset][()][order]
        print(f"{path}: t = {float(np.ravel(f['Header'].attrs['Time'])[0]):.4g}")


def main() -> None:
    problem = evrard_collapse(n_particles=20000)
    gas = problem.gas
    if len(sys.argv) > 1:
        _load_snapshot(gas, sys.argv[1])
    solver = HydroSolver(HydroConfig(scheme="disph", dim=3, gamma=problem.gamma))
    solver.compute(gas)  # converged H; the gas is left in the tree's order
    tree = solver._tree
    x, h = gas.positions, gas.smoothing_length
    box = table = pairs = neighbours = 0
    for leaf in tree.leaves:
        start, count = tree.node_start[leaf], tree.node_count[leaf]
        for lo in range(start, start + count, GROUP_SIZE):
            hi = min(lo + GROUP_SIZE, start + count)
            gap = np.maximum(np.maximum(x[lo:hi].min(0) - x, x - x[lo:hi].max(0)), 0.0)
            box += (hi - lo) * int(((gap ** 2).sum(1) < np.maximum(h[lo:hi].max() ** 2, h ** 2)).sum())
            union = np.zeros(len(x), dtype=bool)
            for i in range(lo, hi):
                r2 = ((x - x[i]) ** 2).sum(1)
                pair = r2 < np.maximum(h[i] ** 2, h ** 2)
                union |= pair
                pairs += int((pair & (r2 > 0)).sum())
                neighbours += int((r2 < h[i] ** 2).sum())
            table += (hi - lo) * int(union.sum())
    n = len(gas)
    print(f"{n} particles, per particle: group box {box / n:.1f} candidates, group table (union of the group's "
          f"pairs) {table / n:.1f}, force pairs {pairs / n:.1f}, density neighbours (r < H_i) {neighbours / n:.1f}")


if __name__ == "__main__":
    main()
