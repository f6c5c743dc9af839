"""Files written whole or not at all: write to a temporary name in the same folder, then rename.

Every file the project writes that a later step reads or a user keeps goes through this module,
so a process killed at any instant (``kill -9``, a full disk, Ctrl-C) leaves each target either
as it was or complete, never truncated:

- :func:`atomic_path`: a context manager yielding a temporary path next to the target, for
  writers that take a file name (``fig.savefig``, SB3's ``model.save``, video writers); on a
  clean exit the file is flushed to disk and renamed onto the target (``os.replace``, atomic on
  POSIX and Windows within one file system); on an exception it is removed;
- :func:`write_text`, :func:`write_bytes`, :func:`write_json`, :func:`copy_file`: the common
  cases on top of it;
- :func:`atomic_dir`: the same for a folder of files (a checkpoint): it appears under its name
  complete, or not at all.

The temporary name is ``.<name>.tmp-<pid>-<random><suffix>`` (the suffix kept, as writers pick
the format from it). A process killed between writing and renaming leaves such a file behind;
the next write of the same target removes those whose process is gone.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
from collections.abc import Generator
from contextlib import contextmanager
from pathlib import Path

__all__ = [
    "atomic_path",
    "atomic_dir",
    "write_text",
    "write_bytes",
    "write_json",
    "copy_file",
    "temp_files",
    "os_error_text",
]


def _temp_prefix(target: Path) -> str:
    return f".{target.stem}.tmp-"


def temp_files(target) -> list:
    """The leftover temporary files of ``target`` (from writers killed before the rename)."""
    target = Path(target)
    if not target.parent.is_dir():
        return []
    prefix = _temp_prefix(target)
    return sorted(p for p in target.parent.iterdir() if p.name.startswith(prefix) and p.name.endswith(target.suffix))


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` runs (one of another user counts as running)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def _remove_stale(target: Path) -> None:
    """Remove the temporary files of ``target`` left by processes that no longer run."""
    prefix = _temp_prefix(target)
    for p in temp_files(target):
        pid = p.name[len(prefix) :].split("-", 1)[0]
        if pid.isdigit() and int(pid) != os.getpid() and not _pid_alive(int(pid)):
            try:
                shutil.rmtree(p) if p.is_dir() else p.unlink()
            except OSError:
                pass


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path) -> Generator[Path, None, None]:
    """Yield a temporary path in ``path``'s folder; rename it onto ``path`` on a clean exit.

    The folder must exist. If the block raises, or writes nothing at the temporary path, the
    target is left as it was (an exception is re-raised; writing nothing raises
    ``FileNotFoundError`` naming the target).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with atomic_path(d / "a.txt") as tmp:
    ...     _ = tmp.write_text("complete")
    >>> (d / "a.txt").read_text()
    'complete'
    """
    target = Path(path)
    _remove_stale(target)
    tmp = target.with_name(f"{_temp_prefix(target)}{os.getpid()}-{secrets.token_hex(4)}{target.suffix}")
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"nothing was written for {str(target)!r}")
        _fsync(tmp)
        os.replace(tmp, target)
    except BaseException as exc:
        try:
            tmp.unlink()
        except OSError:
            pass
        if isinstance(exc, OSError) and exc.errno is not None and exc.filename in (None, str(tmp)):
            raise OSError(exc.errno, exc.strerror, str(target)) from exc  # name the file the user asked for
        raise


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path, text: str, encoding: str = "utf-8", newline: str | None = None) -> Path:
    """Write ``text`` to ``path`` atomically (``newline`` as in :func:`open`); returns the path."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding=encoding, newline=newline) as fh:
            fh.write(text)
    return Path(path)


def write_json(path, obj, indent: int | None = 2, **kwargs) -> Path:
    """``json.dumps(obj, indent=indent, **kwargs)`` written to ``path`` atomically."""
    return write_text(path, json.dumps(obj, indent=indent, **kwargs))


def copy_file(src, dst) -> Path:
    """Copy ``src`` onto ``dst`` atomically (the content only, like :func:`shutil.copyfile`)."""
    with atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)
    return Path(dst)


@contextmanager
def atomic_dir(path) -> Generator[Path, None, None]:
    """Yield a new temporary folder beside ``path``; on a clean exit its files are flushed to disk
    and the folder is renamed to ``path`` (which must not exist: a folder rename cannot replace
    one atomically); on an exception it is removed. Leftovers of killed writers are removed as
    in :func:`atomic_path`.
    """
    target = Path(path)
    if target.exists():
        raise FileExistsError(f"{str(target)!r} exists")
    _remove_stale(target)
    tmp = target.with_name(f"{_temp_prefix(target)}{os.getpid()}-{secrets.token_hex(4)}{target.suffix}")
    tmp.mkdir()
    try:
        yield tmp
        for f in tmp.rglob("*"):
            if f.is_file():
                _fsync(f)
        os.rename(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def os_error_text(exc: OSError) -> str:
    """One line for an ``OSError``: the file it concerns and what went wrong
    (``'runs/a/model.zip': No space left on device``)."""
    what = exc.strerror or str(exc)
    return f"{str(exc.filename)!r}: {what}" if exc.filename else what
