"""CPU seconds of the hydro solver's parts over the first STEPS block steps of the Evrard example
(examples/Gravity/EvrardCollapse_3D): the density and force loops, the interaction lists, the
smoothing-length solver and the time-step limiter's passes, with the run's total.

    NUMBA_NUM_THREADS=1 PYTHONPATH=SRC python3 benchmarks/evrard_hydro_phases.py [STEPS]

Run it once per source tree (``SRC``) to compare two trees on the same steps (the first steps
of the collapse, most of them with part of the particles active).  Snapshots go to a temporary
directory.
"""

import collections
import sys
import tempfile
import time
from pathlib import Path

import disph.hydro.engine as engine
from disph import runner, simulation
from disph.config import load_parameters

ROOT = Path(__file__).resolve().parents[1]
CPU = collections.defaultdict(float)
CALLS = collections.defaultdict(int)


def _timed(name, function, label=None):
    def timed(*args, **kwargs):
        start = time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            key = label(args, kwargs) if label else name
            CPU[key] += time.process_time() - start
            CALLS[key] += 1
    return timed


def _limiter_label(args, kwargs):
    solver, flag = args[0], args[4] if len(args) > 4 else kwargs.get("flag")
    covered = flag is not None and not (flag & ~solver._last_lists[3]).any()
    return "limited_bins (active)" if covered else "limited_bins (wake candidates)"


def main() -> None:
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 1200
    solver = engine.HydroSolver
    solver.limited_bins = _timed("", solver.limited_bins, _limiter_label)
    solver.wake_candidates = _timed("wake_candidates", solver.wake_candidates)
    solver.compute = _timed("compute (all of it)", solver.compute)
    solver._lists = _timed("interaction lists", solver._lists)
    engine.solve_smoothing_lengths = _timed("smoothing-length solver", engine.solve_smoothing_lengths)
    make_loops = engine._loops

    def timed_loops(*key):
        density, force, predict = make_loops(*key)
        return _timed("density loop", density), _timed("force loop", force), predict

    engine._loops = timed_loops
    run = simulation.Simulation.run

    def limited_run(self, *args, **kwargs):
        kwargs["max_steps"] = steps
        return run(self, *args, **kwargs)

    simulation.Simulation.run = limited_run
    params = load_parameters(ROOT / "examples" / "Gravity" / "EvrardCollapse_3D" / "params.toml")
    with tempfile.TemporaryDirectory() as out:
        params.output.directory = out
        start, wall = time.process_time(), time.perf_counter()
        runner.run_problem(params, progress=False)
        total, wall = time.process_time() - start, time.perf_counter() - wall
    print(f"{steps} steps: CPU {total:.1f} s, wall {wall:.1f} s")
    for key in sorted(CPU, key=CPU.get, reverse=True):
        print(f"  {key}: {CPU[key]:.2f} s CPU, {CALLS[key]} calls")


if __name__ == "__main__":
    main()
