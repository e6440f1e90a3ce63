"""FAST (Saitoh & Makino 2010) in the Santa Barbara run: on as in the seed (§3.2), and what it changes."""

import numpy as np

from disph import cosmology
from disph.cosmological_run import SantaBarbaraConfig, build_simulation


def _short_run(fast: bool):
    # hot gas (T = 1e6 K) and a small Courant number make some hydro steps shorter than the
    # gravity steps within a few steps of z = 63; max_step_fraction = 1 lets the steps be set by the
    # criteria rather than by the cosmic-time ceiling
    sim = build_simulation(SantaBarbaraConfig(fast=fast, max_step_fraction=1.0, courant=0.002))
    sim.gas.internal_energy[:] *= 1e4
    t_end = float(cosmology.cosmic_time(40.0, 0.5))
    sim.run(t_end, [t_end], max_steps=6)
    return sim


def test_fast_is_on_in_the_santa_barbara_run():
    assert SantaBarbaraConfig().fast is True
    assert build_simulation(SantaBarbaraConfig()).timestep.fast is True
    assert build_simulation(SantaBarbaraConfig(fast=False)).timestep.fast is False


def test_fast_gives_gas_separate_longer_gravity_steps():
    with_fast, without = _short_run(True), _short_run(False)
    gas = with_fast.gas
    # hydro step <= gravity step (theory.md §7.5), and some gas particles have strictly longer
    # gravity steps (measured: 18 of 2112 after 6 steps)
    assert np.all(gas.grav_bin >= gas.time_bin)
    assert np.count_nonzero(gas.grav_bin > gas.time_bin) >= 5
    # without FAST the gas has one step (the gravity bins are not used) and the same hydro bins
    assert np.all(without.gas.grav_bin == 0)
    np.testing.assert_array_equal(np.sort(without.gas.time_bin), np.sort(gas.time_bin))
    # dark matter has only gravity steps either way
    np.testing.assert_array_equal(without.dm.time_bin, with_fast.dm.time_bin)
