"""`--ics FILE`: Santa Barbara ICs written as a GADGET binary file (comoving kpc/h, v/sqrt(a),
1e10 Msun/h) and read back run to the same state as the built-in path."""

import dataclasses
import json
import math

import h5py
import numpy as np
import pytest

from disph import cosmology
from disph.cli import main
from disph.cosmological_run import (
    SantaBarbaraConfig,
    initial_conditions_for,
    run_santa_barbara,
)
from disph.ics.santa_barbara import default_softening
from disph.io.gadget import write_gadget_binary
from disph.io.initial_conditions import detect_format, load_initial_conditions
from disph.io.snapshot import write_initial_conditions

H = 0.5
BOX_KPC = 64000.0  # comoving
Z_END = 30.0  # 57 steps from z = 63 at 2 x 16^3 (108 when the largest bin was a quarter segment)


def _to_gadget(ics):
    """Physical kpc, km/s (with the Hubble flow), Msun about the centre -> GADGET comoving units."""
    a = ics.scale_factor
    hubble = float(cosmology.hubble(a, H))  # km/s/kpc

    def species(x, v, m, ids):
        return {"positions": (x / a + BOX_KPC / 2) * H, "velocities": (v - hubble * x) / math.sqrt(a),
                "masses": m * H / 1e10, "ids": ids}

    gas = species(ics.gas_positions, ics.gas_velocities, ics.gas_masses, ics.gas_ids)
    gas["internal_energy"] = ics.gas_internal_energy
    dm = species(ics.dm_positions, ics.dm_velocities, ics.dm_masses, ics.dm_ids)
    return {0: gas, 1: dm}


@pytest.fixture(scope="module")
def builtin():
    config = SantaBarbaraConfig(grid_size=16, scheme="disph")
    ics, config = initial_conditions_for(config)
    return ics, config


@pytest.mark.parametrize("snap_format,num_files", [(1, 1), (2, 3)])
def test_gadget_binary_round_trip_of_the_builtin_ics(builtin, tmp_path, snap_format, num_files):
    ics, _ = builtin
    path = tmp_path / "sb16.gadget"
    files = write_gadget_binary(path, _to_gadget(ics), time=ics.scale_factor, redshift=ics.redshift,
                                box_size=BOX_KPC * H, h=H, snap_format=snap_format, num_files=num_files)
    assert len(files) == num_files and detect_format(files[0]) == "gadget-binary"
    read = load_initial_conditions(path, sphere_radius_mpc=None)  # the file holds the sphere already
    assert read.redshift == ics.redshift and read.n_gas == ics.n_gas and read.n_dm == ics.n_dm
    for name in ("gas_ids", "dm_ids", "gas_internal_energy"):
        assert np.array_equal(getattr(read, name), getattr(ics, name)), name
    # float64 round trip through comoving kpc/h: a few ulp of the largest value
    for name in ("gas_positions", "dm_positions", "gas_velocities", "dm_velocities", "gas_masses", "dm_masses"):
        want, got = getattr(ics, name), getattr(read, name)
        assert np.max(np.abs(got - want)) <= 1e-14 * np.max(np.abs(want)), name


def _final_state(folder):
    with h5py.File(folder / "checkpoint.hdf5", "r") as f:
        out = {}
        for group in ("gas", "dm"):
            order = np.argsort(f[group]["ids"][...])
            for name in ("positions", "velocities", "internal_energy", "density", "time_bin"):
                if name in f[group]:
                    out[f"{group}/{name}"] = f[group][name][...][order]
        return out


def test_run_from_gadget_file_matches_builtin_run(builtin, tmp_path):
    ics, _ = builtin
    path = tmp_path / "sb16.gadget"
    write_gadget_binary(path, _to_gadget(ics), time=ics.scale_factor, redshift=ics.redshift, box_size=BOX_KPC * H,
                        h=H)
    eps_dm, eps_gas = default_softening(16)
    base = SantaBarbaraConfig(grid_size=16, scheme="disph", output_redshifts=[40.0], z_end=Z_END)
    straight = run_santa_barbara(dataclasses.replace(base, output=str(tmp_path / "builtin")), progress=False)
    # through the command line, as a user would: units are GADGET's defaults (kpc/h, 1e10 Msun/h, v/sqrt(a))
    params = tmp_path / "sb.toml"
    params.write_text(f"[santa_barbara]\nz_end = {Z_END}\noutput_redshifts = [40.0]\nsoftening_dm = {eps_dm}\n"
                      f"softening_gas = {eps_gas}\n[initial_conditions]\nsphere_radius_mpc = 'none'\n")
    assert main(["santa-barbara", "--ics", str(path), "--params", str(params), "--schemes", "disph", "--output",
                 str(tmp_path / "file"), "--no-analysis", "--quiet"]) == 0
    expected, got = _final_state(straight), _final_state(tmp_path / "file" / "disph")
    folders = (straight, tmp_path / "file" / "disph")
    steps = [json.loads((folder / "run.json").read_text())["summary"]["steps"] for folder in folders]
    assert steps[0] == steps[1] >= 50  # z = 63 to Z_END: 57 steps, everyone in the largest bin
    assert sorted(expected) == sorted(got)
    # Not bitwise: the GADGET units (x/a + centre in kpc/h, v - H r) round 14 % of the IC coordinates
    # by one ulp (2e-16 of the largest).  The same time bins everywhere (exact) and differences
    # of round-off size after the run (measured: <= 4e-15 at z = 30, 108 steps; <= 5e-15 at z = 10) show the two
    # paths integrate the same system; a different step or bin anywhere would differ by >~ 1e-6.
    for name, want in expected.items():
        if name.endswith("time_bin"):
            assert np.array_equal(got[name], want), name
            continue
        scale = np.max(np.abs(want))
        assert np.max(np.abs(got[name] - want)) <= 1e-11 * scale, (name, np.max(np.abs(got[name] - want)) / scale)


