"""`disph santa-barbara --restart` of a run that already reached z_end says so and writes nothing;
an option that contradicts the checkpoint is refused; a lower --z-end extends the run."""

from disph.cli import main
from disph.cosmological_run import SantaBarbaraConfig, run_santa_barbara


def test_restart_of_a_finished_run_changes_nothing(tmp_path, capsys):
    out = tmp_path / "disph"  # the folder `disph santa-barbara --output tmp_path` gives the scheme
    config = SantaBarbaraConfig(grid_size=16, scheme="disph", z_end=62.0, output_redshifts=[62.0], output=str(out))
    run_santa_barbara(config, progress=False)  # z = 63 -> 62: a few steps
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()}
    assert {"checkpoint.hdf5", "run.json", "snapshot_0000.hdf5"} <= set(before)
    capsys.readouterr()
    assert main(["santa-barbara", "--schemes", "disph", "--output", str(tmp_path), "--restart", "--quiet",
                 "--no-analysis"]) == 0
    printed = capsys.readouterr().out
    assert "the run is finished (z = 62" in printed and "nothing rewritten" in printed
    after = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()}
    assert after == before
    # an option that differs from the checkpoint's parameters is refused, not silently ignored
    capsys.readouterr()
    assert main(["santa-barbara", "--schemes", "disph", "--output", str(tmp_path), "--restart", "--quiet",
                 "--no-analysis", "--seed", "7"]) == 2
    err = capsys.readouterr().err
    assert "continues its checkpoint's parameters (seed = 2016); --seed 7 differs" in err
    # a new end at or above the checkpoint's redshift cannot be reached: refused, nothing written
    assert main(["santa-barbara", "--schemes", "disph", "--output", str(tmp_path), "--restart", "--quiet",
                 "--no-analysis", "--z-end", "62.5"]) == 2
    err = capsys.readouterr().err
    assert "--z-end 62.5: the checkpoint in" in err and "is at z = 62;" in err
    assert {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()} == before


def test_restart_with_a_lower_z_end_extends_the_run_bit_for_bit(tmp_path):
    """A run to z = 62, extended by `--restart --z-end 61.6`, ends where a run started with z_end
    61.6 ends, bit for bit: the same steps (its synchronisation grid starts at z_start either way),
    the same particles, one run.json history."""
    import json

    import h5py
    import numpy as np

    def config(folder, z_end):
        return SantaBarbaraConfig(grid_size=16, scheme="disph", z_end=z_end, output_redshifts=[62.0],
                                  output=str(tmp_path / folder / "disph"))

    run_santa_barbara(config("straight", 61.6), progress=False)
    run_santa_barbara(config("extended", 62.0), progress=False)
    steps_to_62 = json.loads((tmp_path / "extended" / "disph" / "run.json").read_text())["summary"]["steps"]
    assert main(["santa-barbara", "--schemes", "disph", "--output", str(tmp_path / "extended"), "--restart",
                 "--quiet", "--no-analysis", "--z-end", "61.6"]) == 0
    runs = {}
    for folder in ("straight", "extended"):
        out = tmp_path / folder / "disph"
        record = json.loads((out / "run.json").read_text())
        with h5py.File(out / "checkpoint.hdf5", "r") as f:  # the particles' whole state
            arrays = {f"{group}/{name}": f[group][name][()] for group in ("gas", "dm") for name in f[group]}
        runs[folder] = (record, arrays)
    (straight, straight_arrays), (extended, extended_arrays) = runs["straight"], runs["extended"]
    assert extended["summary"]["finished"] and extended["parameters"]["parameters"]["z_end"] == 61.6
    assert extended["summary"]["steps"] == straight["summary"]["steps"] > steps_to_62 > 0
    assert [r["time"] for r in extended["history"]] == [r["time"] for r in straight["history"]]
    for name in ("gas/positions", "gas/velocities", "gas/internal_energy", "dm/positions", "dm/velocities"):
        assert name in straight_arrays, name
    assert straight_arrays.keys() == extended_arrays.keys()
    for name, values in straight_arrays.items():
        assert np.array_equal(values, extended_arrays[name]), name
