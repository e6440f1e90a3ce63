"""2D hydrostatic square (Saitoh & Makino 2013; theory.md §11.4): DISPH keeps the
contact in pressure equilibrium and the square's corners; SSPH does not."""

import numpy as np
import pytest

from disph.hydro.engine import HydroConfig
from disph.ics.problems import hydrostatic_square
from disph.simulation import Simulation

pytestmark = pytest.mark.slow  # a physics run of a minute or more (see pyproject markers)


def run_square(scheme, resolution=32, t_end=1.0):
    problem = hydrostatic_square(resolution, t_end=t_end)
    x0 = problem.gas.positions
    inner0 = np.isin(problem.gas.ids, problem.extra["inner_ids"])
    corner_ids = problem.gas.ids[inner0 & (np.abs(x0[:, 0] - 0.5) > 0.2) & (np.abs(x0[:, 1] - 0.5) > 0.2)]
    assert corner_ids.size == 36
    config = HydroConfig(scheme=scheme, dim=2, gamma=problem.gamma, periodic=True, box_size=problem.box_size)
    sim = Simulation(problem.gas, config)
    sim.run(problem.t_end)
    gas = sim.gas
    x = gas.positions
    chebyshev = np.maximum(np.abs(x[:, 0] - 0.5), np.abs(x[:, 1] - 0.5))
    near_contact = np.abs(chebyshev - 0.25) < 0.1
    pressure_scatter = np.std(gas.pressure[near_contact]) / problem.extra["pressure"]
    # The 36 inner particles that start in the four 0.05 x 0.05 corners of the square (3 x 3
    # each, at |x - 0.5|, |y - 0.5| = 0.211, 0.227, 0.242): how many still lie outside the
    # inscribed square of half-width 0.19, i.e. have moved inward by less than 1.3 spacings.
    corner = np.isin(gas.ids, corner_ids)
    inward = np.minimum(np.abs(x[corner, 0] - 0.5), np.abs(x[corner, 1] - 0.5))
    return pressure_scatter, int((inward > 0.19).sum())


@pytest.fixture(scope="module")
def square_results():
    return {scheme: run_square(scheme) for scheme in ("ssph", "disph")}


def test_disph_keeps_pressure_equilibrium_and_shape(square_results):
    scatter, corners = square_results["disph"]
    # Measured at t = 1 (about 2 sound crossings of the square): 0.040 scatter, all 36
    # corner particles in place; SSPH: 0.17 and 0.
    assert scatter < 0.06
    assert corners >= 32


def test_ssph_shows_surface_tension(square_results):
    scatter_ssph, corners_ssph = square_results["ssph"]
    scatter_disph, corners_disph = square_results["disph"]
    assert scatter_ssph > 3.0 * scatter_disph
    assert corners_ssph <= corners_disph // 4  # SSPH rounds the corners off
