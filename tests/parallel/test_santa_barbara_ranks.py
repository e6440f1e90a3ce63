"""The Santa Barbara cluster, 2 x 16^3 DISPH + FAST to z = 0, on two ranks against one process.

Gravity across ranks sums other trees (each rank's octree of its own particles), so the runs
are not bitwise: they are compared to the one-process run within the one-process run's own
scatter under a change of the tree's opening decisions and summation order (theta 0.5 ->
0.49 / 0.51, gravity leaf size 8 -> 10; ``benchmarks/santa_barbara_ranks.py``, BENCHMARKS.md).
"""

import subprocess
import sys

import numpy as np
import pytest

from disph.cosmological_ranks import GAS_FIELDS, SPECIES_FIELDS, cluster_summary, gather_by_id
from disph.cosmological_run import SantaBarbaraConfig, initial_conditions_for, santa_barbara_plan, simulation_from_ics
from disph.driver import run

from .ranks import environment as _environment
from .ranks import mpirun as _mpirun

pytestmark = pytest.mark.slow  # two runs of a minute or more each (CI runs the slow tests too)

CHECK_REDSHIFTS = (3.0, 1.0)  # besides z = 0: the ranks check the IDs at each of these outputs

# Eight one-process runs to z = 0 that differ only in theta (0.45, 0.49, 0.5, 0.51, 0.55), the
# gravity leaf size (8, 10), the neighbour tolerance (8, 7.5) or the output redshifts (sync
# points) span (BENCHMARKS.md): R200 2,549.0-2,572.7 kpc, M200 9.578e14-9.787e14 Msun, f_gas
# 0.0853-0.0879, dE/E 0.42200-0.42380, |P| / sum m|v| 0.04107-0.04111.  Largest relative
# differences among them:
SCATTER = {"r200": 0.0093, "m200": 0.0218, "gas_fraction": 0.0307}
ENERGY_SCATTER = 1.8e-3  # absolute, in dE/E
# Two ranks (measured): R200 2,535.6 kpc, M200 9.334e14, f_gas 0.0837, dE/E 0.42233, |P| / sum m|v|
# 0.04116: -1.0 %, -3.9 %, -3.1 % from this one-process run, below all eight (see BENCHMARKS.md).
# Tolerance: twice the one-process scatter; momentum drift within 1 % of one process's.


def _momentum_ratio(gas, dm):
    """|total momentum| / sum m |v|: what the tree forces (not pairwise antisymmetric) let drift."""
    momentum = sum((s["masses"][:, None] * s["velocities"]).sum(axis=0) for s in (gas, dm))
    return float(np.linalg.norm(momentum) / sum((s["masses"] * np.linalg.norm(s["velocities"], axis=1)).sum()
                                                for s in (gas, dm)))


def _one_process(out):
    config = SantaBarbaraConfig(grid_size=16, scheme="disph", output=str(out),
                                output_redshifts=[*CHECK_REDSHIFTS, 0.0])
    ics, config = initial_conditions_for(config)
    sim = simulation_from_ics(ics, config)
    run(santa_barbara_plan(config), sim, progress=False)
    return sim, gather_by_id(sim.gas, GAS_FIELDS), gather_by_id(sim.dm, SPECIES_FIELDS)


def test_two_ranks_reproduce_the_one_process_cluster(tmp_path):
    out = tmp_path / "sb_r2.npz"
    command = [_mpirun(), "-n", "2", sys.executable, "-m", "disph.cosmological_ranks", "--grid-size", "16",
               "--z-end", "0", "--check-redshifts", *(str(z) for z in CHECK_REDSHIFTS), "--out", str(out)]
    log = tmp_path / "ranks.log"
    with log.open("w") as sink:
        ranks = subprocess.Popen(command, env=_environment(), stdout=sink, stderr=subprocess.STDOUT)
        try:
            sim, gas, dm = _one_process(tmp_path / "one")  # meanwhile, the one-process run
            ranks.wait(timeout=1800)
        finally:
            ranks.kill()
    assert ranks.returncode == 0, log.read_text()
    r = np.load(out)
    two = ({k: r[f"gas_{k}"] for k in GAS_FIELDS}, {k: r[f"dm_{k}"] for k in SPECIES_FIELDS})
    # never lost, never duplicated: checked across ranks at z = 3, 1 and 0, and the final sets
    # are exactly the one-process sets
    assert int(r["id_checks"]) == len(CHECK_REDSHIFTS) + 1
    assert np.array_equal(two[0]["ids"], gas["ids"]) and np.array_equal(two[1]["ids"], dm["ids"])
    # both ranks held particles, balanced their cost and imported the other's mass for gravity
    assert int(r["ranks"]) == 2 and np.all(r["local_counts"] > 0) and int(r["rebalances"]) >= 1
    assert np.all(r["gravity_received"].sum(axis=1) > 0)
    assert abs(float(r["time"]) - sim.time) <= 1e-12 * sim.time
    one_cluster, two_cluster = cluster_summary(gas, dm, 0.0), cluster_summary(*two, 0.0)
    for name, scatter in SCATTER.items():
        assert abs(two_cluster[name] / one_cluster[name] - 1.0) <= 2.0 * scatter, (name, one_cluster, two_cluster)
    # conservation as in one process: the energy history's end-to-start change (the softening
    # schedule moves it by 42 %) and the momentum the tree forces let drift
    energy = np.array([h.total_energy for h in sim.history])
    one_change = (energy[-1] - energy[0]) / abs(energy[0])
    two_change = (r["energy"][-1] - r["energy"][0]) / abs(r["energy"][0])
    assert abs(two_change - one_change) <= 2.0 * ENERGY_SCATTER
    assert abs(_momentum_ratio(*two) / _momentum_ratio(gas, dm) - 1.0) <= 0.01
