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


def _relative_errors(gas, dm, G=1.0):
    x = np.concatenate([gas.positions, dm.positions])
    m = np.concatenate([gas.masses, dm.masses])
    eps = np.concatenate([gas.softening, dm.softening])
    ref, _ = direct_accelerations(x, m, eps, G=G)
    got = np.concatenate([gas.acceleration_gravity, dm.acceleration_gravity])
    return np.linalg.norm(got - ref, axis=1) / np.linalg.norm(ref, axis=1)


def test_refreshed_tree_after_a_drift_is_as_accurate_as_a_fresh_one():
    """A kept tree whose particles moved by ~ a leaf size keeps the walk's accuracy (its cells are
    judged by cubes that enclose the moved particles), and the tree is refreshed, not rebuilt."""
    rng = np.random.default_rng(11)
    gas, dm = make_species(rng)
    kept = TreeGravity(G=1.0, rebuild_fraction=1.0, max_refreshes=100)
    kept.compute(gas, dm)  # builds
    for s in (gas, dm):
        s.positions += 0.05 * rng.normal(size=s.positions.shape)
    kept.compute(gas, dm)
    assert kept._kept.refreshes == 1
    err_kept = _relative_errors(gas, dm)
    TreeGravity(G=1.0).compute(gas, dm)  # rebuilt from the drifted positions
    err_fresh = _relative_errors(gas, dm)
    assert np.median(err_kept) < 5e-4 and np.percentile(err_kept, 99) < 3e-3
    assert np.percentile(err_kept, 99) < 1.5 * np.percentile(err_fresh, 99)


def test_kept_tree_follows_reordered_particles_by_id():
    """Reordering the gas between calls (as the hydro solver does) gives the same bits as not reordering."""
    rng = np.random.default_rng(12)
    gas, dm = make_species(rng)
    other = gas.copy()
    a = TreeGravity(G=1.0, rebuild_fraction=1.0)
    b = TreeGravity(G=1.0, rebuild_fraction=1.0)
    a.compute(gas, dm)
    b.compute(other, dm)
    permutation = rng.permutation(len(other))
    other.reorder(permutation)
    active = rng.random(len(gas)) < 0.1
    a.compute(gas, dm, active, np.zeros(len(dm), dtype=np.bool_))
    b.compute(other, dm, active[permutation], np.zeros(len(dm), dtype=np.bool_))
    assert a._kept.refreshes == b._kept.refreshes == 1
    mine = active[permutation]
    assert np.array_equal(other.acceleration_gravity[mine], gas.acceleration_gravity[permutation][mine])
    assert np.array_equal(other.potential[mine], gas.potential[permutation][mine])


def test_kept_tree_is_rebuilt_on_many_targets_after_max_refreshes_and_for_unknown_particles():
    rng = np.random.default_rng(13)
    gas, dm = make_species(rng, n_gas=600, n_dm=400)
    solver = TreeGravity(G=1.0, rebuild_fraction=0.5, max_refreshes=2)
    few = np.arange(10)
    ages = []
    for active in (None, few, few, few, None, few):
        solver.compute(gas, dm, active, active)
        ages.append(solver._kept.refreshes)
    assert ages == [0, 1, 2, 0, 0, 1]
    gas.ids[3] = gas.ids[4]  # ids no longer unique: the particles cannot be followed
    solver.compute(gas, dm, few, few)
    assert solver._kept.refreshes == 0
    assert TreeGravity(G=1.0, max_refreshes=0)._kept.max_refreshes == 0
    with pytest.raises(ValueError, match="rebuild_fraction"):
        TreeGravity(G=1.0, rebuild_fraction=1.5)
