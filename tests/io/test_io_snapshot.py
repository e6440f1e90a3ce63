"""Snapshot writer/reader: round trip, SWIFT-layout metadata, validation and atomic writes."""

import math
import os

import h5py
import numpy as np
import pytest

import disph
from disph.ics import santa_barbara as sb
from disph.io import snapshot, snapshot_writer
from disph.kernels import kernel_gamma
from disph.units import ASTRO_UNITS, DIMENSIONLESS_UNITS

# SWIFT's a-scale exponents for gamma = 5/3 (src/hydro_io.h, gravity_io.h); all others 0
SWIFT_A_EXPONENTS = {"Coordinates": 1.0, "SmoothingLengths": 1.0, "Softenings": 1.0, "Densities": -3.0,
                     "DensitiesScheme": -3.0, "InternalEnergies": -2.0, "Pressures": -5.0, "Potentials": -1.0}
COSMOLOGY = {"h": 0.5, "Omega_m": 1.0, "Omega_b": 0.1, "Omega_lambda": 0.0}


def _particles(n_gas=50, n_dm=40, seed=0):
    rng = np.random.default_rng(seed)
    gas = {
        "positions": rng.uniform(-500, 500, (n_gas, 3)),
        "velocities": rng.normal(0, 300, (n_gas, 3)),
        "masses": np.full(n_gas, 8.67e8),
        "particle_ids": np.arange(1, n_gas + 1),
        "smoothing_length": rng.uniform(20, 40, n_gas),
        "internal_energy": rng.uniform(1e2, 1e4, n_gas),
        "density": rng.uniform(1e3, 1e5, n_gas),
        "density_scheme": rng.uniform(1e3, 1e5, n_gas),
        "pressure": rng.uniform(1e5, 1e8, n_gas),
        "temperature": rng.uniform(1e3, 1e7, n_gas),
        "entropy": rng.normal(-3, 1, n_gas),
        "alpha_visc": rng.uniform(0.1, 1.0, n_gas),
        "time_bin": rng.integers(0, 20, n_gas).astype(np.int8),
        "mean_molecular_weight": np.full(n_gas, 0.59),
        "potential": rng.normal(-1e6, 1e5, n_gas),
        "softening": np.full(n_gas, 10.0),
    }
    dm = {
        "positions": rng.uniform(-600, 600, (n_dm, 3)),
        "velocities": rng.normal(0, 300, (n_dm, 3)),
        "masses": np.full(n_dm, 7.81e9),
        "particle_ids": np.arange(n_gas + 1, n_gas + n_dm + 1),
        "potential": rng.normal(-1e6, 1e5, n_dm),
        "time_bin": rng.integers(0, 20, n_dm).astype(np.int8),
        "softening": np.full(n_dm, 20.0),
    }
    return gas, dm


def _write(path, gas, dm, **kwargs):
    options = {
        "time": 0.5,
        "redshift": 1.0,
        "scale_factor": 0.5,
        "gas": gas,
        "dm": dm,
        "cosmology": COSMOLOGY,
        "parameters": {"SPH:scheme": "disph", "run_name": "unit-test"},
        "scheme_name": "DISPH",
    }
    options.update(kwargs)
    return snapshot.write_snapshot(path, **options)


def _position_tolerance(snap) -> float:
    """Positions go through x / a + Shift and back: a few roundings of numbers of size BoxSize."""
    return 4.0 * np.finfo(float).eps * float(np.max(snap.box_size))


def test_round_trip_all_fields(tmp_path):
    gas, dm = _particles()
    path = tmp_path / "snap.hdf5"
    _write(path, gas, dm)
    snap = snapshot.read_snapshot(path)
    assert set(snap.gas.arrays()) == set(gas) and set(snap.dm.arrays()) == set(dm)
    for part, truth in ((snap.gas, gas), (snap.dm, dm)):
        for name, values in truth.items():
            if name == "positions":
                np.testing.assert_allclose(part.positions, values, rtol=0, atol=_position_tolerance(snap))
            elif name in ("particle_ids", "time_bin"):
                np.testing.assert_array_equal(getattr(part, name), values, err_msg=name)
            else:
                # a = 0.5: the a^e scalings are exact; H is stored as H / gamma_K: one rounding each way
                np.testing.assert_allclose(getattr(part, name), values, rtol=1e-15, atol=0, err_msg=name)
    assert snap.gas.time_bin.dtype == np.int8
    assert (snap.time, snap.redshift, snap.scale_factor) == (0.5, 1.0, 0.5)
    assert (snap.gas.count, snap.dm.count) == (50, 40)
    assert snap.units is ASTRO_UNITS
    assert snap.cosmology.as_dict() == COSMOLOGY
    assert snap.parameters["SPH:scheme"] == "disph"
    assert snap.parameters["Cosmology:h"] == "0.5"
    assert snap.scheme_name == "DISPH" and snap.kernel_name == "wendland_c4"
    assert snap.kernel_gamma == kernel_gamma("wendland_c4", 3)
    assert snap.code == "disph" and snap.code_version == disph.__version__
    assert snap.self_gravity is True  # non-zero potentials given
    assert math.isclose(snap.gamma, 5.0 / 3.0, rel_tol=1e-15)
    # vacuum boundary: a cube 1 % larger than the origin-centred cube holding every particle,
    # with the run's origin at its centre
    extent = max(np.abs(gas["positions"]).max(), np.abs(dm["positions"]).max())
    np.testing.assert_allclose(snap.box_size, 2.02 * extent, rtol=1e-15)
    np.testing.assert_allclose(snap.shift, snap.box_size / 2, rtol=1e-15)


