"""1D Lagrangian Evrard-collapse reference against theory.md §11.6."""

import numpy as np
import pytest

from disph.exact.evrard1d import evrard_reference

N_SHELLS = 1000  # ~0.7 s to t = 3 (plus one-off compilation)


@pytest.fixture(scope="module")
def reference():
    return evrard_reference(n_shells=N_SHELLS, t_end=3.0, output_times=(0.8,))


def test_initial_energies(reference):
    ek, eth, epot = reference.kinetic_energy[0], reference.thermal_energy[0], reference.potential_energy[0]
    assert ek == 0.0
    assert eth == pytest.approx(0.05, rel=1e-12)
    # Thin-shell discretisation of E_pot = -2/3 (theory.md §11.6): error O(1/N).
    assert epot == pytest.approx(-2.0 / 3.0, abs=1.0 / N_SHELLS)


def test_reference_conserves_total_energy(reference):
    # Compatible staggered scheme, second order in dt: measured |dE/E| = 3.1e-5 at t = 3 for
    # 1000 shells (1.1e-5 for 3000).  1e-4 is well inside theory.md's own 1 % drift.
    assert np.max(np.abs(reference.relative_energy_error)) < 1e-4


def test_energy_extrema(reference):
    t_kin, e_kin = reference.extremum("kinetic")
    t_th, e_th = reference.extremum("thermal")
    t_pot, e_pot = reference.extremum("potential")
    # theory.md: E_kin max 0.452 at 0.88, E_th max 1.761 at 1.07, E_pot min -2.55 at 1.05 (3000 shells).
    # 1000 shells give 0.4499 / 1.7582 / -2.5427 (3000: 0.4513 / 1.7615 / -2.5474; 6000: 0.4517 /
    # 1.7624 / -2.5486), so 1 % covers the resolution difference.
    assert e_kin == pytest.approx(0.452, rel=0.01)
    assert e_th == pytest.approx(1.761, rel=0.01)
    assert e_pot == pytest.approx(-2.55, rel=0.01)
    # Times are resolution-converged to < 0.001; the table gives two decimals (+-0.005) -> 0.01.
    assert t_kin == pytest.approx(0.88, abs=0.01)
    assert t_pot == pytest.approx(1.05, abs=0.01)
    # theory.md pass criterion for E_th: peak time within +-0.1 of 1.07 (measured 1.0655).
    assert abs(t_th - 1.07) < 0.1
    assert t_th == pytest.approx(1.07, abs=0.01)


ENERGY_TABLE_T = np.array([0.6, 0.8, 0.9, 1.0, 1.1, 1.3, 1.6, 2.0, 3.0])
ENERGY_TABLE = np.array(
    [
        [0.208, 0.413, 0.446, 0.275, 0.126, 0.160, 0.243, 0.228, 0.204],
        [0.120, 0.466, 0.911, 1.578, 1.726, 1.121, 0.715, 0.744, 0.779],
        [-0.944, -1.496, -1.976, -2.474, -2.474, -1.905, -1.581, -1.596, -1.607],
    ]
)


def test_energy_table(reference):
    energies = np.array(reference.energies_at(ENERGY_TABLE_T))
    # The table comes from a 3000-shell run with 1.1 % energy drift after bounce; ours drifts
    # 3e-5 and 1000 vs 3000 shells differ by <= 0.8 %.  Largest deviation measured: 1.5 % (E_kin at
    # t = 1.1, where it falls steeply), so 2 % relative.
    np.testing.assert_allclose(energies, ENERGY_TABLE, rtol=0.02)


# theory.md §11.6 profile at t = 0.8: (r, rho, v, P).
PROFILE_POINTS = [
    (0.02, 198.0, -0.018, 158.0),
    (0.05, 77.6, -0.052, 67.6),
    (0.10, 21.0, -0.14, 20.2),
    (0.15, 2.95, -1.56, 0.46),
    (0.2, 1.92, -1.40, 0.235),
    (0.3, 1.06, -1.22, 0.095),
    (0.5, 0.41, -1.00, 0.023),
    (0.7, 0.098, -0.71, 0.0023),
]


@pytest.mark.parametrize(("radius", "rho", "v", "pressure"), PROFILE_POINTS)
def test_profile_at_t08(reference, radius, rho, v, pressure):
    profile = reference.profiles[0.8]
    got_rho, got_v, got_p = (float(a) for a in profile.interpolate(radius))
    if radius < 0.13:
        # Shocked core: only ~7-30 shells inside r = 0.05 at N = 1000; N = 1000 vs 6000 differ by
        # <= 1.5 %.  3 %, plus the rounding of the two-digit velocities (+-0.0005 on 0.018 = 2.8 %).
        tol = 0.03
        v_tol = 0.03 + 0.0005 / abs(v)
    else:
        # Unshocked infall: converged to 0.1 %; the table keeps 2-3 digits (0.46: +-1.1 %), so 1.5 %.
        tol = 0.015
        v_tol = 0.015
    assert got_rho == pytest.approx(rho, rel=tol)
    assert got_p == pytest.approx(pressure, rel=tol)
    assert got_v == pytest.approx(v, rel=v_tol)


def test_shock_position_at_t08(reference):
    profile = reference.profiles[0.8]
    k = int(np.argmin(np.diff(profile.v)))  # steepest velocity drop = the accretion shock
    # theory.md: shock at r ~ 0.13-0.14 (measured 0.137-0.138 for 1000 shells, 0.1363 for 6000).
    assert 0.13 < profile.r[k] < 0.14
    assert np.all(profile.u > 0.0) and np.all(np.diff(profile.node_r) > 0.0)


def test_input_validation():
    with pytest.raises(ValueError, match="n_shells"):
        evrard_reference(n_shells=10)
    with pytest.raises(ValueError, match="output_times"):
        evrard_reference(n_shells=100, t_end=1.0, output_times=(2.0,))
