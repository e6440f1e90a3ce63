"""Artificial conductivity (paper Eq. 8-9; theory.md §5): the pair term is antisymmetric,
so it moves thermal energy between particles without creating any; the switch stays in
[1e-5, alpha_max]; bad alpha_max values are refused."""

import numpy as np
import pytest

from disph.config import parameters_from_dict
from disph.hydro.conductivity import ALPHA_FLOOR, ConductivityParams
from disph.hydro.engine import HydroConfig, HydroSolver
from disph.ics.instabilities import composition_contact
from disph.particles import make_gas
from disph.simulation import Simulation

ALPHA_SWEEP = (0.01, 0.1, 0.25, 1.0, 5.0)  # the paper's alpha_AC,max values


def gas_at_rest(n, dim, seed, noise=0.1):
    """Random particles at rest with a hot and a cold half (u = 3 and 1, times a random
    factor within +-``noise``), so that AC is active."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 3))
    x[:, :dim] = rng.random((n, dim))
    u = np.where(x[:, 0] < 0.5, 3.0, 1.0) * rng.uniform(1.0 - noise, 1.0 + noise, n)
    masses = rng.uniform(0.5, 1.5, n) / n
    return make_gas(x, np.zeros((n, 3)), masses, u, alpha_visc=0.5)


def du_dt(gas, scheme, dim, alpha_max=None):
    conductivity = ConductivityParams(enabled=alpha_max is not None, alpha_max=alpha_max or 1.0)
    config = HydroConfig(scheme=scheme, dim=dim, periodic=True, box_size=1.0, conductivity=conductivity)
    HydroSolver(config).compute(gas)
    return gas.du_dt.copy()


@pytest.mark.parametrize("scheme", ["ssph", "disph"])
@pytest.mark.parametrize("dim,n", [(1, 300), (2, 800), (3, 1500)])
def test_conductivity_alone_sums_to_zero(scheme, dim, n):
    gas = gas_at_rest(n, dim, seed=dim)
    # At rest the pressure work and the viscosity vanish identically, so du/dt is the AC part alone.
    assert np.all(du_dt(gas.copy(), scheme, dim) == 0.0)
    gas = gas_at_rest(n, dim, seed=dim)
    rate = du_dt(gas, scheme, dim, alpha_max=1.0)
    weighted = gas.masses * rate
    # Antisymmetric pair terms: the sum is round-off (measured <= 1.0e-16 of sum |m du/dt|).
    assert abs(weighted.sum()) < 1e-13 * np.abs(weighted).sum()
    # heat flows from the hot half (x < 0.5, u ~ 3) to the cold half: theory.md §5 sign
    hot = gas.positions[:, 0] < 0.5
    assert weighted[hot].sum() < 0.0 < weighted[~hot].sum()


@pytest.mark.parametrize("scheme", ["ssph", "disph"])
def test_conductivity_part_of_a_moving_flow_sums_to_zero(scheme):
    rng = np.random.default_rng(3)
    gas = gas_at_rest(1500, 3, seed=4)
    gas.velocities = rng.normal(0.0, 1.0, (1500, 3))
    with_ac, without = gas.copy(), gas.copy()
    du_dt(with_ac, scheme, 3, alpha_max=1.0)
    du_dt(without, scheme, 3)
    # Both copies are reordered identically, so the difference of du/dt is the AC part;
    # its round-off is set by the full du/dt of each particle.
    assert np.array_equal(with_ac.ids, without.ids)
    ac_part = with_ac.masses * (with_ac.du_dt - without.du_dt)
    scale = np.sum(with_ac.masses * (np.abs(with_ac.du_dt) + np.abs(without.du_dt)))
    assert np.abs(ac_part).sum() > 1e-3 * scale  # the AC part is not negligible here
    assert abs(ac_part.sum()) < 1e-13 * scale


def test_switch_bounds_and_strength_over_the_alpha_sweep():
    strengths = []
    for alpha_max in ALPHA_SWEEP:
        gas = gas_at_rest(800, 2, seed=11, noise=0.0)
        rate = du_dt(gas, "ssph", 2, alpha_max=alpha_max)
        alpha = gas.alpha_cond
        # Eq. 9 clipped to [1e-5, alpha_max]: particles whose support misses the steps at
        # x = 0, 0.5 see grad u = 0 exactly and sit on the floor.
        assert alpha.min() == ALPHA_FLOOR
        assert alpha.max() <= alpha_max
        if alpha_max <= 1.0:  # the u step drives alpha up to ~2 at most: the cap is reached
            assert alpha.max() == alpha_max
        strengths.append(np.abs(gas.masses * rate).sum())
    # A larger cap can only strengthen the diffusion (the pair coefficient grows with both
    # alphas); measured total |m du/dt| 0.11 (cap 0.01) ... 2.1 (cap 5).
    assert np.all(np.diff(strengths) >= 0.0)
    assert strengths[-1] > 10.0 * strengths[0]


def test_contact_run_with_conductivity_conserves_total_energy():
    problem = composition_contact(100, t_end=1.0)
    inner = np.isin(problem.gas.ids, problem.extra["inner_ids"])
    thermal_inner_start = np.sum((problem.gas.masses * problem.gas.internal_energy)[inner])
    config = HydroConfig(scheme="ssph", dim=1, gamma=problem.gamma, periodic=True, box_size=problem.box_size,
                         conductivity=ConductivityParams(enabled=True, alpha_max=1.0))
    sim = Simulation(problem.gas, config)
    sim.run(problem.t_end)
    energy = np.array([r.total_energy for r in sim.history])
    # Measured max |dE/E| = 4.2e-6 to t = 1 (4.6e-6 without AC): integrator error only.
    assert np.abs(energy - energy[0]).max() < 1e-4 * energy[0]
    inner = np.isin(sim.gas.ids, problem.extra["inner_ids"])
    thermal_inner_end = np.sum((sim.gas.masses * sim.gas.internal_energy)[inner])
    # AC carried heat out of the hot (u = 1.5) inner gas: measured a 1.9 % drop by t = 1
    # (without AC the pressure blip's work gives a 0.4 % rise instead).
    assert thermal_inner_end < (1.0 - 0.01) * thermal_inner_start


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf])
def test_bad_alpha_max_is_refused(bad):
    with pytest.raises(ValueError, match="alpha_max"):
        ConductivityParams(enabled=True, alpha_max=bad)
    with pytest.raises(ValueError, match="alpha_max"):
        parameters_from_dict({"conductivity": {"enabled": True, "alpha_max": bad}})