def test_stored_coordinates_are_comoving_inside_the_box(tmp_path):
    # SWIFT's convention: Coordinates in [0, BoxSize), comoving (x / a + Shift); BoxSize and Shift comoving
    gas, dm = _particles()
    path = tmp_path / "snap.hdf5"
    _write(path, gas, dm)
    a = 0.5
    with h5py.File(path, "r") as f:
        box = f["Header"].attrs["BoxSize"]
        shift = f["Header"].attrs["Shift"]
        assert f["Header"].attrs["Periodic"][0] == 0
        for group, truth in (("PartType0", gas), ("PartType1", dm)):
            stored = f[f"{group}/Coordinates"][...]
            assert np.all(stored >= 0.0) and np.all(stored < box)
            np.testing.assert_allclose(stored, truth["positions"] / a + shift, rtol=1e-15)
        np.testing.assert_allclose(f["PartType0/Densities"][...], gas["density"] * a**3, rtol=1e-15)
        np.testing.assert_allclose(f["PartType0/InternalEnergies"][...], gas["internal_energy"] * a**2, rtol=1e-15)
        np.testing.assert_allclose(f["PartType0/Pressures"][...], gas["pressure"] * a**5, rtol=1e-15)
        np.testing.assert_allclose(f["PartType0/Velocities"][...], gas["velocities"], rtol=0)


def test_file_layout_follows_swift_conventions(tmp_path):
    gas, dm = _particles()
    path = tmp_path / "snap.hdf5"
    _write(path, gas, dm)
    gamma_k = kernel_gamma("wendland_c4", 3)
    with h5py.File(path, "r") as f:
        for group in (
            "Header",
            "Units",
            "InternalCodeUnits",
            "Cosmology",
            "Policy",
            "Parameters",
            "HydroScheme",
            "SubgridScheme",
            "Code",
            "PartType0",
            "PartType1",
        ):
            assert group in f, group
        # fixed-length strings (yt cannot decode variable-length ones)
        for obj, key in (
            (f["Header"], "Code"),
            (f["Parameters"], "SPH:scheme"),
            (f["HydroScheme"], "Scheme"),
            (f["PartType0/Coordinates"], "Description"),
        ):
            string_info = h5py.check_string_dtype(obj.attrs.get_id(key).dtype)
            assert string_info is not None and string_info.length is not None, key
        assert f["Header"].attrs["Code"] == b"SWIFT"
        assert f["Header"].attrs["Dimension"].shape == (1,)  # length-1 arrays, as swiftsimio indexes [0]
        assert list(f["Header"].attrs["NumPart_ThisFile"]) == [50, 40, 0, 0, 0, 0, 0]
        assert math.isclose(f["HydroScheme"].attrs["Kernel gamma"][0], gamma_k)
        np.testing.assert_allclose(f["PartType0/SmoothingLengths"][...], gas["smoothing_length"] / gamma_k / 0.5,
                                   rtol=1e-15)
        for group in ("PartType0", "PartType1"):
            for name, dataset in f[group].items():
                attrs = dataset.attrs
                assert attrs["a-scale exponent"][0] == SWIFT_A_EXPONENTS.get(name, 0.0), name
                assert attrs["h-scale exponent"][0] == 0.0, name
                assert attrs["Value stored as physical"][0] == 0, name
                assert attrs["Property can be converted to comoving"][0] == 1, name
                exponents = [attrs[f"U_{u} exponent"][0] for u in ("M", "L", "t", "T")]
                expected_cgs = (
                    ASTRO_UNITS.mass_cgs ** exponents[0]
                    * ASTRO_UNITS.length_cgs ** exponents[1]
                    * ASTRO_UNITS.time_cgs ** exponents[2]
                )
                key = "Conversion factor to CGS (not including cosmological corrections)"
                assert math.isclose(attrs[key][0], expected_cgs, rel_tol=1e-14), name
                key = "Conversion factor to physical CGS (including cosmological corrections)"
                physical = expected_cgs * 0.5 ** attrs["a-scale exponent"][0]
                assert math.isclose(attrs[key][0], physical, rel_tol=1e-14), name
        # velocity unit is km/s, density unit Msun/kpc^3
        assert math.isclose(
            f["PartType0/Velocities"].attrs["Conversion factor to CGS (not including cosmological corrections)"][0],
            1e5,
            rel_tol=1e-14,
        )
        assert f["PartType0/LogEntropies"].attrs["U_L exponent"][0] == 0.0
        # H0 in internal units: 0.05 km/s/kpc for h = 0.5
        assert math.isclose(f["Cosmology"].attrs["H0 [internal units]"][0], 0.05, rel_tol=1e-9)
        assert f["Code"].attrs["Code Version"] == disph.__version__.encode()


