"""Run folders: one layout and one writer for every trainer, the versions record, JSON coercion.

One copy each of what every trainer and the evaluation write next to their results:

- :class:`RunFolder`: the run folder of a training run, SB3 (:mod:`.sb3`) or RLlib
  (:mod:`.rllib.train`), with the layout below;
- :func:`new_run_dir` (``<parent>/<name>``, then ``<name>-2``, ``-3``...) and
  :func:`prepare_dir` (an explicit folder: new or empty, or replaced with ``force``);
- :func:`versions`: Python, packages, platform, CPU, and the git commit read from the
  repository's files without running a git command that could rewrite ``.git/index``
  (:func:`git_commit`, :func:`git_dirty`);
- :func:`jsonable` / :func:`json_default`: numpy scalars and arrays, non-finite floats and
  unknown objects made JSON-ready.

The layout every trainer writes (``<out_dir>/<name>``, ``<name>-2``, ``-3``... if it exists, or
the folder given as ``run_dir``)::

    config.toml       the resolved configuration (feed it back with ``--config``)
    seed.txt          the training seed
    backend.txt       who trained it: ``sb3`` or ``rllib`` (``train --resume`` reads it)
    versions.json     Python, packages, platform, CPU, git commit (:func:`versions`), torch
                      threads; RLlib adds Ray's version, address and CPUs
    train_info.json   budget, wall time, throughput; written last: a folder without it is an
                      interrupted run (:attr:`RunFolder.complete`)
    tb/               TensorBoard logs
    eval/             evaluation results (``train --evaluate`` or ``mas-quant-env evaluate RUN``)

and each trainer's own files beside them: SB3's ``model.zip``, ``vecnormalize.pkl``,
``learning_curve.json`` and ``checkpoints/`` (:mod:`.sb3`); RLlib's ``checkpoint/``,
``checkpoints/iter_<k>/``, ``progress.csv`` and ``result.json`` (:mod:`.rllib`). Every file is
written to a temporary name and renamed (:mod:`mas_quant_env.files`). A folder without
``backend.txt`` (written before it existed) tells the back end by its configuration.

Run folders hold pickles (SB3's ``model.zip`` and ``vecnormalize.pkl``, RLlib checkpoints):
loading one executes code, so treat a run folder as trusted input, like any model file.
"""

from __future__ import annotations

import math
import os
import platform
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np

from mas_quant_env.files import write_json, write_text

from .errors import ConfigError
from .tomlio import dump_toml, read_toml

#: distributions whose versions every run records
PACKAGES = (
    "numpy",
    "numba",
    "gymnasium",
    "pettingzoo",
    "torch",
    "stable-baselines3",
    "sb3-contrib",
    "tensorboard",
    "mas_quant_env",
)


# ---------------------------------------------------------------------------- folders
def check_folder_path(path, what: str = "output folder") -> None:
    """Refuse a folder path that is a file, or lies below one (so that mkdir would fail)."""
    p = Path(path)
    for q in (p, *p.absolute().parents):
        if q.exists():
            if not q.is_dir():
                where = "" if q == p or q == p.absolute() else f": {str(q)!r}"
                raise ConfigError(f"{what} {str(p)!r}{where} is a file, not a folder")
            return


def new_run_dir(out_dir, name: str) -> Path:
    """Create and return ``<out_dir>/<name>``, or ``<name>-2``, ``-3``... if it exists."""
    base = Path(out_dir)
    check_folder_path(base, "out_dir")
    base.mkdir(parents=True, exist_ok=True)
    d = base / name
    k = 2
    while d.exists():
        d = base / f"{name}-{k}"
        k += 1
    d.mkdir()
    return d


def check_empty_or_absent(path, what: str = "output folder", hint: str = "choose another folder") -> None:
    """Refuse ``path`` if it is (or lies below) a file, or is a non-empty folder (creates nothing)."""
    p = Path(path)
    check_folder_path(p, what)
    if p.is_dir() and any(p.iterdir()):
        raise ConfigError(f"{what} {str(p)!r} is not empty; {hint}")


