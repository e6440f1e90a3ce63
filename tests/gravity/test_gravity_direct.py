"""Direct summation with the symmetrised Plummer softening (theory.md §6.1)."""

import numpy as np

from disph.gravity import direct_accelerations, potential_energy


def numpy_reference(x, m, eps, G):
    """O(N^2) broadcasting evaluation of theory.md §6.1, self pairs excluded."""
    dx = x[:, None, :] - x[None, :, :]
    r2 = (dx**2).sum(-1) + eps[:, None] ** 2 + eps[None, :] ** 2
    inv = 1.0 / np.sqrt(r2)
    np.fill_diagonal(inv, 0.0)
    acc = -G * np.einsum("ij,ijk->ik", m[None, :] * inv**3, dx)
    pot = -G * (m[None, :] * inv).sum(1)
    return acc, pot


def test_two_bodies_unequal_softening_pair_formula():
    # Exact pair: a_1 = -G m_2 r_12 / (r^2 + eps_1^2 + eps_2^2)^(3/2), no factor 1/2 (theory.md §6.1).
    x = np.array([[0.0, 0.0, 0.0], [0.3, -0.4, 1.2]])
    m = np.array([2.0, 5.0])
    eps = np.array([0.05, 0.7])
    G = 4.3e-6
    acc, pot = direct_accelerations(x, m, eps, G=G)
    r12 = x[0] - x[1]
    s2 = r12 @ r12 + eps[0] ** 2 + eps[1] ** 2
    np.testing.assert_allclose(acc[0], -G * m[1] * r12 / s2**1.5, rtol=1e-14)
    np.testing.assert_allclose(pot, [-G * m[1] / np.sqrt(s2), -G * m[0] / np.sqrt(s2)], rtol=1e-14)
    # Equal and opposite pair forces although eps_1 != eps_2 (the symmetrisation's point).
    np.testing.assert_allclose(m[0] * acc[0], -m[1] * acc[1], rtol=1e-14)


def test_matches_numpy_reference_and_conserves_momentum():
    rng = np.random.default_rng(3)
    n = 400
    x = rng.normal(size=(n, 3))
    m = rng.uniform(0.5, 2.0, n)
    eps = rng.uniform(0.01, 0.2, n)
    acc, pot = direct_accelerations(x, m, eps, G=2.0)
    ref_acc, ref_pot = numpy_reference(x, m, eps, 2.0)
    # Same sums in another order: agreement to rounding (1e-12 relative leaves 4 orders of headroom).
    np.testing.assert_allclose(acc, ref_acc, rtol=1e-12, atol=1e-12 * np.abs(ref_acc).max())
    np.testing.assert_allclose(pot, ref_pot, rtol=1e-12)
    # Pairwise antisymmetry => total force zero to rounding of the N-term sums.
    total = (m[:, None] * acc).sum(0)
    assert np.abs(total).max() < 1e-13 * (m[:, None] * np.abs(acc)).sum()


def test_targets_index_array_and_mask_agree_with_full():
    rng = np.random.default_rng(4)
    x = rng.normal(size=(300, 3))
    m = np.ones(300)
    eps = 0.05
    acc, pot = direct_accelerations(x, m, eps)
    idx = np.array([17, 3, 250, 3])
    sub_acc, sub_pot = direct_accelerations(x, m, eps, targets=idx)
    np.testing.assert_array_equal(sub_acc, acc[idx])
    np.testing.assert_array_equal(sub_pot, pot[idx])
    mask = np.zeros(300, dtype=bool)
    mask[[5, 100]] = True
    mask_acc, _ = direct_accelerations(x, m, eps, targets=mask)
    np.testing.assert_array_equal(mask_acc, acc[[5, 100]])


def test_coincident_particles_are_finite_and_potential_energy():
    # Softened: two particles at the same point feel no force from each other, a finite potential.
    x = np.zeros((3, 3))
    x[2] = [1.0, 0.0, 0.0]
    m = np.array([1.0, 2.0, 3.0])
    eps = np.array([0.1, 0.2, 0.3])
    acc, pot = direct_accelerations(x, m, eps)
    assert np.all(np.isfinite(acc))
    s01 = np.sqrt(0.1**2 + 0.2**2)
    s02 = np.sqrt(1.0 + 0.1**2 + 0.3**2)
    s12 = np.sqrt(1.0 + 0.2**2 + 0.3**2)
    np.testing.assert_allclose(pot[0], -(2.0 / s01 + 3.0 / s02), rtol=1e-14)
    # E = 1/2 sum m_i phi_i = -sum_{i<j} m_i m_j / s_ij.
    expected = -(1.0 * 2.0 / s01 + 1.0 * 3.0 / s02 + 2.0 * 3.0 / s12)
    np.testing.assert_allclose(potential_energy(m, pot), expected, rtol=1e-14)
