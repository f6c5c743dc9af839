"""Figures of closed-loop runs (Figs. 3-6 of the paper); matplotlib is imported on use."""

from __future__ import annotations

import numpy as np

from ..files import atomic_path

WHAT = ("outputs", "inputs", "both")


def _input_peak(runs):
    """``(peak, run, agent, k)``: the largest abs(Q_i) over every sample of every run (from
    ``q_absmax``, the max since the previous grid point, or abs(q) where that is not finite) and
    where it is: grid index k covers (t[k-1], t[k]]. ``peak`` is 0 when nothing is finite."""
    best = (0.0, 0, 0, 0)
    for r_i, r in enumerate(runs):
        a = _absmax(r)
        if a.size and np.isfinite(a).any():
            k, i = np.unravel_index(np.nanargmax(a), a.shape)
            if a[k, i] > best[0]:
                best = (float(a[k, i]), r_i, int(i), int(k))
    return best


def _absmax(r):
    """(T, N) max abs(Q_i) per grid interval of one run, NaN where neither record is finite."""
    q = np.abs(np.asarray(r.q, dtype=float))
    a = np.fmax(np.asarray(r.q_absmax, dtype=float), q)
    return np.where(np.isfinite(a), a, np.nan)


def build_figure(runs, what: str = "both", title: str | None = None):
    """The matplotlib Figure that :func:`plot_runs` saves (for tests and notebooks)."""
    if what not in WHAT:
        raise ValueError(f"what must be 'outputs', 'inputs' or 'both', got {what!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = runs[0].n_agents
    alpha = 1.0 if len(runs) == 1 else 0.6
    panels = {"outputs": 2, "inputs": 1, "both": 3}[what]

    # the input panel's y range is the steady one (as the paper's Figs. 4/6); when the start-up
    # transient goes beyond it, a note says so and an extra log-log panel shows the full range
    lim, clipped, peak = 1.0, False, None
    if what in ("inputs", "both"):
        lim = 0.0
        for r in runs:
            qs = r.q[r.t >= min(1.0, r.t[-1] / 2)]
            qs = qs[np.isfinite(qs)]
            if qs.size:
                lim = max(lim, float(np.max(np.abs(qs))))
        lim = 1.15 * (lim if lim > 0 else 1.0)
        peak = _input_peak(runs)
        clipped = peak[0] > lim and all(r.t.size > 1 for r in runs)

    heights = [2.6] * panels + ([2.3] if clipped else [])
    fig = plt.figure(figsize=(8, sum(heights) + 0.6), layout="constrained")
    gs = fig.add_gridspec(len(heights), 1, height_ratios=heights)
    axes = [fig.add_subplot(gs[0])]
    for k in range(1, panels):
        axes.append(fig.add_subplot(gs[k], sharex=axes[0]))
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)

    def lab(k, text):
        return text if k == 0 else None

    k = 0
    if what in ("outputs", "both"):
        ax, ax_e = axes[0], axes[1]
        ax.plot(runs[0].t, runs[0].y_r, "k--", lw=1.5, label="$y_r$")
        for r_i, r in enumerate(runs):
            for i in range(n):
                ax.plot(r.t, r.y[:, i], lw=1, color=f"C{i % 10}", alpha=alpha, label=lab(r_i, f"$y_{i + 1}$"))
                ax_e.plot(r.t, r.error[:, i], lw=1, color=f"C{i % 10}", alpha=alpha, label=lab(r_i, f"$y_{i + 1}-y_r$"))
        ax.set_ylabel("output")
        ax.legend(loc="upper right", ncol=n + 1, fontsize=8)
        ax_e.set_ylabel("tracking error")
        ax_e.legend(loc="upper right", ncol=n, fontsize=8)
        k += 2
    if what in ("inputs", "both"):
        ax = axes[k]
        for r_i, r in enumerate(runs):
            for i in range(n):
                ax.step(
                    r.t,
                    r.q[:, i],
                    where="post",
                    lw=0.8,
                    color=f"C{i % 10}",
                    alpha=alpha,
                    label=lab(r_i, f"$Q_{i + 1}(u_{i + 1})$"),
                )
        ax.set_ylim(-lim, lim)
        ax.set_ylabel("quantized input")
        ax.legend(loc="upper right", ncol=n, fontsize=8)
        if clipped:
            ax.set_ylabel(f"quantized input\n(clipped at ±{lim:.3g})")
    axes[-1].set_xlabel("t (s)")
    if clipped:
        _full_range_panel(fig.add_subplot(gs[panels]), runs, n, alpha, lim, peak)
    if title:
        axes[0].set_title(title)
    return fig


def _full_range_panel(ax, runs, n, alpha, lim, peak):
    """max abs(Q_i) over every sample of each grid interval (t[k-1], t[k]], log-log; the first
    interval (0, t[1]] reaches the left edge."""
    left = min(r.t[1] for r in runs) / 3.0
    for r_i, r in enumerate(runs):
        a = _absmax(r)
        a[1] = np.fmax(a[0], a[1])  # the leftmost step covers [0, t[1]]
        a = np.where(a[1:] > 0, a[1:], np.nan)
        t = np.concatenate([[left], r.t[1:]])
        for i in range(n):
            ax.step(
                t,
                np.concatenate([a[:1, i], a[:, i]]),
                where="pre",
                lw=0.8,
                color=f"C{i % 10}",
                alpha=alpha,
                label=f"$|Q_{i + 1}|$" if r_i == 0 else None,
            )
    ax.axhline(lim, color="k", ls=":", lw=1.0, label=f"±{lim:.3g} (y limit above)")
    value, r_i, i, kk = peak
    t = runs[r_i].t
    when = f"t in ({t[kk - 1]:.3g}, {t[kk]:.3g}] s" if kk else f"t = {t[0]:.3g} s"
    kk = max(kk, 1)
    ax.plot([t[kk]], [value], "v", color=f"C{i % 10}", mec="k", ms=7, zorder=5)
    ax.annotate(f"{value:.3g}", (t[kk], value), xytext=(7, 0), textcoords="offset points", fontsize=8, va="center")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(left, max(r.t[-1] for r in runs))
    ax.set_ylim(top=value * 5)
    ax.set_title(
        f"Full range: the panel above is clipped at ±{lim:.3g}; max |Q_i| = {value:.3g} ($Q_{{{i + 1}}}$, {when})",
        fontsize=9,
        loc="left",
    )
    ax.set_ylabel("max |Q_i| over the\nsamples of each step")
    ax.set_xlabel(f"t (s), log scale; steps = output grid ({t[1] - t[0]:.3g} s)")
    ax.grid(alpha=0.3, which="major")
    ax.legend(loc="upper right", ncol=n + 1, fontsize=8)


def plot_runs(runs, path, what: str = "both", title: str | None = None):
    """Save a figure of one or more :class:`~.result.SimulationResult` on shared axes.

    ``what`` = "outputs" (y_i with y_r, and tracking errors, Figs. 3/5), "inputs" (quantized
    inputs Q_i, Figs. 4/6) or "both". With several runs agent i keeps colour Ci in every run
    and only the first run is labelled. The input panel shows the steady range (the inputs
    after t = 1 s, as the paper's figures); when the start-up transient exceeds it, the panel
    says so (the peak, from every sample, and when) and a log-log panel below shows max |Q_i|
    per grid interval over the whole run.
    """
    fig = build_figure(runs, what, title)
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    return path
