"""Snapshot container and SWIFT-layout reader: units, a-scaling, kernel gamma, bad input."""

import math

import numpy as np
import pytest
from analysis_testdata import write_swift_snapshot

from disph.analysis import (
    AnalysisWarning,
    Snapshot,
    find_cluster,
    find_snapshots,
    load_snapshot,
)
from disph.analysis.halo import minimum_energy_centre
from disph.analysis.potential import particle_softening_squared
from disph.analysis.snapshot import GasParticles, ParticleSpecies
from disph.cosmology import background_density, cosmic_time
from disph.thermo import entropy, temperature
from disph.units import GYR_PER_TIME_UNIT


def _random_snapshot(rng, n=300, redshift=1.0, with_potential=True):
    gas = GasParticles(
        positions=rng.normal(scale=500.0, size=(n, 3)), velocities=rng.normal(scale=300.0, size=(n, 3)),
        masses=rng.uniform(1e8, 2e8, n), particle_ids=np.arange(n), internal_energy=rng.uniform(1e3, 1e6, n),
        density=rng.uniform(10.0, 1e5, n), smoothing_length=rng.uniform(10.0, 200.0, n),
        potential=rng.uniform(-1e6, -1e5, n) if with_potential else None, softening=np.full(n, 7.5))
    dm = ParticleSpecies(
        positions=rng.normal(scale=500.0, size=(n, 3)), velocities=rng.normal(scale=300.0, size=(n, 3)),
        masses=np.full(n, 1e9), particle_ids=np.arange(n, 2 * n),
        potential=rng.uniform(-1e6, -1e5, n) if with_potential else None, softening=np.full(n, 15.0))
    return Snapshot(gas=gas, dm=dm, redshift=redshift, time=cosmic_time(redshift), label="x")


def test_round_trip_converts_units_and_comoving_storage(tmp_path):
    # Stored in Mpc / 1e10 Msun / Mpc/(km/s), comoving with SWIFT's a-exponents at a = 0.5:
    # reading back must give the physical kpc / Msun / km/s values to round-off.
    rng = np.random.default_rng(3)
    snap = _random_snapshot(rng)
    path = tmp_path / "snapshot_0001.hdf5"
    write_swift_snapshot(path, snap)
    back = load_snapshot(path)
    assert back.redshift == pytest.approx(1.0) and back.scale_factor == pytest.approx(0.5)
    assert back.time == pytest.approx(snap.time, rel=1e-12)
    assert back.label == tmp_path.name
    for name in ("positions", "velocities", "masses", "internal_energy", "density", "smoothing_length", "potential",
                 "softening"):
        np.testing.assert_allclose(getattr(back.gas, name), getattr(snap.gas, name), rtol=1e-12, err_msg=name)
    for name in ("positions", "velocities", "masses", "potential", "softening"):
        np.testing.assert_allclose(getattr(back.dm, name), getattr(snap.dm, name), rtol=1e-12, err_msg=name)
    np.testing.assert_array_equal(back.gas.particle_ids, snap.gas.particle_ids)
    assert back.gas.mean_molecular_weight == 0.59
    assert back.h == 0.5 and back.gamma == pytest.approx(5.0 / 3.0)


def test_missing_kernel_gamma_uses_wendland_c4_value(tmp_path):
    # Files state h = H / gamma_K; without "Kernel gamma" the reader assumes 2.207940 (3D Wendland C4).
    rng = np.random.default_rng(4)
    snap = _random_snapshot(rng)
    path = tmp_path / "snapshot_0000.hdf5"
    write_swift_snapshot(path, snap, kernel_gamma=None)
    np.testing.assert_allclose(load_snapshot(path).gas.smoothing_length, snap.gas.smoothing_length, rtol=1e-12)


@pytest.mark.parametrize("missing", ["PartType0/InternalEnergies", "PartType1/Coordinates", "PartType0/ParticleIDs"])
def test_missing_required_dataset_names_file_and_field(tmp_path, missing):
    snap = _random_snapshot(np.random.default_rng(5))
    path = tmp_path / "snapshot_0002.hdf5"
    write_swift_snapshot(path, snap, omit=(missing,))
    with pytest.raises(ValueError) as info:
        load_snapshot(path)
    assert str(path) in str(info.value) and missing.split("/")[1] in str(info.value)


def test_missing_unit_exponent_is_an_error(tmp_path):
    snap = _random_snapshot(np.random.default_rng(6))
    path = tmp_path / "snapshot_0003.hdf5"
    write_swift_snapshot(path, snap, omit_attribute=("PartType1/Masses", "U_M exponent"))
    with pytest.raises(ValueError, match="U_M exponent"):
        load_snapshot(path)


def test_find_snapshots_orders_by_number(tmp_path):
    for name in ("snapshot_0010.hdf5", "snapshot_0002.hdf5", "snapshot_0100.hdf5", "other.hdf5"):
        (tmp_path / name).write_bytes(b"")
    assert [p.name for p in find_snapshots(tmp_path)] == ["snapshot_0002.hdf5", "snapshot_0010.hdf5",
                                                          "snapshot_0100.hdf5"]


