"""Suite-wide settings: the hydro test helpers on the path, and how pytest-xdist shares the work.

With ``-n 2`` (the README's test command) the test files are handed to the two workers whole
(``loadfile``: a module-scoped run is made once, in one worker), the files that run whole
simulations first, so that the two workers finish together; each worker gets its share of
the numba threads (NUMBA_NUM_THREADS / workers), so two workers do not oversubscribe the cores
(the environment variable itself stays: numba re-reads it and refuses a change once its threads run).
"""

import os
import sys

import numba
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "hydro"))

# Files that run whole simulations or several processes (Santa Barbara to z = 0, a process that
# compiles every kernel afresh, every example, kill and restart): started first under xdist, in this
# order, so that no worker is left with one of them at the end.
# test_cache_reproducibility compiles into a cache of its own, so it runs beside the first
# Santa Barbara run; test_kill_restart's processes then load the kernels that run compiled.
LONG_FILES = (
    "test_santa_barbara_run.py",
    "test_cache_reproducibility.py",
    "test_examples.py",
    "test_kill_restart.py",
    "test_evrard.py",
)

_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
WORKER_THREADS = max(1, numba.config.NUMBA_NUM_THREADS // _WORKERS)


def pytest_collection_modifyitems(items):
    """Long files first (stable: the rest keep their order); with one process the order only
    moves where their time is spent."""
    rank = {name: k for k, name in enumerate(LONG_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(LONG_FILES)))


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """``-n N`` alone: whole files per worker, in the collection order above (not reordered by size)."""
    if config.getoption("dist") != "load":
        return None  # a distribution mode given on the command line
    from xdist.scheduler import LoadFileScheduling

    config.option.loadscopereorder = False
    return LoadFileScheduling(config, log)


@pytest.fixture(autouse=True)
def _worker_numba_threads():
    """Each xdist worker runs its tests on its share of the threads (a test may set others)."""
    if _WORKERS > 1:
        numba.set_num_threads(WORKER_THREADS)
    yield
