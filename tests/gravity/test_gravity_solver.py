"""The run-loop adapter: gas and DM in one tree, results written to the active particles only."""

import numpy as np
import pytest

from disph.gravity import TreeGravity, direct_accelerations
from disph.particles import make_dark_matter, make_gas


def make_species(rng, n_gas=3000, n_dm=2000):
    gas = make_gas(rng.normal(size=(n_gas, 3)), np.zeros((n_gas, 3)), 1.0 / n_gas, 1.0, softening=0.01)
    dm = make_dark_matter(rng.normal(size=(n_dm, 3)) * 1.5, np.zeros((n_dm, 3)), 2.0 / n_dm, 0.02)
    return gas, dm


def test_tree_gravity_fills_active_particles_of_both_species():
    rng = np.random.default_rng(6)
    gas, dm = make_species(rng)
    gas_active = rng.random(len(gas)) < 0.3
    dm_active = rng.random(len(dm)) < 0.3
    gas.acceleration_gravity[:] = 7.0  # inactive rows must keep these values
    solver = TreeGravity(G=2.0)
    solver.compute(gas, dm, gas_active, dm_active)
    assert np.all(gas.acceleration_gravity[~gas_active] == 7.0)
    x = np.concatenate([gas.positions, dm.positions])
    m = np.concatenate([gas.masses, dm.masses])
    eps = np.concatenate([gas.softening, dm.softening])
    targets = np.concatenate([np.flatnonzero(gas_active), len(gas) + np.flatnonzero(dm_active)])
    ref, ref_pot = direct_accelerations(x, m, eps, G=2.0, targets=targets)
    got = np.concatenate([gas.acceleration_gravity[gas_active], dm.acceleration_gravity[dm_active]])
    got_pot = np.concatenate([gas.potential[gas_active], dm.potential[dm_active]])
    err = np.linalg.norm(got - ref, axis=1) / np.linalg.norm(ref, axis=1)
    # Same acceptance as the per-particle walk of theory.md §6.2 (median 5e-4, 99 % 3e-3).
    assert np.median(err) < 5e-4 and np.percentile(err, 99) < 3e-3
    assert np.median(np.abs(got_pot / ref_pot - 1.0)) < 5e-5


def test_tree_gravity_without_dm_and_with_zero_softening():
    rng = np.random.default_rng(7)
    gas, _ = make_species(rng, n_gas=500)
    TreeGravity(G=1.0).compute(gas, None)
    assert np.all(np.isfinite(gas.acceleration_gravity)) and np.all(gas.potential < 0)
    gas.softening[12] = 0.0
    with pytest.raises(ValueError, match=r"gas softening\[12\]"):
        TreeGravity(G=1.0).compute(gas, None)
