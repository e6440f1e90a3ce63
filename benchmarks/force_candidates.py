"""Candidates per particle in the force pass's group tables against the pairs they hold, on the
20k Evrard ICs (brute force in NumPy; a few seconds).

    python3 benchmarks/force_candidates.py

A group is a run of ``neighbours.GROUP_SIZE`` particles of a hydro leaf, as the force loop forms
them; its table holds every particle closer to the group's bounding box than max(largest H of
the group, its own H).  A pair of particle i is a j with 0 < r_ij < max(H_i, H_j).
"""

import numpy as np

from disph.hydro.engine import HydroConfig, HydroSolver
from disph.ics.problems import evrard_collapse
from disph.neighbours import GROUP_SIZE


def main() -> None:
    problem = evrard_collapse(n_particles=20000)
    gas = problem.gas
    solver = HydroSolver(HydroConfig(scheme="disph", dim=3, gamma=problem.gamma))
    solver.compute(gas)  # converged H; the gas is left in the tree's order
    tree = solver._tree
    x, h = gas.positions, gas.smoothing_length
    table = pairs = neighbours = 0
    for leaf in tree.leaves:
        start, count = tree.node_start[leaf], tree.node_count[leaf]
        for lo in range(start, start + count, GROUP_SIZE):
            hi = min(lo + GROUP_SIZE, start + count)
            gap = np.maximum(np.maximum(x[lo:hi].min(0) - x, x - x[lo:hi].max(0)), 0.0)
            table += (hi - lo) * int(((gap ** 2).sum(1) < np.maximum(h[lo:hi].max() ** 2, h ** 2)).sum())
            for i in range(lo, hi):
                r2 = ((x - x[i]) ** 2).sum(1)
                pairs += int(((r2 < np.maximum(h[i] ** 2, h ** 2)) & (r2 > 0)).sum())
                neighbours += int((r2 < h[i] ** 2).sum())
    n = len(gas)
    print(f"{n} particles: group table {table / n:.1f} candidates per particle, force pairs {pairs / n:.1f}, "
          f"density neighbours (r < H_i) {neighbours / n:.1f}")


if __name__ == "__main__":
    main()
