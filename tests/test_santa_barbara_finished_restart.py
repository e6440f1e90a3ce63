"""`disph santa-barbara --restart` of a run that already reached z_end says so and writes nothing;
an option that contradicts the checkpoint is refused."""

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
                 "--no-analysis", "--z-end", "50"]) == 2
    err = capsys.readouterr().err
    assert "continues its checkpoint's parameters (z_end = 62.0); --z-end 50.0 differs" in err
    assert {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()} == before
