"""Santa Barbara 2 x 16^3 across ranks against one process, and the one-process scatter.

    python3 benchmarks/santa_barbara_ranks.py --redshifts 3 2 1 0.5 0 --variants 0.5:8 0.49:8 0.51:8 0.5:10
    python3 benchmarks/santa_barbara_ranks.py --redshifts 1 --variants --ranks 2

Runs the one-process job (:func:`disph.driver.run`) once per ``theta:leaf_size`` variant (a
perturbation of the tree's opening decisions and summation order only) and, with ``--ranks R``,
the same job to the last redshift with ``mpirun -n R python -m disph.cosmological_ranks``;
prints R200, M200, f_gas, the relative energy error and the total momentum at each redshift,
the steps and wall time taken to it, and the largest relative difference of each quantity
among the one-process variants.  One numba thread per process.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from disph.cosmological_ranks import GAS_FIELDS, SPECIES_FIELDS, cluster_summary, gather_by_id
from disph.cosmological_run import SantaBarbaraConfig, initial_conditions_for, santa_barbara_plan, simulation_from_ics
from disph.driver import run


def _summary(gas: dict, dm: dict, energy: np.ndarray, redshift: float, steps: int, wall: float) -> dict:
    momentum = sum((s["masses"][:, None] * s["velocities"]).sum(axis=0) for s in (gas, dm))
    scale = sum((s["masses"] * np.linalg.norm(s["velocities"], axis=1)).sum() for s in (gas, dm))
    return {**cluster_summary(gas, dm, redshift), "energy_error": float((energy[-1] - energy[0]) / abs(energy[0])),
            "momentum_over_sum_m_v": float(np.linalg.norm(momentum) / scale), "steps": steps, "wall_s": wall}


def one_process(redshifts: list[float], theta: float, leaf_size: int, out: Path) -> dict:
    """{z: summary} of the one-process job with ``theta`` and the gravity tree's ``leaf_size``."""
    config = SantaBarbaraConfig(grid_size=16, scheme="disph", z_end=redshifts[-1], theta=theta, output=str(out),
                                output_redshifts=redshifts)
    ics, config = initial_conditions_for(config)
    sim = simulation_from_ics(ics, config)
    sim.gravity.leaf_size = leaf_size
    sim.gravity.__post_init__()
    start = time.perf_counter()
    results = {}

    def summarise(s, path: Path) -> None:
        z = redshifts[int(path.stem.split("_")[-1])]
        gas, dm = gather_by_id(s.gas, GAS_FIELDS), gather_by_id(s.dm, SPECIES_FIELDS)
        results[z] = _summary(gas, dm, np.array([r.total_energy for r in s.history]), z, s.step_count,
                              time.perf_counter() - start)

    run(dataclasses.replace(santa_barbara_plan(config), write_snapshot=summarise), sim, progress=False)
    return results


def ranks(redshifts: list[float], count: int, out: Path) -> dict:
    """{z_end: summary} of the job on ``count`` ranks, with the one-process runs' outputs (the same
    synchronisation points) and the IDs checked at each."""
    z_end = redshifts[-1]
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    launcher = shutil.which("mpirun") or shutil.which("mpiexec")
    start = time.perf_counter()
    subprocess.run([launcher, "-n", str(count), sys.executable, "-m", "disph.cosmological_ranks", "--z-end",
                    str(z_end), "--check-redshifts", *(str(z) for z in redshifts[:-1]), "--out", str(out)],
                   env=env, check=True)
    wall = time.perf_counter() - start
    r = np.load(out)
    gas = {k: r[f"gas_{k}"] for k in GAS_FIELDS}
    dm = {k: r[f"dm_{k}"] for k in SPECIES_FIELDS}
    return {z_end: _summary(gas, dm, r["energy"], z_end, int(r["steps"]), wall)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--redshifts", type=float, nargs="+", default=[3.0, 2.0, 1.0, 0.5, 0.0])
    parser.add_argument("--variants", nargs="*", default=["0.5:8", "0.49:8", "0.51:8", "0.5:10"])
    parser.add_argument("--ranks", type=int, default=0)
    args = parser.parse_args()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for variant in args.variants:
            theta, leaf = variant.split(":")
            results[f"R=1 theta={theta} leaf={leaf}"] = one_process(args.redshifts, float(theta), int(leaf),
                                                                   Path(tmp) / variant)
            print(json.dumps(results), flush=True)
        if args.ranks:
            results[f"R={args.ranks}"] = ranks(args.redshifts, args.ranks, Path(tmp) / "ranks.npz")
    singles = [v for k, v in results.items() if k.startswith("R=1")]
    spread = {z: {q: max(abs(a[z][q] / b[z][q] - 1) for a in singles for b in singles)
                  for q in ("r200", "m200", "gas_fraction")} for z in (singles[0] if singles else {})}
    print(json.dumps({"results": results, "one_process_spread": spread}, indent=1))


if __name__ == "__main__":
    main()
