"""End to end: Santa Barbara ICs at 2 x 16^3, run to z = 0 with each scheme, then the
cluster analysis finds a bound central object of the expected mass."""

import json

import numpy as np
import pytest

from disph.analysis import find_cluster, load_snapshot
from disph.cosmological_run import SantaBarbaraConfig, run_santa_barbara

pytestmark = pytest.mark.slow  # a physics run of a minute or more (see pyproject markers)


@pytest.fixture(scope="module", params=["ssph", "disph"])
def finished_run(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"sb16_{request.param}")
    config = SantaBarbaraConfig(grid_size=16, scheme=request.param, output=str(out), output_redshifts=[1.0, 0.0])
    run_santa_barbara(config, progress=False)
    return request.param, out


def test_bound_cluster_of_the_expected_mass_forms(finished_run):
    scheme, out = finished_run
    summary = json.loads((out / "run.json").read_text())["summary"]
    assert summary["finished"] and summary["snapshots"] == ["snapshot_0000.hdf5", "snapshot_0001.hdf5"]
    snap = load_snapshot(out / "snapshot_0001.hdf5")
    assert abs(snap.redshift) < 1e-9
    cluster = find_cluster(snap)
    # Bounds from what 2 x 16^3 justifies.  Measured on an idle-ish and a loaded machine alike (the
    # result does not depend on the load): default seed M200 = 9.6e14 (SSPH) / 9.8e14 (DISPH) without
    # FAST, 9.7e14 with; f_gas 0.083-0.088.  Eight seeds (2016, 1-7; both schemes, no FAST) span
    # M200 = 4.4e14-1.28e15 (mean 8.5e14, sd 2.3e14) and f_gas = 0.074-0.090, and the two schemes of
    # one seed differ by <= 5 %.  Inside R200 there are ~200 particles per species, so Poisson noise
    # alone is ~7 % on M200 and f_gas.  The 16^3 lattice lacks the small-scale power of the seed's
    # 128^3 set (M200 1.1-1.4e15, f_gas 0.093-0.098), so the low side is wider: M200 within
    # -30 % / +35 % of the measured value, R200 the matching radii, f_gas within +-12 %.
    assert 7.0e14 < cluster.m200 < 1.3e15, cluster
    assert 2250.0 < cluster.r200 < 2850.0, cluster
    assert cluster.n_inside > 300
    assert 0.075 < cluster.gas_fraction < 0.097
    # The cluster forms from the constrained peak at the box centre: the Lagrangian centroid of its
    # DM (lattice cell from the particle ID) is within one 16^3 lattice spacing (4 Mpc) of the
    # centre (measured 2.2-2.3 Mpc; the Lagrangian radius of the cluster is 15 Mpc).
    inside_dm = np.linalg.norm(snap.dm.positions - cluster.centre_min_energy, axis=1) < cluster.r200
    cell = snap.dm.particle_ids[inside_dm].astype(np.int64) - 1
    lagrangian = np.stack([cell // 16**2, (cell // 16) % 16, cell % 16], axis=1) * 4.0 - 32.0  # Mpc from centre
    assert np.linalg.norm(lagrangian.mean(axis=0)) < 4.0
    # Bound: inside R200 the energy about the mean motion, 1/2 |v - v_mean|^2 + phi with the
    # stored potentials (everything is synchronised at z = 0), is negative in total and for
    # most particles.
    x = np.vstack([snap.gas.positions, snap.dm.positions])
    v = np.vstack([snap.gas.velocities, snap.dm.velocities])
    m = np.concatenate([snap.gas.masses, snap.dm.masses])
    phi = np.concatenate([snap.gas.potential, snap.dm.potential])
    inside = np.linalg.norm(x - cluster.centre_min_energy, axis=1) < cluster.r200
    v_mean = np.average(v[inside], axis=0, weights=m[inside])
    energy = 0.5 * np.sum((v[inside] - v_mean) ** 2, axis=1) + phi[inside]
    assert np.sum(m[inside] * energy) < 0, scheme
    assert np.mean(energy < 0) > 0.8, scheme
