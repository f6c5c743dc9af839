"""Reporting of an evaluation: Markdown tables, the results files and the plots.

Every function takes an :class:`mas_quant_baselines.evaluate.EvalResult` (its ``policies``,
``scenarios``, ``seeds``, ``summary``, ``per_seed``, ``trajectories`` and ``settings``) and
only reads it. :func:`write_results` writes ``results.md`` (Markdown tables),
``results.json`` (per-seed and aggregated metrics), ``tracking_error.png`` and
``metrics.png`` into a folder; the plots need matplotlib (the ``plot`` extra).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mas_quant_env.files import atomic_path, write_json, write_text

from .errors import require
from .metrics import HIGHER_IS_BETTER, METRIC_LABELS, METRICS
from .runs import json_default


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only), or MissingExtra naming ``plot``."""
    matplotlib = require("matplotlib", "plot", "the evaluation plots")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ---------------------------------------------------------------------------- tables
def _num(v: float, digits: int) -> str:
    a = abs(v)
    if a == 0:
        return "0"
    if a >= 1e5 or a < 1e-3:
        return f"{v:.{max(digits - 1, 0)}e}"
    return f"{v:.{digits}g}" if a < 10**digits else f"{v:.0f}"


def _fmt(mean: float, std: float, metric: str) -> str:
    """``mean ± std`` with 3 significant digits for the mean and 2 for the spread."""
    if not math.isfinite(mean):
        return "—"
    if metric == "diverged":
        return f"{mean:.0%}"
    return f"{_num(mean, 3)} ± {_num(std, 2)}"


#: columns whose values do not compare across rows, never bolded: ``train_reward`` is each
#: policy's own training reward (rows differ in reward weights and forms)
NOT_COMPARABLE = frozenset({"train_reward"})


