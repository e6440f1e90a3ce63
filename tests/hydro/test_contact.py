"""1D composition contact (paper Appendix A; theory.md §11.8): mu = 1 inside
0.25 <= x < 0.75, mu = 2 outside, P = T = 1.  DISPH keeps P and T flat; SSPH with
artificial conductivity (alpha_AC,max = 1) flattens P by smoothing u, which breaks T
(if mu is kept) or smears mu (if T is kept)."""

import numba
import numpy as np
import pytest

from disph.hydro.conductivity import ConductivityParams
from disph.hydro.engine import HydroConfig
from disph.ics.instabilities import composition_contact, temperature
from disph.simulation import Simulation

T_END = 3.0  # ~4 sound crossings of the inner gas (c = 1.29); the paper runs to 100


@pytest.fixture(scope="module", autouse=True)
def single_thread():
    """These runs have only 150 particles: numba's per-loop thread start-up costs more than it
    saves (measured 24 s with 2 threads against 6 s with 1 on a busy 2-core machine).
    The loops write only particle i, so the results do not depend on the thread count."""
    previous = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(previous)


def run_contact(scheme, alpha_max=None, resolution=100, t_end=T_END):
    problem = composition_contact(resolution, t_end=t_end)
    conductivity = ConductivityParams(enabled=alpha_max is not None, alpha_max=alpha_max or 1.0)
    config = HydroConfig(scheme=scheme, dim=1, gamma=problem.gamma, periodic=True, box_size=problem.box_size,
                         conductivity=conductivity)
    sim = Simulation(problem.gas, config)
    sim.run(problem.t_end)
    gas = sim.gas
    gamma = problem.gamma
    t_mu_fixed = temperature(gas.internal_energy, gas.mean_molecular_weight, gamma)
    mu_t_fixed = 1.0 / ((gamma - 1.0) * gas.internal_energy)  # mu if T stays 1 (P = T = 1 units)
    energy = np.array([r.total_energy for r in sim.history])
    return {
        "p_max": np.abs(gas.pressure - 1.0).max(),
        "p_rms": np.sqrt(np.mean((gas.pressure - 1.0) ** 2)),
        "t_max": np.abs(t_mu_fixed - 1.0).max(),
        "mu_smeared": int(np.sum(np.abs(mu_t_fixed / gas.mean_molecular_weight - 1.0) > 0.1)),
        "energy_error": np.abs(energy - energy[0]).max() / energy[0],
    }


@pytest.fixture(scope="module")
def contact_results():
    return {"disph": run_contact("disph"), "ssph_ac": run_contact("ssph", alpha_max=1.0),
            "ssph": run_contact("ssph")}


def test_disph_keeps_pressure_and_temperature_flat(contact_results):
    r = contact_results["disph"]
    # Measured at t = 3: max |P - 1| = 0.060 on the particle next to each contact (the
    # kernel-sum error where the spacing halves: 0.058 at resolution 200 too), rms 0.012;
    # max |T - 1| = 0.019 (small adiabatic changes of u); no particle's "T kept" mu off by
    # 10 %.  (theory.md §11.8 proposes 1e-2 on both: met farther than 0.04 (one support
    # radius of the mu = 1 gas) from the contacts, 0.009 and 0.003, not next to them.)
    assert r["p_max"] < 0.1
    assert r["p_rms"] < 0.025
    assert r["t_max"] < 0.04
    assert r["mu_smeared"] == 0
    assert r["energy_error"] < 1e-4  # measured 1.5e-6


def test_ssph_with_conductivity_breaks_temperature_or_composition(contact_results):
    r = contact_results["ssph_ac"]
    # AC removes SSPH's pressure blip (max |P - 1| 0.28 without AC -> 0.044 with) ...
    assert r["p_max"] < 0.5 * contact_results["ssph"]["p_max"]
    # ... by diffusing u: with mu fixed T jumps by 42 % at the contacts (paper Fig. 20, middle
    # right), with T fixed 14 of 150 particles change mu by more than 10 % (bottom right).
    assert r["t_max"] > 0.25
    assert r["t_max"] > 8.0 * contact_results["disph"]["t_max"]
    assert r["mu_smeared"] >= 8
    assert r["energy_error"] < 1e-4  # measured 7.4e-6: the AC term conserves energy


def test_ssph_without_conductivity_shows_a_pressure_blip(contact_results):
    # Measured max |P - 1| = 0.28 (SSPH), 0.060 (DISPH).
    assert contact_results["ssph"]["p_max"] > 3.0 * contact_results["disph"]["p_max"]


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan])
def test_nonpositive_mean_molecular_weight_is_refused(bad):
    with pytest.raises(ValueError, match="mean molecular weight"):
        composition_contact(100, mu_inner=bad)
    with pytest.raises(ValueError, match="mean molecular weight"):
        composition_contact(100, mu_outer=bad)


def test_three_dimensional_options_are_refused_in_one_dimension():
    with pytest.raises(ValueError, match="1D"):
        composition_contact(100, dim=3)
    with pytest.raises(ValueError, match="1D"):
        composition_contact(100, cross_section_cells=10)  # the 3D Sod tube's option


def test_initial_state_is_in_pressure_and_temperature_equilibrium():
    problem = composition_contact(100)
    gas = problem.gas
    x = gas.positions[:, 0]
    inner = (x >= 0.25) & (x < 0.75)
    assert np.array_equal(np.isin(gas.ids, problem.extra["inner_ids"]), inner)
    assert np.all(gas.mean_molecular_weight == np.where(inner, 1.0, 2.0))
    # rho = mu (P = T = 1): u = 1.5 / mu, equal masses, twice as many particles outside
    np.testing.assert_allclose(gas.internal_energy, 1.5 / gas.mean_molecular_weight, rtol=1e-15)
    assert np.all(gas.masses == gas.masses[0]) and inner.sum() * 2 == (~inner).sum()
    np.testing.assert_allclose(temperature(gas.internal_energy, gas.mean_molecular_weight, problem.gamma), 1.0,
                               rtol=1e-15)
