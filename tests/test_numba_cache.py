"""numba's disk cache is keyed on every source file of the package: editing a function that a
cached kernel calls from another file recompiles the kernel (numba alone would load the stale
machine code, keyed on the kernel's own file)."""

from __future__ import annotations

import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import numba

import mas_quant_env
from mas_quant_env import _numba_cache

PACKAGE = Path(mas_quant_env.__file__).resolve().parent

CALLER = """from ._compile import njit
from .cache_probe_callee import value

@njit(cache=True)
def probe():
    return value() + 1
"""
CALLEE = """from ._compile import njit

@njit(cache=True)
def value():
    return {v}
"""
RUN = "from mas_quant_env.cache_probe_caller import probe; print(probe(), sum(probe.stats.cache_hits.values()))"


def _run(root: Path, env: dict) -> str:
    r = subprocess.run([sys.executable, "-c", RUN], cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout.split()


def test_editing_a_callee_in_another_file_recompiles_the_caller(tmp_path, monkeypatch):
    root = tmp_path / "site"
    shutil.copytree(PACKAGE, root / "mas_quant_env", ignore=shutil.ignore_patterns("__pycache__"))
    (root / "mas_quant_env" / "cache_probe_caller.py").write_text(CALLER)
    callee = root / "mas_quant_env" / "cache_probe_callee.py"
    callee.write_text(CALLEE.format(v=1))
    env = {k: v for k, v in __import__("os").environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(root)
    assert _run(root, env) == ["2", "0"]  # compiled, written to the cache
    assert _run(root, env) == ["2", "1"]  # loaded from the cache
    cache = root / "mas_quant_env" / "__pycache__"
    old = sorted(p.name for p in cache.glob("*.nb[ic]"))
    for index in cache.glob("*.nbi"):  # as numba writes an index, naming a type no longer defined
        index.write_bytes(pickle.dumps(numba.__version__) + _pickle_of_a_vanished_type())
    callee.write_text(CALLEE.format(v=41))  # an edit of the callee's file only
    assert _run(root, env) == ["42", "0"]  # recompiled, without opening the old files
    assert _run(root, env) == ["42", "1"]
    new = sorted(p.name for p in cache.glob("*.nb[ic]"))
    assert new and not set(old) & set(new)  # the other sources' files are deleted
    assert len({name.split(".")[-3 if name.endswith(".nbi") else -4] for name in new}) == 1  # one stamp


def _pickle_of_a_vanished_type() -> bytes:
    """A pickle of (stamp, overloads) whose overload names a class its module no longer has."""
    from mas_quant_env import _compile

    gone = type("_VanishedType", (), {"__module__": _compile.__name__})
    _compile._VanishedType = gone  # ty: ignore[unresolved-attribute]
    try:
        return pickle.dumps(("stamp", {"key": gone()}), protocol=-1)
    finally:
        del _compile._VanishedType  # ty: ignore[unresolved-attribute]


def test_the_stamp_covers_every_source_file(tmp_path):
    root = tmp_path / "pkg"
    (root / "sub").mkdir(parents=True)
    (root / "a.py").write_text("import numba\n")
    (root / "sub" / "b.py").write_text("from numba import njit\ny = 2\n")
    (root / "cli.py").write_text("print('no kernels here')\n")
    before = _numba_cache.source_hash(root)
    (root / "sub" / "b.py").write_text("from numba import njit\ny = 3\n")
    assert _numba_cache.source_hash(root) != before
    (root / "sub" / "b.py").write_text("from numba import njit\ny = 2\n")
    assert _numba_cache.source_hash(root) == before
    (root / "cli.py").write_text("print('edited')\n")  # no numba: no recompilation
    assert _numba_cache.source_hash(root) == before
    (root / "__init__.py").write_text("__version__ = '9'\n")  # the version: recompile
    assert _numba_cache.source_hash(root) != before
    before = _numba_cache.source_hash(root)
    (root / "sub" / "b.py").rename(root / "b.py")  # same bytes, another file
    assert _numba_cache.source_hash(root) != before


def test_a_read_only_installation_caches_in_the_user_folder(tmp_path):
    """The package on a read-only file system (a tmpfs remounted read-only, where this machine
    lets a test mount one; skipped elsewhere): kernels are cached under $XDG_CACHE_HOME."""
    import os

    disk = tmp_path / "ro"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", str(disk)], capture_output=True).returncode:
        import pytest

        pytest.skip("cannot mount a tmpfs here")
    try:
        shutil.copytree(PACKAGE, disk / "mas_quant_env", ignore=shutil.ignore_patterns("__pycache__"))
        (disk / "mas_quant_env" / "cache_probe_caller.py").write_text(CALLER)
        (disk / "mas_quant_env" / "cache_probe_callee.py").write_text(CALLEE.format(v=1))
        assert subprocess.run(["mount", "-o", "remount,ro", str(disk)]).returncode == 0
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        env.update(PYTHONPATH=str(disk), XDG_CACHE_HOME=str(tmp_path / "user-cache"), PYTHONDONTWRITEBYTECODE="1")
        assert _run(tmp_path, env) == ["2", "0"]
        assert _run(tmp_path, env) == ["2", "1"]
        assert list((tmp_path / "user-cache" / "numba").rglob("*.nbi"))
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_every_kernel_module_takes_njit_from_the_package():
    """``import mas_quant_env`` loads no numba, so the package's cache locators are installed by
    ``mas_quant_env._compile`` when a kernel module first imports it; a module that took numba's
    own ``njit`` would define kernels under numba's locators (keyed on their own file only)."""
    import re

    own = []
    for p in sorted(PACKAGE.rglob("*.py")):
        if p.name == "_compile.py":
            continue
        text = p.read_text()
        if re.search(r"^from numba import .*\b(njit|jit)\b|numba\.(njit|jit)\b", text, re.M):
            own.append(p.relative_to(PACKAGE).as_posix())
        if "cache=True" in text:
            assert re.search(r"^from \.+_compile import .*\bnjit\b", text, re.M), p
    assert not own, own
    code = (
        "import sys, mas_quant_env; assert 'numba' not in sys.modules\n"
        "import mas_quant_env.quantizer\nfrom numba.core import caching\n"
        "print(type(caching.CacheImpl._locator_classes[0]).__name__, caching.CacheImpl._locator_classes[0].__name__)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split()[-1] == "PackageUserProvidedCacheLocator", r.stdout
