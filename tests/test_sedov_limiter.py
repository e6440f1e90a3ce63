"""Sedov–Taylor blast with hierarchical time steps: the time-step limiter's effect
(theory.md §7.4, §11.2) is measured, not assumed."""

import numpy as np
import pytest

from disph.exact.sedov import sedov_shock_radius
from disph.hydro.engine import HydroConfig
from disph.ics.problems import sedov_3d
from disph.simulation import Simulation, TimeSettings

pytestmark = pytest.mark.slow  # a physics run of a minute or more (see pyproject markers)


def swept_radius(gas, exact_radius, t, gamma, centre=0.5):
    """Radius of the sphere holding the mass already set moving by the blast: particles whose
    radial velocity exceeds a quarter of the exact post-shock speed v_2 = 2/(gamma+1) dR/dt.
    Unlike a density-peak position, this barely depends on the kernel's smoothing of the jump
    (the inner quarter of the Sedov interior moves slower than v_2/4 and holds ~2% of the volume)."""
    dx = gas.positions - centre
    r = np.linalg.norm(dx, axis=1)
    v_r = np.einsum("ij,ij->i", gas.velocities, dx) / np.maximum(r, 1e-12)
    v_post = 2.0 / (gamma + 1.0) * 0.4 * exact_radius / t
    moving = v_r > 0.25 * v_post
    return (3.0 * gas.masses[moving].sum() / (4.0 * np.pi)) ** (1.0 / 3.0)  # background density 1


def run_sedov(limiter, resolution=20):
    problem = sedov_3d(resolution)
    config = HydroConfig(scheme="disph", dim=3, gamma=problem.gamma, periodic=True, box_size=problem.box_size)
    sim = Simulation(problem.gas, config, timestep=TimeSettings(individual=True, limiter=limiter))
    sim.run(problem.t_end)
    energy = np.array([r.total_energy for r in sim.history])
    exact = sedov_shock_radius(problem.extra["energy"], problem.extra["density"], problem.t_end, problem.gamma, 3)
    return {"energy_error": abs(energy[-1] - energy[0]) / energy[0],
            "radius_ratio": swept_radius(sim.gas, exact, problem.t_end, problem.gamma) / exact,
            "wakeups": sim.wakeups, "steps": sim.step_count}


@pytest.fixture(scope="module")
def sedov_runs():
    return {limiter: run_sedov(limiter) for limiter in (True, False)}


def test_limiter_keeps_energy_and_shock_position(sedov_runs):
    on = sedov_runs[True]
    assert on["wakeups"] > 0
    # Measured (DISPH, 20^3): energy error 7.9e-5 (theory.md §11.2 asks < 1e-3), swept
    # radius 1.088 x exact; at 28^3 the radius came to 1.065 x (the kernel's precursor,
    # H ~ R/2 here, shrinks with resolution).
    assert on["energy_error"] < 1e-3
    assert abs(on["radius_ratio"] - 1.0) < 0.12


def test_without_limiter_the_blast_goes_wrong(sedov_runs):
    on, off = sedov_runs[True], sedov_runs[False]
    assert off["wakeups"] == 0
    # Cold particles on long steps ignore the arriving shock: measured energy error 6.9 %
    # (~900x the limited run) and a blast that lags (swept radius 0.93 x exact).
    assert off["energy_error"] > 5.0 * on["energy_error"]
    assert off["radius_ratio"] < on["radius_ratio"] - 0.05
