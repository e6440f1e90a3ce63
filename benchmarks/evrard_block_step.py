"""Benchmark: the gravity call and the hydro interaction lists of one block step, on an Evrard snapshot.

For each time bin b found in the snapshot the active set is every particle in a bin <= b (those
that end a step together at a sync point where bin b does); for it this script times, in process
CPU time (median of ``--repeats``, one call each after a warm-up call):

* ``gravity``: :meth:`disph.gravity.solver.TreeGravity.compute` on a kept tree (refresh, packing,
  walk), the tree rebuilt first when the active fraction asks for it;
* ``walk``: :func:`disph.gravity.tree_accelerations` on a fresh tree (packing + walk);
* ``lists``: :func:`disph.tree.interaction_lists` of the hydro tree (leaf size 64, symmetric,
  lists only for leaves with active particles), as the hydro solver asks for them.

    bash examples/Gravity/EvrardCollapse_3D/run.sh out20          # writes out20/snapshot_0009.hdf5 (t = 0.9)
    NUMBA_NUM_THREADS=1 python3 benchmarks/evrard_block_step.py out20/snapshot_0009.hdf5

Run it with ``PYTHONPATH`` pointing at each source tree to compare two trees on the same file.
"""

from __future__ import annotations

import argparse
import time
from functools import partial

import h5py
import numpy as np

from disph.gravity import build_gravity_tree, tree_accelerations
from disph.gravity.solver import TreeGravity
from disph.tree import build_octree, identity_order, interaction_lists, leaf_hmax, leaves_with, update_node_hmax

EVRARD_SOFTENING_61432 = 0.0034  # the example's softening at 61,432 particles, scaled as N^(-1/3)


class Gas:
    """The arrays :class:`TreeGravity` reads and writes, for one species."""

    def __init__(self, positions, masses, softening, ids):
        self.positions, self.masses, self.softening, self.ids = positions, masses, softening, ids
        self.acceleration_gravity = np.zeros_like(positions)
        self.potential = np.zeros(len(masses))

    def __len__(self):
        return len(self.masses)


def read_gas(path: str):
    """Positions (centred as in the run), masses, smoothing lengths, time bins, ids of ``PartType0``."""
    with h5py.File(path, "r") as f:
        for name in ("Coordinates", "Masses", "SmoothingLengths", "TimeBins", "ParticleIDs"):
            if f"PartType0/{name}" not in f:
                raise SystemExit(f"{path}: no dataset PartType0/{name} (an Evrard snapshot of disph is needed)")
        gas = f["PartType0"]
        shift = np.asarray(f["Header"].attrs.get("Shift", np.zeros(3)), dtype=np.float64)
        positions = gas["Coordinates"][:].astype(np.float64) - shift
        return (positions, gas["Masses"][:].astype(np.float64), gas["SmoothingLengths"][:].astype(np.float64),
                gas["TimeBins"][:].astype(np.int64), gas["ParticleIDs"][:].astype(np.int64),
                float(f["Header"].attrs["Time"][0]))


def median_cpu(fn, repeats: int) -> float:
    """Median process CPU time [s] of ``repeats`` calls after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.process_time()
        fn()
        times.append(time.process_time() - start)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("snapshot")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    x, m, h, bins, ids, t = read_gas(args.snapshot)
    n = m.size
    softening = np.full(n, EVRARD_SOFTENING_61432 * (n / 61432.0) ** (-1.0 / 3.0))
    tree, moments = build_gravity_tree(x, m, softening)
    hydro = build_octree(x, 3, False, None, 64)
    h_sorted, bins_sorted = h[hydro.order], bins[hydro.order]
    hydro = identity_order(hydro)
    update_node_hmax(hydro, h_sorted)
    search = leaf_hmax(hydro.order, hydro.leaves, hydro.node_start, hydro.node_count, h_sorted)
    print(f"{args.snapshot}: t = {t:g}, {n} particles; CPU ms, median of {args.repeats}")
    print("| bins | active | gravity [ms] | walk [ms] | walk per target [us] | lists [ms] |")
    print("|---|---|---|---|---|---|")
    for b in np.unique(bins):
        active = bins <= b
        index = np.flatnonzero(active)
        gravity = TreeGravity(G=1.0)
        gas = Gas(x, m, softening, ids)
        gravity.compute(gas, None)  # the kept tree
        t_gravity = median_cpu(partial(gravity.compute, gas, None, active, None), args.repeats)
        t_walk = median_cpu(partial(tree_accelerations, tree, moments, x, m, softening, active=index), args.repeats)
        mask = leaves_with(hydro.order, hydro.leaves, hydro.node_start, hydro.node_count,
                           np.ascontiguousarray(bins_sorted <= b))
        t_lists = median_cpu(partial(interaction_lists, hydro, search, symmetric=True, leaf_mask=mask), args.repeats)
        print(f"| <= {b} | {index.size} | {t_gravity * 1e3:.2f} | {t_walk * 1e3:.2f} | "
              f"{t_walk / index.size * 1e6:.2f} | {t_lists * 1e3:.3f} |")


if __name__ == "__main__":
    main()
