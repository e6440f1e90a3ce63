"""The viscosity switches the seed fixes (theory.md §4.1-4.3), against hand-computed cases.

Morris & Monaghan (1997) alpha with the Rosswog et al. (2000) source, alpha in [0.1, 1], decay
time tau = H / (2 x 0.2 c), implicit update; Balsara (1995) limiter; Monaghan (1997) pair term.
"""

import numpy as np
import pytest

from disph.hydro.viscosity import (
    ViscosityParams,
    balsara_factor,
    update_alpha,
    viscosity_pair,
)


def _alpha_after(alpha, div_v, c, h, dt, **params):
    a = np.array([alpha], dtype=float)
    update_alpha(a, np.array([div_v], float), np.array([c], float), np.array([h], float), dt, ViscosityParams(**params))
    return float(a[0])


def test_paper_values_are_the_defaults():
    p = ViscosityParams()
    assert (p.alpha_min, p.alpha_max, p.decay_constant, p.beta) == (0.1, 1.0, 0.2, 3.0)
    assert p.time_dependent and p.rosswog and p.balsara


def test_rosswog_source_rises_slower_near_alpha_max_than_plain_morris_monaghan():
    # tau = H / (2 C c) = 0.4 / (2 x 0.2 x 1) = 1; S_hat = max(-div v, 0) = 2; dt = 0.1
    # Rosswog: (0.1 + 0.1 (0.1/1 + 2 x 1)) / (1 + 0.1 (1 + 2)) = 0.31 / 1.3
    assert _alpha_after(0.1, -2.0, 1.0, 0.4, 0.1) == pytest.approx(0.31 / 1.3, rel=1e-14)
    # plain Morris & Monaghan: (0.1 + 0.1 (0.1 + 2)) / (1 + 0.1) = 0.31 / 1.1
    assert _alpha_after(0.1, -2.0, 1.0, 0.4, 0.1, rosswog=False) == pytest.approx(0.31 / 1.1, rel=1e-14)
    # starting at 0.9 the Rosswog factor (alpha_max - alpha) nearly stops the rise:
    # (0.9 + 0.1 (0.1 + 2)) / 1.3 = 1.11 / 1.3 = 0.8538..., a fall (the decay wins)
    assert _alpha_after(0.9, -2.0, 1.0, 0.4, 0.1) == pytest.approx(1.11 / 1.3, rel=1e-14)


def test_decay_time_is_half_the_support_over_0_2_c():
    # expanding flow: no source.  c = 2, H = 0.4 -> tau = 0.4 / (2 x 0.2 x 2) = 0.5; dt = 0.05:
    # (1 + 0.05 x 0.1 / 0.5) / (1 + 0.05 / 0.5) = 1.01 / 1.1
    assert _alpha_after(1.0, 1.0, 2.0, 0.4, 0.05) == pytest.approx(1.01 / 1.1, rel=1e-14)
    # many short implicit steps follow the exponential decay alpha_min + 0.9 exp(-t / tau)
    a = np.array([1.0])
    for _ in range(2000):
        update_alpha(a, np.array([1.0]), np.array([2.0]), np.array([0.4]), 0.5 / 2000, ViscosityParams())
    assert a[0] == pytest.approx(0.1 + 0.9 * np.exp(-1.0), rel=2e-4)  # first-order implicit: error ~ dt / 2 tau


def test_alpha_stays_within_0_1_and_1():
    # plain MM with a huge source would overshoot: (0.9 + 1 (0.1 + 100)) / 2 = 50.5 -> clipped to 1
    assert _alpha_after(0.9, -100.0, 1.0, 0.4, 1.0, rosswog=False) == 1.0
    # the Rosswog form tends to alpha_max from below for any step and never exceeds it
    assert 0.99 < _alpha_after(0.1, -1e6, 1.0, 0.4, 1.0) <= 1.0
    # below alpha_min (e.g. from an old file) -> decays towards it and is clipped up to it
    assert _alpha_after(0.05, 1.0, 1.0, 0.4, 0.01) == 0.1
    # a very long step without source lands on alpha_min
    assert _alpha_after(0.7, 0.0, 1.0, 0.4, 1e9) == pytest.approx(0.1 + 0.6e-9, rel=1e-12)  # (0.7 + 1e8) / (1 + 1e9)


def test_inactive_particles_keep_alpha_and_constant_alpha_is_alpha_max():
    a = np.array([0.5, 0.5])
    update_alpha(a, np.array([-2.0, -2.0]), np.ones(2), np.full(2, 0.4), 0.1, ViscosityParams(),
                 active=np.array([True, False]))
    assert a[0] == pytest.approx((0.5 + 0.1 * (0.1 + 2.0)) / 1.3, rel=1e-14) and a[1] == 0.5
    b = np.array([0.3, 0.3])
    update_alpha(b, np.zeros(2), np.ones(2), np.ones(2), 0.1, ViscosityParams(time_dependent=False))
    assert np.all(b == 1.0)


def test_balsara_factor_hand_cases():
    # F = |div v| / (|div v| + |curl v| + 1e-4 c / H)
    assert balsara_factor(-3.0, 0.0, 1.0, 1.0) == pytest.approx(3.0 / 3.0001, rel=1e-14)  # pure compression
    assert balsara_factor(0.0, 5.0, 1.0, 1.0) == 0.0  # pure shear: no viscosity
    assert balsara_factor(1.0, 1.0, 2.0, 0.5) == pytest.approx(1.0 / (2.0 + 4e-4), rel=1e-14)
    assert balsara_factor(2.0, -6.0, 0.0, 1.0) == pytest.approx(0.25, rel=1e-14)  # |curl| enters


def test_pair_term_hand_case():
    # Pi = -(alpha_i + alpha_j)/4 v_sig w / rho_mean x mean Balsara, v_sig = c_i + c_j - 3 w
    # w = -1, c = 1, 1, rho = 1, 3, alpha = 1, 0.5, F = 1, 0.5:
    # v_sig = 5, Pi = -(1.5/4) 5 (-1) / 2 x 0.75 = 0.703125
    assert viscosity_pair(-1.0, 1.0, 1.0, 1.0, 3.0, 1.0, 0.5, 1.0, 0.5, 3.0) == pytest.approx(0.703125, rel=1e-14)
    assert viscosity_pair(1.0, 1.0, 1.0, 1.0, 3.0, 1.0, 0.5, 1.0, 0.5, 3.0) == 0.0  # receding pair
