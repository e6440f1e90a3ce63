"""Evrard (1988) collapse with self-gravity, block steps and the limiter (theory.md §11.6),
at a CI size: N ~ 2,000 particles to t = 3 (collapse, bounce and the settled core)."""

import numpy as np
import pytest

from disph.exact.evrard1d import evrard_reference
from disph.gravity.solver import TreeGravity
from disph.hydro.engine import HydroConfig
from disph.ics.problems import evrard_collapse
from disph.simulation import Simulation, TimeSettings

pytestmark = pytest.mark.slow  # a physics run of a minute or more (see pyproject markers)

T_END = 3.0


@pytest.fixture(scope="module")
def evrard_run():
    problem = evrard_collapse(n_particles=2000)
    config = HydroConfig(scheme="disph", dim=3, gamma=problem.gamma, periodic=False)
    sim = Simulation(problem.gas, config, gravity=TreeGravity(G=1.0),
                     timestep=TimeSettings(individual=True, limiter=True))
    samples = np.round(np.arange(0.0, T_END + 1e-9, 0.05), 10)
    records = []
    sim.run(T_END, samples, on_output=lambda s, k: records.append((s.time, *s.energies())))
    return np.array(records)


def test_energy_conserved_with_block_steps(evrard_run):
    total = evrard_run[:, 1:].sum(axis=1)
    error = np.abs(total - total[0]) / abs(total[0])
    # Measured: 2.6e-4 at t = 3, largest excursion 1.7e-3 at t = 1.3 (the bounce; sampled
    # every 0.05, where all particles are synchronised).  The paper's 61,432-particle runs
    # lose 0.19-0.22 %; without drifting the density and pressure of inactive neighbours
    # between their evaluations this run lost 1 % by t = 1.5.  Bound: 3x the excursion.
    assert error[-1] < 5e-3
    assert error.max() < 5e-3


def test_energy_curves_follow_the_1d_reference(evrard_run):
    t, kinetic, thermal = evrard_run[:, 0], evrard_run[:, 1], evrard_run[:, 2]
    reference = evrard_reference(n_shells=1000, t_end=T_END)
    k_time, k_peak = reference.extremum("kinetic")  # 0.88, 0.45 (theory.md §11.6)
    th_time, th_peak = reference.extremum("thermal")  # 1.07, 1.76
    # The timing of the collapse and bounce is set by gravity and is resolved already:
    assert abs(t[np.argmax(kinetic)] - k_time) <= 0.1
    assert abs(t[np.argmax(thermal)] - th_time) <= 0.15
    # The peak heights are not: with 2,000 particles 128 neighbours span a sixteenth of the
    # mass and smooth the central shock (measured E_kin peak 0.29, E_th peak 1.33).  Assert
    # the order of magnitude here; the N = 20,000 and 61,432 comparisons are benchmarks.
    assert 0.5 * k_peak < kinetic.max() < 1.05 * k_peak
    assert 0.6 * th_peak < thermal.max() < 1.05 * th_peak
