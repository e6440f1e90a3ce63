"""Every key of every parameter table and every numeric CLI option: a bad value is a one-line
error naming the key and the value, exit status 2, never a traceback."""

import dataclasses
import math

import pytest

from disph.cli import main
from disph.config import (
    _SECTIONS,
    PARAMETER_SPECS,
    ParameterError,
    Spec,
    check_value,
    parameters_from_dict,
)
from disph.cosmological_run import SantaBarbaraConfig


def _bad_values(spec: Spec) -> list:
    """Values the spec must refuse: wrong types, out of range, not finite, not a choice."""
    wrong_type = {"float": "abc", "int": "abc", "bool": "yes", "str": 3, "floats": "abc"}[spec.kind]
    bad = [wrong_type]
    if spec.kind in ("float", "int", "floats"):
        wrap = (lambda v: [v]) if spec.kind == "floats" else (lambda v: v)
        bad.append(wrap(math.nan))
        if spec.low is not None:
            bad.append(wrap(spec.low if spec.open_low else spec.low - 1))
        if spec.high is not None:
            bad.append(wrap(spec.high if spec.open_high else 2 * spec.high + 1))
        if spec.kind == "int":
            bad.append(1.5)
        if spec.power_of_two:
            bad.append(20)
    if spec.kind == "bool":
        bad.append(1)
    if spec.choices:
        bad.append("nosuch")
    return bad


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


CASES = [(table, key, value) for table, specs in PARAMETER_SPECS.items() for key, spec in specs.items()
         for value in _bad_values(spec)]


def test_every_field_has_a_spec():
    for table, section in _SECTIONS.items():
        fields = {f.name for f in dataclasses.fields(section)} - ({"kernel"} if table == "neighbours" else set())
        assert fields == set(PARAMETER_SPECS[table]), table
    fields = {f.name for f in dataclasses.fields(SantaBarbaraConfig)} - {"ics_options"}  # = [initial_conditions]
    assert fields == set(PARAMETER_SPECS["santa_barbara"])


@pytest.mark.parametrize("table,key,value", CASES, ids=[f"{t}.{k}={v!r}" for t, k, v in CASES])
def test_bad_value_in_a_parameter_file(table, key, value, tmp_path, capsys):
    path = tmp_path / "params.toml"
    path.write_text(f"[{table}]\n{key} = {_toml(value)}\n")
    command = "santa-barbara" if table == "santa_barbara" else "run"
    argv = [command, "--params", str(path), "--output", str(tmp_path / "out"), "--quiet"]
    if command == "santa-barbara":
        argv.append("--no-analysis")
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err
    assert err.count("\n") == 1, err
    assert f"[{table}] {key} = " in err and str(path) in err and "expected" in err, err
    assert not (tmp_path / "out").exists()


def test_issue_examples(tmp_path, capsys):
    path = tmp_path / "run.toml"
    path.write_text('[time]\nt_end = "abc"\n')
    assert main(["run", "sod", "--params", str(path), "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"disph run: error: {path}: [time] t_end = 'abc' is not allowed: expected a number > 0 "
        "[problem time units] or none")
    assert main(["run", "sod", "--resolution", "-4", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--resolution" in err and "resolution = -4" in err and "box_size" not in err


OPTION_CASES = [
    ["run", "sod", "--resolution", "-4"], ["run", "sod", "--resolution", "x"], ["run", "sod", "--t-end", "-1"],
    ["run", "sod", "--t-end", "nan"], ["run", "sod", "--conductivity", "0"], ["run", "sod", "--set", "time.t_end=abc"],
    ["run", "sod", "--set", "nosuch.key=1"], ["run", "sod", "--set", "time.nosuch=1"], ["run", "sod", "--set", "oops"],
    ["run", "--ics", "x.hdf5", "--length-unit-kpc-over-h", "-1"], ["run", "--ics", "x.hdf5", "--ics-redshift", "0"],
    ["run", "--ics", "x.hdf5", "--sphere-radius-mpc", "-3"], ["run", "--ics", "x.hdf5", "--velocity-unit-kms", "0"],
    ["santa-barbara", "--grid-size", "20"], ["santa-barbara", "--grid-size", "-16"], ["santa-barbara", "--seed", "-1"],
    ["santa-barbara", "--z-end", "-1"], ["santa-barbara", "--schemes", "bogus"],
    ["santa-barbara", "--schemes", "ssph+ac-1"], ["santa-barbara", "--mass-unit-msun-over-h", "-1", "--ics", "x"],
    ["ics", "santa-barbara", "--grid-size", "12", "-o", "x.hdf5"],
    ["ics", "santa-barbara", "--z-start", "0", "-o", "x"],
    ["ics", "santa-barbara", "--softening-dm", "-1", "-o", "x"], ["ics", "santa-barbara", "--seed", "-2", "-o", "x"],
    ["ics", "santa-barbara", "--peak-height", "nan", "-o", "x"],
    ["ics", "gadget", "x.dat", "--length-unit-kpc-over-h", "0", "-o", "y"],
    ["analyze", ".", "-o", "out", "--pixel-size", "0"], ["analyze", ".", "-o", "out", "--softening-dm", "-1"],
    ["analyze", ".", "-o", "out", "--clumps", "some"], ["run", "sod", "--scheme", "xsph"],
]


def _status(argv) -> int:
    """Exit status of ``disph ARGV`` (argparse exits; the handlers return)."""
    try:
        return main(argv)
    except SystemExit as stop:
        return stop.code


@pytest.mark.parametrize("argv", OPTION_CASES, ids=[" ".join(a) for a in OPTION_CASES])
def test_bad_command_line_option(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _status([*argv, *(["--quiet"] if argv[0] == "run" else [])]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error" in err, err
    assert not any(tmp_path.iterdir()), sorted(tmp_path.iterdir())


def test_check_value_converts_and_describes():
    assert check_value("t", "k", 3, Spec("float", low=0.0)) == 3.0
    assert check_value("t", "k", "none", Spec("float", optional=True)) is None
    with pytest.raises(ParameterError, match=r"\[t\] k = True is not allowed: expected an integer >= 1"):
        check_value("t", "k", True, Spec("int", low=1))
    with pytest.raises(ParameterError, match=r"expected a list of numbers in \[0, 5\] each"):
        check_value("t", "k", [1.0, 6.0], Spec("floats", low=0.0, high=5.0))
    with pytest.raises(ParameterError, match=r"unknown key\(s\) \['shceme'\] in \[hydro\]"):
        parameters_from_dict({"hydro": {"shceme": "disph"}})
