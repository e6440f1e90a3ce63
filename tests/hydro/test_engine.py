"""The SPH engine against an O(N^2) NumPy reference, conservation, and scheme identities."""

import numba
import numpy as np
import pytest
from reference import reference_hydro

from disph.hydro import schemes
from disph.hydro.conductivity import ConductivityParams
from disph.hydro.engine import HydroConfig, HydroSolver
from disph.ics.lattice import cubic_lattice
from disph.ics.problems import sod_tube_3d
from disph.kernels import kernel_value
from disph.particles import make_gas

SCHEME_NAMES = schemes.names()


def random_gas(n, dim, rng, uniform_u=False):
    x = np.zeros((n, 3))
    x[:, :dim] = rng.random((n, dim))
    v = np.zeros((n, 3))
    v[:, :dim] = rng.normal(0, 1, (n, dim))
    m = rng.uniform(0.5, 1.5, n) / n if not uniform_u else np.full(n, 1.0 / n)
    u = np.full(n, 2.0) if uniform_u else rng.uniform(1, 3, n)
    return make_gas(x, v, m, u, alpha_visc=rng.uniform(0.1, 1.0, n))


def compute(gas, scheme, dim, conductivity=False):
    config = HydroConfig(scheme=scheme, dim=dim, periodic=True, box_size=1.0,
                         conductivity=ConductivityParams(enabled=conductivity))
    HydroSolver(config).compute(gas)
    return gas


@pytest.mark.parametrize("scheme", SCHEME_NAMES)
@pytest.mark.parametrize("dim,n", [(1, 200), (2, 600), (3, 1200)])
def test_engine_matches_reference(scheme, dim, n):
    rng = np.random.default_rng(10 + dim)
    gas = random_gas(n, dim, rng)
    x0, v0, m0, u0, a0 = (gas.positions.copy(), gas.velocities.copy(), gas.masses.copy(),
                          gas.internal_energy.copy(), gas.alpha_visc.copy())
    compute(gas, scheme, dim, conductivity=True)
    ids = gas.ids  # the solver reorders particles; ids map back to the input order
    ref = reference_hydro(x0[ids], v0[ids], m0[ids], u0[ids], gas.smoothing_length, a0[ids], scheme, dim, 5 / 3,
                          box=(1.0, 1.0, 1.0), conductivity=True)
    # Same equations, different summation order: agreement to ~1e-13 relative.
    for name, mine in [("density", gas.density), ("pressure", gas.pressure), ("div_v", gas.div_v),
                       ("acc", gas.acceleration_hydro[:, :dim]), ("du_dt", gas.du_dt),
                       ("alpha_cond", gas.alpha_cond)]:
        scale = np.abs(ref[name]).max()
        assert np.abs(mine - ref[name]).max() <= 1e-11 * scale, name


@pytest.mark.parametrize("scheme", SCHEME_NAMES)
def test_pair_antisymmetry_conserves_momentum_and_energy(scheme):
    rng = np.random.default_rng(5)
    gas = compute(random_gas(2000, 3, rng), scheme, 3, conductivity=True)
    momentum_rate = (gas.masses[:, None] * gas.acceleration_hydro).sum(axis=0)
    energy_rate = np.sum(gas.masses * (np.einsum("ij,ij->i", gas.velocities, gas.acceleration_hydro) + gas.du_dt))
    # Round-off scale: each sum adds ~2000 terms of size |m a| ~ |m du/dt|.
    scale = np.sum(np.abs(gas.masses * gas.du_dt))
    assert np.abs(momentum_rate).max() < 1e-12 * np.sum(gas.masses * np.linalg.norm(gas.acceleration_hydro, axis=1))
    assert abs(energy_rate) < 1e-12 * scale


def test_disph_equals_ssph_for_uniform_u_and_equal_masses():
    rng = np.random.default_rng(6)
    a = compute(random_gas(1500, 3, rng, uniform_u=True), "ssph", 3)
    rng = np.random.default_rng(6)
    b = compute(random_gas(1500, 3, rng, uniform_u=True), "disph", 3)
    assert np.array_equal(a.ids, b.ids)
    # theory.md §3.2 "strong unit test": identical to round-off.
    np.testing.assert_allclose(b.acceleration_hydro, a.acceleration_hydro, rtol=0,
                               atol=1e-11 * np.abs(a.acceleration_hydro).max())
    np.testing.assert_allclose(b.du_dt, a.du_dt, rtol=0, atol=1e-11 * np.abs(a.du_dt).max())
    np.testing.assert_allclose(b.pressure, a.pressure, rtol=1e-12)