def test_only_required_fields_and_empty_species(tmp_path):
    _gas, dm = _particles()
    required = {k: dm[k] for k in ("positions", "velocities", "masses", "particle_ids")}
    path = tmp_path / "dm_only.hdf5"
    _write(path, {}, required, cosmology=None, units=DIMENSIONLESS_UNITS, box_size=1500.0)
    snap = snapshot.read_snapshot(path)
    assert snap.gas is None and set(snap.dm.arrays()) == set(required)
    assert snap.cosmology is None and snap.dm.count == 40 and snap.self_gravity is False
    np.testing.assert_array_equal(snap.box_size, [1500.0, 1500.0, 1500.0])
    # a periodic box centred on the origin, [-750, 750)^3, is shifted by L / 2 into [0, L)
    assert np.all(snap.shift == 750.0)
    np.testing.assert_allclose(snap.dm.positions, required["positions"], rtol=0, atol=_position_tolerance(snap))
    assert snap.units is DIMENSIONLESS_UNITS


def test_one_dimensional_positions(tmp_path):
    n = 20
    x = np.linspace(0.0, 1.0, n)
    gas = {
        "positions": x,
        "velocities": np.zeros(n),
        "masses": np.ones(n),
        "particle_ids": np.arange(n),
        "smoothing_length": np.full(n, 0.2),
        "internal_energy": np.ones(n),
    }
    path = tmp_path / "sod.hdf5"
    _write(path, gas, {}, cosmology=None, units=DIMENSIONLESS_UNITS, dimension=1, kernel_name="wendland_c4")
    snap = snapshot.read_snapshot(path)
    assert snap.dimension == 1 and snap.gas.positions.shape == (n, 1)
    np.testing.assert_allclose(snap.gas.positions[:, 0], x, rtol=0, atol=_position_tolerance(snap))
    np.testing.assert_allclose(snap.gas.smoothing_length, 0.2, rtol=1e-15)
    with h5py.File(path, "r") as f:
        assert f["PartType0/Coordinates"].shape == (n, 3)
        assert math.isclose(f["HydroScheme"].attrs["Kernel gamma"][0], kernel_gamma("wendland_c4", 1))


def test_bad_input_is_rejected(tmp_path):
    gas, dm = _particles()
    path = tmp_path / "bad.hdf5"
    with pytest.raises(ValueError, match="unknown field.*'rho'"):
        _write(path, dict(gas, rho=gas["density"]), dm)
    with pytest.raises(ValueError, match="unknown field.*internal_energy"):
        _write(path, gas, dict(dm, internal_energy=np.ones(40)))
    with pytest.raises(ValueError, match=r"required field\(s\) \['particle_ids'\]"):
        _write(path, {k: v for k, v in gas.items() if k != "particle_ids"}, dm)
    with pytest.raises(ValueError, match=r"gas.density must have shape \(50,\)"):
        _write(path, dict(gas, density=np.ones(49)), dm)
    bad_u = gas["internal_energy"].copy()
    bad_u[7] = np.nan
    with pytest.raises(ValueError, match="gas.internal_energy: non-finite value at particle index 7"):
        _write(path, dict(gas, internal_energy=bad_u), dm)
    assert not path.exists() and not os.path.exists(str(path) + ".tmp")


