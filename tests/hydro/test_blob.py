"""Blob test (Agertz et al. 2007; theory.md §11.5), 2D variant at CI resolution: the
cold-cloud mass fraction against time in units of t_KH for SSPH, SSPH + AC and DISPH.
SSPH's surface tension at the cloud boundary keeps the cloud longest."""

import numba
import numpy as np
import pytest

from disph.hydro.conductivity import ConductivityParams
from disph.hydro.engine import HydroConfig
from disph.ics.instabilities import blob, cold_cloud_mass, temperature
from disph.simulation import Simulation

pytestmark = pytest.mark.slow  # a physics run of a minute or more (see pyproject markers)

# 2D cylindrical cloud, 3 ambient spacings per cloud radius (cloud: 276 particles, 892 in
# all) in a 6 x 12 cloud-radius tunnel; chi = 10, Mach 2.7.  t_KH = 2.90 time units.
RESOLUTION = 3
BOX = (6.0, 12.0)
T_END_KH = 3.0


@pytest.fixture(scope="module", autouse=True)
def single_thread():
    """These runs have only 892 particles: numba's per-loop thread start-up costs more than it
    saves (measured 171 s with 2 threads against 26 s with 1 on a busy 2-core machine).
    The loops write only particle i, so the results do not depend on the thread count."""
    previous = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(previous)


def cold_fraction_history(scheme, alpha_max=None):
    problem = blob(RESOLUTION, dim=2, box=BOX, t_end_kh=T_END_KH)
    conductivity = ConductivityParams(enabled=alpha_max is not None, alpha_max=alpha_max or 1.0)
    config = HydroConfig(scheme=scheme, dim=2, gamma=problem.gamma, periodic=True, box_size=problem.box_size,
                         conductivity=conductivity)
    sim = Simulation(problem.gas, config)
    extra = problem.extra
    masses = []

    def record(s, _index):
        g = s.gas
        t = temperature(g.internal_energy, g.mean_molecular_weight, problem.gamma)
        masses.append(cold_cloud_mass(g.masses, g.density_scheme, t, extra["cloud_density"],
                                      extra["ambient_temperature"]))

    times = np.linspace(0.0, problem.t_end, 13)  # every t_KH / 4
    sim.run(problem.t_end, output_times=times, on_output=record)
    masses = np.array(masses)
    return times / extra["t_kh"], masses / masses[0], masses[0] / extra["cloud_mass"]


@pytest.fixture(scope="module")
def blob_runs():
    return {"ssph": cold_fraction_history("ssph"), "ssph_ac": cold_fraction_history("ssph", alpha_max=1.0),
            "disph": cold_fraction_history("disph")}


def test_initial_cloud_is_cold_and_dense(blob_runs):
    for _t, _f, initial in blob_runs.values():
        # Measured 0.94 (SSPH) / 0.97 (DISPH) of the cloud mass passes rho > 0.64 rho_cl and
        # T < 0.9 T_amb at t = 0: only particles within ~H of the edge smear out.
        assert 0.85 < initial <= 1.0


def test_ssph_keeps_the_most_cold_gas(blob_runs):
    t_kh, _, _ = blob_runs["ssph"]
    late = t_kh >= 1.0
    mean = {name: float(np.mean(fraction[late])) for name, (_t, fraction, _i) in blob_runs.items()}
    final = {name: float(fraction[-1]) for name, (_t, fraction, _i) in blob_runs.items()}
    # Mean cold fraction over 1-3 t_KH, measured: SSPH 0.65, DISPH 0.51, SSPH+AC 0.31; at
    # 3 t_KH: 0.42, 0.16, 0.15.  Margins are a third of the measured gaps or more.
    assert mean["ssph"] > mean["disph"] + 0.05
    assert mean["ssph"] > mean["ssph_ac"] + 0.1
    assert final["ssph"] > max(final["disph"], final["ssph_ac"]) + 0.1
    # all three lose cold gas (the cloud is being shredded)
    assert max(final.values()) < 0.8


def test_blob_needs_two_or_three_dimensions():
    with pytest.raises(ValueError, match="2D or 3D"):
        blob(4, dim=1)
    with pytest.raises(ValueError, match="tunnel lengths"):
        blob(4, dim=2, box=(10.0, 10.0, 30.0))
    with pytest.raises(ValueError, match="lower the resolution"):
        blob(32, dim=3)  # the CLI default resolution would mean 1e8 particles
