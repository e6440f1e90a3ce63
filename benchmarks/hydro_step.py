"""Benchmark: one full hydro step (smoothing lengths + density + force) on a 3D periodic box.

    python3 benchmarks/hydro_step.py [--n 64] [--repeats 5]

Each configuration (scheme x threads) runs in its own process so that peak memory
is measured cleanly.  Particles sit on a jittered 64^3 lattice; between repeats they
move by 5 % of a spacing (as in a real step), so the smoothing-length solver has
work to do.  Reports the median wall time after one warm-up step.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys


def worker(n: int, scheme: str, repeats: int, leaf_size: int | None) -> dict:
    import resource
    import time

    import numpy as np

    from disph.hydro.engine import HydroConfig, HydroSolver
    from disph.ics.lattice import cubic_lattice
    from disph.particles import make_gas

    rng = np.random.default_rng(42)
    x = cubic_lattice([n] * 3, [0, 0, 0], [1, 1, 1], jitter=0.5, rng=rng) % 1.0
    gas = make_gas(x, rng.normal(0, 0.1, x.shape), 1.0 / len(x), rng.uniform(0.9, 1.1, len(x)))
    solver = HydroSolver(HydroConfig(scheme=scheme, dim=3, periodic=True, box_size=1.0, leaf_size=leaf_size))
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    solver.compute(gas)  # warm-up: compile (or load cache) and converge h
    times = []
    for _ in range(repeats):
        gas.positions[:] = (gas.positions + rng.normal(0, 0.05 / n, gas.positions.shape)) % 1.0
        start = time.perf_counter()
        solver.compute(gas)
        times.append(time.perf_counter() - start)
    rss_after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    median = float(np.median(times))
    return {
        "scheme": scheme,
        "threads": int(os.environ.get("NUMBA_NUM_THREADS", "0")),
        "particles": len(gas),
        "leaf_size": solver.config.leaf_size,
        "median_s": median,
        "updates_per_s": len(gas) / median,
        "peak_rss_increase_bytes_per_particle": (rss_after - rss_before) / len(gas),
        "peak_rss_bytes_per_particle": rss_after / len(gas),
        "mean_neighbours": float(gas.neighbour_count.mean()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=64, help="particles per dimension (default 64)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", default="1,2")
    parser.add_argument("--leaf-size", type=int, default=None, help="tree leaf size (default: the solver's)")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.n, args.worker, args.repeats, args.leaf_size)))
        return
    rows = []
    for scheme in ("ssph", "disph"):
        for threads in args.threads.split(","):
            env = dict(os.environ, NUMBA_NUM_THREADS=threads)
            command = [sys.executable, __file__, "--worker", scheme, "--n", str(args.n), "--repeats", str(args.repeats)]
            if args.leaf_size is not None:
                command += ["--leaf-size", str(args.leaf_size)]
            out = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    print("| scheme | threads | N | leaf size | median step [s] | particle-updates/s | peak RSS growth [B/particle] | "
          "peak RSS total [B/particle] | mean neighbours |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['scheme']} | {r['threads']} | {r['particles']} | {r['leaf_size']} | {r['median_s']:.3f} | "
              f"{r['updates_per_s']:.3g} | "
              f"{r['peak_rss_increase_bytes_per_particle']:.0f} | {r['peak_rss_bytes_per_particle']:.0f} | "
              f"{r['mean_neighbours']:.1f} |")


if __name__ == "__main__":
    main()
