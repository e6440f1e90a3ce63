"""2D Kelvin-Helmholtz instability, McNally et al. (2012) smooth set-up with density
contrast 2 (theory.md §11.3): growth rate of the seeded k = 4 pi mode against the
linear theory of :mod:`disph.exact.kelvin_helmholtz`."""

import numpy as np
import pytest

from disph.exact.kelvin_helmholtz import kh_growth_rate, mcnally_profile
from disph.hydro.engine import HydroConfig, HydroSolver
from disph.ics.instabilities import growth_rate_fit, kelvin_helmholtz, kh_mode_amplitude
from disph.neighbours import NeighbourSettings
from disph.simulation import Simulation

pytestmark = pytest.mark.slow  # a physics run of a minute or more (see pyproject markers)

RESOLUTION = 48  # particles per unit length in the light gas: 3458 equal-mass particles
# 64 neighbours in 2D (theory.md §1.3 allows 32-50; Wendland C4 is pairing-stable at 64).
# Measured growth rates over 0.015 <= M <= 0.06 (reference 2.832):
#   32 neighbours, 64^2: DISPH 1.98, SSPH 1.85 (the E0 noise of 32 neighbours swamps the 1 %
#     seed; AV off changes nothing; DISPH at 128^2 still only 2.15);
#   64 neighbours: DISPH 2.88 / 2.88 / 2.80 and SSPH 2.43 / 2.63 / 2.78 at 48^2 / 64^2 / 128^2.
NEIGHBOURS = NeighbourSettings.for_dimension(2, target=64.0, tolerance=0.064)
T_END = 1.25  # the linear phase: M = 0.015 at t ~ 0.6, 0.06 at t ~ 1.1 (DISPH), 1.25 (SSPH)
LINEAR_AMPLITUDE_AT_1 = 0.0486  # M(t = 1) of the linearised initial value problem
# (examples/Hydro/KelvinHelmholtz_2D/linear_mode.py; 1000 and 2000 cells agree to 0.05 %)


def config_for(problem, scheme):
    return HydroConfig(scheme=scheme, dim=2, gamma=problem.gamma, periodic=True, box_size=problem.box_size,
                       neighbours=NEIGHBOURS)


def run_kh(scheme):
    problem = kelvin_helmholtz(RESOLUTION, t_end=T_END)
    sim = Simulation(problem.gas, config_for(problem, scheme))
    times, amplitudes = [], []

    def record(s, _index):
        g = s.gas
        times.append(s.time)
        amplitudes.append(kh_mode_amplitude(g.positions, g.velocities, g.masses, g.density_scheme))

    sim.run(problem.t_end, output_times=np.arange(0.0, T_END + 1e-9, 0.05), on_output=record)
    return np.array(times), np.array(amplitudes)


@pytest.fixture(scope="module")
def kh_runs():
    return {scheme: run_kh(scheme) for scheme in ("disph", "ssph")}


def test_disph_growth_rate_matches_linear_theory(kh_runs):
    reference = kh_growth_rate().growth_rate  # 2.832 for the McNally profile
    times, amplitudes = kh_runs["disph"]
    rate = growth_rate_fit(times, amplitudes)
    # Measured 2.88 (+1.9 %) at 48^2 with 64 neighbours; the requirement is 10 %.
    assert abs(rate / reference - 1.0) < 0.10, rate
    # The whole curve, including the early dip while the seed sheds sound waves: measured
    # M(1) = 0.0456, 6 % below linear theory.
    at_one = np.argmin(np.abs(times - 1.0))
    assert abs(amplitudes[at_one] / LINEAR_AMPLITUDE_AT_1 - 1.0) < 0.15


def test_ssph_grows_more_slowly_than_disph(kh_runs):
    t_d, m_d = kh_runs["disph"]
    t_s, m_s = kh_runs["ssph"]
    rate_disph = growth_rate_fit(t_d, m_d)
    rate_ssph = growth_rate_fit(t_s, m_s)
    # Measured at 48^2: SSPH 2.43 vs DISPH 2.88 (-16 %), M(t = 1) = 0.033 vs 0.046 (-27 %).
    # SSPH's deficit shrinks with resolution (-9 % at 64^2, -1 % at 128^2): with smooth
    # layers and contrast 2 it is slower, not suppressed.
    assert rate_ssph < 0.95 * rate_disph
    at_one = np.argmin(np.abs(t_d - 1.0))
    assert m_s[at_one] < 0.85 * m_d[at_one]


def test_initial_conditions_follow_the_smooth_profile():
    problem = kelvin_helmholtz(RESOLUTION)
    gas = problem.gas
    assert np.all(gas.masses == gas.masses[0])
    # the seed alone: M = perturbation exactly (see kh_mode_amplitude)
    rho_exact = mcnally_profile(gas.positions[:, 1])[0]
    assert abs(kh_mode_amplitude(gas.positions, gas.velocities, gas.masses, rho_exact) - 0.01) < 1e-4
    HydroSolver(config_for(problem, "disph")).compute(gas)
    rho_exact = mcnally_profile(gas.positions[:, 1])[0]
    # Equal-mass rows follow rho(y): measured max |rho/rho_exact - 1| = 0.26 % (DISPH density,
    # 64 neighbours) and max |P/2.5 - 1| = 0.26 %, so the shear layers start in pressure equilibrium.
    assert np.abs(gas.density_scheme / rho_exact - 1.0).max() < 0.01
    assert np.abs(gas.pressure / 2.5 - 1.0).max() < 0.01


def test_kelvin_helmholtz_is_two_dimensional_only():
    with pytest.raises(ValueError, match="2D"):
        kelvin_helmholtz(64, dim=3)
    with pytest.raises(ValueError, match="layout"):
        kelvin_helmholtz(64, layout="glass")