def test_validation_names_field_and_index():
    with pytest.raises(ValueError, match=r"gas.masses\[2\]"):
        GasParticles(positions=np.zeros((3, 3)), velocities=np.zeros((3, 3)), masses=[1.0, 1.0, -1.0],
                     internal_energy=np.ones(3))
    with pytest.raises(ValueError, match=r"dm.positions\[1\]"):
        ParticleSpecies(positions=[[0, 0, 0], [np.nan, 0, 0]], velocities=np.zeros((2, 3)), masses=np.ones(2))
    with pytest.raises(ValueError, match="no particles"):
        Snapshot(gas=None, dm=None)


@pytest.mark.filterwarnings("ignore:the mean density inside")
def test_snapshot_without_gas_gives_nan_gas_quantities_with_warning(tmp_path):
    rng = np.random.default_rng(7)
    snap = _random_snapshot(rng, n=2000, redshift=0.0, with_potential=False)
    path = tmp_path / "snapshot_0004.hdf5"
    write_swift_snapshot(path, Snapshot(gas=None, dm=snap.dm, redshift=0.0))
    back = load_snapshot(path)
    assert back.gas is None and back.dm.count == 2000
    with pytest.warns(AnalysisWarning, match="no gas"):
        info = find_cluster(back)
    assert math.isnan(info.gas_fraction) and np.all(np.isnan(info.density_weighted_centre))


def test_temperature_entropy_and_background_numbers():
    # theory.md §8.6: T = 47.65 u for mu = 0.59; s = ln T - 2/3 ln rho_kpc - 13.8155.
    assert float(temperature(1.0)) == pytest.approx(47.65, rel=1e-3)
    assert float(entropy(1.0e7, 1.0e3)) == pytest.approx(math.log(1e7) - 2.0 / 3.0 * math.log(1e3) - 13.8155,
                                                          abs=1e-4)
    # theory.md §8.5: rho_crit,0 = 69.38 Msun/kpc^3 for h = 0.5; t0 = 13.037 Gyr
    assert background_density(0.0) == pytest.approx(69.38, rel=1e-3)
    assert background_density(1.0) == pytest.approx(8 * 69.38, rel=1e-3)
    assert cosmic_time(0.0) * GYR_PER_TIME_UNIT == pytest.approx(13.037, rel=1e-3)


def test_reads_files_written_by_the_simulation_writer(tmp_path):
    # Interoperability with disph.io (comoving storage x / a + Shift, h = H / gamma_K): every field
    # comes back to round-off; positions to round-off of the box side.
    io_snapshot = pytest.importorskip("disph.io.snapshot")
    rng = np.random.default_rng(8)
    snap = _random_snapshot(rng, redshift=0.5)
    g, d = snap.gas, snap.dm
    path = tmp_path / "snapshot_0005.hdf5"
    io_snapshot.write_snapshot(
        path, time=float(snap.time), redshift=0.5, scale_factor=1 / 1.5,
        gas=dict(positions=g.positions, velocities=g.velocities, masses=g.masses, particle_ids=g.particle_ids,
                 internal_energy=g.internal_energy, smoothing_length=g.smoothing_length, density=g.density,
                 potential=g.potential, mean_molecular_weight=np.full(g.count, 0.6)),
        dm=dict(positions=d.positions, velocities=d.velocities, masses=d.masses, particle_ids=d.particle_ids,
                potential=d.potential),
        cosmology=dict(h=0.5, Omega_m=1.0, Omega_b=0.1, Omega_lambda=0.0))
    back = load_snapshot(path)
    assert back.redshift == pytest.approx(0.5) and back.time == pytest.approx(snap.time)
    box = float(np.max(back.box_size))
    np.testing.assert_allclose(back.gas.positions, g.positions, rtol=0, atol=4 * np.finfo(float).eps * box)
    for name in ("velocities", "masses", "internal_energy", "density", "smoothing_length", "potential"):
        np.testing.assert_allclose(getattr(back.gas, name), getattr(g, name), rtol=1e-12, err_msg=name)
    np.testing.assert_allclose(back.gas.mean_molecular_weight, 0.6)
    np.testing.assert_allclose(back.dm.positions, d.positions, rtol=0, atol=4 * np.finfo(float).eps * box)


def test_analysis_softenings_come_from_the_file(tmp_path):
    # the potentials of the centre finder and the unbinding use the file's Softenings (7.5 and 15 kpc here),
    # an explicit value only where given; a file without them is an error naming the species
    snap = _random_snapshot(np.random.default_rng(9), with_potential=False)
    path = tmp_path / "snapshot_0006.hdf5"
    write_swift_snapshot(path, snap)
    back = load_snapshot(path)
    eps2 = particle_softening_squared(back)
    np.testing.assert_allclose(eps2[: back.gas.count], 7.5**2, rtol=1e-12)
    np.testing.assert_allclose(eps2[back.gas.count:], 15.0**2, rtol=1e-12)
    np.testing.assert_allclose(particle_softening_squared(back, softening_dm=40.0)[back.gas.count:], 1600.0)
    path = tmp_path / "snapshot_0007.hdf5"
    write_swift_snapshot(path, snap, omit=("PartType1/Softenings",))
    with pytest.raises(ValueError, match="dm particles carry no Softenings"):
        minimum_energy_centre(load_snapshot(path))
