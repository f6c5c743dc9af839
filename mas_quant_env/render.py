"""Matplotlib frames: the outputs y_i vs the reference y_r so far, and the communication graph.

One figure and its artists are built once per env. The static parts (axes, legend, graph) are
drawn once and cached; a frame of the same episode draws only the new pieces of the lines on
top of the last frame (blitting), and the whole figure is redrawn only when an axis range has to
grow. A frame costs a few milliseconds instead of a fresh figure's hundreds.

:class:`EpisodeView` keeps the trace of an episode that the frames draw; it reads the
environment only through :class:`~mas_quant_env.engine.FrameData` samples and the episode's
timing (:attr:`~mas_quant_env.engine.TrackingBatch.decision_period`,
:attr:`~mas_quant_env.engine.TrackingBatch.episode_seconds`). Whole-episode videos are
written by :mod:`mas_quant_env.video`.

matplotlib is an optional extra (``pip install mas_quant_env[plot]``); it is imported only
when a frame is drawn.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, cast

import numpy as np

from .extras import check_extras
from .options import default_every

if TYPE_CHECKING:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

_NON_INTERACTIVE = {"agg", "pdf", "ps", "svg", "pgf", "cairo", "template"}
#: agents drawn in the output panel (the first ones); all are in the graph panel
MAX_LINES = 16
#: the names of :mod:`mas_quant_env.video` that are importable from here too
_VIDEO_NAMES = ("FFMPEG_SUFFIXES", "VIDEO_SUFFIXES", "ffmpeg_path", "record_episode", "video_writer")


def _import_matplotlib():
    try:
        import matplotlib
        from matplotlib.figure import Figure
    except ImportError as e:  # pragma: no cover - depends on the installation
        raise ImportError(
            "rendering needs matplotlib: pip install 'mas_quant_env[plot]' (or pip install matplotlib)"
        ) from e
    return matplotlib, Figure


def __getattr__(name):
    if name in _VIDEO_NAMES:
        from . import video

        return getattr(video, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _grown_limits(lo, hi, cur):
    """Axis range that holds [lo, hi]: ``cur`` if it does, else a range with 25% headroom."""
    if cur is not None and cur[0] <= lo and hi <= cur[1]:
        return cur
    span = max(hi - lo, 1e-3 * max(abs(lo), abs(hi)), 0.1)
    return (lo - 0.25 * span, hi + 0.25 * span)


#: the first three bytes of each RGBA pixel as one item: copying them is several times faster
#: than numpy's strided uint8 copy of ``rgba[..., :3]``
_RGB_OF_RGBA = np.dtype({"names": ["rgb"], "formats": ["V3"], "offsets": [0], "itemsize": 4})


def _rgb(rgba: np.ndarray) -> np.ndarray:
    """A contiguous uint8 (H, W, 3) copy of the RGB channels of a uint8 (H, W, 4) image."""
    h, w, _ = rgba.shape
    packed = np.ascontiguousarray(np.ascontiguousarray(rgba).view(_RGB_OF_RGBA)[..., 0]["rgb"])  # ty: ignore[invalid-argument-type]  # a field of the structured view
    return packed.view(np.uint8).reshape(h, w, 3)


class Renderer:
    """One figure, drawn incrementally: left, the outputs and the reference; right, the graph.

    Parameters
    ----------
    graph : Graph
    mode : {"rgb_array", "human"}
        "rgb_array": :meth:`draw` returns uint8 (H, W, 3); "human": a window (pyplot).
    fps : float
        Frames per second of a "human" window: each frame is held until 1 / fps after the last.

    Attributes
    ----------
    n_full_draws : int
        Times the whole figure was drawn (first frame, resize, an axis range grown); the other
        frames draw only the new pieces of the lines over what the canvas already holds.
    """

    def __init__(self, graph, mode: str, fps: float = 30.0):
        if mode not in ("rgb_array", "human"):
            raise ValueError(f"mode must be 'rgb_array' or 'human', got {mode!r}")
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a finite number > 0, got {fps!r}")
        self.graph = graph
        self.mode = mode
        self.fps = float(fps)
        self.n_full_draws = 0
        self._fig = None
        self._pos = self._layout(graph.n_agents)

    @staticmethod
    def _layout(n):
        ang = np.pi / 2 - 2 * np.pi * np.arange(n) / max(n, 1)
        return np.stack([np.cos(ang), np.sin(ang)], axis=1)

    # ------------------------------------------------------------------ building (once)
    def _build(self):
        matplotlib, Figure = _import_matplotlib()
        if self.mode == "human":
            import matplotlib.pyplot as plt

            fig = plt.figure(figsize=(9, 4))
            self._interactive = matplotlib.get_backend().lower() not in _NON_INTERACTIVE
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            fig = Figure(figsize=(9, 4), dpi=80)
            FigureCanvasAgg(fig)
            self._interactive = False
        ax, axg = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2.2, 1]})
        n = self.graph.n_agents
        shown = min(n, MAX_LINES)
        # animated artists are left out of canvas.draw() and drawn over the cached background
        (self._ref_line,) = ax.plot([], [], "k--", lw=1.5, label="$y_r$", animated=True)
        self._lines = [
            ax.plot([], [], lw=1.0, label=f"$y_{{{i + 1}}}$", animated=True, solid_capstyle="butt")[0]
            for i in range(shown)
        ]
        ax.set_xlabel("t [s]")
        ax.set_ylabel("output")
        ax.set_title("outputs vs reference" + (f" (first {shown} of {n})" if shown < n else ""))
        # the legend stays on top of the lines: its patch of the background is pasted back
        self._legend = ax.legend(loc="upper right", fontsize=7) if n <= 8 else None
        ax.grid(alpha=0.3)
        self._draw_graph(axg)
        self._ax, self._fig = ax, fig
        self._xlim = self._ylim = self._yrange = None
        self._background = None
        self._data = None
        self._drawn = 0
        self._dashes = list(matplotlib.rcParams["lines.dashed_pattern"])
        self._dash_offset = 0.0
        self._last_shown = 0.0
        fig.canvas.mpl_connect("draw_event", self._on_draw)

    def _draw_graph(self, ax):
        g = self.graph
        pos = self._pos
        n = g.n_agents
        small = n <= 32
        for i in range(n):
            for j in g.in_neighbors[i]:  # j -> i
                ax.annotate(
                    "",
                    xy=pos[i],
                    xytext=pos[j],
                    arrowprops=dict(arrowstyle="->", lw=0.8, color="0.4", shrinkA=8, shrinkB=8),
                )
        leader = np.array([0.0, 0.0])
        for i in np.flatnonzero(g.pinned):
            ax.annotate(
                "",
                xy=pos[i],
                xytext=leader,
                arrowprops=dict(arrowstyle="->", lw=1.0, color="tab:red", ls="--", shrinkA=8, shrinkB=8),
            )
        ax.scatter(pos[:, 0], pos[:, 1], s=220 if small else 20, c="tab:blue", zorder=3)
        ax.scatter([0], [0], s=220 if small else 40, c="tab:red", zorder=3)
        if small:
            for i in range(n):
                ax.text(*pos[i], str(i + 1), ha="center", va="center", color="w", fontsize=8, zorder=4)
            ax.text(0, 0, "r", ha="center", va="center", color="w", fontsize=8, zorder=4)
        ax.set_xlim(-1.3, 1.3)
        ax.set_ylim(-1.3, 1.3)
        ax.set_aspect("equal")
        ax.axis("off")
        ax.set_title("communication graph (r: reference)")

    def _figure(self):
        """(figure, its Agg canvas) of a built renderer."""
        assert self._fig is not None, "the figure is built by the first draw"
        return self._fig, cast("FigureCanvasAgg", self._fig.canvas)

    def _on_draw(self, event):
        """After every full draw (ours, a resize, a window expose): cache it, redraw the lines."""
        fig, canvas = self._figure()
        self._background = canvas.copy_from_bbox(fig.bbox)
        if self._legend is not None:
            self._legend_patch = canvas.copy_from_bbox(self._legend.get_window_extent())
        self._drawn = 0
        if self._data is not None:
            self._draw_lines(0)
        self.n_full_draws += 1

    def _draw_lines(self, start: int):
        """Draw samples ``start:`` of the current data over what the canvas holds (from
        ``start - 1``, so that the pieces join); the reference's dashes continue the pattern."""
        assert self._data is not None
        fig, canvas = self._figure()
        t, y, yr = self._data
        s = max(start - 1, 0)
        ts, rs = t[s:], yr[s:]
        ax, ref = self._ax, self._ref_line
        if s == 0:
            self._dash_offset = 0.0
        ref.set_linestyle((self._dash_offset / ref.get_linewidth(), self._dashes))
        ref.set_data(ts, rs)
        ax.draw_artist(ref)
        for i, line in enumerate(self._lines):
            line.set_data(ts, y[s:, i])
            ax.draw_artist(line)
        if len(ts) > 1:  # arc length in points of this piece of the reference
            d = np.diff(ax.transData.transform(np.column_stack([ts, rs])), axis=0)
            self._dash_offset += float(np.hypot(d[:, 0], d[:, 1]).sum()) * 72.0 / fig.dpi
        if self._legend is not None:
            canvas.restore_region(self._legend_patch)
        self._drawn = len(t)

    # ------------------------------------------------------------------ per frame
    def draw(self, t, y, yr, t_max: float | None = None, extends: bool = False, ylim=None):
        """Draw the episode so far: t (T,), y (T, N) outputs, yr (T,) reference (finite).

        Parameters
        ----------
        t_max : float, optional
            Right end of the time axis (default: the last time, at least 1 s). A time axis
            that changes means a whole-figure redraw: pass the episode's end for speed.
        extends : bool
            True if the data continue those of the last call (same first samples, more of
            them): only the new samples are drawn, and the output axis range only grows.
            False: all lines are redrawn and the range is fitted to the data anew.
        ylim : (float, float), optional
            A fixed output axis range instead.

        Returns
        -------
        numpy.ndarray or None
            A uint8 (H, W, 3) copy of the frame in "rgb_array" mode, else None.
        """
        if self._fig is None:
            self._build()
        ax, (_, canvas) = self._ax, self._figure()
        t, yr = np.asarray(t, dtype=float), np.asarray(yr, dtype=float)
        y = np.asarray(y, dtype=float)[:, : len(self._lines)]
        if len(t) == 0 or y.shape[0] != len(t) or yr.shape != t.shape:
            raise ValueError(f"t, y, yr must have T >= 1 rows each, got {t.shape}, {y.shape}, {yr.shape}")
        extends = bool(extends) and self._background is not None and len(t) >= self._drawn > 0
        new = slice(max(self._drawn - 1, 0) if extends else 0, None)
        lo, hi = min(y[new].min(), yr[new].min()), max(y[new].max(), yr[new].max())
        if extends and self._yrange is not None:
            lo, hi = min(lo, self._yrange[0]), max(hi, self._yrange[1])
        self._yrange = (lo, hi)
        t_hi = max(float(t[-1]), 1.0 if t_max is None else float(t_max))
        xlim = (0.0, t_hi if t_hi > 0 else 1.0)
        ylim = (
            _grown_limits(lo, hi, self._ylim if extends else None) if ylim is None else (float(ylim[0]), float(ylim[1]))
        )
        self._data = (t, y, yr)
        if xlim != self._xlim or ylim != self._ylim or self._background is None:
            self._xlim, self._ylim = xlim, ylim
            ax.set_xlim(*xlim)
            ax.set_ylim(*ylim)
            canvas.draw()  # the draw_event handler caches the background and draws the lines
        elif not extends:
            canvas.restore_region(self._background)
            self._draw_lines(0)
        elif len(t) > self._drawn:
            self._draw_lines(self._drawn)
        if self.mode == "rgb_array":
            return _rgb(np.asarray(canvas.buffer_rgba()))
        if self._interactive:
            self._show(canvas)
        return None

    @property
    def ylim(self):
        """The output axis range of the last frame (None before the first)."""
        return self._ylim

    def _show(self, canvas):
        import matplotlib.pyplot as plt

        if self._last_shown == 0.0:
            plt.show(block=False)
        canvas.blit(self._figure()[0].bbox)
        canvas.flush_events()
        wait = 1.0 / self.fps - (time.perf_counter() - self._last_shown)
        if wait > 0:
            time.sleep(wait)
        self._last_shown = time.perf_counter()

    def close(self):
        if self._fig is not None and self.mode == "human":
            import matplotlib.pyplot as plt

            plt.close(self._fig)
        self._fig = None
        self._background = None


