"""Sedov-Taylor similarity solution: xi0 table, energy and mass integrals, jump conditions."""

import numpy as np
import pytest

from disph.exact.sedov import sedov_profile, sedov_shock_radius, sedov_solution, sedov_xi0

# theory.md §11.2 (3D: Sedov 1959's 1.033 for gamma = 1.4; 1.15167 for 5/3).
XI0_TABLE = [(5.0 / 3.0, 3, 1.15167), (1.4, 3, 1.0328), (5.0 / 3.0, 2, 1.1538), (1.4, 2, 1.0040)]
CASES = [(g, d) for g, d, _ in XI0_TABLE]


@pytest.mark.parametrize(("gamma", "dim", "expected"), XI0_TABLE)
def test_xi0_matches_table(gamma, dim, expected):
    # Brief: 1e-3 relative (the table itself is given to 4-6 digits).
    assert sedov_xi0(gamma, dim) == pytest.approx(expected, rel=1e-3)


def _radial_integrals(gamma, dim, energy=2.0, rho0=0.5, t=0.3):
    radius = sedov_shock_radius(energy, rho0, t, gamma, dim)
    r = np.linspace(0.0, radius, 200_001)
    rho, v, p = sedov_profile(r, t, energy, rho0, gamma, dim)
    area = (2.0 * np.pi if dim == 2 else 4.0 * np.pi) * r ** (dim - 1)
    total_energy = np.trapezoid((0.5 * rho * v * v + p / (gamma - 1.0)) * area, r)
    mass = np.trapezoid(rho * area, r)
    swept_mass = rho0 * (2.0 * np.pi if dim == 2 else 4.0 * np.pi) * radius**dim / dim
    return total_energy / energy, mass / swept_mass


@pytest.mark.parametrize(("gamma", "dim"), CASES)
def test_profile_carries_the_blast_energy_and_the_swept_mass(gamma, dim):
    energy_ratio, mass_ratio = _radial_integrals(gamma, dim)
    # Energy fixes xi0, so this checks profile sampling + scaling (brief: 1e-3; measured ~3e-6).
    assert energy_ratio == pytest.approx(1.0, abs=1e-3)
    # Mass is NOT used in the construction: an independent check of the ODE solution.
    assert mass_ratio == pytest.approx(1.0, abs=1e-4)


@pytest.mark.parametrize(("gamma", "dim"), CASES)
def test_strong_shock_jump_and_centre_limit(gamma, dim):
    energy, rho0, t = 1.0, 1.0, 0.05
    radius = sedov_shock_radius(energy, rho0, t, gamma, dim)
    shock_speed = 2.0 / (dim + 2.0) * radius / t
    rho, v, p = sedov_profile(np.array([radius * (1.0 - 1e-9), radius * (1.0 + 1e-9)]), t, energy, rho0, gamma, dim)
    # Strong-shock Rankine-Hugoniot values behind the shock, undisturbed cold gas ahead.
    assert rho[0] == pytest.approx((gamma + 1.0) / (gamma - 1.0) * rho0, rel=1e-6)
    assert v[0] == pytest.approx(2.0 / (gamma + 1.0) * shock_speed, rel=1e-6)
    assert p[0] == pytest.approx(2.0 / (gamma + 1.0) * rho0 * shock_speed**2, rel=1e-6)
    assert (rho[1], v[1], p[1]) == (rho0, 0.0, 0.0)
    # Centre: v -> 2 r / ((D+2) gamma t) (homologous core), density -> 0, pressure finite.
    r_small = np.array([1e-4, 1e-2]) * radius
    rho_c, v_c, p_c = sedov_profile(r_small, t, energy, rho0, gamma, dim)
    np.testing.assert_allclose(v_c, 2.0 * r_small / ((dim + 2.0) * gamma * t), rtol=1e-4)
    assert rho_c[0] < 1e-6 * rho0 and p_c[0] == pytest.approx(p_c[1], rel=1e-3)


def test_shock_radius_scaling_and_input_checks():
    r1 = sedov_shock_radius(1.0, 1.0, 1.0, 5.0 / 3.0, 3)
    assert r1 == pytest.approx(1.15167, rel=1e-3)
    # R ~ (E t^2 / rho0)^(1/(D+2)).
    assert sedov_shock_radius(32.0, 1.0, 1.0, 5.0 / 3.0, 3) == pytest.approx(2.0 * r1, rel=1e-12)
    assert sedov_shock_radius(1.0, 1.0, 4.0, 1.4, 2) == pytest.approx(2.0 * sedov_xi0(1.4, 2), rel=1e-12)
    with pytest.raises(ValueError, match="dim"):
        sedov_xi0(5.0 / 3.0, 1)
    with pytest.raises(ValueError, match="gamma"):
        sedov_xi0(1.0, 3)
    with pytest.raises(ValueError, match="t ="):
        sedov_profile(np.array([0.1]), 0.0, 1.0, 1.0, 5.0 / 3.0, 3)
    solution = sedov_solution(5.0 / 3.0, 3)
    assert np.all(np.diff(solution.xi) > 0.0) and solution.xi[-1] == 1.0
