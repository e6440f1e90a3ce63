"""The synthetic cluster used to time the analysis: the particles it promises, with the entropy it prescribes."""

import numpy as np
import pytest

from disph.analysis.sph import gas_entropy
from disph.analysis.synthetic import SYNTHETIC_PAIR_MASS, synthetic_cluster

N_PER_SPECIES = 6000
N_CLUMPS = 3


@pytest.fixture(scope="module")
def cluster():
    return synthetic_cluster(N_PER_SPECIES, seed=4, n_clumps=N_CLUMPS, background=False)


def test_counts_masses_and_ids(cluster):
    snap, truth = cluster
    assert snap.gas.count == snap.dm.count == N_PER_SPECIES
    assert truth["n_background"] == 0 and truth["clump_masses"].size == N_CLUMPS
    n_clump = N_PER_SPECIES - truth["n_halo"]
    assert n_clump * SYNTHETIC_PAIR_MASS == pytest.approx(truth["clump_masses"].sum(), rel=1e-12)
    # 10 % of each pair is gas; the two species' ids do not overlap
    assert snap.gas.masses.sum() / (snap.gas.masses.sum() + snap.dm.masses.sum()) == pytest.approx(0.1, rel=1e-12)
    assert np.unique(np.concatenate([snap.gas.particle_ids, snap.dm.particle_ids])).size == 2 * N_PER_SPECIES
    # without a background the halo holds every particle outside the clumps, out to 2 R200
    halo = snap.dm.positions[: truth["n_halo"]]
    assert np.linalg.norm(halo, axis=1).max() <= 2.0 * truth["r200"] * (1 + 1e-12)


def test_gas_carries_the_prescribed_entropy_at_its_stored_density(cluster):
    # u was set from the stored SSPH density, so the entropy read back is the target to round-off
    # (s ~ -7..-2, float64 exp/log: |error| ~ 1e-15).
    snap, truth = cluster
    s = gas_entropy(snap)
    n_halo = truth["n_halo"]
    r = np.linalg.norm(snap.gas.positions[:n_halo], axis=1)
    np.testing.assert_allclose(s[:n_halo], -4.0 + np.log1p((r / 150.0) ** 1.1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(s[n_halo:], -7.0, rtol=0, atol=1e-12)
    assert snap.gas.density is not None and snap.gas.smoothing_length is not None