def test_write_is_atomic(tmp_path, monkeypatch):
    gas, dm = _particles()
    path = tmp_path / "snap.hdf5"
    _write(path, gas, dm)
    before = path.read_bytes()

    def failing(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(snapshot_writer, "dataset_attributes", failing)  # fails half-way through the datasets
    with pytest.raises(RuntimeError, match="disk full"):
        _write(path, gas, dm, time=0.7)
    assert path.read_bytes() == before
    assert not os.path.exists(str(path) + ".tmp")


def test_read_reports_missing_dataset(tmp_path):
    gas, dm = _particles()
    path = tmp_path / "snap.hdf5"
    _write(path, gas, dm)
    with h5py.File(path, "a") as f:
        del f["PartType1/Velocities"]
    with pytest.raises(ValueError, match=r"snap\.hdf5: required dataset /PartType1/Velocities is missing"):
        snapshot.read_snapshot(path)
    with h5py.File(path, "a") as f:
        del f["Units"]
    with pytest.raises(ValueError, match=r"group /Units is missing"):
        snapshot.read_snapshot(path)


def test_initial_conditions_round_trip(tmp_path):
    ics = sb.make_santa_barbara_ics(16, seed=4)
    path = tmp_path / "sb16.hdf5"
    snapshot.write_initial_conditions(path, ics)
    back = snapshot.read_initial_conditions(path)
    for name in (
        "gas_positions",
        "gas_velocities",
        "gas_masses",
        "gas_internal_energy",
        "gas_ids",
        "gas_softening",
        "gas_mean_molecular_weight",
        "dm_positions",
        "dm_velocities",
        "dm_masses",
        "dm_ids",
        "dm_softening",
    ):
        if name.endswith("_positions"):
            # through x / a + Shift and back: round-off of the box side (a = 1/64 itself scales exactly)
            box = float(np.max(snapshot.read_snapshot(path).box_size))
            np.testing.assert_allclose(getattr(back, name), getattr(ics, name), rtol=0,
                                       atol=4 * np.finfo(float).eps * box)
        else:
            np.testing.assert_array_equal(getattr(back, name), getattr(ics, name), err_msg=name)
    assert (back.redshift, back.time, back.scale_factor, back.seed, back.grid_size) == (
        ics.redshift,
        ics.time,
        ics.scale_factor,
        4,
        16,
    )
    assert math.isclose(back.Omega_b, 0.1, rel_tol=1e-12)
    assert back.parameters["generator"] == "disph.ics.santa_barbara"


def test_policy_and_temperature_metadata_tell_the_truth(tmp_path):
    # hydro-only runs say "self gravity" = 0; (gamma - 1) mu u of a dimensionless run is not labelled Kelvin
    n = 10
    gas = {"positions": np.random.default_rng(1).uniform(0, 1, (n, 3)), "velocities": np.zeros((n, 3)),
           "masses": np.ones(n), "particle_ids": np.arange(n), "internal_energy": np.ones(n),
           "temperature": np.full(n, 2.0 / 3.0 * 0.59), "potential": np.zeros(n)}
    hydro_only = tmp_path / "hydro.hdf5"
    _write(hydro_only, gas, {}, cosmology=None, units=DIMENSIONLESS_UNITS, box_size=1.0, self_gravity=False)
    inferred = tmp_path / "inferred.hdf5"
    _write(inferred, gas, {}, cosmology=None, units=DIMENSIONLESS_UNITS, box_size=1.0)  # potential all zero
    gravity = tmp_path / "gravity.hdf5"
    _write(gravity, gas, {}, self_gravity=True)
    for path, flag in ((hydro_only, 0), (inferred, 0), (gravity, 1)):
        with h5py.File(path, "r") as f:
            assert f["Policy"].attrs["self gravity"][0] == flag, path.name
        assert snapshot.read_snapshot(path).self_gravity is bool(flag)
    with h5py.File(hydro_only, "r") as f:
        attrs = f["PartType0/Temperatures"].attrs
        assert attrs["U_T exponent"][0] == 0.0 and (attrs["U_L exponent"][0], attrs["U_t exponent"][0]) == (2.0, -2.0)
        assert b"not Kelvin" in attrs["Description"]
    with h5py.File(gravity, "r") as f:
        attrs = f["PartType0/Temperatures"].attrs
        assert attrs["U_T exponent"][0] == 1.0 and attrs["U_L exponent"][0] == 0.0
    np.testing.assert_allclose(snapshot.read_snapshot(hydro_only).gas.temperature, gas["temperature"], rtol=1e-15)
