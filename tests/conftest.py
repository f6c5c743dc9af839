"""What several test modules share: a headless matplotlib, a fresh interpreter for a snippet of
code, SB3's default log folder in ``tmp_path``, and a system temp folder under pytest's own.

No test writes outside pytest's temp folders. Libraries that write into the system temp folder
on their own (SB3's ``learn()`` without a log folder makes an empty ``SB3-<date>`` folder there;
torch caches compiled kernels in ``torchinductor_<user>``) get a folder under pytest's base
temp folder instead, for this process and the subprocesses it starts (``TMPDIR``); at the end
of the session, ``SB3-*`` folders in it fail the run, naming them: a test that trains gives
SB3 a logger or a log folder in its ``tmp_path`` (:func:`sb3_log_in_tmp_path`).

The real system temp folder is not compared before and after the session: other processes on a
shared machine write there too (another test run, another user), so such a check would fail
for files that are not this run's.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")  # before any test module imports matplotlib

#: what a test may not leave in the (redirected) system temp folder
FORBIDDEN_TEMP_ENTRIES = ("SB3-*",)


@pytest.fixture(scope="session", autouse=True)
def system_temp_folder(tmp_path_factory):
    """The system temp folder of the session: ``<basetemp>/system-tmp`` (``TMPDIR`` and
    :func:`tempfile.gettempdir`); fails the session if a test left an SB3 log folder there."""
    folder = tmp_path_factory.mktemp("system-tmp", numbered=False)
    saved_env, saved_tempdir = os.environ.get("TMPDIR"), tempfile.tempdir
    os.environ["TMPDIR"] = str(folder)
    tempfile.tempdir = str(folder)
    try:
        yield folder
    finally:
        tempfile.tempdir = saved_tempdir
        if saved_env is None:
            os.environ.pop("TMPDIR", None)
        else:
            os.environ["TMPDIR"] = saved_env
    left = sorted(p.name for pattern in FORBIDDEN_TEMP_ENTRIES for p in folder.glob(pattern))
    if left:
        pytest.fail(
            f"tests left {left} in the system temp folder ({folder}): SB3's learn() makes "
            "one per model without a logger; give the model one (model.set_logger) or a "
            "tensorboard_log under tmp_path",
            pytrace=False,
        )


@pytest.fixture
def sb3_log_in_tmp_path(tmp_path, monkeypatch):
    """For code that trains as a user would, without a logger (documentation blocks, example
    scripts): SB3's default log folder is ``tmp_path / "sb3"`` (``SB3_LOGDIR``) instead of a new
    ``SB3-<date>`` folder in the system temp folder."""
    folder = tmp_path / "sb3"
    monkeypatch.setenv("SB3_LOGDIR", str(folder))
    return folder


@pytest.fixture
def run_python(tmp_path):
    """``run_python(code, *args, env=None, timeout=300, cwd=None)``: ``python -c code *args`` in
    a fresh interpreter, in ``tmp_path`` unless ``cwd`` is given, with ``env`` added to the
    environment; returns the :class:`subprocess.CompletedProcess` (text stdout and stderr)."""

    def run(code: str, *args: str, env: dict | None = None, timeout: float = 300, cwd=None):
        return subprocess.run(
            [sys.executable, "-c", code, *args],
            cwd=tmp_path if cwd is None else cwd,
            capture_output=True,
            text=True,
            timeout=timeout,
            env=None if env is None else {**os.environ, **env},
        )

    return run
