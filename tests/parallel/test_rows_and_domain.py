"""Particle rows, migration and the cost weights on one rank (no MPI needed)."""

import numpy as np
import pytest

from disph.parallel.comm import SerialCommunicator
from disph.parallel.domain import Decomposition, morton_keys, particle_cost
from disph.parallel.ghosts import positions_of
from disph.parallel.rows import migrate, pack_rows, unpack_rows
from disph.particles import make_gas


def _gas(n=50, seed=1):
    rng = np.random.default_rng(seed)
    gas = make_gas(rng.random((n, 3)), rng.normal(size=(n, 3)), 1.0 / n, 1.0 + rng.random(n), ids=rng.permutation(n))
    gas.time_bin[:] = rng.integers(0, 5, n)
    gas.neighbour_count[:] = rng.integers(50, 70, n)
    gas.force_state[:] = rng.normal(size=(n, 2))
    return gas


def test_rows_carry_every_field_bit_for_bit():
    gas = _gas()
    index = np.array([3, 0, 7, 7])
    arrays = unpack_rows(gas.schema, pack_rows(gas, index))
    assert set(arrays) == set(gas.schema)
    for name, values in gas.arrays.items():
        assert arrays[name].dtype == values.dtype and np.array_equal(arrays[name], values[index]), name
    some = unpack_rows(gas.schema, pack_rows(gas, index, ("ids", "time_bin")), ("ids", "time_bin"))
    assert set(some) == {"ids", "time_bin"} and np.array_equal(some["time_bin"], gas.time_bin[index])


def test_rows_of_another_layout_are_refused():
    gas = _gas()
    with pytest.raises(ValueError, match="layout"):
        unpack_rows(gas.schema, pack_rows(gas, np.arange(3), ("ids",)))
    with pytest.raises(ValueError, match="unknown particle field"):
        pack_rows(gas, np.arange(3), ("nonsense",))


def test_migration_on_one_rank_keeps_everyone_and_refuses_bad_ranks():
    gas = _gas()
    before = gas.copy()
    migrate(gas, np.zeros(len(gas), dtype=np.int64), SerialCommunicator())
    for name in gas.arrays:
        assert np.array_equal(gas.arrays[name], before.arrays[name])
    with pytest.raises(ValueError, match="rank in"):
        migrate(gas, np.ones(len(gas), dtype=np.int64), SerialCommunicator())


def test_cost_is_neighbour_work_per_tick_with_a_count_fallback():
    gas = _gas()
    cost = particle_cost(gas)
    expected = gas.neighbour_count / 2.0 ** gas.time_bin.astype(float)
    assert np.allclose(cost, expected, rtol=1e-15)
    gas.neighbour_count[:] = 0  # never evaluated: one per tick of the step
    assert np.allclose(particle_cost(gas), 1.0 / 2.0 ** gas.time_bin.astype(float))


def test_morton_keys_follow_the_curve_and_one_rank_owns_all():
    x = np.array([[0.1, 0.1, 0.1], [0.1, 0.9, 0.1], [0.9, 0.1, 0.1], [0.9, 0.9, 0.9]])
    keys = morton_keys(x, 3, np.zeros(3), 1.0)
    # z-order: the top 3 of the 63 bits are the first octant, x its most significant bit
    assert list(keys >> 60) == [0b000, 0b010, 0b100, 0b111]
    gas = _gas()
    decomposition = Decomposition(SerialCommunicator(), 3, True, (1.0, 1.0, 1.0))
    assert decomposition.update(gas) == 0.0 and len(gas) == 50


def test_positions_of_names_a_missing_particle():
    ids = np.array([5, 2, 9])
    assert np.array_equal(positions_of(ids, np.array([9, 5])), [2, 0])
    with pytest.raises(RuntimeError, match="particle id 4"):
        positions_of(ids, np.array([4]))


class DirectGravity:
    def compute(self, gas, dm, gas_active=None, dm_active=None):
        raise AssertionError("never called")


def test_what_is_not_distributed_yet_says_so():
    from disph.hydro.engine import HydroConfig
    from disph.parallel.run import DistributedSimulation
    from disph.particles import make_dark_matter

    gas = _gas()
    config = HydroConfig(periodic=True, box_size=(1.0, 1.0, 1.0))
    dm = make_dark_matter(np.zeros((1, 3)), np.zeros((1, 3)), 1.0, 0.1)
    with pytest.raises(ValueError, match="dark matter needs gravity"):
        DistributedSimulation(gas, config, dm=dm, comm=SerialCommunicator())
    with pytest.raises(TypeError, match="needs a TreeGravity, got DirectGravity"):
        DistributedSimulation(gas, config, dm=dm, gravity=DirectGravity(), comm=SerialCommunicator())
