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
    summary = json.loads((out / "run.json").read_text())
    assert summary["finished"] and summary["snapshots"] == ["snapshot_0000.hdf5", "snapshot_0001.hdf5"]
    snap = load_snapshot(out / "snapshot_0001.hdf5")
    assert abs(snap.redshift) < 1e-9
    cluster = find_cluster(snap)
    # The constraint (physics.md §8.1) targets the SB cluster, M200 ~ 1.1-1.4e15 Msun and
    # R200 ~ 2.7-2.9 Mpc at high resolution.  At 2 x 16^3 a particle weighs 4.4e12 Msun, so
    # allow a factor ~2.5 either way (measured: DISPH M200 = 1.5e15, R200 = 2.98 Mpc).
    assert 5e14 < cluster.m200 < 3e15, cluster
    assert 2000.0 < cluster.r200 < 3800.0, cluster
    assert cluster.n_inside > 150
    # Gas fraction near the cosmic 0.1 (seed: 0.093-0.098; coarse runs lose a little).
    assert 0.05 < cluster.gas_fraction < 0.12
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
