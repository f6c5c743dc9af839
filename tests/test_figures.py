"""What the saved figures show: the Section 4 input figures' full range (clipped steady panel plus
a log-log panel of max |Q_i|, with the peak the metrics report), the outputs figures' full range,
evaluate's metrics.png (no empty panels, readable value axes), and which results.md columns are
bolded as "best"."""

from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip("matplotlib")

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure

from mas_quant_env.closed_loop.result import SimulationResult


@pytest.fixture
def saved(monkeypatch):
    """The Figure objects saved during the test, in order (inspected after the file is written)."""
    figs = []
    orig = Figure.savefig

    def savefig(self, *a, **kw):
        figs.append(self)
        return orig(self, *a, **kw)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return figs


def _run(q, q_absmax=None, dt=0.001, n=None):
    """A SimulationResult with quantized inputs ``q`` (T, N) on the grid k*dt, sinusoidal outputs."""
    q = np.asarray(q, dtype=float)
    T, N = q.shape
    t = np.arange(T) * dt
    y_r = np.sin(t)
    y = y_r[:, None] + 0.1 * (np.arange(N) + 1) * np.exp(-5 * t)[:, None]
    z = np.zeros((T, N))
    return SimulationResult(
        t=t,
        y_r=y_r,
        y=y,
        u=q.copy(),
        q=q,
        u_absmax=np.abs(q),
        q_absmax=np.abs(q) if q_absmax is None else q_absmax,
        mu_hat=z,
        theta_hat=np.zeros((T, N, 1)),
        theta_hat_ij=np.zeros((T, 1, 1)),
        z1=z,
        z2=z,
        h_min=np.full(T, dt),
        n_steps=np.ones(T, dtype=int),
        switches=np.zeros(N, dtype=int),
        status="ok",
        t_end=float(t[-1]),
        total_steps=T,
        wall_time=0.0,
        mode="adaptive",
        tol=0.4,
    )


def _spiky(T=3001, N=3, peak=8.8e4, agent=2):
    """Steady inputs 5 sin(2 pi t) plus a first-millisecond spike seen only between grid points."""
    t = np.arange(T) * 0.001
    q = 5 * np.sin(2 * np.pi * t)[:, None] * np.ones(N)
    q[1:40] *= 30  # a transient the grid does see (up to about 9)
    qa = np.abs(q)
    qa[1, agent] = peak  # inside (0, 1 ms]: q at the grid points never shows it
    return _run(q, qa)


def _texts(fig):
    out = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        out += [ax.get_title(loc=s) for s in ("left", "center", "right")]
        out += [ax.get_ylabel(), ax.get_xlabel()] + [t.get_text() for t in ax.texts]
    return " ".join(out)


def _line_max(ax):
    return max(np.nanmax(np.asarray(ln.get_ydata(), dtype=float)) for ln in ax.get_lines() if len(ln.get_ydata()) > 1)


# ---------------------------------------------------------------------------- Section 4 figures
def test_clipped_input_figure_shows_the_full_range(saved, tmp_path):
    res = _spiky()
    res.plot(tmp_path / "inputs.png", what="inputs", title="Quantized inputs")
    (fig,) = saved
    assert len(fig.axes) == 2, "a second panel must show what the steady y range clips"
    main, full = fig.axes
    lo, hi = main.get_ylim()
    assert hi < 10 and lo > -10  # the steady range, as the paper's figures
    text = _texts(fig)
    assert "clipped at ±" in text and f"{8.8e4:.3g}" in text, text
    assert "(0, 0.001] s" in text  # where the peak is
    assert full.get_yscale() == "log" and full.get_xscale() == "log"
    assert full.get_ylim()[1] >= 8.8e4
    assert _line_max(full) == pytest.approx(8.8e4)  # the peak is drawn, not only written
    assert full.get_xlim()[0] < 0.001  # the first interval is visible
    assert full.get_xlim()[1] == pytest.approx(res.t[-1])
    # the peak stated is the one the metrics table reports
    assert res.metrics()["max_q"].max() == pytest.approx(8.8e4)


