"""Whole-episode videos: mp4 (through ffmpeg) and GIF writers, and :func:`record_episode`.

:func:`record_episode` runs a policy for one episode and writes a frame every ``every`` control
steps to an mp4 or a GIF at ``1 / (every * dt)`` frames per second, so the video plays in
simulated time. The frames are the env's own ``render()`` (:mod:`mas_quant_env.render`).

Every writer writes a temporary file next to the target (:func:`mas_quant_env.files.atomic_path`)
that only a clean ``close()`` renames onto the target: a failing or killed recording never
leaves a truncated video.

mp4 needs an ffmpeg binary: ``pip install imageio-ffmpeg`` (ships one), or an ``ffmpeg`` on
PATH that matplotlib's animation writers find. GIFs need Pillow (installed with matplotlib).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from contextlib import ExitStack

import numpy as np

from .files import atomic_path
from .options import default_every

FFMPEG_SUFFIXES = (".mp4", ".m4v", ".mov", ".mkv")
VIDEO_SUFFIXES = FFMPEG_SUFFIXES + (".gif",)

__all__ = ["FFMPEG_SUFFIXES", "VIDEO_SUFFIXES", "ffmpeg_path", "record_episode", "video_writer"]


def ffmpeg_path() -> str:
    """An ffmpeg executable: imageio-ffmpeg's bundled binary, else the one matplotlib's
    animation writers find (``rcParams["animation.ffmpeg_path"]``, default ``ffmpeg`` on PATH).

    Raises
    ------
    RuntimeError
        Naming what to install when there is none.
    """
    try:
        import imageio_ffmpeg
    except ImportError:
        pass
    else:
        return imageio_ffmpeg.get_ffmpeg_exe()
    try:
        from matplotlib import animation
    except ImportError:
        animation = None
    if animation is not None and animation.writers.is_available("ffmpeg"):
        return animation.FFMpegWriter.bin_path()
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    raise RuntimeError(
        "writing an mp4 needs ffmpeg: install the 'video' extra, pip install "
        '"mas_quant_env[video]" (imageio-ffmpeg bundles an ffmpeg binary), or install '
        "ffmpeg on PATH (e.g. apt-get install ffmpeg); or write a .gif instead (needs only "
        "Pillow, which matplotlib installs)"
    )


class _Discarded(Exception):
    """Thrown into :func:`~mas_quant_env.files.atomic_path` to remove an unfinished video."""


class _AtomicWriter:
    """Base of the writers: frames go to a temporary file that :meth:`close` renames onto
    ``path`` once the video is complete and :meth:`discard` removes.

    Used as a context manager, a block that raises discards the video.
    """

    def __init__(self, path, fps):
        self.path, self.fps = path, fps
        self._target = ExitStack()
        self._tmp = self._target.enter_context(atomic_path(path))

    def _finish(self) -> bool:
        """Complete the temporary file; False if no frame was written (nothing to keep)."""
        raise NotImplementedError

    def _abandon(self) -> None:
        """Stop writing without completing the temporary file."""

    def close(self):
        """Complete the video and rename it onto ``path`` (nothing is written without frames)."""
        try:
            written = self._finish()
        except BaseException:
            self._discard_file()
            raise
        if written:
            self._target.close()
        else:
            self._discard_file()

    def discard(self):
        """Stop and remove what was written: ``path`` is left as it was."""
        try:
            self._abandon()
        finally:
            self._discard_file()

    def _discard_file(self):
        err = _Discarded()
        self._target.__exit__(_Discarded, err, None)  # atomic_path removes its temporary file

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.discard()
        return False


class _FFmpegWriter(_AtomicWriter):
    """Raw RGB frames piped to ffmpeg (H.264, yuv420p): frames are not held in memory."""

    def __init__(self, path, fps):
        self._exe = ffmpeg_path()  # before any file is touched
        self._proc = None
        super().__init__(path, fps)

    def write(self, frame):
        h, w, _ = frame.shape
        if self._proc is None:
            if h % 2 or w % 2:
                raise ValueError(f"H.264 needs even frame sizes, got {w}x{h}")
            self._size = (h, w)
            self._proc = subprocess.Popen(
                [
                    self._exe,
                    "-y",
                    "-loglevel",
                    "error",
                    "-f",
                    "rawvideo",
                    "-pix_fmt",
                    "rgb24",
                    "-s",
                    f"{w}x{h}",
                    "-r",
                    f"{self.fps:.6g}",
                    "-i",
                    "-",
                    "-an",
                    "-vcodec",
                    "libx264",
                    "-pix_fmt",
                    "yuv420p",
                    os.fspath(self._tmp),
                ],
                stdin=subprocess.PIPE,
                stderr=subprocess.PIPE,
            )
        elif (h, w) != self._size:
            raise ValueError(f"frame size changed from {self._size} to {(h, w)} during the video")
        assert self._proc.stdin is not None  # opened with stdin=PIPE
        try:
            self._proc.stdin.write(np.ascontiguousarray(frame, dtype=np.uint8).tobytes())
        except BrokenPipeError:
            self.close()  # raises with ffmpeg's message

    def _finish(self) -> bool:
        if self._proc is None:
            return False
        proc, self._proc = self._proc, None
        assert proc.stdin is not None and proc.stderr is not None  # opened with PIPE
        try:
            proc.stdin.close()
        except BrokenPipeError:
            pass
        err = proc.stderr.read().decode(errors="replace")
        proc.stderr.close()
        if proc.wait() != 0:
            raise RuntimeError(f"ffmpeg ({self._exe}) failed writing {self.path}: {err.strip()}")
        return True

    def _abandon(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None:
            proc.kill()
            for pipe in (proc.stdin, proc.stderr):
                try:
                    if pipe is not None:
                        pipe.close()
                except OSError:
                    pass
            proc.wait()


class _GifWriter(_AtomicWriter):
    """Frames mapped to the first frame's palette as they come (a third of the RGB memory),
    saved at close."""

    def __init__(self, path, fps):
        try:
            from PIL import Image
        except ImportError as e:  # pragma: no cover - Pillow comes with matplotlib
            raise ImportError("writing a GIF needs Pillow: pip install pillow") from e
        self._image = Image
        self._frames = []
        super().__init__(path, fps)

    def write(self, frame):
        img = self._image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8))
        if not self._frames:  # the first frame holds every colour (lines, legend, graph)
            self._palette = img.quantize(colors=128, method=self._image.Quantize.FASTOCTREE)
        self._frames.append(img.quantize(palette=self._palette, dither=self._image.Dither.NONE))

    def _finish(self) -> bool:
        frames, self._frames = self._frames, []
        if not frames:
            return False
        first, *rest = frames
        first.save(
            self._tmp,
            format="GIF",
            save_all=True,
            append_images=rest,
            loop=0,
            duration=max(10, int(round(1000.0 / self.fps))),
        )
        return True

    def _abandon(self) -> None:
        self._frames = []


def video_writer(path, fps: float):
    """A writer for ``path`` by its suffix (:data:`VIDEO_SUFFIXES`); mp4 and the other
    containers go through ffmpeg.

    The writer has ``write(frame)`` (uint8 (H, W, 3)), ``close()``, which completes the video
    and renames it onto ``path``, and ``discard()``, which removes what was written; as a
    context manager it closes on a clean exit and discards on an exception. Until ``close()``
    the frames are in a temporary file next to ``path``, so ``path`` is never a truncated video.
    """
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"video path must end in one of {list(VIDEO_SUFFIXES)}, got {os.fspath(path)!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a finite number > 0, got {fps!r}")
    return _GifWriter(path, fps) if suffix == ".gif" else _FFmpegWriter(path, fps)


def _parallel_actions(env, actions):
    if isinstance(actions, dict):
        return actions
    a = np.asarray(actions, dtype=np.float32).reshape(len(env.agents), -1)
    return dict(zip(env.agents, a))


def record_episode(
    env,
    policy,
    path,
    every: int | None = None,
    fps: float | None = None,
    seed: int | None = None,
    max_steps: int | None = None,
) -> dict:
    """Run ``policy`` for one episode of ``env`` and write every ``every``-th frame to ``path``.

    Parameters
    ----------
    env : ParallelEnv or gymnasium.Env
        A ``consensus_tracking_v0.parallel_env(render_mode="rgb_array", ...)`` or the Gymnasium
        view (``gymnasium.make(..., render_mode="rgb_array")``, wrappers allowed).
    policy : callable
        ``policy(obs) -> action``. ParallelEnv: the observation dict; return a dict of actions
        or an array with one row per live agent. Gymnasium view: the observation array and the
        (N,) action. A policy that needs ``env.measurements()`` closes over ``env``.
    path : str or Path
        ``.mp4``/``.m4v``/``.mov``/``.mkv`` (needs ffmpeg, see :func:`ffmpeg_path`) or ``.gif``.
        Written only when the episode is recorded completely: if the policy or the env raises,
        ``path`` is left as it was.
    every : int, optional
        Control steps per frame (>= 1); default the env's ``render_every`` when it has one,
        else the step count closest to 25 frames per simulated second (4 at dt = 0.01 s).
    fps : float, optional
        Frames per second of the file; default ``1 / (every * dt)``: the video plays in
        simulated time. The first frame is the reset state and the last one the final state.
    seed : int, optional
        Passed to ``reset``.
    max_steps : int, optional
        Stop after this many steps (default: when the episode ends).

    Returns
    -------
    dict
        ``path``, ``frames``, ``fps``, ``every``, ``steps`` and ``sim_seconds`` (simulated time
        covered), ``return`` (summed reward; per agent summed for a ParallelEnv).
    """
    base = getattr(env, "unwrapped", env)
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError(
            "record_episode needs an env made with render_mode='rgb_array', got "
            f"render_mode={getattr(env, 'render_mode', None)!r}"
        )
    period = getattr(base, "decision_period", None)  # simulated time of one env step (a decision)
    if period is None:
        raise TypeError(f"record_episode needs a mas_quant_env ParallelEnv or Gymnasium env, got {type(env).__name__}")
    if every is None:
        every = base.options.render_every
        every = default_every(period, 25.0) if every is None else every
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"every must be an integer >= 1 (control steps per frame), got {every!r}")
    if max_steps is not None and (
        isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1
    ):
        raise ValueError(f"max_steps must be None or an integer >= 1, got {max_steps!r}")
    fps = 1.0 / (every * period) if fps is None else float(fps)
    parallel = hasattr(env, "possible_agents")
    frames = steps = 0
    total = 0.0
    # the writer checks the suffix and finds ffmpeg before any step
    with video_writer(path, fps) as writer:
        obs, _ = env.reset(seed=seed)
        writer.write(env.render())
        frames = 1
        done = False
        while not done and (max_steps is None or steps < max_steps):
            if parallel:
                obs, rew, term, trunc, _ = env.step(_parallel_actions(env, policy(obs)))
                total = total + np.fromiter(rew.values(), float, len(rew))
                done = not env.agents
            else:
                obs, rew, term, trunc, _ = env.step(policy(obs))
                total += float(rew)
                done = bool(term or trunc)
            steps += 1
            if steps % every == 0 or done or steps == max_steps:
                writer.write(env.render())
                frames += 1
    ret = total.tolist() if isinstance(total, np.ndarray) else total
    return {
        "path": os.fspath(path),
        "frames": frames,
        "fps": fps,
        "every": int(every),
        "steps": steps,
        "sim_seconds": steps * period,
        "return": ret,
    }
