"""End-to-end comparison report: two runs of SWIFT-layout files, a DM-only snapshot, an empty run."""

import csv
import json
import math

import numpy as np
import pytest
from analysis_testdata import nfw_snapshot, write_swift_snapshot

from disph.analysis import Snapshot, analyze_runs, main_analyze
from disph.analysis.snapshot import GasParticles, ParticleSpecies
from disph.analysis.synthetic import sample_plummer
from disph.cosmology import cosmic_time


def _with_cold_clump(snap, offset, seed):
    """Add a bound 300-pair Plummer clump with cold gas at ``offset`` (kpc) to an NFW snapshot."""
    rng = np.random.default_rng(seed)
    n = 300
    m_dm, m_gas = snap.dm.masses[0], snap.gas.masses[0]
    pos_dm, vel_dm = sample_plummer(n, n * (m_dm + m_gas), 100.0, rng, r_max=300.0, velocity_scale=0.8)
    pos_gas, vel_gas = sample_plummer(n, n * (m_dm + m_gas), 150.0, rng, r_max=450.0, velocity_scale=0.2)
    gas = GasParticles(
        positions=np.vstack([snap.gas.positions, pos_gas + offset]),
        velocities=np.vstack([snap.gas.velocities, vel_gas]),
        masses=np.full(snap.gas.count + n, m_gas),
        particle_ids=np.concatenate([snap.gas.particle_ids, 10**7 + np.arange(n)]),
        internal_energy=np.concatenate([snap.gas.internal_energy, np.full(n, 1.0e4)]),
        softening=np.full(snap.gas.count + n, 10.0))
    dm = ParticleSpecies(
        positions=np.vstack([snap.dm.positions, pos_dm + offset]), velocities=np.vstack([snap.dm.velocities, vel_dm]),
        masses=np.full(snap.dm.count + n, m_dm),
        particle_ids=np.concatenate([snap.dm.particle_ids, 2 * 10**7 + np.arange(n)]),
        softening=np.full(snap.dm.count + n, 20.0))
    return Snapshot(gas=gas, dm=dm, redshift=snap.redshift, time=cosmic_time(snap.redshift))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    truth = {}
    for run, seed in (("DISPH", 1), ("SSPH", 2)):
        directory = root / run
        directory.mkdir()
        for k, z in enumerate((0.1, 0.0)):
            snap, r200, _ = nfw_snapshot(6000, m200=1.0e15, redshift=z, seed=seed + 10 * k)
            snap = _with_cold_clump(snap, np.array([900.0 - 300.0 * k, 0.0, 0.0]), seed + 100 * k)
            write_swift_snapshot(directory / f"snapshot_{k:04d}.hdf5", snap)
            truth[(run, k)] = r200
    # a DM-only snapshot at the end of the SSPH run: gas quantities become NaN, nothing crashes
    snap, _, _ = nfw_snapshot(3000, redshift=0.0, seed=9, with_gas=False)
    write_swift_snapshot(root / "SSPH" / "snapshot_0002.hdf5", snap)
    (root / "empty").mkdir()
    return root, truth


def test_analyze_runs_writes_summaries_and_figures(runs, tmp_path):
    root, truth = runs
    out = tmp_path / "report"
    with pytest.warns(UserWarning):
        summary = analyze_runs([root / "DISPH", root / "SSPH", root / "empty"], out, clumps="late", verbose=False)
    labels = [r["label"] for r in summary["runs"]]
    assert labels == ["DISPH", "SSPH", "empty"]
    assert any("no snapshot" in e for e in summary["errors"])
    for run in ("DISPH", "SSPH"):
        records = next(r for r in summary["runs"] if r["label"] == run)["snapshots"]
        for k in range(2):
            rec = records[k]
            # the added clump is 5 % of M200, so R200 moves by < 2 %; sampling adds ~1 %: 5 %
            assert rec["r200_kpc"] == pytest.approx(truth[(run, k)], rel=0.05)
            assert 0.07 < rec["gas_fraction"] < 0.13
            assert rec["core_radius_kpc"] > 0 and math.isfinite(rec["core_entropy"])
            assert isinstance(rec["n_clumps"], int)
    dm_only = next(r for r in summary["runs"] if r["label"] == "SSPH")["snapshots"][2]
    assert dm_only["gas_fraction"] is None and dm_only["r200_kpc"] is not None
    assert any("no gas" in w for w in dm_only["warnings"])

    loaded = json.loads((out / "summary.json").read_text())
    assert loaded["runs"][0]["snapshots"][0]["file"] == "snapshot_0000.hdf5"
    with open(out / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert sum(r["kind"] == "run" for r in rows) == 5
    references = [r for r in rows if r["kind"] == "reference"]
    assert any(r["r200_kpc"] == "2900.0" for r in references)
    for name in ("profiles.png", "entropy_profiles.png", "core_radius.png", "core_entropy.png", "maps_DISPH.png",
                 "entropy_distribution_DISPH.png", "clump_mass_functions.png"):
        assert (out / name).stat().st_size > 1000, name
    assert all(str(out) in f for f in summary["figures"])


def test_command_line_entry_point(runs, tmp_path, capsys):
    root, _ = runs
    status = main_analyze([str(root / "DISPH"), "--output", str(tmp_path / "cli"), "--clumps", "none",
                           "--no-maps", "--labels", "A"])
    assert status == 0
    printed = capsys.readouterr().out
    assert "R200/kpc" in printed and "snapshot_0001.hdf5" in printed
    assert (tmp_path / "cli" / "summary.csv").exists()


def test_host_clump_is_found_when_the_gas_centre_is_off_the_potential_minimum(tmp_path):
    # gas displaced by 0.2 R200: the density-weighted gas centre (profiles) lies 0.2 R200 from the
    # minimum-energy particle (the cluster centre, seed §3.3), the DM halo's peak stays at the latter
    snap, r200, _ = nfw_snapshot(6000, seed=5)
    gas = GasParticles(positions=snap.gas.positions + [0.2 * r200, 0.0, 0.0], velocities=snap.gas.velocities,
                       masses=snap.gas.masses, particle_ids=snap.gas.particle_ids,
                       internal_energy=snap.gas.internal_energy, softening=snap.gas.softening)
    shifted = Snapshot(gas=gas, dm=snap.dm, redshift=0.0, time=cosmic_time(0.0))
    (tmp_path / "run").mkdir()
    write_swift_snapshot(tmp_path / "run" / "snapshot_0000.hdf5", shifted)
    summary = analyze_runs([tmp_path / "run"], tmp_path / "out", clumps="last", maps=False, figures=False,
                           verbose=False)
    record = summary["runs"][0]["snapshots"][0]
    offset = np.linalg.norm(np.subtract(record["density_weighted_centre_kpc"], record["centre_min_energy_kpc"]))
    assert offset > 0.15 * r200  # the case this test is about
    host = summary["runs"][0]["final_clumps"][0]
    assert host["mass_msun"] > 0.5 * record["m200_msun"]  # the halo itself
    assert host["is_host"] and host["distance_kpc"] < 0.1 * record["r200_kpc"]
