"""Figures of closed-loop runs (Figs. 3-6 of the paper); matplotlib is imported on use."""

from __future__ import annotations

import numpy as np

WHAT = ("outputs", "inputs", "both")


def plot_runs(runs, path, what: str = "both", title: str | None = None):
    """Save a figure of one or more :class:`~.result.SimulationResult` on shared axes.

    ``what`` = "outputs" (y_i with y_r, and tracking errors, Figs. 3/5), "inputs" (quantized
    inputs Q_i, Figs. 4/6) or "both". With several runs agent i keeps colour Ci in every run
    and only the first run is labelled.
    """
    if what not in WHAT:
        raise ValueError(f"what must be 'outputs', 'inputs' or 'both', got {what!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = runs[0].n_agents
    alpha = 1.0 if len(runs) == 1 else 0.6
    panels = {"outputs": 2, "inputs": 1, "both": 3}[what]
    fig, axes = plt.subplots(panels, 1, figsize=(8, 2.6 * panels + 0.6), sharex=True)
    axes = np.atleast_1d(axes)

    def lab(k, text):
        return text if k == 0 else None

    k = 0
    if what in ("outputs", "both"):
        ax, ax_e = axes[0], axes[1]
        ax.plot(runs[0].t, runs[0].y_r, "k--", lw=1.5, label="$y_r$")
        for r_i, r in enumerate(runs):
            for i in range(n):
                ax.plot(r.t, r.y[:, i], lw=1, color=f"C{i % 10}", alpha=alpha,
                        label=lab(r_i, f"$y_{i + 1}$"))
                ax_e.plot(r.t, r.error[:, i], lw=1, color=f"C{i % 10}", alpha=alpha,
                          label=lab(r_i, f"$y_{i + 1}-y_r$"))
        ax.set_ylabel("output")
        ax.legend(loc="upper right", ncol=n + 1, fontsize=8)
        ax_e.set_ylabel("tracking error")
        ax_e.legend(loc="upper right", ncol=n, fontsize=8)
        k += 2
    if what in ("inputs", "both"):
        ax = axes[k]
        lim = 0.0
        for r_i, r in enumerate(runs):
            for i in range(n):
                ax.step(r.t, r.q[:, i], where="post", lw=0.8, color=f"C{i % 10}", alpha=alpha,
                        label=lab(r_i, f"$Q_{i + 1}(u_{i + 1})$"))
            qs = r.q[r.t >= min(1.0, r.t[-1] / 2)]
            if qs.size and np.isfinite(qs).any():
                lim = max(lim, float(np.nanmax(np.abs(qs))))
        lim = lim if lim > 0 else 1.0
        ax.set_ylim(-1.15 * lim, 1.15 * lim)
        ax.set_ylabel("quantized input")
        ax.legend(loc="upper right", ncol=n, fontsize=8)
    axes[-1].set_xlabel("t (s)")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