def test_unclipped_input_figure_has_one_panel_and_no_note(saved, tmp_path):
    t = np.arange(3001) * 0.001
    res = _run(5 * np.sin(2 * np.pi * t)[:, None] * np.ones(2))
    res.plot(tmp_path / "inputs.png", what="inputs")
    (fig,) = saved
    assert len(fig.axes) == 1
    assert "clipped" not in _texts(fig)
    lo, hi = fig.axes[0].get_ylim()
    assert hi >= 5 and lo <= -5


def test_both_and_batches_share_time_and_name_the_peak_run(saved, tmp_path):
    from mas_quant_env.closed_loop.result import SimulationResults

    quiet = _run(_spiky().q)  # the same grid values, no sub-grid spike
    loud = _spiky(peak=3.1e6, agent=0)
    SimulationResults([quiet, loud]).plot(tmp_path / "both.png", what="both", title="batch")
    (fig,) = saved
    assert len(fig.axes) == 4
    out, err, inp, full = fig.axes
    assert out.get_shared_x_axes().joined(out, inp) and not out.get_shared_x_axes().joined(out, full)
    text = _texts(fig)
    assert f"{3.1e6:.3g}" in text and "$Q_{1}$" in text
    assert full.get_ylim()[1] >= 3.1e6


def test_diverged_run_with_non_finite_inputs_still_plots(saved, tmp_path):
    res = _spiky()
    res.q[-5:] = np.inf
    res.q_absmax[-5:] = np.nan
    res.q_absmax[0, 1] = 5e5  # a peak at t = 0 itself
    res.plot(tmp_path / "inputs.png", what="inputs")
    (fig,) = saved
    main, full = fig.axes
    assert np.isfinite(main.get_ylim()).all() and main.get_ylim()[1] < 10
    assert "t = 0 s" in _texts(fig) and f"{5e5:.3g}" in _texts(fig)
    assert _line_max(full) == pytest.approx(5e5)


def test_output_figures_are_not_clipped(saved, tmp_path):
    res = _spiky()
    res.plot(tmp_path / "outputs.png", what="outputs")
    (fig,) = saved
    ax, ax_e = fig.axes
    for a, v in ((ax, np.concatenate([res.y.ravel(), res.y_r])), (ax_e, res.error.ravel())):
        lo, hi = a.get_ylim()
        assert lo <= v.min() and hi >= v.max()


def test_paper_inputs_figure_states_the_tables_peak(saved, tmp_path):
    """Scenario.paper(), tau = 6 (2 s): the figure names the max |Q_i| of the metrics table."""
    from mas_quant_env import KFilterBackstepping, Scenario, simulate

    sc = Scenario.paper()
    res = simulate(sc, KFilterBackstepping.paper(sc, tau=6.0), horizon=2.0, tol=0.4)
    peak = res.metrics()["max_q"].max()
    assert peak > 1e4  # the first-millisecond spike (8.8e4 in docs/figures/section4/metrics.md)
    res.plot(tmp_path / "fig4.png", what="inputs")
    (fig,) = saved
    assert len(fig.axes) == 2 and f"{peak:.3g}" in _texts(fig)
    assert fig.axes[0].get_ylim()[1] < 10
    assert _line_max(fig.axes[1]) == pytest.approx(peak)


# ---------------------------------------------------------------------------- evaluate's metrics.png
def _eval_result(rewards, diverged=0.0, own=None):
    """A synthetic EvalResult: policies A, B, C on scenarios train, params; ``rewards[p]`` the
    v0-weight reward of policy p (both scenarios)."""
    from mas_quant_baselines.evaluate import EvalResult
    from mas_quant_baselines.metrics import METRICS

    pols, scs = ["A", "B", "C"], ["train", "params"]
    base = {"A": 0.01, "B": 0.05, "C": 0.3}
    own = own or {"A": -0.9, "B": -0.001, "C": -0.2}
    summary = {}
    for k, p in enumerate(pols):
        summary[p] = {}
        for j, s in enumerate(scs):
            v = {
                "rms_error": base[p] * (1 + 0.1 * j),
                "max_error": 3 * base[p],
                "mean_reward": rewards[p],
                "train_reward": own[p],
                "energy": (0.0 if p == "C" else 40.0 + 30 * k),
                "switch_rate": 10.0 * (k + 1),
                "diverged": diverged if p == "C" else 0.0,
            }
            summary[p][s] = {m: (v[m], 0.1 * abs(v[m])) for m in METRICS}
    settings = {"horizon": 2.0, "settle": 1.0, "dt": 0.01, "not_applicable": {}}
    return EvalResult(
        pols,
        scs,
        {p: {s: [] for s in scs} for p in pols},
        summary,
        {p: {s: [] for s in scs} for p in pols},
        [0, 1],
        settings,
    )