def test_disph_differs_from_ssph_for_nonuniform_u():
    rng = np.random.default_rng(7)
    a = compute(random_gas(1000, 3, rng), "ssph", 3)
    rng = np.random.default_rng(7)
    b = compute(random_gas(1000, 3, rng), "disph", 3)
    assert np.abs(b.acceleration_hydro - a.acceleration_hydro).max() > 1e-3 * np.abs(a.acceleration_hydro).max()


@pytest.mark.parametrize("scheme", SCHEME_NAMES)
def test_results_independent_of_thread_count(scheme):
    results = []
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        numba.set_num_threads(threads)
        try:
            rng = np.random.default_rng(8)
            results.append(compute(random_gas(1500, 3, rng), scheme, 3))
        finally:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    # Each particle's sums run in the same order whatever the thread: bitwise equal.
    assert np.array_equal(results[0].acceleration_hydro, results[1].acceleration_hydro)
    assert np.array_equal(results[0].du_dt, results[1].du_dt)


def test_clustered_active_particles_give_the_same_forces_on_any_thread_count():
    # A block step's active particles sit together (here the corner x, y, z < 0.3 of the box): the
    # loops hand their leaves to the threads in a balanced order, and each particle's sums are the
    # same whichever thread runs its leaf.  Bitwise equal to one thread and to the same particles'
    # values in an all-active compute.
    config = HydroConfig(scheme="disph", dim=3, periodic=True, box_size=1.0)
    full = random_gas(3000, 3, np.random.default_rng(9))
    HydroSolver(config).compute(full)
    results = []
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        numba.set_num_threads(threads)
        try:
            gas = random_gas(3000, 3, np.random.default_rng(9))
            solver = HydroSolver(config)
            solver.compute(gas)  # smoothing lengths and the tree of an all-active step
            active = np.all(gas.positions < 0.3, axis=1)
            gas.acceleration_hydro[active] = np.nan  # must be written again
            solver.compute(gas, active=active)
            results.append((gas.ids[active], gas.acceleration_hydro[active], gas.du_dt[active]))
        finally:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    assert results[0][0].size > 50
    for ids, acc, dudt in results:
        assert np.array_equal(ids, results[0][0])
        assert np.array_equal(acc, results[0][1]) and np.array_equal(dudt, results[0][2])
    order = np.argsort(full.ids)
    where = order[np.searchsorted(full.ids, results[0][0], sorter=order)]
    assert np.array_equal(results[0][1], full.acceleration_hydro[where])


@pytest.mark.parametrize(
    "field,index,value,message",
    [
        ("positions", 3, np.nan, "gas particle 3: positions"),
        ("velocities", 5, np.inf, "gas particle 5: velocities"),
        ("masses", 7, -1.0, "gas particle 7: masses"),
        ("internal_energy", 9, 0.0, "gas particle 9: internal_energy"),
    ],
)
def test_bad_input_is_named(field, index, value, message):
    gas = random_gas(300, 3, np.random.default_rng(1))
    arr = getattr(gas, field)
    if arr.ndim == 2:
        arr[index, 0] = value
    else:
        arr[index] = value
    with pytest.raises(ValueError, match=message):
        compute(gas, "disph", 3)


def test_particle_outside_periodic_box_is_named():
    gas = random_gas(300, 3, np.random.default_rng(1))
    gas.positions[11, 1] = 1.5
    with pytest.raises(ValueError, match="gas particle 11: position .* outside the periodic box"):
        compute(gas, "ssph", 3)


def test_too_few_particles_and_unknown_scheme():
    with pytest.raises(ValueError, match="cannot reach the neighbour target 128"):
        compute(random_gas(100, 3, np.random.default_rng(1)), "ssph", 3)
    with pytest.raises(ValueError, match="unknown hydro scheme 'gadget'"):
        HydroConfig(scheme="gadget")


