"""Benchmark of whole runs: wall time, steps, updates/s, peak memory, accuracy, per-phase times.

    python3 benchmarks/end_to_end.py [--runs sod,sod_noh,evrard,sb32_ssph,sb32_disph] [--threads 2]
                                     [--src DIR[,DIR2...]] [--repeats 1] [--fast] [--max-steps N]
                                     [--json FILE]

Each run goes in its own process (``PYTHONPATH`` = the ``--src`` tree, so two source
trees can be measured one after another on the same machine; runs are interleaved
tree by tree).  Runs:

* ``sod`` / ``sod_noh``: 3D periodic Sod tube in [0, 2) x [0, 0.5)^2, left lattice
  spacing 1/64 (rho = 1, P = 1), right 2/64 (rho = 0.125, P = 0.1), equal masses,
  gamma = 5/3, DISPH, ``courant = 0.2``, block steps, to t = 0.2 (N = 73,728);
  ``sod`` starts with H set from the lattice number density for 128 neighbours,
  ``sod_noh`` with no H.  ``sod_ssph``: the first with SSPH.  Accuracy: L1 errors of
  rho, v_x, P against the exact solution in |x - 1| < 0.5.
* ``evrard``: the example ``examples/Gravity/EvrardCollapse_3D`` (20,672 particles, DISPH,
  to t = 3, 31 snapshots); accuracy: relative energy error.
* ``sb32_ssph`` / ``sb32_disph``: Santa Barbara 2 x 32^3 to z = 0 (default outputs; ``sbN_...``
  for 2 x N^3, e.g. ``sb16_disph``, the main job);
  accuracy: R200, M200, f_gas at z = 0 (each tree's default settings: FAST is on by default
  in trees that have it there).  ``--fast`` switches FAST (theory.md §7.5) on in every run.

Phases are the exclusive wall time inside named functions, wrapped at run time (no
timers in the code itself): tree (hydro octree build or refresh + reorder), lists (leaf interaction
lists), smoothing (smoothing-length solver), density, force, predict (inactive
particles' state), gravity build, gravity walk, limiter (the time-step limiter's neighbour
passes), step (the per-step passes: drifts, active sets, kicks, bins, alpha, energies), io
(snapshots, checkpoints), python = the rest.  Functions missing in a tree are skipped, so
older trees count some per-step work (their inline NumPy passes) as python.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNS = ("sod", "sod_noh", "sod_ssph", "evrard", "sb32_ssph", "sb32_disph", "sbN_ssph", "sbN_disph")


# -- phase timers (installed in the worker) ----------------------------------------------------------------------
class PhaseClock:
    """Exclusive wall time per phase: a wrapped call inside another is not counted twice."""

    def __init__(self):
        self.totals: dict[str, float] = {}
        self.stack: list[list[float]] = []

    def wrap(self, phase, fn):
        clock = self

        def timed(*args, **kwargs):
            clock.stack.append([0.0])
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                children = clock.stack.pop()[0]
                clock.totals[phase] = clock.totals.get(phase, 0.0) + elapsed - children
                if clock.stack:
                    clock.stack[-1][0] += elapsed

        timed.__wrapped__ = fn
        return timed


# (module, attribute, phase); attributes missing in a source tree are skipped
_PATCHES = [
    ("disph.hydro.engine", "build_octree", "tree"),
    ("disph.hydro.engine", "refresh_octree", "tree"),
    ("disph.particles", "ParticleSet.reorder", "tree"),
    ("disph.hydro.engine", "interaction_lists", "lists"),
    ("disph.hydro.engine", "HydroSolver._lists", "lists"),
    ("disph.hydro.engine", "solve_smoothing_lengths", "smoothing"),
    ("disph.hydro.engine", "HydroSolver._converged", "smoothing"),
    ("disph.hydro.engine", "HydroSolver._run_density", "density"),
    ("disph.hydro.engine", "_predict_inactive", "predict"),
    ("disph.gravity.solver", "build_gravity_tree", "gravity build"),
    ("disph.gravity.solver", "GravityTree.update", "gravity build"),
    ("disph.gravity.solver", "tree_accelerations", "gravity walk"),
    ("disph.hydro.engine", "HydroSolver.limited_bins", "limiter"),
    ("disph.hydro.engine", "HydroSolver.wake_candidates", "limiter"),
    # the per-step passes: this tree's names first, then those of older trees
    ("disph.simulation", "next_sync", "step"),
    ("disph.simulation", "select_active", "step"),
    ("disph.simulation", "shift_by_gravity_offset", "step"),
    ("disph.simulation", "Simulation._drift_to", "step"),
    ("disph.simulation", "Simulation._close_steps", "step"),
    ("disph.simulation", "Simulation._open_steps", "step"),
    ("disph.simulation", "drift", "step"),
    ("disph.simulation", "finish_step", "step"),
    ("disph.simulation", "start_step", "step"),
    ("disph.simulation", "gravity_kick", "step"),
    ("disph.simulation", "update_alpha", "step"),
    ("disph.simulation", "Simulation._fast_velocity_offset", "step"),
    ("disph.simulation", "Simulation._choose_bins", "step"),
    ("disph.simulation", "Simulation._record", "step"),
    ("disph.runner", "write_snapshot", "io"),
    ("disph.cosmological_run", "write_snapshot", "io"),
    ("disph.driver", "save_checkpoint", "io"),
]


def install_timers(clock: PhaseClock) -> None:
    import importlib

    for module_name, attribute, phase in _PATCHES:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError:  # a tree of another age: nothing there to time
            continue
        owner, name = module, attribute
        if "." in attribute:
            cls, name = attribute.split(".")
            owner = getattr(module, cls, None)
        if owner is None or not hasattr(owner, name):
            continue
        setattr(owner, name, clock.wrap(phase, getattr(owner, name)))
    # the pair loops are closures made per configuration: wrap what _loops hands out
    engine = importlib.import_module("disph.hydro.engine")
    make = engine._loops

    def timed_loops(*args):
        loops = make(*args)  # (density, force) or (density, force, predict): trees of different ages
        wrapped = (clock.wrap("density", loops[0]), clock.wrap("force", loops[1]))
        return wrapped + tuple(clock.wrap("predict", loop) for loop in loops[2:])

    engine._loops = timed_loops


# -- the runs --------------------------------------------------------------------------------------------------------
def _sod(scheme: str, with_h: bool, fast: bool, max_steps: int | None) -> dict:
    import numpy as np

    from disph.exact.riemann import sample_riemann
    from disph.hydro.engine import HydroConfig
    from disph.ics.problems import sod_tube_3d
    from disph.kernels import VOLUME_UNIT_SPHERE
    from disph.simulation import Simulation, TimeSettings

    # left spacing 1/64 in [0, 1) x [0, 0.5)^2, right 2/64: 64 x 32 x 32 + 32 x 16 x 16 particles
    problem = sod_tube_3d(64, cross_section_cells=16)
    gas = problem.gas
    assert len(gas) == 73_728 and problem.box_size == (2.0, 0.5, 0.5)
    if with_h:
        # H of 128 neighbours at the lattice number density of each side
        n = np.where(gas.positions[:, 0] < 1.0, 64.0**3, 32.0**3)
        gas.smoothing_length[:] = (128.0 / (VOLUME_UNIT_SPHERE[2] * n)) ** (1.0 / 3.0)
    else:
        gas.smoothing_length[:] = 0.0
    config = HydroConfig(scheme=scheme, dim=3, gamma=problem.gamma, periodic=True, box_size=problem.box_size)
    _capture_simulations(fast, max_steps)
    sim = Simulation(gas, config, timestep=TimeSettings(courant=0.2, individual=True))
    start = time.perf_counter()
    finished = sim.run(problem.t_end)
    wall = time.perf_counter() - start
    if finished is False:
        return _summary(sim, wall, {})
    x = sim.gas.positions[:, 0]
    window = np.abs(x - 1.0) < 0.5
    extra = problem.extra
    rho, v, p, _u = sample_riemann(x[window], problem.t_end, 1.0, (extra["rho_left"], 0.0, extra["p_left"]),
                                   (extra["rho_right"], 0.0, extra["p_right"]), problem.gamma)
    accuracy = {"L1_rho": float(np.mean(np.abs(sim.gas.density[window] - rho))),
                "L1_v": float(np.mean(np.abs(sim.gas.velocities[window, 0] - v))),
                "L1_p": float(np.mean(np.abs(sim.gas.pressure[window] - p)))}
    return _summary(sim, wall, accuracy)


def _summary(sim, wall: float, accuracy: dict) -> dict:
    e0, e1 = sim.history[0].total_energy, sim.history[-1].total_energy
    updates = sum(r.active_gas + r.active_dm for r in sim.history[1:])
    particles = len(sim.gas) + (len(sim.dm) if sim.dm else 0)
    everyone = sum(r.active_gas + r.active_dm == particles for r in sim.history[1:])
    return {"wall_s": wall, "steps": sim.step_count, "steps_everyone_active": everyone, "particles": particles,
            "updates": updates, "updates_per_s": updates / wall, "energy_error": abs(e1 - e0) / abs(e0), **accuracy}


def _capture_simulations(fast: bool, max_steps: int | None) -> list:
    """Keep a handle on every Simulation the run makes (``--fast``: switch FAST on in each;
    ``--max-steps``: stop each after that many steps)."""
    from disph import simulation

    made = []
    original_init, original_run = simulation.Simulation.__post_init__, simulation.Simulation.run

    def recording(self):
        original_init(self)
        if fast:
            self.timestep.fast = True
        made.append(self)

    def limited(self, *args, **kwargs):
        if max_steps is not None:
            kwargs["max_steps"] = max_steps
        return original_run(self, *args, **kwargs)

    simulation.Simulation.__post_init__ = recording
    simulation.Simulation.run = limited
    return made


def _evrard(workdir: Path, fast: bool, max_steps: int | None) -> dict:
    from disph import runner
    from disph.config import load_parameters

    params = load_parameters(ROOT / "examples" / "Gravity" / "EvrardCollapse_3D" / "params.toml")
    params.output.directory = str(workdir / "evrard")
    made = _capture_simulations(fast, max_steps)
    start = time.perf_counter()
    runner.run_problem(params, progress=False)
    wall = time.perf_counter() - start
    return _summary(made[-1], wall, {})


def _santa_barbara(workdir: Path, grid_size: int, scheme: str, fast: bool, max_steps: int | None) -> dict:
    import numpy as np

    from disph.analysis import find_cluster, load_snapshot
    from disph.cosmological_run import SantaBarbaraConfig, run_santa_barbara

    made = _capture_simulations(fast, max_steps)
    out = workdir / f"sb{grid_size}_{scheme}"
    start = time.perf_counter()
    run_santa_barbara(SantaBarbaraConfig(grid_size=grid_size, scheme=scheme, output=str(out)), progress=False)
    wall = time.perf_counter() - start
    if max_steps is not None and made[-1].step_count >= max_steps:
        return _summary(made[-1], wall, {})  # stopped early: no cluster yet
    last = max(out.glob("snapshot_*.hdf5"))
    cluster = find_cluster(load_snapshot(last))
    accuracy = {"R200_kpc": float(cluster.r200), "M200_Msun": float(cluster.m200),
                "f_gas": float(cluster.gas_fraction), "z_last": float(load_snapshot(last).redshift)}
    assert np.isfinite(cluster.r200)
    return _summary(made[-1], wall, accuracy)


def warm_up() -> None:
    """Compile (or load from the numba cache) every kernel the runs use, on tiny problems, with
    FAST off and on."""
    from disph.cosmological_run import SantaBarbaraConfig, build_simulation
    from disph.gravity.solver import TreeGravity
    from disph.hydro.engine import HydroConfig
    from disph.ics.problems import evrard_collapse, sod_tube_3d
    from disph.simulation import Simulation, TimeSettings

    for scheme in ("ssph", "disph"):
        problem = sod_tube_3d(16)
        config = HydroConfig(scheme=scheme, dim=3, gamma=problem.gamma, periodic=True, box_size=problem.box_size)
        Simulation(problem.gas, config, timestep=TimeSettings(courant=0.2, individual=True)).run(0.2, max_steps=5)
        for fast in (False, True):
            problem = evrard_collapse(12)
            Simulation(problem.gas, HydroConfig(scheme=scheme), gravity=TreeGravity(G=1.0),
                       timestep=TimeSettings(individual=True, fast=fast)).run(1.0, max_steps=5)
            sim = build_simulation(SantaBarbaraConfig(grid_size=16, scheme=scheme))
            sim.timestep.fast = fast
            sim.run(sim.time * 1.5, max_steps=5)


def worker(run: str, fast: bool, max_steps: int | None) -> dict:
    import resource

    clock = PhaseClock()
    install_timers(clock)
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        if run.startswith("sod"):
            result = _sod("ssph" if run == "sod_ssph" else "disph", run != "sod_noh", fast, max_steps)
        elif run == "evrard":
            result = _evrard(workdir, fast, max_steps)
        elif re.fullmatch(r"sb\d+_(ssph|disph)", run):
            grid, scheme = run[2:].split("_")
            result = _santa_barbara(workdir, int(grid), scheme, fast, max_steps)
        else:
            raise SystemExit(f"unknown run {run!r}; choose from {RUNS}")
    phases = dict(sorted(clock.totals.items()))
    phases["python"] = result["wall_s"] - sum(phases.values())
    usage = resource.getrusage(resource.RUSAGE_SELF)  # CPU time: the firmer figure on a shared machine
    import disph

    return {"run": run + ("_fast" if fast else ""), "src": str(Path(disph.__file__).resolve().parents[1]),
            "threads": int(os.environ.get("NUMBA_NUM_THREADS", "0")), **result,
            "cpu_s": usage.ru_utime + usage.ru_stime, "peak_rss_MB": usage.ru_maxrss / 1024.0, "phases_s": phases}


def _load() -> str:
    return os.getloadavg().__repr__()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", default="sod,sod_noh,evrard,sb32_ssph,sb32_disph")
    parser.add_argument("--src", default=str(ROOT / "src"), help="comma-separated source trees (PYTHONPATH)")
    parser.add_argument("--threads", default="2")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--fast", action="store_true", help="switch FAST on (gravity runs)")
    parser.add_argument("--max-steps", type=int, help="stop every run after this many steps (no accuracy then)")
    parser.add_argument("--json", help="append one JSON line per run to this file")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker == "warmup":
        warm_up()
        return
    if args.worker:
        print("RESULT " + json.dumps(worker(args.worker, args.fast, args.max_steps)))
        return
    for src in args.src.split(","):
        env = dict(os.environ, NUMBA_NUM_THREADS=args.threads, PYTHONPATH=src)
        subprocess.run([sys.executable, __file__, "--worker", "warmup"], env=env, check=True)
    rows = []
    for run in args.runs.split(","):
        for _ in range(args.repeats):
            for src in args.src.split(","):  # interleaved: tree after tree, same run
                env = dict(os.environ, NUMBA_NUM_THREADS=args.threads, PYTHONPATH=src)
                command = [sys.executable, __file__, "--worker", run] + (["--fast"] if args.fast else []) \
                    + ([f"--max-steps={args.max_steps}"] if args.max_steps is not None else [])
                load_before = _load()
                out = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
                if out.returncode != 0:
                    print(out.stderr, file=sys.stderr)
                    raise SystemExit(f"run {run} with {src} failed")
                row = json.loads([line for line in out.stdout.splitlines() if line.startswith("RESULT ")][-1][7:])
                row["load_before"], row["load_after"] = load_before, _load()
                row["date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
                rows.append(row)
                print(json.dumps(row), flush=True)
                if args.json:
                    with open(args.json, "a") as f:
                        f.write(json.dumps(row) + "\n")
    print_table(rows)


def print_table(rows: list[dict]) -> None:
    phases = ["tree", "lists", "smoothing", "density", "force", "predict", "gravity build", "gravity walk", "limiter",
              "step", "io", "python"]
    print("| run | src | wall [s] | steps | updates/s | peak RSS [MB] | accuracy | "
          + " | ".join(phases) + " | load (1/5/15 min) |")
    print("|" + "---|" * (8 + len(phases)))
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["run"], r["src"]), []).append(r)
    for (run, src), rs in groups.items():
        wall = statistics.median(r["wall_s"] for r in rs)
        r = min(rs, key=lambda x: abs(x["wall_s"] - wall))
        acc = ", ".join(f"{k} {r[k]:.4g}" for k in ("L1_rho", "L1_v", "L1_p", "energy_error", "R200_kpc", "M200_Msun",
                                                     "f_gas") if k in r)
        ph = " | ".join(f"{r['phases_s'].get(p, 0.0):.1f}" for p in phases)
        print(f"| {run} | {src} | {wall:.1f} | {r['steps']} | {r['updates_per_s']:.3g} | {r['peak_rss_MB']:.0f} | "
              f"{acc} | {ph} | {r['load_before']} |")


if __name__ == "__main__":
    main()
