"""Keep numba's on-disk cache of compiled kernels in step with the package's sources.

numba keys each cached kernel on the modification time and size of the one file that defines it.
A kernel that inlines functions of another file (the pair loops of :mod:`disph.hydro.engine` inline
:mod:`disph.neighbours`, :mod:`disph.kernels` and the schemes) is therefore loaded from the cache
unchanged after only that other file was edited: stale code would run (e.g. after ``git pull`` on an
editable install).  :func:`invalidate_stale_kernels` guards against that at import of the package:
it compares a digest of every source file with the one recorded beside the cache and, when they
differ, removes the package's cached kernels (they are compiled again on first use) and records the
new digest.  Unchanged sources cost one read and hash of the files (a few milliseconds).  A process
that was started before an edit and compiles a new kernel after it still stores the code it
imported; the next change of the sources clears that too.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

_STAMP_SUFFIX = ".sources-sha256"


def source_digest(package_dir: Path) -> str:
    """SHA-256 over the relative path and contents of every ``*.py`` file below ``package_dir``."""
    digest = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        digest.update(path.relative_to(package_dir).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def _probe():  # a function object for numba's cache locators, which read its first line number
    pass


def _numba_cache_dir(py_file: Path) -> Path | None:
    """The directory where numba caches kernels defined in ``py_file`` (None if it would not cache)."""
    from numba.core.caching import CacheImpl

    for locator_class in CacheImpl._locator_classes:
        locator = locator_class.from_function(_probe, str(py_file))
        if locator is not None:
            return Path(locator.get_cache_path())
    return None


def _stamp_path(package_dir: Path) -> Path | None:
    """Where the digest of the cached kernels' sources is kept: beside the package's own cache."""
    name = package_dir.name + "-" + hashlib.sha1(str(package_dir.resolve()).encode()).hexdigest()[:12] + _STAMP_SUFFIX
    if not os.environ.get("NUMBA_CACHE_DIR"):
        in_tree = package_dir / "__pycache__"  # numba's first choice when writable (no numba import needed)
        try:
            in_tree.mkdir(exist_ok=True)
            if os.access(in_tree, os.W_OK):
                return in_tree / name
        except OSError:
            pass
    cache_dir = _numba_cache_dir(package_dir / "__init__.py")
    return None if cache_dir is None else cache_dir / name


def _remove_kernels(package_dir: Path) -> int:
    """Remove numba's index (``.nbi``) and data (``.nbc``) files of every module below ``package_dir``."""
    removed = 0
    for py_file in sorted(package_dir.rglob("*.py")):
        cache_dir = _numba_cache_dir(py_file)
        if cache_dir is None or not cache_dir.is_dir():
            continue
        prefix = py_file.stem + "."
        # indexes first: a data file without its index is never read
        for suffix in (".nbi", ".nbc"):
            for entry in cache_dir.glob(prefix + "*" + suffix):
                try:
                    entry.unlink()
                    removed += 1
                except FileNotFoundError:
                    pass  # another process removed it first
    return removed


def invalidate_stale_kernels(package_dir: Path) -> int:
    """Remove the cached kernels of the package at ``package_dir`` if any of its sources changed since
    they were cached (see the module docstring); returns the number of cache files removed.

    Never raises for an unwritable or missing cache: then there is nothing numba could reuse either."""
    package_dir = Path(package_dir)
    try:
        digest = source_digest(package_dir)
        stamp = _stamp_path(package_dir)
        if stamp is None:
            return 0
        try:
            if stamp.read_text() == digest:
                return 0
        except OSError:
            pass  # no stamp yet: the cache, if any, is of unknown sources
        removed = _remove_kernels(package_dir)
        stamp.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=stamp.parent, prefix=stamp.name, suffix=".tmp")
        with os.fdopen(fd, "w") as handle:
            handle.write(digest)
        os.chmod(tmp, 0o644)  # readable by every user of a shared install, like the cache files
        os.replace(tmp, stamp)  # atomic: concurrent imports see the old or the new digest
        return removed
    except OSError:
        return 0