@pytest.mark.parametrize("scheme", SCHEME_NAMES)
def test_block_step_on_the_kept_tree_equals_a_new_tree(scheme):
    """A compute with some particles active keeps the last tree (boxes refreshed after the particles
    moved, no reorder); it finds the same neighbours as a new tree, so the results agree to round-off."""
    rng = np.random.default_rng(21)
    config = HydroConfig(scheme=scheme, dim=3, periodic=True, box_size=1.0)
    gas = random_gas(1500, 3, rng)
    solver = HydroSolver(config)
    solver.compute(gas)
    # moved by ~0.2 spacings, none across the periodic boundary (a wrapped particle forces a new tree)
    gas.positions[:] = np.clip(gas.positions + rng.normal(0.0, 0.02, gas.positions.shape), 0.0, 1.0 - 1e-9)
    active = rng.random(len(gas)) < 0.3
    fresh = gas.copy()
    ids = gas.ids.copy()
    solver.compute(gas, active)
    assert np.array_equal(gas.ids, ids)  # kept tree: nothing reordered
    HydroSolver(config).compute(fresh, active[np.argsort(ids)][fresh.ids])
    back = np.argsort(fresh.ids)[gas.ids]  # fresh row of each particle of gas
    assert not np.array_equal(back, np.arange(len(gas)))  # the new tree did reorder
    for name in ("smoothing_length", "density", "pressure", "acceleration_hydro", "du_dt"):
        mine, other = getattr(gas, name)[active], getattr(fresh, name)[back][active]
        assert np.abs(mine - other).max() <= 1e-11 * np.abs(other).max(), name


def minimum_image_separations(x, rows, box):
    """x[rows] - x for every particle, each component at its nearest periodic image."""
    dx = x[rows, None, :] - x[None, :, :]
    return dx - box * np.round(dx / box)


def test_narrow_periodic_box_finds_every_minimum_image_neighbour():
    """A cross-section where a support plus half a leaf exceeds half the box (H = 0.78 of the half
    width): images about the leaf centre are not every particle's nearest ones.  The neighbour count
    of every particle is exactly the brute-force minimum-image count, the density its sum, and the
    time-step limiter's bin the minimum over the pairs r < max(H_i, H_j)."""
    problem = sod_tube_3d(16, cross_section_cells=8)
    gas, box = problem.gas, np.asarray(problem.box_size)
    solver = HydroSolver(HydroConfig(scheme="disph", dim=3, gamma=problem.gamma, periodic=True,
                                     box_size=problem.box_size))
    solver.compute(gas)
    bins = np.where(np.random.default_rng(4).random(len(gas)) < 0.01, 0, 11)  # few low bins: each pair counts
    limited = solver.limited_bins(gas, bins, 2)
    x, h = gas.positions, gas.smoothing_length
    assert h.max() > 0.7 * 0.5 * box[1:].min()  # the case in question
    for lo in range(0, len(gas), 1024):  # in chunks: (1024, N) separations at a time
        rows = np.arange(lo, min(lo + 1024, len(gas)))
        r = np.sqrt((minimum_image_separations(x, rows, box) ** 2).sum(-1))
        assert np.array_equal(gas.neighbour_count[rows], (r < h[rows, None]).sum(1))
        rho = (gas.masses[None, :] * kernel_value(r, h[rows, None], 3)).sum(1)
        # the same terms summed in another order: round-off of ~128 terms
        np.testing.assert_allclose(gas.density[rows], rho, rtol=1e-13, atol=0)
        pairs = r < np.maximum(h[rows, None], h[None, :])
        assert np.array_equal(limited[rows], np.minimum(bins[rows], 2 + np.where(pairs, bins, 99).min(1)))


