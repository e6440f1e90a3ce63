"""Snapshots load in swiftsimio and pynbody with every particle and the right physical values.

A Santa-Barbara-like set-up (a concentrated cluster at the run's origin inside a uniform sphere,
physical coordinates) is written at z = 3 and z = 0.  A reader that treated the stored comoving
values as physical, or the physical ones as comoving, would be off by powers of a = 1/4 at z = 3,
far outside every tolerance below; a reader that dropped particles outside [0, BoxSize) would
lose about half of them without the shift.
"""

import math

import numpy as np
import pynbody
import pytest
import swiftsimio
from scipy.spatial import cKDTree
from swiftsimio.visualisation.projection import project_gas

from disph.io import snapshot
from disph.kernels import kernel_gamma
from disph.units import ASTRO_UNITS

N_GAS, N_DM = 3000, 2000
COSMOLOGY = {"h": 0.5, "Omega_m": 1.0, "Omega_b": 0.1, "Omega_lambda": 0.0}
GAMMA_K = kernel_gamma("wendland_c4", 3)


def _cluster_in_sphere(rng, n, a):
    """Half the particles in a Gaussian cluster (sigma 60 comoving kpc), half in a uniform sphere."""
    cluster = rng.normal(0.0, 240.0 * a, (n // 2, 3))
    directions = rng.normal(size=(n - n // 2, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    radii = 4000.0 * a * rng.uniform(0.0, 1.0, n - n // 2) ** (1.0 / 3.0)
    return np.vstack([cluster, directions * radii[:, None]])


@pytest.fixture(scope="module", params=[3.0, 0.0], ids=["z3", "z0"])
def written(request, tmp_path_factory):
    redshift = request.param
    a = 1.0 / (1.0 + redshift)
    rng = np.random.default_rng(7)
    positions = _cluster_in_sphere(rng, N_GAS, a)
    masses = np.full(N_GAS, 1.0e9)
    support = cKDTree(positions).query(positions, k=58)[0][:, -1]  # H holding 57 neighbours
    gas = {
        "positions": positions,
        "velocities": rng.normal(0.0, 300.0, (N_GAS, 3)),
        "masses": masses,
        "particle_ids": np.arange(1, N_GAS + 1),
        "smoothing_length": support,
        "internal_energy": rng.uniform(1e3, 1e5, N_GAS),
        "density": 58.0 * masses / (4.0 / 3.0 * math.pi * support**3),
        "temperature": rng.uniform(1e4, 1e7, N_GAS),
    }
    dm = {
        "positions": _cluster_in_sphere(rng, N_DM, a),
        "velocities": rng.normal(0.0, 300.0, (N_DM, 3)),
        "masses": np.full(N_DM, 9.0e9),
        "particle_ids": np.arange(N_GAS + 1, N_GAS + N_DM + 1),
    }
    path = tmp_path_factory.mktemp(f"readers_z{redshift:g}") / "snapshot_0001.hdf5"
    snapshot.write_snapshot(path, time=0.3, redshift=redshift, scale_factor=a, gas=gas, dm=dm, cosmology=COSMOLOGY,
                            parameters={"run_name": "readers"}, scheme_name="DISPH")
    shift = snapshot.read_snapshot(path).shift  # physical, kpc
    return str(path), a, gas, dm, shift


# swiftsimio rounds each internal base unit to 5 significant figures (find_nearest_base_unit:
# kpc/(km/s) -> 0.97779 Gyr, our Msun 1.98847e33 g -> 1.0000 unyt Msun), so its arrays converted to
# other units agree to ~1e-5.
SWIFTSIMIO_UNIT_RTOL = 2e-5


def _box_tolerance(shift, rtol):
    return rtol * 2.0 * float(np.max(shift))


def test_swiftsimio_keeps_every_particle_with_physical_values(written):
    path, a, gas, dm, shift = written
    data = swiftsimio.load(path)
    assert math.isclose(float(data.metadata.scale_factor), a, rel_tol=1e-15)
    assert math.isclose(float(data.metadata.z), 1.0 / a - 1.0, rel_tol=1e-12, abs_tol=1e-15)
    assert len(data.gas.masses) == N_GAS and len(data.dark_matter.masses) == N_DM
    box = data.metadata.boxsize.to_value("kpc")
    for part, truth in ((data.gas, gas), (data.dark_matter, dm)):
        comoving = part.coordinates.to_value("kpc")
        assert np.all(comoving >= 0.0) and np.all(comoving < box)  # SWIFT's [0, BoxSize)
        physical = part.coordinates.to_physical().to_value("kpc") - shift
        np.testing.assert_allclose(physical, truth["positions"], rtol=0,
                                   atol=_box_tolerance(shift, SWIFTSIMIO_UNIT_RTOL))
        np.testing.assert_allclose(part.velocities.to_physical().to_value("km/s"), truth["velocities"],
                                   rtol=SWIFTSIMIO_UNIT_RTOL)
        np.testing.assert_allclose(part.masses.to_physical().to_value("Msun"), truth["masses"],
                                   rtol=SWIFTSIMIO_UNIT_RTOL)
    checks = [
        (data.gas.densities, gas["density"], "Msun/kpc**3"),
        (data.gas.internal_energies, gas["internal_energy"], "km**2/s**2"),
        (data.gas.smoothing_lengths, gas["smoothing_length"] / GAMMA_K, "kpc"),  # SWIFT's h = H / gamma_K
        (data.gas.temperatures, gas["temperature"], "K"),
    ]
    for array, truth, unit in checks:
        np.testing.assert_allclose(array.to_physical().to_value(unit), truth, rtol=SWIFTSIMIO_UNIT_RTOL, err_msg=unit)
    np.testing.assert_array_equal(data.gas.particle_ids.value, gas["particle_ids"])


def test_swiftsimio_default_projection_is_centred_on_the_cluster(written):
    path, *_ = written
    image = np.asarray(project_gas(swiftsimio.load(path), resolution=128, project="masses"))
    row, column = np.unravel_index(np.argmax(image), image.shape)
    # the cluster (sigma = 60 comoving kpc) sits at the box centre; the box is ~8000 comoving kpc,
    # 63 kpc per pixel: its projected peak lies within a few pixels of the centre
    assert abs(row - 63.5) <= 4 and abs(column - 63.5) <= 4, (row, column)


def test_pynbody_keeps_every_particle_with_physical_values(written):
    path, a, gas, dm, shift = written
    sim = pynbody.load(path)
    assert isinstance(sim, pynbody.snapshot.swift.SwiftSnap)
    assert len(sim.gas) == N_GAS and len(sim.dm) == N_DM
    assert math.isclose(float(sim.properties["a"]), a, rel_tol=1e-15)
    order = np.argsort(np.asarray(sim.gas["iord"]))
    np.testing.assert_array_equal(np.asarray(sim.gas["iord"])[order], gas["particle_ids"])
    # compare in CGS, where pynbody's and our constants play no role: only the file's factors do
    kpc = ASTRO_UNITS.length_cgs
    positions = np.asarray(sim.gas["pos"].in_units("cm", a=a))[order] - shift * kpc
    np.testing.assert_allclose(positions, gas["positions"] * kpc, rtol=0, atol=_box_tolerance(shift, 1e-12) * kpc)
    checks = [
        (sim.gas["vel"], gas["velocities"], "cm s**-1", ASTRO_UNITS.velocity_cgs),
        (sim.gas["u"], gas["internal_energy"], "cm**2 s**-2", ASTRO_UNITS.specific_energy_cgs),
        (sim.gas["rho"], gas["density"], "g cm**-3", ASTRO_UNITS.density_cgs),
        (sim.gas["smooth"], gas["smoothing_length"] / GAMMA_K, "cm", kpc),
        (sim.gas["temp"], gas["temperature"], "K", 1.0),
        (sim.gas["mass"], gas["masses"], "g", ASTRO_UNITS.mass_cgs),
    ]
    for array, truth, unit, factor in checks:
        values = np.asarray(array.in_units(unit, a=a))[order]
        np.testing.assert_allclose(values, truth * factor, rtol=1e-12, err_msg=unit)
    dm_order = np.argsort(np.asarray(sim.dm["iord"]))
    dm_positions = np.asarray(sim.dm["pos"].in_units("cm", a=a))[dm_order] - shift * kpc
    np.testing.assert_allclose(dm_positions, dm["positions"] * kpc, rtol=0, atol=_box_tolerance(shift, 1e-12) * kpc)


def test_pynbody_image_about_the_recorded_shift_is_centred_on_the_cluster(written):
    # pynbody images are centred on its co-ordinate origin; the file's Shift (physical: a * Header/Shift)
    # is where the run's origin, and the cluster, lie.
    path, _a, _gas, _dm, shift = written
    sim = pynbody.load(path)
    sim.physical_units()
    width = float(sim.properties["boxsize"].in_units("kpc"))
    assert math.isclose(width, 2.0 * float(shift[0]), rel_tol=1e-9)  # BoxSize is comoving: times a
    with sim.translate(-shift):
        image = np.asarray(pynbody.plot.sph.image(sim.gas, qty="rho", width=width / 2, resolution=64, noplot=True))
    row, column = np.unravel_index(np.argmax(image), image.shape)
    assert abs(row - 31.5) <= 3 and abs(column - 31.5) <= 3, (row, column)
