"""Wall time of one hydro compute (density, smoothing lengths, force) on the 20k Evrard ICs with a
spatially clustered active set, the innermost 100 %, 30 % and 10 % of the particles by radius
(as a block step's smallest bins are), median of five.

    NUMBA_NUM_THREADS=1 PYTHONPATH=SRC python3 benchmarks/clustered_active.py
    NUMBA_NUM_THREADS=2 PYTHONPATH=SRC python3 benchmarks/clustered_active.py

The ratio of the two is the pair loops' parallel speed-up on clustered work: a loop that hands each
thread one contiguous range of leaves gives the inner particles to one thread.
"""

import statistics
import time

import numba as nb
import numpy as np

from disph.hydro.engine import HydroConfig, HydroSolver
from disph.ics.problems import evrard_collapse


def main() -> None:
    problem = evrard_collapse(n_particles=20000)
    gas = problem.gas
    solver = HydroSolver(HydroConfig(scheme="disph", dim=3, gamma=problem.gamma))
    solver.compute(gas)  # converged smoothing lengths, compiled loops
    radius = np.linalg.norm(gas.positions, axis=1)
    for fraction in (1.0, 0.3, 0.1):
        active = radius <= np.quantile(radius, fraction)
        walls = []
        for _ in range(5):
            start = time.perf_counter()
            solver.compute(gas, active=active)
            walls.append(time.perf_counter() - start)
        print(f"{nb.get_num_threads()} thread(s), innermost {fraction:.0%} active: "
              f"{1e3 * statistics.median(walls):.1f} ms (median of 5)")


if __name__ == "__main__":
    main()
