"""Cost of block steps by their number of active particles, continuing a Santa Barbara checkpoint.

    NUMBA_NUM_THREADS=2 python3 benchmarks/block_steps.py RUN_DIR [--steps 40] [--src DIR]

Restores ``RUN_DIR/checkpoint.hdf5`` (a ``disph santa-barbara`` run), takes ``--steps`` block
steps in memory (nothing is written to ``RUN_DIR``) under the phase clock of
``benchmarks/end_to_end.py``, and prints each step's active particles and wall time, then the
mean and median wall and the median per-phase times of the steps with < 1,000, 10^4-3x10^4 and
6x10^4-1.2x10^5 active particles.  The first steps after a checkpoint at an output redshift
repeat the block pattern of the run's deep bins: most of them update a few hundred particles,
so this measures what a block step costs beyond its active particles (the passes over all
particles).  Run it twice and keep the second: the first compiles what the cache lacks.
``--src``: a source tree to import (e.g. another commit's ``src``) instead of the installed one.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

CLASSES = ((0, 1_000), (10_000, 30_000), (60_000, 120_000))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", help="output folder of one scheme of a santa-barbara run (with checkpoint.hdf5)")
    parser.add_argument("--steps", type=int, default=40, help="block steps to take (default 40)")
    parser.add_argument("--src", help="source tree to import disph from")
    args = parser.parse_args()
    if args.src:
        sys.path.insert(0, str(Path(args.src).resolve()))
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import end_to_end

    clock = end_to_end.PhaseClock()
    end_to_end.install_timers(clock)
    from disph.cosmological_run import extended_config, restored_run, santa_barbara_plan

    sim, config = restored_run(args.run_dir)
    if config.z_end > 0.0:
        config = extended_config(config, sim, 0.0)  # a finished run: the steps after its end
    plan = santa_barbara_plan(config)
    first = sim.step_count
    marks = []

    def on_step(s) -> None:
        record = s.history[-1]
        marks.append((record.step, record.active_gas + record.active_dm, dict(clock.totals), time.perf_counter()))

    start = time.perf_counter()
    marks.append((first, 0, {}, start))
    sim.run(plan.t_end, [t for t in plan.sync_times if t > sim.time], on_step=on_step, max_steps=first + args.steps)
    print(f"{args.run_dir}: steps {first + 1}-{sim.step_count}, {len(sim.gas) + len(sim.dm)} particles, "
          f"wall {time.perf_counter() - start:.1f} s")
    phases = sorted(clock.totals)
    steps = []
    for (_, _, before, t0), (step, active, after, t1) in zip(marks, marks[1:]):
        spent = {k: after.get(k, 0.0) - before.get(k, 0.0) for k in phases}
        steps.append((step, active, t1 - t0, spent))
        print(f"  step {step}: {active} active, {t1 - t0:.3f} s")
    for lo, hi in CLASSES:
        chosen = [s for s in steps[1:] if lo <= s[1] < hi]  # the first step also restores the trees
        if not chosen:
            continue
        walls = [s[2] for s in chosen]
        print(f"active {lo}-{hi}: {len(chosen)} steps, mean {statistics.mean(walls):.3f} s, "
              f"median {statistics.median(walls):.3f} s")
        for k in phases:
            print(f"   {k:14s} {1e3 * statistics.median(s[3][k] for s in chosen):7.1f} ms")
        print(f"   {'python':14s} {1e3 * statistics.median(s[2] - sum(s[3].values()) for s in chosen):7.1f} ms")


if __name__ == "__main__":
    main()