def prepare_dir(path, force: bool = False, what: str = "output folder", hint: str = "choose another folder") -> Path:
    """Create ``path`` if needed and return it; it must be a folder and empty unless ``force``.

    With ``force`` an existing non-empty folder is emptied first. ``what`` names the option in
    the error messages (``"--out"``, ``"run_dir"``), ``hint`` says what to do instead.
    """
    p = Path(path)
    if force and p.is_dir():
        shutil.rmtree(p)
    check_empty_or_absent(p, what, hint)
    p.mkdir(parents=True, exist_ok=True)
    return p


#: the back ends that write run folders (:attr:`RunFolder.backend`)
BACKENDS = ("sb3", "rllib", "benchmarl")


class RunFolder:
    """The run folder of one training run (layout in the module docstring).

    :meth:`create` makes the folder and writes what identifies the run (``config.toml``,
    ``seed.txt``, ``backend.txt``); the trainer then writes :meth:`write_versions`, its own
    files, and :meth:`write_train_info` last, which marks the run :attr:`complete`.

    Parameters
    ----------
    path : path
        An existing run folder (use :meth:`create` for a new one).
    """

    #: what :meth:`create` writes: the files an interrupted run restarted from scratch keeps
    IDENTITY = ("config.toml", "seed.txt", "backend.txt")
    #: the files of every complete run folder, whoever trained it
    FILES = (*IDENTITY, "versions.json", "train_info.json")

    def __init__(self, path):
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    @classmethod
    def create(
        cls, backend: str, config: dict, seed: int, *, out_dir=None, name: str | None = None, path=None
    ) -> RunFolder:
        """A new run folder: ``path`` (new or empty), else ``<out_dir>/<name>`` (:func:`new_run_dir`),
        with ``config`` (the resolved configuration as a dict), ``seed`` and ``backend`` written."""
        d = new_run_dir(out_dir, name) if path is None else prepare_dir(path, what="run_dir")
        run = cls(d)
        run.write_config(backend, config, seed)
        return run

    def write_config(self, backend: str, config: dict, seed: int) -> None:
        """Write ``config.toml``, ``seed.txt`` and ``backend.txt``."""
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        write_text(self.path / "config.toml", dump_toml(config))
        write_text(self.path / "seed.txt", f"{seed}\n")
        write_text(self.path / "backend.txt", f"{backend}\n")

    def write_versions(self, record: dict) -> None:
        """Write ``versions.json`` (:func:`versions` and what the trainer adds)."""
        write_json(self.path / "versions.json", record)

    def write_train_info(self, info: dict) -> None:
        """Write ``train_info.json``: last, it marks the run complete."""
        write_json(self.path / "train_info.json", info)

    @property
    def complete(self) -> bool:
        """True once :meth:`write_train_info` has run (an interrupted run has no ``train_info.json``)."""
        return (self.path / "train_info.json").is_file()

    def require_complete(self) -> None:
        """ConfigError unless the run is :attr:`complete`: an interrupted run is not a policy yet."""
        if not self.complete:
            how = (
                "run its python -m mas_quant_baselines.benchmarl command again"
                if (self.path / "backend.txt").is_file()
                and (self.path / "backend.txt").read_text().strip() == "benchmarl"
                else f"mas-quant-env train --resume {self.path}"
            )
            raise ConfigError(
                f"{self.path} is not a finished run (no train_info.json, which training writes last): continue it with {how}"
            )

    @property
    def backend(self) -> str:
        """``"sb3"``, ``"rllib"`` or ``"benchmarl"``: ``backend.txt``; for a folder without it (written before it
        existed, or killed between ``config.toml`` and it), the configuration says: RLlib's has
        ``iterations``, SB3's does not (an unreadable one: ``"sb3"``, whose loader names the problem)."""
        try:
            recorded = (self.path / "backend.txt").read_text().strip()
        except OSError:
            try:
                return "rllib" if "iterations" in read_toml(self.path / "config.toml") else "sb3"
            except ConfigError:
                return "sb3"
        if recorded not in BACKENDS:
            raise ConfigError(
                f"{self.path / 'backend.txt'}: unknown back end {recorded!r}; expected one of {list(BACKENDS)}"
            )
        return recorded

    def clear(self) -> None:
        """Remove everything but the :data:`IDENTITY` files (an interrupted run that starts over)."""
        for p in self.path.iterdir():
            if p.name not in self.IDENTITY:
                shutil.rmtree(p) if p.is_dir() else p.unlink()


