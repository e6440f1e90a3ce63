"""`disph analyze` on paths that are not run folders, single snapshot files, and the warning summary."""

import json

import pytest
from analysis_testdata import nfw_snapshot, write_swift_snapshot

from disph.analysis import main_analyze
from disph.analysis.report import warning_summary
from disph.cli import main

QUICK = ["--clumps", "none", "--no-maps", "--no-figures", "--quiet"]


@pytest.fixture(scope="module")
def snapshot_file(tmp_path_factory):
    root = tmp_path_factory.mktemp("single")
    snap, _, _ = nfw_snapshot(2000, redshift=0.0, seed=4)
    path = root / "cluster_z0.hdf5"
    write_swift_snapshot(path, snap)
    return path


def test_single_snapshot_file_is_a_run_of_one(snapshot_file, tmp_path):
    out = tmp_path / "report"
    assert main(["analyze", str(snapshot_file), "--output", str(out), *QUICK]) == 0
    summary = json.loads((out / "summary.json").read_text())
    (run,) = summary["runs"]
    assert [rec["file"] for rec in run["snapshots"]] == ["cluster_z0.hdf5"]
    assert run["snapshots"][0]["r200_kpc"] > 0


def _bad_paths(tmp_path, snapshot_file):
    empty = tmp_path / "empty_folder"
    empty.mkdir()
    truncated = tmp_path / "truncated.hdf5"
    truncated.write_bytes(snapshot_file.read_bytes()[:4096])
    text = tmp_path / "notes.txt"
    text.write_text("not a snapshot\n")
    return [(tmp_path / "no_such_run", "no such file or folder"),
            (empty, "not a run folder"),
            (truncated, "not a readable snapshot"),
            (text, "not a readable snapshot")]


@pytest.mark.parametrize("entry", ["cli", "module"])
def test_bad_paths_exit_2_naming_path_and_reason(entry, snapshot_file, tmp_path, capsys):
    for path, reason in _bad_paths(tmp_path, snapshot_file):
        args = [str(path), "--output", str(tmp_path / "out"), *QUICK]
        status = main(["analyze", *args]) if entry == "cli" else main_analyze(args)
        err = capsys.readouterr().err.strip()
        assert status == 2, path
        assert err.count("\n") == 0 and str(path) in err and reason in err, err
        assert not (tmp_path / "out" / "summary.json").exists()
        # a good run beside a bad path is no excuse: still an error before any work
        args = [str(snapshot_file), str(path), "--output", str(tmp_path / "out"), *QUICK]
        assert main(["analyze", *args]) == 2
        capsys.readouterr()


def test_warnings_are_summarised_once_per_kind(tmp_path, capsys):
    run = tmp_path / "dm_only"
    run.mkdir()
    for k in range(3):
        snap, _, _ = nfw_snapshot(1500, redshift=0.1 * (2 - k), seed=k, with_gas=False)
        write_swift_snapshot(run / f"snapshot_{k:04d}.hdf5", snap)
    assert main_analyze([str(run), "--output", str(tmp_path / "out"), "--clumps", "none", "--no-maps",
                         "--no-figures"]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    per_snapshot = [rec["warnings"] for rec in summary["runs"][0]["snapshots"]]
    assert all(any("no gas" in w for w in ws) for ws in per_snapshot)
    # every kind of warning is printed once, with its count, never once per snapshot
    no_gas_lines = [line for line in printed.splitlines() if "has no gas: gas fraction" in line]
    assert len(no_gas_lines) == 1 and no_gas_lines[0].strip().startswith("3 x"), printed
    assert summary["warning_summary"] == warning_summary(summary["runs"])


def test_warning_summary_groups_messages_that_differ_in_numbers():
    runs = [{"label": "a", "snapshots": [{"file": "s0", "warnings": ["empty radial bins: dm bins [0, 1, 14]"]},
                                         {"file": "s1", "warnings": ["empty radial bins: dm bins [2]", "other"]}]}]
    lines = warning_summary(runs)
    assert len(lines) == 3 and lines[1].strip().startswith("2 x empty radial bins") and "a/s0, a/s1" in lines[1]
    assert warning_summary([{"label": "a", "snapshots": [{"file": "s0", "warnings": []}]}]) == []