@pytest.mark.parametrize("scheme", SCHEME_NAMES)
def test_engine_matches_reference_in_a_narrow_periodic_box(scheme):
    """Density and force (pairs r < max(H_i, H_j)) against the O(N^2) reference on a jittered
    lattice in a (2, 1, 1) box, 8 spacings across: supports reach 0.8 of the half width."""
    rng = np.random.default_rng(31)
    box = (2.0, 1.0, 1.0)
    x = cubic_lattice([16, 8, 8], [0.0, 0.0, 0.0], box, jitter=0.2, rng=rng)
    n = len(x)
    gas = make_gas(x, rng.normal(0, 1, (n, 3)), np.full(n, 2.0 / n), rng.uniform(1, 3, n),
                   alpha_visc=rng.uniform(0.1, 1.0, n))
    x0, v0, m0, u0, a0 = (gas.positions.copy(), gas.velocities.copy(), gas.masses.copy(),
                          gas.internal_energy.copy(), gas.alpha_visc.copy())
    HydroSolver(HydroConfig(scheme=scheme, dim=3, periodic=True, box_size=box,
                            conductivity=ConductivityParams(enabled=True))).compute(gas)
    assert gas.smoothing_length.max() > 0.7 * 0.5
    ids = gas.ids
    ref = reference_hydro(x0[ids], v0[ids], m0[ids], u0[ids], gas.smoothing_length, a0[ids], scheme, 3, 5 / 3,
                          box=box, conductivity=True)
    for name, mine in [("density", gas.density), ("acc", gas.acceleration_hydro), ("du_dt", gas.du_dt),
                       ("div_v", gas.div_v), ("alpha_cond", gas.alpha_cond)]:
        # as test_engine_matches_reference: the same sums in another order
        assert np.abs(mine - ref[name]).max() <= 1e-11 * np.abs(ref[name]).max(), name


@pytest.mark.parametrize("fraction", [0.01, 0.1])
def test_few_active_particles_get_the_all_active_results_bitwise(fraction):
    """A pass over a few active particles gathers about them, not about their whole leaves; on
    unchanged inputs it must find the same pairs in the same order as the pass over everyone:
    bitwise the same density, force and limited bins."""
    rng = np.random.default_rng(41)
    gas = random_gas(3000, 3, rng)
    solver = HydroSolver(HydroConfig(scheme="disph", dim=3, periodic=True, box_size=1.0))
    solver.compute(gas)
    bins = rng.integers(0, 8, len(gas))
    names = ("density", "pressure", "div_v", "curl_v", "balsara", "acceleration_hydro", "du_dt", "signal_velocity")
    everyone = {name: getattr(gas, name).copy() for name in names}
    limited_everyone = solver.limited_bins(gas, bins, 2)
    active = rng.random(len(gas)) < fraction
    solver.compute(gas, active)
    for name in names:
        assert np.array_equal(getattr(gas, name)[active], everyone[name][active]), name
    limited = solver.limited_bins(gas, bins, 2, active)
    assert np.array_equal(limited[active], limited_everyone[active])
    assert np.array_equal(limited[~active], bins[~active])


def test_reorder_permutes_every_field_and_refuses_a_non_permutation():
    """ParticleSet.reorder gathers each field's rows as raw words in parallel: the result is numpy's
    ``field[permutation]`` for every dtype and row shape; indices that are not a permutation of the
    particles are refused with the counts named (never a read past the arrays)."""
    from disph.particles import ParticleSet

    rng = np.random.default_rng(5)
    n = 1000
    arrays = {"positions": rng.random((n, 3)), "masses": rng.random(n), "ids": rng.integers(0, 10**9, n),
              "flag": rng.random(n) < 0.5,
              "small": rng.integers(0, 100, (n, 3)).astype(np.int8), "single": rng.random((n, 2)).astype(np.float32)}
    particles = ParticleSet(schema={k: (v.shape[1:], v.dtype) for k, v in arrays.items()},
                            arrays={k: v.copy() for k, v in arrays.items()})
    permutation = rng.permutation(n)
    particles.reorder(permutation)
    for name, values in arrays.items():
        got = particles.arrays[name]
        assert got.dtype == values.dtype and got.flags.c_contiguous and np.array_equal(got, values[permutation])
    with pytest.raises(ValueError, match="permutation of the 1000 particles, got 999 indices"):
        particles.reorder(permutation[:-1])
    with pytest.raises(ValueError, match=r"got 1000 indices in \[0, 1000\]"):
        particles.reorder(np.where(permutation == 0, n, permutation))