def metrics_table(result, scenario: str) -> str:
    """Markdown table for one scenario: rows policies, columns metrics (mean ± std over seeds).

    The best mean of each comparable column (lowest; highest for the v0-weight reward) is in
    bold; the own-reward column (:data:`NOT_COMPARABLE`) is not marked.
    """
    head = "| policy | " + " | ".join(METRIC_LABELS[m] for m in METRICS) + " |"
    lines = [head, "|" + "---|" * (len(METRICS) + 1)]
    best = {}
    for m in METRICS:
        if m in NOT_COMPARABLE:
            continue
        vals = [result.summary[p][scenario][m][0] for p in result.policies]
        vals = [v for v in vals if math.isfinite(v)]
        if vals:
            best[m] = max(vals) if m in HIGHER_IS_BETTER else min(vals)
    for p in result.policies:
        cells = []
        na = scenario in result.settings.get("not_applicable", {}).get(p, {})
        for m in METRICS:
            mean, std = result.summary[p][scenario][m]
            c = "n/a" if na else _fmt(mean, std, m)
            if m in best and math.isfinite(mean) and mean == best[m] and len(result.policies) > 1:
                c = f"**{c}**"
            cells.append(c)
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def generalization_table(result, metric: str = "rms_error") -> str:
    """Markdown table: rows policies, one column per scenario, cell = metric mean ± std
    (and the divergence rate when nonzero)."""
    lines = ["| policy | " + " | ".join(result.scenarios) + " |", "|" + "---|" * (len(result.scenarios) + 1)]
    for p in result.policies:
        cells = []
        for s in result.scenarios:
            mean, std = result.summary[p][s][metric]
            c = _fmt(mean, std, metric)
            if s in result.settings.get("not_applicable", {}).get(p, {}):
                c = "n/a"
            div = result.summary[p][s]["diverged"][0]
            if div > 0:
                c += f" ({div:.0%} div.)"
            cells.append(c)
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def results_markdown(result, title: str = "Evaluation") -> str:
    st = result.settings
    seeds = result.seeds
    out = [
        f"# {title}",
        "",
        f"Seeds {seeds[0]}–{seeds[-1]} ({len(seeds)} episodes per policy and scenario), "
        f"horizon {st['horizon']:g} s at dt = {st['dt']:g} s, RMS / max error over "
        f"t ≥ {st['settle']:g} s; mean ± std over seeds (divergence: rate over seeds; other "
        f"metrics over non-diverged seeds). Best mean per column in bold, except own reward (each "
        "policy's own training reward, which differs between rows).",
        "",
    ]
    out += ["## Generalization: RMS tracking error per scenario", "", generalization_table(result), ""]
    for s in result.scenarios:
        out += [f"## Scenario `{s}`", "", metrics_table(result, s), ""]
    for p, d in result.settings.get("not_applicable", {}).items():
        for s, why in d.items():
            out.append(f"- n/a: `{p}` on `{s}`: {why}")
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------- plots
def plot_tracking_error(result, path, scenario: str | None = None, seed: int | None = None):
    """Tracking error y_i - y_r over time, one panel per policy, on one seed.

    Each panel has its own y range (errors differ by orders of magnitude between policies);
    the panel title gives the episode's RMS error after the settling window.
    """
    plt = pyplot()

    scenario = scenario or result.scenarios[0]
    seed = result.seeds[0] if seed is None else seed
    c = result.seeds.index(seed)
    n = len(result.policies)
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.6 * n + 0.6), sharex=True, squeeze=False)
    settle = result.settings["settle"]
    for ax, p in zip(axes[:, 0], result.policies):
        if not result.trajectories[p][scenario]:
            ax.set_title(f"{p}: not applicable to this scenario", fontsize=9, loc="left")
            continue
        tr = result.trajectories[p][scenario][c]
        e = tr.error
        for i in range(e.shape[1]):
            ax.plot(tr.t, e[:, i], lw=0.9, label=f"agent {i + 1}")
        finite = e[np.isfinite(e)]
        if finite.size:
            lim = float(np.percentile(np.abs(finite), 99.5))
            if lim > 0:
                ax.set_ylim(-1.1 * lim, 1.1 * lim)
        ax.axvline(settle, color="0.6", lw=0.8, ls=":")
        rms = result.per_seed[p][scenario][c]["rms_error"]
        title = f"{p}: RMS error (t ≥ {settle:g} s) {rms:.3g}" + (" — diverged" if tr.diverged else "")
        ax.set_title(title, fontsize=9, loc="left")
        ax.set_ylabel("y_i − y_r", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=4, loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"Tracking error, scenario '{scenario}', seed {seed} (note the different y ranges)", fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def _value_scale(ax, values) -> str:
    """Scale of a signed metric's axis (energy, rewards): "linear" when its nonzero means span
    less than a decade, else "symlog" with the linear range below the smallest of them and a
    labelled tick at each power of ten (and at 2 and 5 times it, over two decades or less)."""
    from matplotlib.ticker import FuncFormatter, NullLocator, SymmetricalLogLocator

    v = np.abs(np.asarray(values, dtype=float))
    v = v[np.isfinite(v) & (v > 0)]
    if v.size == 0 or v.max() < 10 * v.min():
        return "linear"
    lo = 10.0 ** math.floor(math.log10(v.min()))
    ax.set_yscale("symlog", linthresh=lo)
    few = v.max() <= 100 * lo  # two decades or less: label 1, 2 and 5 times each power of ten
    ax.yaxis.set_major_locator(SymmetricalLogLocator(linthresh=lo, base=10, subs=(1.0, 2.0, 5.0) if few else (1.0,)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:.3g}"))
    ax.yaxis.set_minor_locator(
        NullLocator() if few else SymmetricalLogLocator(linthresh=lo, base=10, subs=np.arange(2.0, 10.0))
    )
    return "symlog"


def plot_metrics(result, path, metrics=("rms_error", "max_error", "energy", "switch_rate", "mean_reward", "diverged")):
    """Bar chart: one panel per metric, grouped by scenario, one bar per policy (± std).

    A metric that is 0 for every policy and scenario (typically ``diverged``) gets a line of
    text under the panels instead of an empty panel. Errors are on log axes; energy and rewards
    on linear axes when their means span less than a decade, else symlog (:func:`_value_scale`).
    """
    plt = pyplot()

    n_p, n_s = len(result.policies), len(result.scenarios)

    def column(m, k):
        return np.array([result.summary[p][s][m][k] for p in result.policies for s in result.scenarios], dtype=float)

    shown, notes = [], []
    for m in metrics:
        mean = column(m, 0)
        mean = mean[np.isfinite(mean)]
        if not mean.size:
            notes.append(f"{METRIC_LABELS[m]}: no value")
        elif np.all(mean == 0):
            notes.append(
                "no episode diverged (rate 0 for every policy and scenario)"
                if m == "diverged"
                else f"{METRIC_LABELS[m]}: 0 for every policy and scenario"
            )
        else:
            shown.append(m)
    n_m = max(len(shown), 1)
    cols = min(3, n_m)
    rows = math.ceil(n_m / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * max(cols, 2), 3.0 * rows), squeeze=False)
    width = 0.8 / n_p
    x = np.arange(n_s)
    for ax, m in zip(axes.ravel(), shown):
        for k, p in enumerate(result.policies):
            mean = np.array([result.summary[p][s][m][0] for s in result.scenarios])
            std = np.array([result.summary[p][s][m][1] for s in result.scenarios])
            ax.bar(
                x + (k - (n_p - 1) / 2) * width,
                np.nan_to_num(mean),
                width,
                yerr=None if m == "diverged" else np.nan_to_num(std),
                label=p,
                capsize=2,
                color=f"C{k}",
            )
        ax.set_xticks(x, result.scenarios, fontsize=8)
        if m in ("rms_error", "max_error"):
            ax.set_yscale("log")
            scale = "log"
        elif m in ("energy", "mean_reward", "train_reward"):
            scale = _value_scale(ax, column(m, 0))
        else:
            scale = "linear"
        ax.set_title(METRIC_LABELS[m] + (f" ({scale})" if scale != "linear" else ""), fontsize=9)
        if m == "diverged":
            ax.set_ylim(0, 1)
        ax.grid(alpha=0.3, axis="y")
    for ax in axes.ravel()[len(shown) :]:
        fig.delaxes(ax)
    handles, labels = (
        axes[0, 0].get_legend_handles_labels()
        if shown
        else ([plt.Rectangle((0, 0), 1, 1, color=f"C{k}") for k in range(n_p)], result.policies)
    )
    n_leg = math.ceil(n_p / 4)
    fig.legend(handles, labels, loc="lower center", ncol=min(n_p, 4), fontsize=8, frameon=False)
    bottom = 0.04 + 0.03 * n_leg
    if notes:
        fig.text(0.5, bottom + 0.005, "; ".join(notes), ha="center", va="bottom", fontsize=8.5, color="0.25")
        bottom += 0.05
    fig.tight_layout(rect=(0, bottom, 1, 1))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def write_results(result, out_dir, title: str = "Evaluation", plot_scenario=None, plot_seed=None) -> Path:
    """results.md, results.json, tracking_error.png, metrics.png into ``out_dir`` (created)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "results.md", results_markdown(result, title))
    write_json(out / "results.json", result.to_json(), indent=1, default=json_default)
    plot_tracking_error(result, out / "tracking_error.png", plot_scenario, plot_seed)
    plot_metrics(result, out / "metrics.png")
    return out
