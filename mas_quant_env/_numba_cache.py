"""numba's disk cache for this package, keyed on every source file of the package.

numba decides whether a cached kernel is fresh from the file that defines it alone. A kernel
that calls (or inlines) functions of another file would run stale machine code after an edit
or a partial upgrade of that file. :func:`install` puts, in front of numba's own cache
locators, the same locators for the functions of this package with one change: their
freshness stamp is a hash of the package's compiled sources (every file that uses numba) and
its version, so that any change to any of them recompiles every kernel once; the stamp is in
the cache files' names as well, so that files written by other sources are never opened (and
are deleted when a kernel of the same folder is first defined).
Where the cache goes is numba's choice, unchanged:
``$NUMBA_CACHE_DIR`` when set, else ``__pycache__`` beside the sources, else (a read-only
installation) numba's user-wide cache folder (``~/.cache/numba`` on Linux).
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

from numba.core import caching

PACKAGE = Path(__file__).resolve().parent


def source_hash(root: Path = PACKAGE) -> str:
    """SHA-256 of the relative path and bytes of the compiled sources under ``root``: every
    ``.py`` file that mentions numba or ``njit`` (the kernel modules take it from
    ``_compile``), and the top ``__init__.py`` (the version)."""
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        data = p.read_bytes()
        if b"numba" in data or b"njit" in data or p == root / "__init__.py":
            h.update(p.relative_to(root).as_posix().encode())
            h.update(b"\0")
            h.update(data)
            h.update(b"\0")
    return h.hexdigest()


_STAMP: str | None = None


def _stamp() -> str:
    global _STAMP
    if _STAMP is None:
        _STAMP = source_hash()
    return _STAMP


def _name_stamp() -> str:
    """The stamp as the cache files' names carry it (its first 16 hex digits)."""
    return _stamp()[:16]


def _in_package(py_file) -> bool:
    try:
        return Path(py_file).resolve().is_relative_to(PACKAGE)
    except (OSError, ValueError):
        return False


class _PackageStamp:
    """Locator mixin: only this package's functions, stamped with :func:`source_hash`."""

    @classmethod
    def from_function(cls, py_func, py_file):
        if not _in_package(py_file):
            return None
        return super().from_function(py_func, py_file)  # ty: ignore[missing-attribute]

    def get_source_stamp(self):
        return _stamp()

    def get_disambiguator(self):
        # the stamp in the cache files' names too, so that an index written by other sources
        # is never opened: numba unpickles an index before it compares the stamps, and fails
        # (instead of finding it stale) where the index names a type those sources defined
        return f"{super().get_disambiguator()}.{_name_stamp()}"  # ty: ignore[missing-attribute]

    def ensure_cache_path(self):
        super().ensure_cache_path()  # ty: ignore[missing-attribute]
        _sweep(self.get_cache_path())  # ty: ignore[missing-attribute]


#: a numba cache file of this package: its function's name and line, then the source stamp of
#: the sources that wrote it (none before the stamp was in the names), the Python version, and
#: the index's or a data file's ending
_CACHE_FILE = re.compile(r"-\d+(?:\.(?P<stamp>[0-9a-f]{16}))?\.py\d+(?:\.\d+\.nbc|\.nbi)$")
_SWEPT: set[str] = set()


def _sweep(folder: str) -> None:
    """Delete, once per process and folder, the package's cache files that other sources wrote
    (numba overwrites its own stale files, but these names differ): a cache folder of the
    package holds only its own kernels (numba makes one per source folder)."""
    if folder in _SWEPT:
        return
    _SWEPT.add(folder)
    current = _name_stamp()
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for entry in entries:
        found = _CACHE_FILE.search(entry.name)
        if found and found["stamp"] != current:
            try:
                os.unlink(entry.path)
            except OSError:  # gone already, or not ours to delete
                pass


def _locators() -> list:
    bases = [
        getattr(caching, name) for name in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")
    ]
    return [type(f"Package{b.__name__}", (_PackageStamp, b), {}) for b in bases]


def install() -> None:
    """Put the package's locators first in numba's list (once; before any kernel is defined:
    :mod:`mas_quant_env._compile`, from which every kernel module takes ``njit``, calls it)."""
    # numba 0.68 names the class CacheImpl, older releases _CacheImpl
    impl = next(getattr(caching, name) for name in ("CacheImpl", "_CacheImpl") if hasattr(caching, name))
    classes = impl._locator_classes
    if any(issubclass(c, _PackageStamp) for c in classes):
        return
    classes[:0] = _locators()
