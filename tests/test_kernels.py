"""Kernel normalisation and derivatives (theory.md §1.1–1.2)."""

import numpy as np
import pytest
from scipy import integrate

from disph.kernels import kernel_derivative, kernel_dh, kernel_gamma, kernel_value

SHELL = {1: lambda r: 2.0, 2: lambda r: 2 * np.pi * r, 3: lambda r: 4 * np.pi * r**2}


@pytest.mark.parametrize("kernel", ["wendland_c4", "cubic_spline"])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_normalised(kernel, dim):
    support = 0.7
    total, _ = integrate.quad(lambda r: kernel_value(np.array(r), support, dim, kernel) * SHELL[dim](r), 0, support,
                              points=[0.5 * support], epsabs=1e-13)
    assert abs(total - 1.0) < 1e-10


@pytest.mark.parametrize("kernel", ["wendland_c4", "cubic_spline"])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_derivatives_match_finite_differences(kernel, dim):
    r = np.linspace(0.01, 1.19, 97)
    support, eps = 1.2, 1e-6
    dr = (kernel_value(r + eps, support, dim, kernel) - kernel_value(r - eps, support, dim, kernel)) / (2 * eps)
    dh = (kernel_value(r, support + eps, dim, kernel) - kernel_value(r, support - eps, dim, kernel)) / (2 * eps)
    # central differences: O(eps^2) truncation plus ~1e-16/eps round-off
    np.testing.assert_allclose(kernel_derivative(r, support, dim, kernel), dr, atol=1e-8)
    np.testing.assert_allclose(kernel_dh(r, support, dim, kernel), dh, atol=1e-8)


def test_compact_support_and_known_values():
    assert kernel_value(np.array([1.0, 1.5]), 1.0, 3).tolist() == [0.0, 0.0]
    assert abs(kernel_value(np.array([0.0]), 1.0, 3)[0] - 495 / (32 * np.pi)) < 1e-14  # theory.md §1.1
    assert abs(kernel_gamma("wendland_c4", 3) - 2.207940) < 1e-6
    with pytest.raises(ValueError, match="unknown kernel"):
        kernel_value(np.array([0.1]), 1.0, 3, "gauss")
