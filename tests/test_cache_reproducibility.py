"""Results do not depend on the numba cache state: a run in a process that compiles every
kernel afresh and a run in a process that loads them from that cache agree bitwise
(gravity walk, hydro loops, integrator; a tiny Evrard collapse with block steps).

The probe gives the particles their supports (the kernel reach of ~128 neighbours at the
initial density rho = 1/(2 pi r)) and accepts any neighbour count from 1 to 255, so the
smoothing-length solver never runs: it is the costliest kernel to compile (35 s CPU of the
fresh process's 96 s, measured) and adds nothing to what this test shows.  The supports
still follow the density between evaluations (the predictor), and the probe counts 50-131
neighbours (measured).

A fresh compile and the cache differ where a jitted function allows reassociating fast-math
(measured: with fastmath=True on the walk, this probe's two processes give different bits,
while a gravity-only probe, tree, moments and walk on subsets of a 912-particle sphere for
25 steps, gives the same bits in both; so the whole run stays).  A second test reads the
source: no jitted function of the package is compiled with such a flag."""

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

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

# The direct-summation reference (tests and exact analysis potentials, never the run loop) is
# compiled with fastmath=True: its last bits may depend on the cache state.
REASSOCIATING_ALLOWED = {"disph/gravity/direct.py"}


@pytest.mark.slow
def test_fresh_compile_and_cached_kernels_give_identical_results(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba_cache"), NUMBA_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]))

    def state():
        out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True)
        return [line for line in out.stdout.splitlines() if line.startswith("STATE")][-1]

    fresh = state()  # compiles into the empty cache folder
    assert any((tmp_path / "numba_cache").rglob("*.nbc")), "the first process wrote no cache"
    cached = state()  # loads every kernel from it
    assert fresh == cached


def _reassociating(value: ast.expr) -> bool:
    """Whether a ``fastmath=`` argument allows reassociation (True, or a set naming reassoc/fast);
    a name is looked up by the caller."""
    if isinstance(value, ast.Constant):
        return value.value is True
    if isinstance(value, (ast.Set, ast.List, ast.Tuple)):
        return any(isinstance(e, ast.Constant) and e.value in ("reassoc", "fast") for e in value.elts)
    return True  # anything else (a call, an expression) is not checked: count it as reassociating


def test_no_jitted_function_allows_reassociation():
    checked = 0
    for path in sorted((SRC / "disph").rglob("*.py")):
        name = path.relative_to(SRC).as_posix()
        tree = ast.parse(path.read_text(), filename=name)
        constants = {t.id: node.value for node in ast.walk(tree) if isinstance(node, ast.Assign)
                     for t in node.targets if isinstance(t, ast.Name)}
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call):
                continue
            for keyword in node.keywords:
                if keyword.arg != "fastmath":
                    continue
                value = keyword.value
                if isinstance(value, ast.Name) and value.id in constants:
                    value = constants[value.id]
                checked += 1
                if name not in REASSOCIATING_ALLOWED:
                    assert not _reassociating(value), f"{name}:{node.lineno}: fastmath allows reassociation"
    assert checked >= 7  # the walk's two term helpers and four kernels, and the direct reference, were found
