"""yt reads our snapshots with every particle and physical positions and densities.

Runs only where yt is installed (it is not a test dependency: heavy) and numpy < 2.4 (yt 4.4.3's
SWIFT frontend calls int() on the length-1 Dimension array that swiftsimio requires).  yt ignores
the per-dataset exponents of velocities and specific energies, so those are not checked.
"""

import numpy as np
import pytest

yt = pytest.importorskip("yt")
if tuple(int(p) for p in np.__version__.split(".")[:2]) >= (2, 4):
    pytest.skip("yt 4.4.3 cannot load SWIFT-layout files with numpy >= 2.4", allow_module_level=True)

from disph.io import snapshot  # noqa: E402 (after the module-level skips)


@pytest.mark.parametrize("redshift", [3.0, 0.0])
def test_yt_keeps_every_particle_with_physical_positions_and_densities(tmp_path, redshift):
    a = 1.0 / (1.0 + redshift)
    rng = np.random.default_rng(3)
    n = 500
    positions = rng.normal(0.0, 300.0 * a, (n, 3))  # centred on the run's origin: half at negative x
    gas = {"positions": positions, "velocities": np.zeros((n, 3)), "masses": np.full(n, 1e9),
           "particle_ids": np.arange(n), "smoothing_length": np.full(n, 50.0 * a),
           "internal_energy": np.full(n, 1e4), "density": rng.uniform(1e3, 1e6, n)}
    path = tmp_path / "snapshot_0000.hdf5"
    snapshot.write_snapshot(path, time=0.1, redshift=redshift, scale_factor=a, gas=gas, dm={},
                            cosmology={"h": 0.5, "Omega_m": 1.0, "Omega_b": 0.1, "Omega_lambda": 0.0})
    shift = snapshot.read_snapshot(path).shift
    yt.set_log_level(50)
    ds = yt.load(str(path))
    data = ds.all_data()
    assert abs(ds.current_redshift - redshift) < 1e-9
    ids = data["PartType0", "ParticleIDs"].d.astype(np.int64)
    assert np.array_equal(np.sort(ids), np.arange(n))  # every particle kept
    order = np.argsort(ids)
    x = data["PartType0", "Coordinates"].to("kpc").d[order] - shift
    # yt's kpc and Msun differ from ours by < 3e-5 (constants), hence the tolerances
    np.testing.assert_allclose(x, positions, rtol=0, atol=3e-5 * 2 * float(np.max(shift)))
    rho = data["PartType0", "Densities"].to("Msun/kpc**3").d[order]
    np.testing.assert_allclose(rho, gas["density"], rtol=1e-4)
