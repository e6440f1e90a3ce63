"""The one run driver, the parameter schema and the registries: a built-in problem stopped part way
continues with --restart to the same state, bit for bit; the docs table and --help are the
schema's; every scheme, kernel and problem choice is a registry's."""

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from disph import config, kernels
from disph.cli import main
from disph.config import PARAMETER_SPECS, RUN_TABLES, SANTA_BARBARA_TABLES, RunParameters
from disph.hydro import schemes
from disph.ics import problems
from disph.runner import run_problem

ROOT = Path(__file__).resolve().parents[1]

# square: one global step, no gravity (32 steps to t = 0.1); evrard: block steps, limiter, tree gravity
RUNS = {"square": ["--resolution", "16", "--t-end", "0.1"], "evrard": ["--resolution", "10", "--t-end", "0.3"]}


def _state(path: Path) -> dict:
    with h5py.File(path, "r") as f:
        return {name: f["PartType0"][name][...] for name in f["PartType0"]}


@pytest.mark.parametrize("problem", sorted(RUNS))
def test_builtin_problem_restart_is_bit_identical(problem, tmp_path):
    straight, stopped = tmp_path / "straight", tmp_path / "stopped"
    argv = ["run", problem, *RUNS[problem], "--set", "output.snapshots=3", "--quiet"]
    assert main([*argv, "--output", str(straight)]) == 0
    steps = json.loads((straight / "run.json").read_text())["summary"]["steps"]
    assert steps >= 10
    # the same run stopped half way (between snapshots 1 and 2) by the step limit: checkpoint, run.json
    params = RunParameters()
    params.problem.name = problem
    params.problem.resolution = int(RUNS[problem][1])
    params.time.t_end = float(RUNS[problem][3])
    params.output.snapshots = 3
    params.output.directory = str(stopped)
    run_problem(params, progress=False, max_steps=steps // 2 + 1)
    summary = json.loads((stopped / "run.json").read_text())["summary"]
    assert not summary["finished"] and summary["steps"] == steps // 2 + 1
    assert (stopped / "checkpoint.hdf5").exists() and not (stopped / "snapshot_0002.hdf5").exists()
    # --restart takes the parameters from the checkpoint: only the folder is given
    assert main(["run", "--restart", "--output", str(stopped), "--quiet"]) == 0
    assert json.loads((stopped / "run.json").read_text())["summary"]["steps"] == steps
    for k in (1, 2):
        expected, got = _state(straight / f"snapshot_{k:04d}.hdf5"), _state(stopped / f"snapshot_{k:04d}.hdf5")
        assert sorted(expected) == sorted(got)
        for name, array in expected.items():
            assert np.array_equal(array, got[name]), (k, name)


def test_restart_without_a_checkpoint_is_a_one_line_error(tmp_path, capsys):
    assert main(["run", "--restart", "--output", str(tmp_path / "none"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no checkpoint" in err and "none" in err, err


def test_docs_parameter_table_is_the_schema():
    written = (ROOT / "docs" / "parameters.md").read_text()
    assert written == config.parameters_markdown(), "regenerate: python -m disph.config > docs/parameters.md"
    for table, specs in PARAMETER_SPECS.items():
        assert f"## `[{table}]`" in written
        for key, spec in specs.items():
            assert spec.doc and f"| `{key}` | {spec.default_text()} |" in written, (table, key)


def test_help_lists_every_key_of_its_tables(capsys):
    for command, tables in (("run", RUN_TABLES), ("santa-barbara", SANTA_BARBARA_TABLES)):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = capsys.readouterr().out
        for table in tables:
            assert f"[{table}]" in text
            for key, spec in PARAMETER_SPECS[table].items():
                assert f"{key} = {spec.default_text()}" in text, (command, table, key)


def test_defaults_of_the_sections_are_the_schema_defaults():
    from disph.cosmological_run import SantaBarbaraConfig

    params = RunParameters()
    for table in ("problem", "hydro", "time", "gravity", "output", "initial_conditions"):
        for key, spec in PARAMETER_SPECS[table].items():
            assert getattr(getattr(params, table), key) == spec.default, (table, key)
    sb = SantaBarbaraConfig()
    for key, spec in PARAMETER_SPECS["santa_barbara"].items():
        assert getattr(sb, key) == spec.default, key


def test_name_choices_come_from_the_registries(monkeypatch, capsys):
    assert PARAMETER_SPECS["hydro"]["scheme"].options == tuple(schemes.names())
    assert PARAMETER_SPECS["santa_barbara"]["scheme"].options == tuple(schemes.names())
    assert PARAMETER_SPECS["hydro"]["kernel"].options == tuple(kernels.names())
    assert PARAMETER_SPECS["problem"]["name"].options == tuple(problems.names())
    for name in schemes.names():
        assert schemes.get(name).NAME == name
    with pytest.raises(ValueError, match="unknown hydro scheme 'nosuch'"):
        schemes.get("nosuch")
    # a scheme registered later is a valid choice at once, in files and on the command line
    registered = schemes.names()
    monkeypatch.setattr(schemes, "names", lambda: sorted([*registered, "toy"]))
    assert PARAMETER_SPECS["hydro"]["scheme"].accepts("toy")
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert "toy" in capsys.readouterr().out


def test_run_restart_continues_an_ic_file_run_without_naming_the_file(tmp_path):
    from disph.cosmological_run import SantaBarbaraConfig, run_santa_barbara
    from disph.io.snapshot import read_snapshot

    out = tmp_path / "sb"
    config = SantaBarbaraConfig(grid_size=16, output=str(out), z_end=60.0, output_redshifts=[60.0])
    run_santa_barbara(config, progress=False, max_steps=2)
    assert not (out / "snapshot_0000.hdf5").exists()
    assert main(["run", "--restart", "--output", str(out), "--quiet"]) == 0
    summary = json.loads((out / "run.json").read_text())["summary"]
    assert summary["finished"] and summary["steps"] > 2 and summary["snapshots"] == ["snapshot_0000.hdf5"]
    assert abs(read_snapshot(out / "snapshot_0000.hdf5").redshift - 60.0) < 1e-9
