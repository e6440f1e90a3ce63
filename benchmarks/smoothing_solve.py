"""Benchmark: the first smoothing-length solve from no guess against one density pass.

    NUMBA_NUM_THREADS=1 python3 benchmarks/smoothing_solve.py [--repeats 3] [--guess-factor 1] [--json FILE]
    NUMBA_CACHE_DIR=$(mktemp -d) NUMBA_NUM_THREADS=1 python3 benchmarks/smoothing_solve.py --compile

The Sod ICs of ``benchmarks/end_to_end.py`` (73,728 particles, 3D periodic, DISPH, the default
neighbour settings: 128 +- 8, leaf size 64) without H.  The gas is put in tree order as
:class:`disph.hydro.engine.HydroSolver` does, the first guess comes from the tree
(:func:`disph.neighbours.smoothing_length_from_tree`, times ``--guess-factor`` for a bad guess)
and the solver runs from it.  Then one
density loop runs on the converged H, all particles active.  Each figure is the best of
``--repeats`` calls, in CPU seconds of this process (``time.process_time``) and wall seconds;
the solve is also split into its parts (leaf interaction lists, the solver's passes).

``--compile``: the CPU seconds of the first solve of 6,000 random particles in a periodic box
after the tree's own kernels (lists, ``leaf_hmax``, ``leaves_with``) are compiled, i.e. the
compile of the solver's kernels when the numba cache is empty (point ``NUMBA_CACHE_DIR`` at a
fresh folder), and of a second solve with a few particles pending (the few-leaves path).
"""

from __future__ import annotations

import argparse
import json
import time


def _best(fn, repeats: int) -> tuple[float, float]:
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return min(cpu), min(wall)


def compile_cost() -> dict:
    import numpy as np

    from disph.neighbours import NeighbourSettings, smoothing_length_from_tree, solve_smoothing_lengths
    from disph.tree import build_octree, interaction_lists, leaf_hmax, leaves_with

    x = np.random.default_rng(1).random((6000, 3))
    tree = build_octree(x, 3, True, 1.0, leaf_size=64)
    guess = np.zeros(len(x))
    smoothing_length_from_tree(tree, 128.0, guess)
    search = leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, guess)
    for mask in (np.ones(tree.leaves.size, dtype=bool), np.arange(tree.leaves.size) < 2):
        interaction_lists(tree, search, symmetric=False, leaf_mask=mask)
    leaves_with(tree.order, tree.leaves, tree.node_start, tree.node_count, np.ones(len(x), dtype=bool))
    few = np.zeros(len(x), dtype=bool)
    few[:3] = True
    result = {}
    for name, active in (("first_solve_cpu_s", None), ("few_pending_solve_cpu_s", few)):
        start = time.process_time()
        solve_smoothing_lengths(tree, x, guess.copy(), NeighbourSettings(), active)
        result[name] = time.process_time() - start
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--guess-factor", type=float, default=1.0, help="scale the tree's first guess by this")
    parser.add_argument("--json", default=None, help="write the figures to this file")
    parser.add_argument("--compile", action="store_true", help="measure the solver's compile instead")
    args = parser.parse_args()
    if args.compile:
        print(json.dumps(compile_cost(), indent=1))
        return

    import numpy as np

    from disph import neighbours
    from disph.hydro.engine import HydroConfig, HydroSolver
    from disph.ics.problems import sod_tube_3d
    from disph.tree import interaction_lists

    problem = sod_tube_3d(64, cross_section_cells=16)
    gas = problem.gas
    config = HydroConfig(scheme="disph", dim=3, gamma=problem.gamma, periodic=True, box_size=problem.box_size)
    solver = HydroSolver(config)
    solver.declare_fields(gas)
    tree, _ = solver._tree_for(gas, None)  # reorders the gas along the tree, as compute() does
    guess = np.zeros(len(gas))
    neighbours.smoothing_length_from_tree(tree, config.neighbours.target, guess)
    guess *= args.guess_factor
    h = gas.smoothing_length

    list_time = [0.0]

    def timed_lists(*a, **k):
        start = time.process_time()
        try:
            return interaction_lists(*a, **k)
        finally:
            list_time[0] += time.process_time() - start

    neighbours.interaction_lists = timed_lists
    passes = [0]

    def solve():
        h[:] = guess
        list_time[0] = 0.0
        _counts, passes[0] = neighbours.solve_smoothing_lengths(tree, gas.positions, h, config.neighbours,
                                                                return_passes=True)

    solve()  # compile or load the cache
    solve_cpu, solve_wall = _best(solve, args.repeats)
    lists_cpu = list_time[0]
    active = np.ones(len(gas), dtype=np.bool_)
    offsets, nodes = solver._lists(tree, h, active)

    def density():
        solver._run_density(tree, offsets, nodes, gas, active)

    density()
    density_cpu, density_wall = _best(density, args.repeats)
    counts = gas.neighbour_count
    result = {
        "particles": len(gas),
        "solve_cpu_s": solve_cpu,
        "solve_wall_s": solve_wall,
        "solve_lists_cpu_s (last call)": lists_cpu,
        "solver_passes": passes[0],
        "density_cpu_s": density_cpu,
        "density_wall_s": density_wall,
        "ratio_cpu": solve_cpu / density_cpu,
        "neighbours_min_max": [int(counts.min()), int(counts.max())],
        "h_checksum": float(np.sum(h[np.argsort(gas.ids)] * np.arange(1, len(gas) + 1))),
    }
    print(json.dumps(result, indent=1))
    if args.json:
        h_by_id = h[np.argsort(gas.ids)]
        np.save(args.json.replace(".json", "_h.npy"), h_by_id)
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