def test_disph_ic_file_runs_and_bad_files_are_named(builtin, tmp_path, capsys):
    ics, _ = builtin
    path = write_initial_conditions(tmp_path / "sb16.hdf5", ics)
    assert detect_format(path) == "disph"
    read = load_initial_conditions(path)
    # snapshots store x + Shift in [0, BoxSize) (SWIFT's convention): the round trip rounds to a few
    # ulp of BoxSize (~2.02 max|x|)
    box = 2.02 * np.abs(ics.gas_positions).max()
    np.testing.assert_allclose(read.gas_positions, ics.gas_positions, rtol=0, atol=4 * np.finfo(float).eps * box)
    assert main(["run", "--ics", str(path), "--output", str(tmp_path / "run"), "--quiet", "--set",
                 "initial_conditions.z_end=62.0", "--set", "initial_conditions.output_redshifts=[62.0]"]) == 0
    with h5py.File(tmp_path / "run" / "snapshot_0000.hdf5", "r") as f:
        assert abs(float(np.ravel(f["Header"].attrs["Redshift"])[0]) - 62.0) < 1e-9
    truncated = tmp_path / "cut.gadget"
    write_gadget_binary(truncated, _to_gadget(ics), time=ics.scale_factor, redshift=ics.redshift,
                        box_size=BOX_KPC * H)
    truncated.write_bytes(truncated.read_bytes()[:5000])
    capsys.readouterr()
    assert main(["run", "--ics", str(truncated), "--output", str(tmp_path / "bad"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(truncated) in err and "truncated" in err and err.count("\n") == 1


def test_swift_style_hdf5_ics_round_trip(builtin, tmp_path):
    """h-free comoving kpc, peculiar km/s, Msun, with the units in /Units (SWIFT's attribute names)."""
    from disph import constants

    ics, _ = builtin
    a = ics.scale_factor
    hubble = float(cosmology.hubble(a, H))
    path = tmp_path / "swift_ics.hdf5"
    with h5py.File(path, "w") as f:
        header = f.create_group("Header")
        counts = np.array([ics.n_gas, ics.n_dm, 0, 0, 0, 0])
        for name, value in (("NumPart_ThisFile", counts), ("NumPart_Total", counts), ("MassTable", np.zeros(6)),
                            ("BoxSize", [BOX_KPC] * 3), ("Time", [a]), ("Redshift", [ics.redshift]),
                            ("NumFilesPerSnapshot", [1])):
            header.attrs[name] = value
        units = f.create_group("Units")
        units.attrs["Unit length in cgs (U_L)"] = [constants.KILOPARSEC_CGS]
        units.attrs["Unit mass in cgs (U_M)"] = [constants.SOLAR_MASS_CGS]
        units.attrs["Unit time in cgs (U_t)"] = [constants.KILOPARSEC_CGS / constants.KM_PER_S_CGS]
        for ptype, prefix in ((0, "gas"), (1, "dm")):
            group = f.create_group(f"PartType{ptype}")
            x, v = getattr(ics, f"{prefix}_positions"), getattr(ics, f"{prefix}_velocities")
            group["Coordinates"] = x / a + BOX_KPC / 2
            group["Velocities"] = v - hubble * x
            group["Masses"] = getattr(ics, f"{prefix}_masses")
            group["ParticleIDs"] = getattr(ics, f"{prefix}_ids")
            if ptype == 0:
                group["InternalEnergies"] = ics.gas_internal_energy
    assert detect_format(path) == "gadget-hdf5"
    read = load_initial_conditions(path, h_factors=False, sqrt_a_velocities=False, sphere_radius_mpc=None)
    assert read.n_gas == ics.n_gas and np.array_equal(read.dm_ids, ics.dm_ids)
    for name in ("gas_positions", "dm_velocities", "gas_masses", "gas_internal_energy"):
        want, got = getattr(ics, name), getattr(read, name)
        assert np.max(np.abs(got - want)) <= 1e-14 * np.max(np.abs(want)), name
    with pytest.raises(ValueError, match="format 'disph' requested"):
        load_initial_conditions(path, format="disph")


def test_full_box_gadget_file_with_a_small_lattice_runs(tmp_path):
    """An 8^3-per-species full-box file: its lattice is no SB grid size, the run still starts (and names it 16)."""
    rng = np.random.default_rng(1)
    n = 8
    q = (np.arange(n) + 0.5) * (BOX_KPC * H / n)
    grid = np.stack(np.meshgrid(q, q, q, indexing="ij"), axis=-1).reshape(-1, 3)
    particles = {t: {"positions": grid + rng.uniform(-50, 50, grid.shape), "velocities": rng.normal(0, 5, grid.shape),
                     "ids": np.arange(1, n**3 + 1) + t * n**3, "masses": np.full(n**3, 40.0 * (1 if t else 0.1))}
                 for t in (0, 1)}
    particles[0]["internal_energy"] = np.full(n**3, 1.0)
    path = tmp_path / "box8.gadget"
    write_gadget_binary(path, particles, time=1 / 64, redshift=63.0, box_size=BOX_KPC * H, snap_format=2)
    config = SantaBarbaraConfig(ics=str(path), ics_options={"sphere_radius_mpc": None}, output=str(tmp_path / "r"),
                                output_redshifts=[62.0], z_end=62.0)
    ics, config = initial_conditions_for(config)
    assert ics.grid_size == 8 and config.grid_size == 16 and ics.n_gas == n**3
    run_santa_barbara(config, progress=False)
    assert (tmp_path / "r" / "snapshot_0000.hdf5").exists()
