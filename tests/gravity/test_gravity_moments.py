"""Cell moments and the softened multipole expansion of one cell (theory.md §6.2)."""

import numpy as np

from disph.gravity import build_gravity_tree
from disph.gravity.walk import _quadrupole_term


def test_moments_of_every_node_match_numpy():
    rng = np.random.default_rng(2)
    n = 3000
    x = rng.normal(size=(n, 3)) * [1.0, 2.0, 0.5]
    m = rng.uniform(0.1, 1.0, n)
    eps = rng.uniform(0.01, 0.1, n)
    tree, mom = build_gravity_tree(x, m, eps, leaf_size=8)
    nodes = rng.choice(tree.num_nodes, 200, replace=False)
    nodes[0] = 0  # the root, built from all its children
    for node in nodes:
        members = tree.order[tree.node_start[node]:tree.node_start[node] + tree.node_count[node]]
        mass = m[members].sum()
        com = (m[members, None] * x[members]).sum(0) / mass
        d = x[members] - com
        s = np.einsum("i,ij,ik->jk", m[members], d, d)
        # Leaves sum directly, parents shift children (parallel-axis theorem): equal to rounding.
        np.testing.assert_allclose(mom.mass[node], mass, rtol=1e-13)
        np.testing.assert_allclose(mom.centre_of_mass[node], com, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(mom.eps2_mean[node], (m[members] * eps[members] ** 2).sum() / mass, rtol=1e-12)
        assert mom.eps2_min[node] == (eps[members] ** 2).min()
        assert mom.eps2_max[node] == (eps[members] ** 2).max()
        packed = s[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]
        np.testing.assert_allclose(mom.second_moment[node], packed, rtol=1e-10, atol=1e-12 * np.abs(packed).max())


def cell_field(target, eps_target, x, m, eps, use_trace=True, use_quadrupole=True):
    """Expansion of one cell about its centre of mass, through the walk's own cell term."""
    mass = m.sum()
    com = (m[:, None] * x).sum(0) / mass
    e2 = (m * eps**2).sum() / mass
    d = x - com
    s = np.einsum("i,ij,ik->jk", m, d, d)
    if not use_quadrupole:
        s[:] = 0.0
    trace_s = np.trace(s) if use_trace else 0.0
    dx, dy, dz = target - com
    rinv = 1.0 / np.sqrt(dx * dx + dy * dy + dz * dz + eps_target**2 + e2)
    ax, ay, az, phi = _quadrupole_term(dx, dy, dz, rinv, mass, 3 * s[0, 0], 3 * s[0, 1], 3 * s[0, 2], 3 * s[1, 1],
                                       3 * s[1, 2], 3 * s[2, 2], 1.5 * trace_s)
    return np.array([ax, ay, az]), phi


def exact_field(target, eps_target, x, m, eps):
    r = target - x
    r2 = (r**2).sum(1) + eps_target**2 + eps**2
    return -(m[:, None] * r / r2[:, None] ** 1.5).sum(0), -(m / np.sqrt(r2)).sum()


def test_cell_expansion_converges_at_third_order_and_needs_the_trace_term():
    rng = np.random.default_rng(9)
    x = rng.uniform(-0.5, 0.5, size=(200, 3)) * [1.0, 0.6, 0.3]  # anisotropic: a real quadrupole
    m = rng.uniform(0.5, 1.5, 200)
    eps = np.full(200, 0.05)  # equal eps: the expansion in dx alone
    direction = np.array([0.6, 0.48, 0.64])
    quad_err, mono_err = [], []
    for distance in (4.0, 8.0, 16.0):
        target = distance * direction
        exact_a, _ = exact_field(target, 0.05, x, m, eps)
        quad_a, _ = cell_field(target, 0.05, x, m, eps)
        mono_a, _ = cell_field(target, 0.05, x, m, eps, use_quadrupole=False)
        quad_err.append(np.linalg.norm(quad_a - exact_a) / np.linalg.norm(exact_a))
        mono_err.append(np.linalg.norm(mono_a - exact_a) / np.linalg.norm(exact_a))
    # Relative errors: monopole O((l/d)^2), quadrupole O((l/d)^3); doubling d divides them by 4 and 8.
    assert 3.0 < mono_err[0] / mono_err[1] < 5.0 and 3.0 < mono_err[1] / mono_err[2] < 5.0, mono_err
    assert 6.0 < quad_err[0] / quad_err[1] < 10.0 and 6.0 < quad_err[1] / quad_err[2] < 10.0, quad_err
    assert quad_err[0] < mono_err[0] / 5

    # Softening comparable to the distance: the Laplacian of 1/R is not zero, so dropping tr(S)
    # (as a traceless quadrupole would) leaves an error the raw moment does not have.
    target = 2.0 * direction
    soft = 1.5
    exact_a, exact_phi = exact_field(target, soft, x, m, eps)
    raw_a, raw_phi = cell_field(target, soft, x, m, eps)
    traceless_a, traceless_phi = cell_field(target, soft, x, m, eps, use_trace=False)
    raw_err = np.linalg.norm(raw_a - exact_a)
    traceless_err = np.linalg.norm(traceless_a - exact_a)
    assert raw_err < traceless_err / 10, (raw_err, traceless_err)
    assert abs(raw_phi - exact_phi) < abs(traceless_phi - exact_phi) / 10


def test_mass_weighted_softening_cancels_the_first_order_softening_error():
    # Cell of particles at one point with unequal eps: only the softening enters the expansion.
    # With <eps^2> mass-weighted the error is second order in the eps^2 spread (SM2012).
    m = np.array([1.0, 3.0])
    x = np.zeros((2, 3))
    eps = np.array([0.1, 0.4])
    target = np.array([1.0, 0.0, 0.0])
    exact_a, _ = exact_field(target, 0.05, x, m, eps)
    weighted_a, _ = cell_field(target, 0.05, x, m, eps)
    e2_plain = np.mean(eps**2)
    r2 = 1.0 + 0.05**2 + e2_plain
    plain_a = -m.sum() * target / r2**1.5
    weighted_err = np.linalg.norm(weighted_a - exact_a)
    plain_err = np.linalg.norm(plain_a - exact_a)
    assert weighted_err < plain_err / 5, (weighted_err, plain_err)
