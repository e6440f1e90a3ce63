"""CPU time of one density and one force pass on the 20k Evrard ICs, with all, 10 % or 1 % of the
particles active (a random set), median of five passes each.

    NUMBA_NUM_THREADS=1 PYTHONPATH=SRC python3 benchmarks/force_sparse.py

Run it once per source tree (``SRC``) to compare two trees' pair loops on block steps.
"""

import statistics
import time

import numpy as np

import disph.hydro.engine as engine
from disph.hydro.engine import HydroConfig, HydroSolver
from disph.ics.problems import evrard_collapse

CPU_SECONDS = {"density": 0.0, "force": 0.0}
_make_loops = engine._loops


def _timed(phase, loop):
    def timed(*args, **kwargs):
        start = time.process_time()
        try:
            return loop(*args, **kwargs)
        finally:
            CPU_SECONDS[phase] += time.process_time() - start
    return timed


def _timed_loops(*args):
    loops = _make_loops(*args)  # (density, force, ...): time the first two
    return (_timed("density", loops[0]), _timed("force", loops[1])) + tuple(loops[2:])


def main() -> None:
    engine._loops = _timed_loops
    problem = evrard_collapse(n_particles=20000)
    gas = problem.gas
    solver = HydroSolver(HydroConfig(scheme="disph", dim=3, gamma=problem.gamma))
    solver.compute(gas)  # converged smoothing lengths, compiled loops
    rng = np.random.default_rng(1)
    for fraction in (1.0, 0.1, 0.01):
        force, density = [], []
        for _ in range(5):
            active = rng.random(len(gas)) < fraction
            CPU_SECONDS.update(density=0.0, force=0.0)
            solver.compute(gas, active=active)
            force.append(CPU_SECONDS["force"])
            density.append(CPU_SECONDS["density"])
        print(f"active {fraction:.0%} (~{int(fraction * len(gas))}): force {1e3 * statistics.median(force):.2f} ms, "
              f"density {1e3 * statistics.median(density):.2f} ms (CPU, median of 5)")


if __name__ == "__main__":
    main()
