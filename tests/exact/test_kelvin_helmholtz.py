"""Linear KH growth rate of the McNally et al. (2012) profile (theory.md §11.3)."""

import numpy as np
import pytest

from disph.exact.kelvin_helmholtz import McNallyParameters, kh_growth_rate, mcnally_profile

K_SEED = 4.0 * np.pi


@pytest.mark.parametrize("symmetry", ["odd", "even"])
def test_compressible_growth_rate(symmetry):
    mode = kh_growth_rate(K_SEED, compressible=True, symmetry=symmetry)
    # theory.md: 2.82 (an independent calculation quotes 2.83); measured 2.832 (odd, the seeded
    # symmetry) and 2.807 (even); the two differ by the weak coupling of the two layers.  Brief: +-0.02.
    assert mode.growth_rate == pytest.approx(2.82, abs=0.02)


def test_incompressible_growth_rate():
    mode = kh_growth_rate(K_SEED, compressible=False)
    # theory.md: 3.02 (finite-difference eigenproblem and shooting agree); measured 3.026.
    assert mode.growth_rate == pytest.approx(3.02, abs=0.02)
    # Mode travels with a speed between the two streams, pulled towards the denser (slower) one.
    assert -0.5 < mode.phase_speed < 0.0


def test_thin_layer_tends_to_vortex_sheet():
    # Vortex sheet: sigma = k dU sqrt(rho1 rho2)/(rho1+rho2) = 5.924; finite width lowers it by
    # O(kL) (measured -5.6 % at L = 0.002 and -1.4 % at L = 0.0005, i.e. linear in L).
    sharp = K_SEED * 1.0 * np.sqrt(2.0) / 3.0
    thin = kh_growth_rate(K_SEED, McNallyParameters(layer_width=0.0005), compressible=False)
    assert thin.growth_rate == pytest.approx(sharp, rel=0.02)
    assert thin.growth_rate < sharp
    assert thin.omega.real == pytest.approx(K_SEED * (1.0 * 0.5 + 2.0 * -0.5) / 3.0, rel=0.03)


def test_profile_is_continuous_and_mirror_symmetric():
    y = np.linspace(0.0, 1.0, 4001, endpoint=False)
    rho, vx, drho, dvx = mcnally_profile(y)
    for edge in (0.25, 0.5, 0.75, 1.0):
        below, above = mcnally_profile(np.array([edge - 1e-12, edge + 1e-12]))[0]
        assert below == pytest.approx(above, abs=1e-9)
    mirrored = mcnally_profile(1.0 - y)
    np.testing.assert_allclose(mirrored[0], rho, atol=1e-12)
    np.testing.assert_allclose(mirrored[1], vx, atol=1e-12)
    # Analytic derivatives agree with centred differences away from the kinks at y = 0, 1/2.
    h = 1e-6
    inner = (np.abs(y - 0.5) > 0.01) & (y > 0.01) & (y < 0.99)
    numeric = (mcnally_profile(y[inner] + h)[0] - mcnally_profile(y[inner] - h)[0]) / (2 * h)
    np.testing.assert_allclose(numeric, drho[inner], atol=1e-5)
    assert rho.min() > 1.0 - 1e-12 and rho.max() < 2.0 + 1e-12
    with pytest.raises(ValueError, match="symmetry"):
        kh_growth_rate(symmetry="both")
