"""GADGET-2 binary (format 1/2, endianness, multi-file) and GADGET/SWIFT HDF5 IC readers.

Every file is written here by the test itself with an independent minimal writer.
"""

import math
import struct

import h5py
import numpy as np
import pytest

from disph import cosmology, thermo
from disph.io import gadget, gadget_ics

H = 0.5
REDSHIFT = 63.0
A = 1.0 / 64.0
BOX_KPC_H = 32000.0  # 64 Mpc with h = 0.5, in GADGET's kpc/h
N_SIDE = 8


def _lattice_ics(seed=0, with_gas=False):
    """DM (and optionally gas) on a jittered 8^3 lattice in GADGET units (kpc/h, 1e10 Msun/h, km/s sqrt(a))."""
    rng = np.random.default_rng(seed)
    spacing = BOX_KPC_H / N_SIDE
    q = (np.arange(N_SIDE) + 0.5) * spacing
    grid = np.stack(np.meshgrid(q, q, q, indexing="ij"), axis=-1).reshape(-1, 3)
    n = len(grid)
    types = {
        1: {
            "positions": grid + rng.uniform(-0.1, 0.1, (n, 3)) * spacing,
            "velocities": rng.normal(0.0, 30.0, (n, 3)),
            "ids": np.arange(1, n + 1, dtype=np.int64),
            "masses": np.full(n, 1.9),  # constant: goes to the mass table
        }
    }
    if with_gas:
        types[0] = {
            "positions": grid + rng.uniform(-0.1, 0.1, (n, 3)) * spacing,
            "velocities": rng.normal(0.0, 30.0, (n, 3)),
            "ids": np.arange(n + 1, 2 * n + 1, dtype=np.int64),
            "masses": rng.uniform(0.2, 0.22, n),  # variable: goes to the MASS block
            "internal_energy": rng.uniform(1.0, 3.0, n),
        }
    return types


def _header_bytes(types, order, num_files=1, totals=None, omega0=1.0):
    dtype = gadget.gadget_header_dtype(order)
    header = np.zeros(1, dtype=dtype)
    npart = np.zeros(6, dtype=np.int64)
    for t, data in types.items():
        npart[t] = len(data["ids"])
    header["npart"] = npart
    masses = np.zeros(6)
    for t, data in types.items():
        if np.all(data["masses"] == data["masses"][0]):
            masses[t] = data["masses"][0]
    header["massarr"] = masses
    header["time"] = A
    header["redshift"] = REDSHIFT
    header["npartTotal"] = npart if totals is None else totals
    header["num_files"] = num_files
    header["BoxSize"] = BOX_KPC_H
    header["Omega0"] = omega0
    header["HubbleParam"] = H
    return header.tobytes(), masses


def _record(payload, order):
    marker = struct.pack(order + "i", len(payload))
    return marker + payload + marker


def write_binary(
    path, types, *, order="<", snap_format=1, double=False, long_ids=False, num_files=1, totals=None, omega0=1.0
):
    head, mass_table = _header_bytes(types, order, num_files, totals, omega0)
    ftype = f"{order}f{8 if double else 4}"
    present = sorted(types)
    blocks = [("HEAD", head)]
    blocks.append(("POS ", np.concatenate([types[t]["positions"] for t in present]).astype(ftype).tobytes()))
    blocks.append(("VEL ", np.concatenate([types[t]["velocities"] for t in present]).astype(ftype).tobytes()))
    blocks.append(
        ("ID  ", np.concatenate([types[t]["ids"] for t in present]).astype(f"{order}u{8 if long_ids else 4}").tobytes())
    )
    variable = [t for t in present if mass_table[t] == 0]
    if variable:
        blocks.append(("MASS", np.concatenate([types[t]["masses"] for t in variable]).astype(ftype).tobytes()))
    if 0 in types:
        blocks.append(("U   ", types[0]["internal_energy"].astype(ftype).tobytes()))
    with open(path, "wb") as fh:
        for name, payload in blocks:
            if snap_format == 2:
                fh.write(_record(name.encode() + struct.pack(order + "i", len(payload) + 8), order))
            fh.write(_record(payload, order))


