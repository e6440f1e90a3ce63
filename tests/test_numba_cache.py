"""The guard against stale cached kernels (disph.numba_cache): numba keys a cached kernel on its own
source file only, so a kernel that inlines a function of another file runs the old code after that
file changes, unless the cache is cleared."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import disph
from disph.numba_cache import invalidate_stale_kernels, source_digest

SRC = str(Path(disph.__file__).resolve().parents[1])


def _fake_package(root: Path) -> Path:
    package = root / "pkg"
    (package / "__pycache__").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("X = 1\n")
    (package / "b.py").write_text("Y = 2\n")
    return package


def _fake_cache(package: Path) -> list[Path]:
    files = [package / "__pycache__" / name for name in
             ("a.f-1.py311.nbi", "a.f-1.py311.1.nbc", "b.g-3.py311.nbi", "b.g-3.py311.1.nbc")]
    for path in files:
        path.write_bytes(b"compiled")
    return files


def test_cached_kernels_are_removed_when_any_source_changes(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    package = _fake_package(tmp_path)
    bytecode = package / "__pycache__" / "a.cpython-311.pyc"
    bytecode.write_bytes(b"bytecode")
    files = _fake_cache(package)
    # no record of the sources yet: the cache is of unknown sources and goes
    assert invalidate_stale_kernels(package) == 4
    assert not any(path.exists() for path in files) and bytecode.exists()
    files = _fake_cache(package)
    assert invalidate_stale_kernels(package) == 0  # sources unchanged: the cache stays
    assert all(path.exists() for path in files)
    before = source_digest(package)
    (package / "b.py").write_text("Y = 3\n")  # same size, other contents
    assert source_digest(package) != before
    assert invalidate_stale_kernels(package) == 4  # a's kernels go too: they may inline b
    assert not any(path.exists() for path in files) and bytecode.exists()


def _kernel_package(root: Path, guarded: bool) -> Path:
    package = root / ("guarded" if guarded else "plain")
    package.mkdir()
    init = "from pathlib import Path\nfrom disph.numba_cache import invalidate_stale_kernels\n" \
           "invalidate_stale_kernels(Path(__file__).parent)\n" if guarded else ""
    (package / "__init__.py").write_text(init)
    (package / "inner.py").write_text(textwrap.dedent("""\
        import numba as nb

        @nb.njit(inline="always", cache=True)
        def value():
            return 1
        """))
    (package / "outer.py").write_text(textwrap.dedent("""\
        import numba as nb
        from .inner import value

        @nb.njit(cache=True)
        def call():
            return value()
        """))
    return package


def _call(root: Path, name: str) -> str:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = os.pathsep.join([str(root), SRC])
    result = subprocess.run([sys.executable, "-c", f"import {name}.outer as o; print(o.call())"], env=env,
                            capture_output=True, text=True, timeout=300, check=True)
    return result.stdout.strip()


def test_an_edit_of_an_inlined_function_reaches_the_cached_kernel(tmp_path):
    results = {}
    for guarded in (False, True):
        package = _kernel_package(tmp_path, guarded)
        assert _call(tmp_path, package.name) == "1"  # compiled and cached
        inner = package / "inner.py"
        inner.write_text(inner.read_text().replace("return 1", "return 2"))  # outer.py untouched
        results[guarded] = _call(tmp_path, package.name)
    assert results[True] == "2"
    # Without the guard numba reuses the kernel compiled with the old inlined function; if this
    # ever gives 2, numba tracks inlined sources itself and the guard has become unnecessary.
    assert results[False] == "1"