def _evrard_gas(n, seed):
    from disph.ics.problems import evrard_collapse

    problem = evrard_collapse(n_particles=n)
    gas = problem.gas
    rng = np.random.default_rng(seed)
    gas.velocities[:] = rng.normal(0.0, 0.3, gas.velocities.shape)
    return gas, problem.gamma


def test_density_pass_sets_count_mode_h_bitwise_as_the_solver():
    """Particles outside the 128 +- 8 window get their H in the density pass where its candidates
    hold every particle the count depends on (theory.md §1.4): every field is bitwise what the
    solver and a second density pass give, and the solver sees only the rest (here under a
    quarter of them: it would take every one without the density pass's solve)."""
    import disph.hydro.engine as engine

    gas, gamma = _evrard_gas(6000, 8)
    solver = HydroSolver(HydroConfig(scheme="disph", dim=3, gamma=gamma))
    solver.compute(gas)
    rng = np.random.default_rng(9)
    # supports off by up to 25 % both ways on a random 40 % (as a block step's drifted H)
    shaken = rng.random(len(gas)) < 0.4
    gas.smoothing_length[shaken] *= np.exp(rng.uniform(-0.22, 0.22, shaken.sum()))
    active = rng.random(len(gas)) < 0.7
    seen = {}

    def counted(label, solve):
        def wrapper(tree, positions, h, settings, flag=None, *args, **kwargs):
            seen[label] = seen.get(label, 0) + int(np.count_nonzero(flag))
            return solve(tree, positions, h, settings, flag, *args, **kwargs)
        return wrapper

    names = ("smoothing_length", "neighbour_count", "density", "pressure", "div_v", "curl_v", "balsara",
             "acceleration_hydro", "du_dt", "signal_velocity")
    results = {}
    original = engine.solve_smoothing_lengths
    for label, target in (("in pass", None), ("solver only", 0.0)):
        copy = gas.copy()
        other = HydroSolver(HydroConfig(scheme="disph", dim=3, gamma=gamma))
        if target is not None:  # the density pass's solve switched off
            other._constants = other._constants._replace(count_target=target)
        engine.solve_smoothing_lengths = counted(label, original)
        try:
            other.compute(copy, active.copy())
        finally:
            engine.solve_smoothing_lengths = original
        order = np.argsort(copy.ids)
        results[label] = {name: getattr(copy, name)[order] for name in names}
    for name in names:
        assert np.array_equal(results["in pass"][name], results["solver only"][name]), name
    assert seen["solver only"] > 1000  # the shaken active particles outside the window
    assert seen.get("in pass", 0) < 0.25 * seen["solver only"]


def test_limiter_matches_brute_force_in_an_open_box():
    """min(bin_i, 2 + min_j bin_j) over the pairs r < max(H_i, H_j) of flagged particles, against an
    O(N^2) scan: the limiter's candidates narrowed per group of particles keep every pair."""
    gas, gamma = _evrard_gas(4000, 10)
    solver = HydroSolver(HydroConfig(scheme="disph", dim=3, gamma=gamma))
    solver.compute(gas)
    rng = np.random.default_rng(11)
    bins = np.where(rng.random(len(gas)) < 0.02, 0, rng.integers(3, 12, len(gas)))  # few low bins
    flag = rng.random(len(gas)) < 0.5
    limited = solver.limited_bins(gas, bins, 2, flag)
    x, h = gas.positions, gas.smoothing_length
    expected = np.empty_like(bins)
    for lo in range(0, len(gas), 500):  # (500, N) separations at a time
        rows = slice(lo, min(lo + 500, len(gas)))
        r = np.sqrt(((x[rows, None, :] - x[None, :, :]) ** 2).sum(-1))
        pairs = r < np.maximum(h[rows, None], h[None, :])
        expected[rows] = np.minimum(bins[rows], 2 + np.where(pairs, bins[None, :], 99).min(1))
    assert np.array_equal(limited[flag], expected[flag])
    assert np.array_equal(limited[~flag], bins[~flag])
    assert (limited[flag] < bins[flag]).sum() > 100  # the low bins limit many of the flagged