def _split(types, parts):
    out = [{} for _ in range(parts)]
    for t, data in types.items():
        pieces = np.array_split(np.arange(len(data["ids"])), parts)
        for i, idx in enumerate(pieces):
            out[i][t] = {k: v[idx] for k, v in data.items()}
    return out


def write_hdf5(path, types, *, swift_style=False, drop=None):
    """GADGET-style (h-full, singular names, no units) or SWIFT-style (h-free, /Units in Mpc, plural names)."""
    with h5py.File(path, "w") as f:
        header = f.create_group("Header")
        npart = np.zeros(6, dtype=np.int64)
        for t, data in types.items():
            npart[t] = len(data["ids"])
        header.attrs["NumPart_ThisFile"] = npart
        header.attrs["NumPart_Total"] = npart
        header.attrs["NumPart_Total_HighWord"] = np.zeros(6, dtype=np.int64)
        header.attrs["MassTable"] = np.zeros(6)
        header.attrs["Redshift"] = REDSHIFT
        header.attrs["Time"] = A
        header.attrs["NumFilesPerSnapshot"] = 1
        length_factor = 1.0 / H / 1000.0 if swift_style else 1.0  # SWIFT style: Mpc without h
        mass_factor = 1.0 / H if swift_style else 1.0  # 1e10 Msun without h
        velocity_factor = math.sqrt(A) if swift_style else 1.0  # SWIFT style: plain peculiar velocity
        header.attrs["BoxSize"] = np.full(3, BOX_KPC_H * length_factor) if swift_style else BOX_KPC_H
        if swift_style:
            units = f.create_group("Units")
            units.attrs["Unit length in cgs (U_L)"] = np.array([3.085677581e24])
            units.attrs["Unit mass in cgs (U_M)"] = np.array([1.98847e43])
            units.attrs["Unit time in cgs (U_t)"] = np.array([3.085677581e19])
        else:
            header.attrs["HubbleParam"] = H
            header.attrs["Omega0"] = 1.0
        for t, data in types.items():
            group = f.create_group(f"PartType{t}")
            group["Coordinates"] = data["positions"] * length_factor
            group["Velocities"] = data["velocities"] * velocity_factor
            group["ParticleIDs"] = data["ids"].astype(np.uint64)
            group["Masses"] = data["masses"] * mass_factor
            if "internal_energy" in data:
                group["InternalEnergies" if swift_style else "InternalEnergy"] = data["internal_energy"]
        if drop:
            del f[drop]


def _expected_dm(types):
    """Independent conversion of the DM of ``types`` to disph physical units (module docstring formulas)."""
    data = types[1]
    x_mpc = data["positions"] / H / 1000.0
    offsets = x_mpc - 32.0
    inside = np.einsum("ij,ij->i", offsets, offsets) < 32.0**2
    r_kpc = 1000.0 * A * offsets[inside]
    v = 0.05 * A**-1.5 * r_kpc + math.sqrt(A) * data["velocities"][inside]
    return inside, r_kpc, v, data["masses"][inside] * 1e10 / H


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"order": ">"},
        {"snap_format": 2},
        {"snap_format": 2, "order": ">", "double": True, "long_ids": True},
        {"double": True},
    ],
    ids=["f1-little", "f1-big", "f2-little", "f2-big-double-longids", "f1-double"],
)
def test_binary_variants_read_identically(tmp_path, options):
    types = _lattice_ics(1, with_gas=True)
    path = tmp_path / "ics.dat"
    write_binary(path, types, **options)
    snap = gadget.read_gadget_binary(path)
    assert snap.header["format"] == ("gadget2" if options.get("snap_format") == 2 else "gadget1")
    assert snap.header["byte_order"] == ("big" if options.get("order") == ">" else "little")
    # float32 files hold the values to float32 precision (relative 6e-8)
    rtol = 1e-15 if options.get("double") else 1e-7
    for t in (0, 1):
        for key in ("positions", "velocities", "masses"):
            np.testing.assert_allclose(snap.particles[t][key], types[t][key], rtol=rtol)
        np.testing.assert_array_equal(snap.particles[t]["ids"], types[t]["ids"])
    np.testing.assert_allclose(snap.particles[0]["internal_energy"], types[0]["internal_energy"], rtol=rtol)
    assert math.isclose(snap.header["box_size"], BOX_KPC_H) and math.isclose(snap.header["redshift"], REDSHIFT)


