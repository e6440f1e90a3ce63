"""Results do not depend on the numba cache state.

1. The gravity walk, where the summation order matters (its pair terms go into a work array
   summed in a fixed order; BENCHMARKS.md, "Gravity walk independent of the numba cache
   state"): a process that compiles the tree, moments and walk afresh and a process that loads
   them from that cache agree bitwise.  The probe is a tiny Evrard sphere (912 particles)
   collapsing for 25 kick-drift-kick steps, every other step with a third of the particles
   active, so that the kept tree is refreshed and rebuilt and the walk runs on subsets.  It
   compiles gravity only (14 s CPU, against 55 s for the earlier probe, a whole DISPH run with
   block steps, whose hydro loops made up most of it).
2. What would make a fresh compile and the cache differ is a reassociating fast-math flag
   (``fastmath=True`` or a set with ``"reassoc"`` / ``"fast"``): no jitted function of the
   package, hydro loops, neighbours, tree, integrator or walk, is compiled with one.  Checked on
   the source of every module, so it also covers the loops made by factories.
"""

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
from disph.ics.problems import evrard_collapse

gas = evrard_collapse(12).gas
gravity = TreeGravity(G=1.0)
dt = 0.02
gravity.compute(gas, None)
for step in range(25):
    active = np.arange(len(gas)) if step % 2 == 0 else np.arange(step % 3, len(gas), 3)
    gas.velocities[active] += 0.5 * dt * gas.acceleration_gravity[active]
    gas.positions[:] += dt * gas.velocities
    gravity.compute(gas, None, active)
    gas.velocities[active] += 0.5 * dt * gas.acceleration_gravity[active]
digest = hashlib.sha256()
for a in (gas.positions, gas.velocities, gas.potential, gas.acceleration_gravity):
    digest.update(np.ascontiguousarray(a).tobytes())
print("STATE", len(gas), repr(float(np.abs(gas.positions).max())), digest.hexdigest())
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
    # the sphere collapsed (radius 1 at the start): the steps moved the particles through the tree
    assert float(fresh.split()[2]) < 0.95, fresh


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
    assert checked >= 8  # the walk's helpers and kernels (and the direct reference) were found
