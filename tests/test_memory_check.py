"""A run whose projected memory exceeds the machine's stops before it starts, saying so (disph.memory)."""

import pytest

from disph import memory
from disph.cli import _build_parser, main


def test_projection_is_the_measured_model():
    # base + per-particle cost; the gathering rank also holds the other ranks' snapshot fields
    assert memory.projected_bytes(1_000) == memory.BASE_BYTES + 1_000 * memory.BYTES_PER_PARTICLE
    assert memory.projected_bytes(100, 1_100, gathers=True) == (
        memory.BASE_BYTES + 100 * memory.BYTES_PER_PARTICLE + 1_000 * memory.GATHER_BYTES_PER_PARTICLE)
    # the 2 x 128^3 Santa Barbara set (2 x 1,104,625 particles in the sphere) on one process: ~5.1 GB
    assert 5.0e9 < memory.projected_bytes(2 * 1_104_625) < 5.2e9


def test_shortfall_names_the_figures_and_fits_return_none():
    need = memory.projected_bytes(1_000_000)
    assert memory.memory_shortfall(1_000_000, 1_000_000, False, available=need * 1.01) is None
    reason = memory.memory_shortfall(1_000_000, 1_000_000, False, available=1.0e9)
    assert f"about {need / 1e9:.1f} GB" in reason and "1,000,000 particles" in reason
    assert "only 1.0 GB is available" in reason and "--no-memory-check" in reason
    # four ranks on one machine share its memory: each gets a quarter
    reason = memory.memory_shortfall(1_000_000, 4_000_000, False, ranks_here=4, available=3.9 * need)
    assert "one of 4 ranks" in reason and "per rank" in reason
    assert memory.memory_shortfall(1_000_000, 4_000_000, False, ranks_here=4, available=4.1 * need) is None


def test_local_ranks_from_the_launcher_environment():
    assert memory.ranks_on_this_machine({}) == 1
    assert memory.ranks_on_this_machine({"MPI_LOCALNRANKS": "8"}) == 8
    assert memory.ranks_on_this_machine({"OMPI_COMM_WORLD_LOCAL_SIZE": "3"}) == 3
    assert memory.ranks_on_this_machine({"MPI_LOCALNRANKS": "x"}) == 1


def test_cli_refuses_a_run_that_does_not_fit_and_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(memory, "available_bytes", lambda: 1.0e6)  # a 1 MB machine
    out = tmp_path / "sod"
    assert main(["run", "sod", "--resolution", "8", "--output", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "disph run: error: this run needs about" in err and "only 0.0 GB is available" in err
    assert not out.exists()  # refused before the output folder is made: nothing written or overwritten


@pytest.mark.parametrize("command", [["run", "sod"], ["santa-barbara"]])
def test_the_check_can_be_switched_off(command):
    parser = _build_parser()
    assert parser.parse_args(command).check_memory is True
    assert parser.parse_args([*command, "--no-memory-check"]).check_memory is False