def _ticks_in_view(ax):
    lo, hi = sorted(ax.get_ylim())
    return [v for v in ax.get_yticks() if lo - 1e-12 <= v <= hi + 1e-12]


def _bar_panels(fig):
    return [ax for ax in fig.axes if ax.patches]


def _panel(fig, label):
    (ax,) = [ax for ax in fig.axes if ax.get_title().startswith(label)]
    return ax


def test_metrics_png_has_no_empty_panel_when_nothing_diverged(saved, tmp_path):
    from mas_quant_baselines.report import plot_metrics

    res = _eval_result({"A": -0.2, "B": -0.5, "C": -0.9})  # less than a decade
    plot_metrics(res, tmp_path / "metrics.png")
    (fig,) = saved
    assert len(fig.axes) == 5 == len(_bar_panels(fig))  # rms, max, energy, switches, reward
    for ax in fig.axes:
        heights = [abs(p.get_height()) for p in ax.patches]
        assert max(heights) > 0, ax.get_title()
        assert not ax.get_title().startswith("diverged")
    assert "no episode diverged" in _texts(fig)
    rew = _panel(fig, "reward (v0 weights)")
    assert rew.get_yscale() == "linear" and len(_ticks_in_view(rew)) > 2
    energy = _panel(fig, "energy")  # 0 (C), 40, 70: nonzero values within a decade
    assert energy.get_yscale() == "linear" and len(_ticks_in_view(energy)) > 2


def test_metrics_png_reward_spanning_decades_gets_labelled_symlog_ticks(saved, tmp_path):
    from mas_quant_baselines.report import plot_metrics

    res = _eval_result({"A": -0.003, "B": -0.05, "C": -2.0}, diverged=0.5)
    plot_metrics(res, tmp_path / "metrics.png")
    (fig,) = saved
    assert len(fig.axes) == 6 == len(_bar_panels(fig))
    div = _panel(fig, "diverged")
    assert max(p.get_height() for p in div.patches) == pytest.approx(0.5)
    rew = _panel(fig, "reward (v0 weights)")
    assert rew.get_yscale() == "symlog"
    fig.canvas.draw()
    ticks = _ticks_in_view(rew)
    labels = [t.get_text() for t in rew.get_yticklabels() if t.get_text()]
    assert len(ticks) > 4 and len(labels) > 4, (ticks, labels)
    assert min(ticks) <= -1.0 and any(-0.01 < v < 0 for v in ticks)  # a tick per decade down to C


# ---------------------------------------------------------------------------- bold "best" cells
def _columns(table):
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in table.splitlines()]
    head, body = rows[0], rows[2:]
    return {h: [r[k] for r in body] for k, h in enumerate(head)}


def test_own_reward_is_never_bolded_comparable_columns_are():
    from mas_quant_baselines.report import metrics_table, results_markdown

    res = _eval_result({"A": -0.2, "B": -0.5, "C": -0.9})
    cols = _columns(metrics_table(res, "train"))
    assert cols["policy"] == ["A", "B", "C"]
    assert not any("**" in c for c in cols["own reward"]), cols["own reward"]
    bold = {h: [p for p, c in zip(cols["policy"], v) if c.startswith("**")] for h, v in cols.items()}
    assert bold["RMS err"] == ["A"] and bold["max err"] == ["A"]
    assert bold["reward (v0 weights)"] == ["A"]  # highest
    assert bold["energy ∫Q²"] == ["C"] and bold["switches/s"] == ["A"]
    md = results_markdown(res)
    assert "except own reward" in md
    assert not re.search(r"\*\*-0\.001", md)  # B's own reward, the column's highest
