"""3D Sod shock tube against the exact Riemann solution (theory.md §11.1)."""

import numpy as np
import pytest

from disph.exact.riemann import sample_riemann
from disph.hydro.engine import HydroConfig
from disph.ics.problems import sod_tube_3d
from disph.simulation import Simulation

pytestmark = pytest.mark.slow  # a physics run of a minute or more (see pyproject markers)


def run_sod(resolution, scheme):
    problem = sod_tube_3d(resolution)
    config = HydroConfig(scheme=scheme, dim=3, gamma=problem.gamma, periodic=True, box_size=problem.box_size)
    sim = Simulation(problem.gas, config)
    sim.run(problem.t_end)
    gas = sim.gas
    x = gas.positions[:, 0]
    window = np.abs(x - 1.0) < 0.5  # away from the mirrored interface at x = 0 = 2
    extra = problem.extra
    rho, v, p, _u = sample_riemann(x[window], problem.t_end, 1.0, (extra["rho_left"], 0.0, extra["p_left"]),
                                   (extra["rho_right"], 0.0, extra["p_right"]), problem.gamma)
    errors = {
        "rho": np.mean(np.abs(gas.density[window] - rho)),
        "v": np.mean(np.abs(gas.velocities[window, 0] - v)),
        "p": np.mean(np.abs(gas.pressure[window] - p)),
    }
    energy = [r.total_energy for r in sim.history]
    return errors, abs(energy[-1] - energy[0]) / abs(energy[0])


@pytest.fixture(scope="module")
def sod_results():
    return {(res, scheme): run_sod(res, scheme) for scheme in ("ssph", "disph") for res in (16, 32)}


@pytest.mark.parametrize("scheme", ["ssph", "disph"])
def test_sod_l1_errors_small_and_converging(sod_results, scheme):
    coarse, _ = sod_results[(16, scheme)]
    fine, energy_error = sod_results[(32, scheme)]
    # Resolution study (BENCHMARKS.md): at 16 / 32 left-state cells per unit length the
    # L1 errors were rho 0.025/0.015, v 0.048/0.027, p 0.039/0.021 (SSPH) and
    # 0.026/0.016, 0.049/0.029, 0.045/0.024 (DISPH): 128 neighbours spread each jump
    # over ~2H = 6 spacings.  Limits are 1.5x the measured fine-grid errors.
    limits = {"rho": 0.025, "v": 0.045, "p": 0.036}
    for name, limit in limits.items():
        assert fine[name] < limit, (scheme, name, fine[name])
        # errors must fall with resolution (measured ratio 0.53-0.60)
        assert fine[name] < 0.85 * coarse[name], (scheme, name, coarse[name], fine[name])
    # global time steps with the Appendix B scheme: total energy to a fraction of a per cent
    assert energy_error < 3e-4  # measured 3.3e-5 at resolution 32


def test_a_run_without_smoothing_lengths_equals_the_run_given_them():
    """ICs without H: the first solve gives the H that a run given them keeps, and the two
    runs agree bitwise (smoothing lengths from no guess)."""
    from disph.simulation import TimeSettings

    def run(h):
        problem = sod_tube_3d(16)
        config = HydroConfig(scheme="disph", dim=3, gamma=problem.gamma, periodic=True, box_size=problem.box_size)
        problem.gas.smoothing_length[:] = h
        sim = Simulation(problem.gas, config, timestep=TimeSettings(courant=0.2, individual=True))
        sim.initialise()
        first_h = sim.gas.smoothing_length[np.argsort(sim.gas.ids)].copy()
        sim.run(0.05)
        order = np.argsort(sim.gas.ids)
        return first_h, sim.gas.positions[order], sim.gas.internal_energy[order], sim.step_count

    solved_h, x0, u0, steps0 = run(0.0)
    given_h, x1, u1, steps1 = run(solved_h)
    assert np.array_equal(solved_h, given_h) and steps0 == steps1 > 3
    assert np.array_equal(x0, x1) and np.array_equal(u0, u1)
