"""Helpers of the tests that start ``mpirun``: the launcher (or a skip saying why there is none), the
environment of the ranks, and the comparison of two HDF5 files."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import disph
from disph.parallel.comm import mpi_available


def mpirun() -> str:
    if not mpi_available():
        pytest.skip("mpi4py is not installed (pip install -e '.[mpi]')")
    launcher = shutil.which("mpirun") or shutil.which("mpiexec")
    if launcher is None:
        pytest.skip("no mpirun/mpiexec on PATH (the [mpi] extra's mpich provides one)")
    return launcher


def environment() -> dict:
    """One numba thread per rank, and this checkout's disph on the ranks' path."""
    return dict(os.environ, NUMBA_NUM_THREADS="1",
                PYTHONPATH=os.pathsep.join([str(Path(disph.__file__).parents[1]), os.environ.get("PYTHONPATH", "")]))


def run_ranks(ranks: int, *argv: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """``mpirun -n ranks python argv...`` (argv[0] a module via -m, or a script or -c)."""
    command = [mpirun(), "-n", str(ranks), sys.executable, *argv]
    return subprocess.run(command, env=environment(), capture_output=True, text=True, timeout=timeout)


def file_contents(path) -> dict:
    """Every dataset's values and every attribute of an HDF5 file, keyed by path."""
    contents = {}
    with h5py.File(path, "r") as f:
        def visit(name, item):
            if isinstance(item, h5py.Dataset):
                contents[name] = item[...]
            for key, value in item.attrs.items():
                contents[f"{name}@{key}"] = value
        for key, value in f.attrs.items():
            contents[f"@{key}"] = value
        f.visititems(visit)
    return contents


def assert_same_file_contents(first, second) -> None:
    """Both files hold the same datasets and attributes with bitwise equal values."""
    a, b = file_contents(first), file_contents(second)
    assert sorted(a) == sorted(b)
    for key, value in a.items():
        assert np.array_equal(np.asarray(value), np.asarray(b[key])), key
