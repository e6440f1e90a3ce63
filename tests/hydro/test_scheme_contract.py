"""The scheme contract (disph.hydro.schemes): every registered scheme, and a third scheme
that joins with one file and one registry line (tests/hydro/volume_element_scheme.py)."""

import numpy as np
import pytest
import volume_element_scheme

from disph.hydro import schemes
from disph.hydro.engine import HydroConfig, HydroSolver
from disph.ics.lattice import cubic_lattice
from disph.particles import make_gas
from disph.simulation import Simulation

TOY = volume_element_scheme.NAME


@pytest.fixture(scope="module", autouse=True)
def toy_registered():
    schemes.register(volume_element_scheme)  # the one registry line a new scheme needs
    yield
    schemes.unregister(TOY)


def random_gas(n, rng, equal_masses=False):
    x = rng.random((n, 3))
    m = np.full(n, 1.0 / n) if equal_masses else rng.uniform(0.5, 1.5, n) / n
    return make_gas(x, rng.normal(0, 1, (n, 3)), m, rng.uniform(1, 3, n), alpha_visc=rng.uniform(0.1, 1.0, n))


def compute(gas, scheme, **parameters):
    config = HydroConfig(scheme=scheme, dim=3, periodic=True, box_size=1.0, scheme_parameters=parameters)
    HydroSolver(config).compute(gas)
    return gas


def test_registry_names_get_and_errors():
    assert {"ssph", "disph", TOY} <= set(schemes.names())
    assert schemes.get(TOY) is volume_element_scheme
    with pytest.raises(ValueError, match="unknown hydro scheme 'nope'.*choose one of"):
        schemes.get("nope")
    with pytest.raises(ValueError, match="unknown hydro scheme"):
        HydroConfig(scheme="nope")
    with pytest.raises(ValueError, match="has no parameter.*'alpha'"):
        HydroConfig(scheme="ssph", scheme_parameters={"alpha": 1.0})
    with pytest.raises(TypeError, match="missing 'CITATION'"):
        schemes.register(type("Half", (), {"NAME": "half"}))
    with pytest.raises(ValueError, match="is taken"):
        schemes.register(type("Clash", (), {k: getattr(volume_element_scheme, k)
                                            for k in schemes.DECLARATIONS + schemes.FUNCTIONS}))


@pytest.mark.parametrize("name", ["ssph", "disph", TOY])
def test_getters_give_the_loops_thermodynamics(name):
    """The array getters reproduce what the loops stored, and the state has one column per slot."""
    gas = compute(random_gas(400, np.random.default_rng(1)), name)
    assert gas.force_state.shape == (400, len(schemes.get(name).STATE))
    thermo = schemes.thermodynamics(name, gas.density_scheme, gas.internal_energy, 5 / 3)
    np.testing.assert_allclose(thermo["pressure"], gas.pressure, rtol=1e-14)
    np.testing.assert_array_equal(thermo["soundspeed"], gas.soundspeed)
    np.testing.assert_allclose(thermo["entropy"] * gas.density_scheme ** (5 / 3), gas.pressure, rtol=1e-13)


@pytest.mark.parametrize("exponent", [0.0, 1.0])
def test_toy_equals_ssph_for_equal_masses(exponent):
    """x = m^k with equal masses is SSPH for every k (Hopkins 2013): same numbers to round-off."""
    a = compute(random_gas(1500, np.random.default_rng(2), equal_masses=True), "ssph")
    b = compute(random_gas(1500, np.random.default_rng(2), equal_masses=True), TOY, mass_exponent=exponent)
    assert np.array_equal(a.ids, b.ids)
    for field in ("pressure", "density_scheme", "acceleration_hydro", "du_dt"):
        ref = getattr(a, field)
        assert np.abs(getattr(b, field) - ref).max() <= 1e-12 * np.abs(ref).max(), field


def test_toy_conserves_momentum_and_energy_with_unequal_masses():
    gas = compute(random_gas(1500, np.random.default_rng(3)), TOY)
    ssph = compute(random_gas(1500, np.random.default_rng(3)), "ssph")
    momentum_rate = (gas.masses[:, None] * gas.acceleration_hydro).sum(axis=0)
    energy_rate = np.sum(gas.masses * (np.einsum("ij,ij->i", gas.velocities, gas.acceleration_hydro) + gas.du_dt))
    scale = np.sum(gas.masses * np.linalg.norm(gas.acceleration_hydro, axis=1))
    assert np.abs(momentum_rate).max() < 1e-12 * scale
    assert abs(energy_rate) < 1e-12 * np.sum(np.abs(gas.masses * gas.du_dt))
    # a different scheme: its pressures depart from SSPH's by the mass scatter (~30 %)
    assert np.abs(gas.pressure / ssph.pressure - 1).max() > 0.05


def contact_lattice(n=8):
    """Uniform periodic lattice, masses 1 and 4 in two slabs, u ~ 1/m: a contact in pressure
    equilibrium for a volume element independent of mass (P = (gamma - 1) m u n)."""
    x = cubic_lattice([n] * 3, [0] * 3, [1] * 3)
    mass = np.where(x[:, 0] < 0.5, 1.0, 4.0) / len(x)
    return make_gas(x, np.zeros_like(x), mass, 1.0 / (mass * len(x)))


def test_toy_keeps_a_contact_at_rest_in_a_simulation():
    """Number-density SPH (k = 0) sees the contact as uniform pressure: no force, the lattice
    stays at rest through the real integrator; SSPH's smoothed density pushes it."""
    ssph = compute(contact_lattice(), "ssph")
    config = HydroConfig(scheme=TOY, dim=3, periodic=True, box_size=1.0)
    sim = Simulation(contact_lattice(), config)
    sim.run(0.05, max_steps=5)
    gas = sim.gas
    c = gas.soundspeed.max()
    assert sim.time > 0
    # The smoothing-length solve converges H to ~2e-8 relative on the lattice (measured), which
    # leaves P uniform to ~1e-7 and residual forces ~2e-6 c^2/H; SSPH's are ~0.8 c^2/H.
    np.testing.assert_allclose(gas.pressure, gas.pressure.mean(), rtol=1e-6)
    scale = c * c / gas.smoothing_length.mean()
    assert np.abs(gas.acceleration_hydro).max() < 1e-4 * scale
    assert np.abs(gas.velocities).max() < 1e-5 * c
    assert np.abs(ssph.acceleration_hydro).max() > 0.1 * scale


def test_force_state_takes_the_scheme_width_and_keeps_leading_columns():
    gas = random_gas(50, np.random.default_rng(4))
    assert gas.force_state.shape == (50, 2)  # the particle set's default layout
    gas.force_state[:] = np.arange(100.0).reshape(50, 2)
    solver = HydroSolver(HydroConfig(scheme="ssph"))
    solver.declare_fields(gas)
    assert gas.force_state.shape == (50, 1) and gas.force_state_reference.shape == (50, 1)
    np.testing.assert_array_equal(gas.force_state[:, 0], np.arange(0.0, 100.0, 2.0))
    HydroSolver(HydroConfig(scheme=TOY)).declare_fields(gas)
    assert gas.force_state.shape == (50, 3) and not gas.force_state.any()