def test_multi_file_binary_set(tmp_path):
    types = _lattice_ics(2)
    totals = np.array([0, len(types[1]["ids"]), 0, 0, 0, 0])
    for i, part in enumerate(_split(types, 3)):
        write_binary(tmp_path / f"snap.{i}", part, num_files=3, totals=totals, double=True)
    for name in ("snap", "snap.0"):
        snap = gadget.read_gadget_binary(tmp_path / name)
        assert len(snap.files) == 3
        np.testing.assert_array_equal(snap.particles[1]["ids"], types[1]["ids"])
        np.testing.assert_array_equal(snap.particles[1]["positions"], types[1]["positions"])
    (tmp_path / "snap.2").unlink()
    with pytest.raises(FileNotFoundError, match=r"snap\.2"):
        gadget.read_gadget_binary(tmp_path / "snap")


def test_ics_from_gadget_binary_converts_units_and_splits(tmp_path):
    types = _lattice_ics(3)
    path = tmp_path / "sb.dat"
    write_binary(path, types, double=True)
    ics = gadget_ics.ics_from_gadget(path, h=H)
    inside, r_kpc, v, m = _expected_dm(types)
    assert ics.n_dm == ics.n_gas == int(inside.sum())
    np.testing.assert_allclose(ics.dm_positions, r_kpc, rtol=1e-13, atol=1e-10)
    np.testing.assert_allclose(ics.dm_velocities, v, rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(ics.dm_masses + ics.gas_masses, m, rtol=1e-14)
    np.testing.assert_allclose(ics.gas_masses / ics.dm_masses, 0.1 / 0.9, rtol=1e-14)
    np.testing.assert_array_equal(ics.gas_positions, ics.dm_positions)
    np.testing.assert_allclose(
        thermo.temperature(ics.gas_internal_energy, 0.59), 100.0, rtol=1e-14
    )
    assert np.unique(np.concatenate([ics.gas_ids, ics.dm_ids])).size == 2 * ics.n_dm
    assert math.isclose(ics.time, float(cosmology.cosmic_time(REDSHIFT, H)), rel_tol=1e-15)
    # N_eff = 8 -> softening 20 kpc * 128 / 8
    assert ics.dm_softening[0] == 320.0 and ics.gas_softening[0] == 160.0


def test_gadget_hdf5_with_gas_is_not_split(tmp_path):
    types = _lattice_ics(4, with_gas=True)
    path = tmp_path / "ics.hdf5"
    write_hdf5(path, types)
    ics = gadget_ics.ics_from_gadget(path, h=H)
    _inside, r_kpc, v, m = _expected_dm(types)
    np.testing.assert_allclose(ics.dm_positions, r_kpc, rtol=1e-13, atol=1e-10)
    np.testing.assert_allclose(ics.dm_velocities, v, rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(ics.dm_masses, m, rtol=1e-14)
    gas = types[0]
    offsets = gas["positions"] / H / 1000.0 - 32.0
    gas_inside = np.einsum("ij,ij->i", offsets, offsets) < 32.0**2
    assert ics.n_gas == int(gas_inside.sum())
    np.testing.assert_allclose(ics.gas_internal_energy, gas["internal_energy"][gas_inside], rtol=1e-15)
    np.testing.assert_array_equal(ics.gas_ids, gas["ids"][gas_inside])


def test_swift_style_hdf5_units_from_file(tmp_path):
    types = _lattice_ics(5)
    path = tmp_path / "swift_ics.hdf5"
    write_hdf5(path, types, swift_style=True)
    snap = gadget.read_gadget_hdf5(path)
    assert math.isclose(snap.units["length_cgs"], 3.085677581e24)
    ics = gadget_ics.ics_from_gadget(path, h=H, h_factors=False, sqrt_a_velocities=False)
    _inside, r_kpc, v, m = _expected_dm(types)
    np.testing.assert_allclose(ics.dm_positions, r_kpc, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(ics.dm_velocities, v, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(ics.dm_masses + ics.gas_masses, m, rtol=1e-12)


def test_truncated_binary_names_file_and_block(tmp_path):
    types = _lattice_ics(6)
    path = tmp_path / "cut.dat"
    write_binary(path, types)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 200])  # cut inside the last block (ID)
    with pytest.raises(ValueError, match=r"cut\.dat.*truncated.*ID"):
        gadget.read_gadget_binary(path)
    path.write_bytes(data[:100])  # cut inside the header
    with pytest.raises(ValueError, match=r"cut\.dat.*HEAD"):
        gadget.read_gadget_binary(path)


def test_wrong_byte_order_and_garbage(tmp_path):
    types = _lattice_ics(7)
    path = tmp_path / "big.dat"
    write_binary(path, types, order=">")
    with pytest.raises(ValueError, match=r"big\.dat.*wrong byte order.*big-endian"):
        gadget.read_gadget_binary(path, byte_order="little")
    assert gadget.read_gadget_binary(path, byte_order="big").header["byte_order"] == "big"
    # header little-endian, blocks big-endian: the record markers disagree
    mixed = tmp_path / "mixed.dat"
    head, _ = _header_bytes(types, "<")
    mixed.write_bytes(_record(head, "<") + _record(types[1]["positions"].astype(">f4").tobytes(), ">"))
    with pytest.raises(ValueError, match=r"mixed\.dat.*POS"):
        gadget.read_gadget_binary(mixed)
    garbage = tmp_path / "garbage.dat"
    garbage.write_bytes(b"\x01\x02\x03\x04" * 100)
    with pytest.raises(ValueError, match=r"garbage\.dat.*not a GADGET-2 binary file"):
        gadget.read_gadget_binary(garbage)


def test_hdf5_missing_field_names_file_and_dataset(tmp_path):
    path = tmp_path / "broken.hdf5"
    write_hdf5(path, _lattice_ics(8), drop="PartType1/Velocities")
    with pytest.raises(ValueError, match=r"broken\.hdf5.*/PartType1/Velocities"):
        gadget.read_gadget_hdf5(path)
    write_hdf5(path, _lattice_ics(8), drop="PartType1/Masses")
    with pytest.raises(ValueError, match=r"/PartType1/Masses is missing and MassTable is 0"):
        gadget.read_gadget_hdf5(path)
    write_hdf5(path, _lattice_ics(8), drop="Header")
    with pytest.raises(ValueError, match=r"broken\.hdf5.*/Header"):
        gadget.read_gadget_hdf5(path)


def test_conversion_guards(tmp_path):
    path = tmp_path / "sb.dat"
    write_binary(path, _lattice_ics(9))
    # the box of 32000 kpc/h read as Mpc/h holds the sphere; read as 1e-3 kpc/h it does not
    with pytest.raises(ValueError, match="length_unit_kpc_over_h"):
        gadget_ics.ics_from_gadget(path, length_unit_kpc_over_h=1e-3)
    lcdm = tmp_path / "lcdm.dat"
    write_binary(lcdm, _lattice_ics(9), omega0=0.3)
    with pytest.raises(ValueError, match="Einstein-de Sitter"):
        gadget_ics.ics_from_gadget(lcdm)