class EpisodeView:
    """The episode so far of copy 0 of a :class:`~mas_quant_env.engine.TrackingBatch`, and a
    lazily built :class:`Renderer` for it: what the ParallelEnv and the Gymnasium view draw.

    The batch is read through a small interface only: ``graph``, ``n_agents``, ``max_cycles``,
    ``decision_period``, ``episode_seconds``, ``scenario.horizon``, and the
    :class:`~mas_quant_env.engine.FrameData` samples of ``frame_data()`` and
    ``initial_frame_data()``.

    Parameters
    ----------
    batch : TrackingBatch
    mode : {None, "rgb_array", "human"}
        None records nothing (no cost on the step path).
    fps : float, optional
        Only used when ``every`` is None: a frame every ``round(1 / (fps * dt))`` steps.
    every : int, optional
        Control steps per frame (>= 1): a "human" window is redrawn after every ``every``-th
        step. Default: from ``fps``; without it, about 30 frames per simulated second for
        "human" (3 steps at dt = 0.01 s) and 1 otherwise (Gymnasium's ``RecordVideo`` takes a
        frame after every step).

    Attributes
    ----------
    every : int
    fps : float
        ``1 / (every * dt)``: frames every ``every`` steps played at this rate run in simulated
        time (the value for ``metadata["render_fps"]``).
    """

    def __init__(self, batch, mode, fps: float | None = None, every: int | None = None):
        if mode is not None:  # the extra is named when the env is built, not at the first frame
            check_extras((("matplotlib", "plot"),), f"render_mode={mode!r}")
        dt = batch.decision_period  # one env step: a decision
        if every is None:
            every = default_every(dt, fps) if fps is not None else default_every(dt) if mode == "human" else 1
        if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
            raise ValueError(f"render_every must be an integer >= 1 (control steps per frame), got {every!r}")
        self.batch = batch
        self.mode = mode
        self.every = int(every)
        self.fps = 1.0 / (self.every * dt)
        self._n = 0  # samples in the trace; 0: no episode started
        self._fresh = True
        self._t, self._y, self._yr = np.empty(0), np.empty((0, batch.n_agents)), np.empty(0)  # filled by start()
        self._renderer = None

    @property
    def frame_every(self) -> int:
        """Alias of :attr:`every` (the name of earlier versions)."""
        return self.every

    def start(self):
        """Begin a new episode's trace (call after the batch was reset)."""
        if self.mode is not None:
            b = self.batch
            cap = min(int(b.max_cycles), 1 << 16) + 1
            self._t = np.empty(cap)
            self._y = np.empty((cap, b.n_agents))
            self._yr = np.empty(cap)
            self._n = 0
            self._fresh = True  # the next frame starts the lines anew
            self._append(b.frame_data())

    def _append(self, d):
        """Add the sample ``d`` (a FrameData) to the trace."""
        k = self._n
        if k == len(self._t):  # grow by doubling (max_cycles changed, or beyond 65536 steps)
            self._t, self._y, self._yr = (np.concatenate([a, np.empty_like(a)]) for a in (self._t, self._y, self._yr))
        self._t[k] = d.t
        self._y[k] = d.y
        self._yr[k] = d.y_r
        self._n = k + 1

    def record(self) -> bool:
        """Append the current sample; True when a "human" frame is due."""
        if self._n == 0:
            return False
        d = self.batch.frame_data()
        self._append(d)
        return self.mode == "human" and d.decision % self.every == 0

    def _t_max(self, t_now: float) -> float:
        """Right end of the time axis: the episode's length, or, for very long episodes, the
        scenario's horizon doubled as often as needed to hold ``t_now``."""
        horizon = self.batch.scenario.horizon
        episode = self.batch.episode_seconds
        if t_now <= episode and episode <= 4 * horizon:
            return episode
        grown = horizon * 2.0 ** max(0, math.ceil(math.log2(max(t_now, 1e-300) / horizon)))
        return grown if t_now > episode else min(episode, grown)

    def frame(self):
        """Draw the trace (the initial condition before the first reset)."""
        if self._renderer is None:
            self._renderer = Renderer(self.batch.graph, self.mode, self.fps)
        if self._n == 0:
            d = self.batch.initial_frame_data()
            t, y, yr = np.array([d.t]), d.y[None, :], np.array([d.y_r])
        else:
            k = self._n
            t, yr = self._t[:k], self._yr[:k]
            y = np.clip(np.nan_to_num(self._y[:k]), -1e300, 1e300)
        extends, self._fresh = not self._fresh, False
        return self._renderer.draw(t, y, yr, t_max=self._t_max(float(t[-1])), extends=extends)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        d = self.__dict__.copy()
        d["_renderer"] = None  # matplotlib figures are rebuilt on demand
        return d
