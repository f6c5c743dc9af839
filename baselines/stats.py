"""Aggregates over training seeds: the interquartile mean and percentile-bootstrap intervals.

Following Agarwal et al., "Deep RL at the edge of the statistical precipice" (NeurIPS 2021,
the ``rliable`` library), a learned row is summarized by its mean over training seeds with a
95 % percentile-bootstrap interval (resampling the training seeds), and by the interquartile
mean (IQM) of all its episodes (training seeds x evaluation seeds): the mean of the middle 50 %,
robust to one lucky or unlucky run. This per-task summary is numpy only (the results tables
use it too; a test checks the interval against scipy's percentile bootstrap, the estimator
rliable applies to one task); the cross-task statistics, which need rliable's stratified
bootstrap, are :mod:`.aggregate`'s.
"""

from __future__ import annotations

import numpy as np

#: bootstrap resamples and seed (fixed: the intervals in the results are reproducible)
N_BOOTSTRAP = 10_000
BOOTSTRAP_SEED = 0


def iqm(values) -> float:
    """Interquartile mean: the mean of the values left after cutting floor(n / 4) from each end
    of the sorted values, as rliable's ``aggregate_iqm`` (``scipy.stats.trim_mean(x, 0.25)``).

    NaN values are dropped; NaN if none is left.
    """
    x = np.sort(np.asarray(values, dtype=float).ravel())
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan")
    cut = x.size // 4
    return float(x[cut : x.size - cut].mean())


def bootstrap_ci(
    values, statistic=np.mean, level: float = 0.95, n_boot: int = N_BOOTSTRAP, seed: int = BOOTSTRAP_SEED
) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``statistic`` over ``values`` (one per training seed).

    Resamples the values with replacement ``n_boot`` times; NaN values are dropped. With one
    value the interval is that value; with none, (NaN, NaN).
    """
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    x = np.asarray(values, dtype=float).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    if x.size == 1:
        return float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(n_boot, x.size))
    stats = np.apply_along_axis(statistic, 1, x[idx]) if statistic is not np.mean else x[idx].mean(axis=1)
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(stats, [a, 1.0 - a])
    return float(lo), float(hi)


def seed_summary(per_run: list, per_episode: list) -> dict:
    """Mean, 95 % bootstrap interval and IQM of one metric of one row.

    Parameters
    ----------
    per_run : list of float
        The metric of each training seed (its mean over the evaluation episodes).
    per_episode : list of float
        The metric of every episode of every training seed (for the IQM).
    """
    x = np.asarray(per_run, dtype=float)
    x = x[np.isfinite(x)]
    lo, hi = bootstrap_ci(x)
    return {
        "mean": float(x.mean()) if x.size else float("nan"),
        "ci": [lo, hi],
        "iqm": iqm(per_episode),
        "n_runs": int(x.size),
    }
