"""Matplotlib frames: outputs y_i vs the reference y_r so far, and the communication graph.

matplotlib is an optional extra (``pip install mas_quant_env[plot]``); it is imported only
when a frame is drawn.
"""

from __future__ import annotations

import numpy as np

_NON_INTERACTIVE = {"agg", "pdf", "ps", "svg", "pgf", "cairo", "template"}


def _import_matplotlib():
    try:
        import matplotlib
        from matplotlib.figure import Figure
    except ImportError as e:  # pragma: no cover - depends on the installation
        raise ImportError("rendering needs matplotlib: pip install 'mas_quant_env[plot]' "
                          "(or pip install matplotlib)") from e
    return matplotlib, Figure


class Renderer:
    """Draws one figure per call; ``mode`` is "rgb_array" (returns uint8 HxWx3) or "human"."""

    def __init__(self, graph, mode: str, fps: float = 30.0):
        self.graph = graph
        self.mode = mode
        self.fps = fps
        self._fig = None
        self._pos = self._layout(graph.n_agents)

    @staticmethod
    def _layout(n):
        ang = np.pi / 2 - 2 * np.pi * np.arange(n) / max(n, 1)
        return np.stack([np.cos(ang), np.sin(ang)], axis=1)

    def _figure(self):
        matplotlib, Figure = _import_matplotlib()
        if self._fig is None:
            if self.mode == "human":
                import matplotlib.pyplot as plt
                self._fig = plt.figure(figsize=(9, 4))
            else:
                from matplotlib.backends.backend_agg import FigureCanvasAgg
                self._fig = Figure(figsize=(9, 4), dpi=80)
                FigureCanvasAgg(self._fig)
        return matplotlib, self._fig

    def draw(self, t, y, yr):
        """t (T,), y (T, N), yr (T,): the episode so far."""
        matplotlib, fig = self._figure()
        fig.clear()
        ax, axg = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2.2, 1]})
        n = self.graph.n_agents
        shown = min(n, 16)
        ax.plot(t, yr, "k--", lw=1.5, label="$y_r$")
        for i in range(shown):
            ax.plot(t, y[:, i], lw=1.0, label=f"$y_{{{i + 1}}}$" if n <= 8 else None)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("output")
        ax.set_title("outputs vs reference" + (f" (first {shown} of {n})" if shown < n else ""))
        if n <= 8:
            ax.legend(loc="upper right", fontsize=7)
        ax.grid(alpha=0.3)
        self._draw_graph(axg)
        if self.mode == "rgb_array":
            fig.canvas.draw()
            return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        import matplotlib.pyplot as plt
        if matplotlib.get_backend().lower() not in _NON_INTERACTIVE:
            plt.pause(1.0 / self.fps)
        else:
            fig.canvas.draw()
        return None

    def _draw_graph(self, ax):
        g = self.graph
        pos = self._pos
        n = g.n_agents
        small = n <= 32
        for i in range(n):
            for j in g.in_neighbors[i]:  # j -> i
                ax.annotate("", xy=pos[i], xytext=pos[j],
                            arrowprops=dict(arrowstyle="->", lw=0.8, color="0.4",
                                            shrinkA=8, shrinkB=8))
        leader = np.array([0.0, 0.0])
        for i in np.flatnonzero(g.pinned):
            ax.annotate("", xy=pos[i], xytext=leader,
                        arrowprops=dict(arrowstyle="->", lw=1.0, color="tab:red", ls="--",
                                        shrinkA=8, shrinkB=8))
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

    def close(self):
        if self._fig is not None and self.mode == "human":
            import matplotlib.pyplot as plt
            plt.close(self._fig)
        self._fig = None


class EpisodeView:
    """The episode so far of copy 0 of a :class:`~mas_quant_env.engine.TrackingBatch`, and a
    lazily built :class:`Renderer` for it: what the ParallelEnv and the Gymnasium view draw.

    ``mode`` None records nothing (no cost on the step path).
    """

    def __init__(self, batch, mode, fps: float):
        self.batch = batch
        self.mode = mode
        self.fps = fps
        self.frame_every = max(1, int(round(1.0 / (fps * batch.scenario.dt))))
        self._trace = None
        self._renderer = None

    def start(self):
        """Begin a new episode's trace (call after the batch was reset)."""
        if self.mode is not None:
            b = self.batch
            self._trace = ([0.0], [b.system.x[0, :, 0].copy()], [b.ref[0, 0]])

    def record(self) -> bool:
        """Append the current sample; True when a "human" frame is due."""
        if self._trace is None:
            return False
        b = self.batch
        self._trace[0].append(float(b.system.t[0]))
        self._trace[1].append(np.clip(np.nan_to_num(b.system.x[0, :, 0]), -1e300, 1e300))
        self._trace[2].append(b.ref[0, 0])
        return self.mode == "human" and int(b.system.steps[0]) % self.frame_every == 0

    def frame(self):
        """Draw the trace (the initial condition before the first reset)."""
        if self._renderer is None:
            self._renderer = Renderer(self.batch.graph, self.mode, self.fps)
        if self._trace is None:
            sc = self.batch.scenario
            t, y, yr = [0.0], [np.array(sc.y0)], [sc.reference.evaluate(0.0)[0]]
        else:
            t, y, yr = self._trace
        return self._renderer.draw(np.asarray(t), np.asarray(y), np.asarray(yr, dtype=float))

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        d = self.__dict__.copy()
        d["_renderer"] = None  # matplotlib figures are rebuilt on demand
        return d