# ---------------------------------------------------------------------------- versions
def cpu_name() -> str:
    """The CPU model (``/proc/cpuinfo``'s ``model name``, else ``platform.processor()``)."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _git_dirs(root: Path):
    """(git dir, common dir) of the repository at ``root``, or None."""
    dot = root / ".git"
    if dot.is_dir():
        gitdir = dot
    elif dot.is_file():  # a worktree or submodule: "gitdir: <path>"
        text = dot.read_text().strip()
        if not text.startswith("gitdir:"):
            return None
        gitdir = (root / text.split(":", 1)[1].strip()).resolve()
    else:
        return None
    common = gitdir
    if (gitdir / "commondir").is_file():
        common = (gitdir / (gitdir / "commondir").read_text().strip()).resolve()
    return gitdir, common


def git_commit(root) -> str | None:
    """The commit checked out at ``root``, read from ``.git/HEAD`` and the ref files (no git command)."""
    try:
        dirs = _git_dirs(Path(root))
        if dirs is None:
            return None
        gitdir, common = dirs
        head = (gitdir / "HEAD").read_text().strip()
        if not head.startswith("ref:"):
            return head or None  # detached HEAD
        ref = head.split(":", 1)[1].strip()
        for d in (gitdir, common):
            f = d / ref
            if f.is_file():
                return f.read_text().strip() or None
        packed = common / "packed-refs"
        if packed.is_file():
            for line in packed.read_text().splitlines():
                parts = line.split()
                if len(parts) == 2 and parts[1] == ref:
                    return parts[0]
    except OSError:
        pass
    return None


def git_dirty(root) -> bool | None:
    """Whether the work tree at ``root`` has changes, without writing to the repository.

    ``git --no-optional-locks status --porcelain`` (with ``GIT_OPTIONAL_LOCKS=0``, and no
    fsmonitor) does not refresh and rewrite ``.git/index`` the way a plain ``git status`` does.
    None if git is missing or ``root`` is not a work tree.
    """
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}
    try:
        r = subprocess.run(
            ["git", "--no-optional-locks", "-c", "core.fsmonitor=false", "-C", str(root), "status", "--porcelain"],
            capture_output=True,
            text=True,
            timeout=10,
            env=env,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return bool(r.stdout.strip()) if r.returncode == 0 else None


def versions(extra_packages=()) -> dict:
    """Package versions, platform, CPU and git commit, for a run folder's ``versions.json``."""
    out = {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu": cpu_name(),
        "cpu_count": os.cpu_count(),
    }
    for p in (*PACKAGES, *extra_packages):
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    root = Path(__file__).resolve().parent.parent
    out["git_commit"] = git_commit(root)
    if out["git_commit"] is not None:
        out["git_dirty"] = git_dirty(root)
    return out


# ---------------------------------------------------------------------------- JSON
def json_default(o):
    """``json.dumps(default=...)``: numpy scalars and arrays as Python numbers and lists."""
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


def jsonable(x):
    """A JSON-ready copy of nested dicts/lists: non-finite floats as None, unknown objects as repr."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (str, bool, type(None))):
        return x
    if isinstance(x, int):
        return int(x)
    try:
        f = float(x)
    except (TypeError, ValueError):
        return repr(x)
    return f if math.isfinite(f) else None
