"""Results do not depend on the numba cache state: a run in a process that compiles every
kernel afresh and a run in a process that loads them from that cache agree bitwise
(gravity walk, hydro loops, integrator; a tiny Evrard collapse with block steps).

The probe gives the particles their supports (the kernel reach of ~128 neighbours at the
initial density rho = 1/(2 pi r)) and accepts any neighbour count from 1 to 255, so the
smoothing-length solver never runs: it is the costliest kernel to compile (35 s CPU of the
fresh process's 96 s, measured) and adds nothing to what this test shows.  The supports
still follow the density between evaluations (the predictor), and the probe counts 50-131
neighbours (measured)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

PROBE = r"""
import hashlib
import numpy as np
from disph.gravity.solver import TreeGravity
from disph.hydro.engine import HydroConfig
from disph.ics.problems import evrard_collapse
from disph.neighbours import NeighbourSettings
from disph.simulation import Simulation, TimeSettings

problem = evrard_collapse(10)
gas = problem.gas
radius = np.linalg.norm(gas.positions, axis=1)
gas.smoothing_length[:] = (3.0 * 128.0 * gas.masses * radius / 2.0) ** (1.0 / 3.0)  # 4 pi H^3 rho / 3 = 128 m
neighbours = NeighbourSettings(target=128.0, tolerance=127.0)
sim = Simulation(gas, HydroConfig(scheme="disph", neighbours=neighbours), gravity=TreeGravity(G=1.0),
                 timestep=TimeSettings(individual=True))
sim.run(3.0, max_steps=25)
digest = hashlib.sha256()
for a in (sim.gas.positions, sim.gas.velocities, sim.gas.internal_energy, sim.gas.potential,
          sim.gas.acceleration_gravity, sim.gas.acceleration_hydro, sim.gas.smoothing_length):
    digest.update(np.ascontiguousarray(a).tobytes())
print("STATE", sim.step_count, repr(sim.history[-1].total_energy), digest.hexdigest())
"""


@pytest.mark.slow
def test_fresh_compile_and_cached_kernels_give_identical_results(tmp_path):
    src = Path(__file__).resolve().parents[1] / "src"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba_cache"), NUMBA_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([str(src), os.environ.get("PYTHONPATH", "")]))

    def state():
        out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True)
        return [line for line in out.stdout.splitlines() if line.startswith("STATE")][-1]

    fresh = state()  # compiles into the empty cache folder
    assert any((tmp_path / "numba_cache").rglob("*.nbc")), "the first process wrote no cache"
    cached = state()  # loads every kernel from it
    assert fresh == cached
