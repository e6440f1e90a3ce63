"""The Santa Barbara cluster, 2 x 16^3 DISPH + FAST, on two ranks against one process.

With the one-process gravity on every rank, the first steps are bitwise those of one process
(everything but the gravity tree is checked exactly).  With the run's own gravity across ranks
(other trees: each rank's octree of its own particles) the runs are not bitwise: they are
compared to z = 0 with the one-process run within the one-process run's own scatter under a
change of the tree's opening decisions and summation order (theta 0.5 -> 0.49 / 0.51, gravity
leaf size 8 -> 10; ``benchmarks/santa_barbara_ranks.py``, BENCHMARKS.md).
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
BITWISE_STEPS = 100

# Nine one-process runs to z = 0 (outputs at z = 3, 1, 0) that differ only in the gravity tree's
# approximation: theta (0.45, 0.49, 0.5, 0.51, 0.55), its leaf size (8, 10), the ICs rotated by 30
# or 70 degrees (the same physics, other cells), or in the neighbour tolerance (8, 7.5) (BENCHMARKS.md).
# About the seed's centre, the lowest-energy particle, they span R200 2,552.9-2,587.5 kpc, M200
# 9.649e14-9.867e14 Msun, f_gas 0.0839-0.0894: that one particle sits in either core of the
# merging cluster (it lies 85-660 kpc from the shrinking-sphere centre in these runs), so the
# cluster is compared about the shrinking-sphere centre, a mean over many particles
# (cluster_summary(..., centre="shrinking-sphere")), about which the nine span R200
# 2,566.0-2,617.7 kpc, M200 9.702e14-9.840e14 Msun, f_gas 0.0886-0.0903, dE/E 0.41383-0.41549,
# |P| / sum m|v| 0.04110-0.04116.  Largest relative differences among them:
SCATTER = {"r200": 0.0202, "m200": 0.0142, "gas_fraction": 0.0186}
ENERGY_SCATTER = 1.7e-3  # absolute, in dE/E
# Two ranks (measured, theta = 0.5): -0.24 %, +0.36 %, -0.87 % from the theta = 0.5 one-process run
# about the shrinking-sphere centre; about the lowest-energy particle -1.9 %, -5.4 %, -4.6 % (its
# particle in the other core).  Five more runs across ranks (two ranks with theta 0.49 / 0.51 or the
# ICs rotated, three ranks) lie within -0.5 %..+1.3 % (R200), +0.5 %..+1.3 % (M200), -2.6 %..+0.1 %
# (f_gas) about the shrinking-sphere centre.
# Tolerance: twice the one-process scatter; momentum drift within 1 % of one process's.


def _momentum_ratio(gas, dm):
    """|total momentum| / sum m |v|: what the tree forces (not pairwise antisymmetric) let drift."""
    momentum = sum((s["masses"][:, None] * s["velocities"]).sum(axis=0) for s in (gas, dm))
    return float(np.linalg.norm(momentum) / sum((s["masses"] * np.linalg.norm(s["velocities"], axis=1)).sum()
                                                for s in (gas, dm)))


def _one_process(out, max_steps=None, keep_tree=True):
    config = SantaBarbaraConfig(grid_size=16, scheme="disph", output=str(out),
                                output_redshifts=[*CHECK_REDSHIFTS, 0.0])
    ics, config = initial_conditions_for(config)
    sim = simulation_from_ics(ics, config)
    sim.solver.keep_tree = keep_tree  # False: a new hydro tree every step, as on the ranks
    run(santa_barbara_plan(config), sim, progress=False, max_steps=max_steps)
    return sim, gather_by_id(sim.gas, GAS_FIELDS), gather_by_id(sim.dm, SPECIES_FIELDS)


def _ranks_and_one_process(tmp_path, *options, max_steps=None, keep_tree=True):
    """The two-rank run (``mpirun``, meanwhile the one-process run here): (its result file, the
    one-process simulation and its particles by ID)."""
    out = tmp_path / "sb_r2.npz"
    command = [_mpirun(), "-n", "2", sys.executable, "-m", "disph.cosmological_ranks", "--grid-size", "16",
               "--z-end", "0", "--check-redshifts", *(str(z) for z in CHECK_REDSHIFTS), "--out", str(out),
               *options, *(["--max-steps", str(max_steps)] if max_steps is not None else [])]
    log = tmp_path / "ranks.log"
    with log.open("w") as sink:
        ranks = subprocess.Popen(command, env=_environment(), stdout=sink, stderr=subprocess.STDOUT)
        try:
            one = _one_process(tmp_path / "one", max_steps, keep_tree)
            ranks.wait(timeout=1800)
        finally:
            ranks.kill()
    assert ranks.returncode == 0, log.read_text()
    return np.load(out), one


def test_with_one_process_gravity_two_ranks_are_the_one_process_run_bitwise(tmp_path):
    # Everything but the gravity tree is the one process's: the smoothing-length guess and
    # solve, the ghosts, FAST's gravity offsets, the limiter across the domain edge, the step
    # criteria, the softening schedule, the bins.  With the gravity of one process on every
    # rank (--gravity gathered) and a new hydro tree every step in both, the first 100 steps
    # are the same bit for bit (measured with the earlier segments of Delta ln t = 0.04: 300
    # steps, z = 63 -> 7.6; later round-off appears in a few densities, as the engine's open-box
    # tree frame, the bounding cube of a rank's particles and ghosts, sums some neighbours in
    # another order).
    r, (sim, gas, dm) = _ranks_and_one_process(tmp_path, "--gravity", "gathered", max_steps=BITWISE_STEPS,
                                               keep_tree=False)
    assert int(r["steps"]) == sim.step_count == BITWISE_STEPS and float(r["time"]) == sim.time
    for prefix, fields, one in (("gas", GAS_FIELDS, gas), ("dm", SPECIES_FIELDS, dm)):
        for name in fields:
            assert np.array_equal(r[f"{prefix}_{name}"], one[name]), (prefix, name)
    # energies are summed over ranks in another order
    np.testing.assert_allclose(r["energy"], [h.total_energy for h in sim.history], rtol=1e-12)


@pytest.fixture(scope="module")
def to_z0(tmp_path_factory):
    """The two-rank run to z = 0 (its result, and its two species by ID) and the one-process run."""
    r, (sim, gas, dm) = _ranks_and_one_process(tmp_path_factory.mktemp("sb_ranks"))
    two = ({k: r[f"gas_{k}"] for k in GAS_FIELDS}, {k: r[f"dm_{k}"] for k in SPECIES_FIELDS})
    return r, two, sim, gas, dm


def test_two_ranks_to_z0_keep_every_particle_and_conserve_as_one_process(to_z0):
    r, two, sim, gas, dm = to_z0
    # never lost, never duplicated: checked across ranks at z = 3, 1 and 0, and the final sets
    # are exactly the one-process sets
    assert int(r["id_checks"]) == len(CHECK_REDSHIFTS) + 1
    assert np.array_equal(two[0]["ids"], gas["ids"]) and np.array_equal(two[1]["ids"], dm["ids"])
    # both ranks held particles, balanced their cost and imported the other's mass for gravity
    assert int(r["ranks"]) == 2 and np.all(r["local_counts"] > 0) and int(r["rebalances"]) >= 1
    assert np.all(r["gravity_received"].sum(axis=1) > 0)
    assert abs(float(r["time"]) - sim.time) <= 1e-12 * sim.time
    # conservation as in one process: the energy history's end-to-start change (the softening
    # schedule moves it by 41 %) and the momentum the tree forces let drift
    energy = np.array([h.total_energy for h in sim.history])
    one_change = (energy[-1] - energy[0]) / abs(energy[0])
    two_change = (r["energy"][-1] - r["energy"][0]) / abs(r["energy"][0])
    assert abs(two_change - one_change) <= 2.0 * ENERGY_SCATTER
    assert abs(_momentum_ratio(*two) / _momentum_ratio(gas, dm) - 1.0) <= 0.01


def test_two_ranks_reproduce_the_one_process_cluster(to_z0):
    _r, two, _sim, gas, dm = to_z0
    one_cluster = cluster_summary(gas, dm, 0.0, centre="shrinking-sphere")
    two_cluster = cluster_summary(*two, 0.0, centre="shrinking-sphere")
    for name, scatter in SCATTER.items():
        assert abs(two_cluster[name] / one_cluster[name] - 1.0) <= 2.0 * scatter, (name, one_cluster, two_cluster)
