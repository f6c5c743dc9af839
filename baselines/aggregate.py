"""Cross-task statistics of the leaderboard with ``rliable``, and an export for marl-eval.

:mod:`.stats` summarizes one row on one task (numpy only). This module aggregates over the
whole task suite, with the ``rliable`` library of Agarwal et al., "Deep Reinforcement Learning
at the Edge of the Statistical Precipice" (NeurIPS 2021), an optional dependency (the ``train``
extra) imported inside the functions that use it:

- :func:`normalized_score` puts the tasks on one scale: 0 is the zero input, 1 the task's best
  analytic row;
- :func:`score_matrix` arranges one row's scores as rliable's ``(runs, tasks)`` matrix;
- :func:`iqm_interval`, :func:`probability_of_improvement` and :func:`performance_profile`
  are rliable's interquartile mean, average probability of improvement and score distribution,
  each with a 95 % stratified-bootstrap interval (runs resampled within each task);
  :func:`performance_profile_figure` draws the profiles with rliable's ``plot_utils``;
- :func:`marl_eval_json` writes the per-episode metrics in the JSON layout read by InstaDeep's
  marl-eval (the format BenchMARL and Mava log).

Reproducibility. rliable's bootstrap classes draw their resampling indices from numpy's *global*
random state (``np.random.choice`` in ``StratifiedBootstrap.update_indices``), whatever
``random_state`` is given, and ``create_performance_profile`` takes no seed at all. Each
function here therefore seeds the global state with its ``seed`` for the duration of the call
and restores the previous state afterwards: the same inputs and seed give bit-identical
outputs, and the caller's own use of ``np.random`` is left undisturbed. (This is not
thread-safe: two threads bootstrapping at once share that global state.)

Rows with one run. An analytic row (zero input, PD, K-filter) is a deterministic controller
evaluated on fixed seeds: it has one run, a ``(1, tasks)`` matrix. rliable accepts it as is:
its bootstrap resamples that single run, so the row's interval is its point estimate (there is
no run-to-run variation to resample), and ``probability_of_improvement`` takes matrices with
different run counts (``StratifiedIndependentBootstrap``). Nothing is repeated for the
statistics. marl-eval, however, requires every algorithm to have the same runs, so
:func:`marl_eval_json` repeats a one-run row under the run ids of the learned rows; that is
exact for a deterministic controller, which would give the same episodes for every training
seed.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from mas_quant_env.files import atomic_path

from .metrics import METRICS

__all__ = [
    "normalized_score",
    "score_matrix",
    "iqm_interval",
    "probability_of_improvement",
    "performance_profile",
    "performance_profile_figure",
    "marl_eval_json",
    "MARL_EVAL_ENV",
    "MARL_EVAL_METRICS",
]

#: bootstrap replications of each statistic (rliable's ``create_performance_profile`` default)
REPS = 2000
#: confidence level of every interval
CONFIDENCE = 0.95
#: environment name of the marl-eval export
MARL_EVAL_ENV = "mas_quant_env"
#: exported metric -> key of :func:`~.metrics.episode_metrics`: ``return`` is the episode's mean
#: reward with the v0 weights (every row on the same reward), then the metrics as they are
MARL_EVAL_METRICS = {"return": "mean_reward", **{m: m for m in METRICS}}


# ---------------------------------------------------------------------------- scores
def normalized_score(rms, rms_zero, rms_best_analytic, diverged_score: float = 0.0):
    """Normalized tracking score: ``(rms_zero - rms) / (rms_zero - rms_best_analytic)``.

    0 is the zero input, 1 the task's best closed-loop analytic row, above 1 better than it, below 0 worse
    than applying no input.

    Parameters
    ----------
    rms : float or array_like
        RMS tracking errors (one per run, or a ``(runs, tasks)`` array). A non-finite value (a
        diverged run, whose RMS error is NaN) scores ``diverged_score``.
    rms_zero : float or array_like
        RMS error of the zero input, broadcast against ``rms`` (one per task).
    rms_best_analytic : float or array_like
        RMS error of the best closed-loop analytic row, broadcast against ``rms``.
    diverged_score : float, default 0.0
        Score of a diverged run: by default 0, "no better than the zero input". It is not
        ``-inf``, which would make a mean undefined and let one run decide a bootstrap
        interval. Note that a finite run worse than the zero input scores below 0, that is
        below a diverged one.

    Returns
    -------
    float or numpy.ndarray
        A float for scalar inputs, else an array of the broadcast shape.

    Raises
    ------
    ValueError
        If ``rms_zero`` or ``rms_best_analytic`` is not finite, if ``rms_zero <=
        rms_best_analytic`` anywhere (the scale is undefined), or if ``rms`` is negative.
    """
    zero = np.asarray(rms_zero, dtype=float)
    best = np.asarray(rms_best_analytic, dtype=float)
    x = np.asarray(rms, dtype=float)
    for name, v in (("rms_zero", zero), ("rms_best_analytic", best)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite, got {v.tolist()}")
    if np.any(zero <= best):
        raise ValueError(
            f"rms_zero must be > rms_best_analytic (the zero input worse than the best analytic row), "
            f"got rms_zero={zero.tolist()}, rms_best_analytic={best.tolist()}"
        )
    if np.any(x < 0):
        raise ValueError(f"rms must be >= 0, got {x.tolist()}")
    finite = np.isfinite(x)
    score = np.where(finite, (zero - np.where(finite, x, 0.0)) / (zero - best), float(diverged_score))
    return float(score) if score.ndim == 0 else score


def score_matrix(per_task, tasks: Sequence[str] | None = None) -> np.ndarray:
    """One row's scores as rliable's ``(runs, tasks)`` matrix.

    Parameters
    ----------
    per_task : mapping or sequence
        Per task, the values of the row's runs: ``{task: [v_run0, v_run1, ...]}`` or a list of
        such lists (one per task). Every task must have the same number of runs; the run order
        within a task is kept (runs are not matched across tasks by rliable).
    tasks : sequence of str, optional
        The column order for a mapping (default: its own order); every name must be a key.

    Returns
    -------
    numpy.ndarray
        Shape ``(runs, tasks)``, float.

    Raises
    ------
    ValueError
        If there is no task, a task has no run, the run counts differ, or a value is not finite.
    KeyError
        If a name of ``tasks`` is not in ``per_task``.
    """
    if isinstance(per_task, Mapping):
        names = list(per_task) if tasks is None else list(tasks)
        missing = [t for t in names if t not in per_task]
        if missing:
            raise KeyError(f"tasks {missing} are not in per_task (it has {list(per_task)})")
        columns = [np.asarray(per_task[t], dtype=float).ravel() for t in names]
    else:
        columns = [np.asarray(v, dtype=float).ravel() for v in per_task]
        names = [str(i) for i in range(len(columns))] if tasks is None else list(tasks)
        if len(names) != len(columns):
            raise ValueError(f"tasks names {len(names)} columns, per_task has {len(columns)}")
    if not columns:
        raise ValueError("score_matrix needs at least one task")
    counts = {t: c.size for t, c in zip(names, columns)}
    if len(set(counts.values())) != 1 or 0 in counts.values():
        raise ValueError(f"every task needs the same number of runs (at least one), got {counts}")
    m = np.stack(columns, axis=1)
    if not np.all(np.isfinite(m)):
        raise ValueError("scores must be finite (normalized_score maps a diverged run to a finite score)")
    return m


def _check_scores(score_dict: Mapping, same_tasks: bool = True) -> dict:
    """``score_dict`` as float ``(runs, tasks)`` arrays, checked: finite, and (``same_tasks``)
    the same task count."""
    if not score_dict:
        raise ValueError("score_dict is empty")
    out, n_tasks = {}, {}
    for row, m in score_dict.items():
        a = np.asarray(m, dtype=float)
        if a.ndim != 2 or 0 in a.shape:
            raise ValueError(f"score_dict[{row!r}] must be a non-empty (runs, tasks) matrix, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"score_dict[{row!r}] has non-finite scores")
        out[row] = a
        n_tasks[row] = a.shape[1]
    if same_tasks and len(set(n_tasks.values())) != 1:
        raise ValueError(f"every row needs the same number of tasks (columns), got {n_tasks}")
    return out


def _check_reps(reps: int) -> int:
    if isinstance(reps, bool) or not isinstance(reps, (int, np.integer)) or reps < 1:
        raise ValueError(f"reps must be a positive integer, got {reps!r}")
    return int(reps)


@contextmanager
def _seeded(seed: int):
    """numpy's global random state seeded with ``seed`` inside the block, restored after it
    (rliable's bootstrap draws from the global state; see the module docstring)."""
    state = np.random.get_state()  # noqa: NPY002 (rliable draws from the legacy global state)
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _bootstrap(score_dict: Mapping, func, reps: int, seed: int):
    """rliable's ``get_interval_estimates`` (percentile, runs resampled within tasks), seeded."""
    from rliable import library

    with _seeded(seed):
        return library.get_interval_estimates(
            score_dict, func, method="percentile", reps=_check_reps(reps), confidence_interval_size=CONFIDENCE
        )


# ---------------------------------------------------------------------------- statistics
def _iqm(scores: np.ndarray) -> np.ndarray:
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(scores)])


def iqm_interval(score_dict: Mapping[str, np.ndarray], reps: int = REPS, seed: int = 0) -> dict:
    """Interquartile mean over all runs and tasks of each row, with a 95 % interval.

    Parameters
    ----------
    score_dict : mapping of str to array_like
        Row -> its ``(runs, tasks)`` normalized scores (:func:`score_matrix`).
    reps : int, default :data:`REPS`
        Bootstrap replications.
    seed : int, default 0
        Seed of the bootstrap (the result is bit-reproducible for a given seed).

    Returns
    -------
    dict
        Row -> ``(iqm, lo, hi)``: rliable's ``aggregate_iqm`` (``scipy.stats.trim_mean`` of the
        pooled scores, cutting 25 % at each end) and the percentile interval of its stratified
        bootstrap. A one-run row's interval is its point estimate.
    """
    scores = _check_scores(score_dict)
    point, ci = _bootstrap(scores, _iqm, reps, seed)
    return {row: (float(point[row][0]), float(ci[row][0, 0]), float(ci[row][1, 0])) for row in scores}


def _improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) averaged over tasks: rliable's ``metrics.probability_of_improvement``
    (Mann-Whitney U / (n_x n_y) per task, a tie counting 1/2), vectorised over runs."""
    greater = np.sum(x[:, None, :] > y[None, :, :], axis=(0, 1))
    ties = np.sum(x[:, None, :] == y[None, :, :], axis=(0, 1))
    return np.mean((greater + 0.5 * ties) / (x.shape[0] * y.shape[0]))


def probability_of_improvement(
    score_dict: Mapping[str, np.ndarray], pairs: Iterable[tuple[str, str]], reps: int = REPS, seed: int = 0
) -> dict:
    """Average probability of improvement P(X > Y) of row X over row Y, with a 95 % interval.

    Per task, P(X_m > Y_m) is the probability that a run of X scores above a run of Y (a tie
    counting 1/2); it is averaged over the tasks. The interval resamples the runs of X and of
    Y independently within each task (rliable's ``StratifiedIndependentBootstrap``), so the
    rows may have different run counts: a deterministic one-run row is used as it is.

    The statistic equals rliable's ``metrics.probability_of_improvement`` (a test checks it),
    computed by counting pairs instead of one ``scipy.stats.mannwhitneyu`` call per task, which
    would cost some milliseconds per bootstrap replication.

    Parameters
    ----------
    score_dict : mapping of str to array_like
        Row -> its ``(runs, tasks)`` normalized scores.
    pairs : iterable of (str, str)
        The ``(x, y)`` row pairs to compare.
    reps : int, default :data:`REPS`
        Bootstrap replications.
    seed : int, default 0
        Seed of the bootstrap.

    Returns
    -------
    dict
        ``(x, y)`` -> ``(p, lo, hi)``.

    Raises
    ------
    KeyError
        If a row of ``pairs`` is not in ``score_dict``.
    ValueError
        If ``pairs`` is empty or the matrices are malformed.
    """
    pairs = [tuple(p) for p in pairs]
    if not pairs or any(len(p) != 2 for p in pairs):
        raise ValueError(f"pairs must be a non-empty list of (x, y) row pairs, got {pairs}")
    missing = sorted({r for p in pairs for r in p if r not in score_dict}, key=str)
    if missing:
        raise KeyError(f"rows {missing} of pairs are not in score_dict (it has {list(score_dict)})")
    scores = _check_scores({r: score_dict[r] for p in pairs for r in p})
    # string keys for rliable (it logs them); a list of matrices selects its independent bootstrap
    point, ci = _bootstrap({str(k): [scores[x], scores[y]] for k, (x, y) in enumerate(pairs)}, _improvement, reps, seed)
    return {
        (x, y): (float(point[str(k)]), float(np.ravel(ci[str(k)])[0]), float(np.ravel(ci[str(k)])[1]))
        for k, (x, y) in enumerate(pairs)
    }


def _default_taus(scores: Mapping[str, np.ndarray]) -> np.ndarray:
    """81 thresholds from min(0, lowest score) to max(1, highest score)."""
    lo = min(0.0, min(float(m.min()) for m in scores.values()))
    hi = max(1.0, max(float(m.max()) for m in scores.values()))
    return np.linspace(lo, hi, 81)


def performance_profile(
    score_dict: Mapping[str, np.ndarray], taus=None, reps: int = REPS, seed: int = 0
) -> tuple[np.ndarray, dict]:
    """Score distributions: the fraction of runs (over all tasks) with normalized score > tau.

    rliable's ``library.create_performance_profile`` (run score distributions, percentile
    stratified bootstrap); its profile is computed for all thresholds at once (the same values
    as rliable's ``score_distributions``).

    Parameters
    ----------
    score_dict : mapping of str to array_like
        Row -> its ``(runs, tasks)`` normalized scores.
    taus : array_like, optional
        Thresholds; default 81 from min(0, lowest score) to max(1, highest score).
    reps : int, default :data:`REPS`
        Bootstrap replications.
    seed : int, default 0
        Seed of the bootstrap.

    Returns
    -------
    taus : numpy.ndarray
        The thresholds.
    profiles : dict
        Row -> ``(profile, lo, hi)``, three arrays of ``len(taus)``.
    """
    from rliable import library

    scores = _check_scores(score_dict, same_tasks=False)  # each row's profile is its own
    taus = _default_taus(scores) if taus is None else np.asarray(taus, dtype=float).ravel()
    if taus.size == 0 or not np.all(np.isfinite(taus)):
        raise ValueError(f"taus must be finite and non-empty, got {taus.tolist()}")
    with _seeded(seed):
        prof, ci = library.create_performance_profile(
            scores,
            taus,
            custom_profile_func=lambda s, t: np.mean(s.reshape(-1, 1) > np.reshape(t, (1, -1)), axis=0),
            method="percentile",
            reps=_check_reps(reps),
            confidence_interval_size=CONFIDENCE,
        )
    return taus, {row: (np.asarray(prof[row]), np.asarray(ci[row][0]), np.asarray(ci[row][1])) for row in scores}


def performance_profile_figure(
    score_dict: Mapping[str, np.ndarray], path, taus=None, reps: int = REPS, seed: int = 0
) -> Path:
    """Draw :func:`performance_profile` with rliable's ``plot_utils`` into a PNG.

    The file is written atomically (:func:`mas_quant_env.files.atomic_path`); the figure is
    drawn on matplotlib's Agg canvas, without pyplot's figure registry (nothing is left open).

    Parameters
    ----------
    score_dict : mapping of str to array_like
        Row -> its ``(runs, tasks)`` normalized scores.
    path : str or path-like
        The PNG to write; its folder must exist.
    taus, reps, seed
        As in :func:`performance_profile`.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from rliable import plot_utils

    taus, profiles = performance_profile(score_dict, taus=taus, reps=reps, seed=seed)
    fig = Figure(figsize=(8, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    plot_utils.plot_performance_profiles(
        {row: p for row, (p, _, _) in profiles.items()},
        taus,
        performance_profile_cis={row: (lo, hi) for row, (_, lo, hi) in profiles.items()},
        ax=ax,
        xlabel=r"normalized score $\tau$ (0: zero input, 1: best closed-loop analytic row)",
        ylabel=r"fraction of runs with score $> \tau$",
        labelsize="medium",
        ticklabelsize="medium",
    )
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    return path


# ---------------------------------------------------------------------------- marl-eval
def _run_key(run_id) -> str:
    """marl-eval's run name: a string as it is, an integer seed ``k`` as ``seed_k``."""
    return run_id if isinstance(run_id, str) else f"seed_{run_id}"


def _episode_values(episodes: Sequence[Mapping], where: str) -> dict:
    """Metric -> per-episode values (:data:`MARL_EVAL_METRICS`) of one run."""
    if not episodes:
        raise ValueError(f"{where} has no evaluation episode")
    out = {}
    for name, key in MARL_EVAL_METRICS.items():
        missing = [i for i, e in enumerate(episodes) if key not in e]
        if missing:
            raise ValueError(f"{where}: episodes {missing} have no {key!r} (needs the keys of episode_metrics)")
        out[name] = [float(e[key]) for e in episodes]
    return out


def _common_runs(per_task: Mapping) -> list:
    """The run keys every multi-run row shares (the learned rows' training seeds)."""
    common, first = None, None
    for task, rows in per_task.items():
        for row, runs in rows.items():
            keys = [_run_key(r) for r in runs]
            if len(set(keys)) != len(keys):
                raise ValueError(f"per_task[{task!r}][{row!r}] has duplicate run ids {keys}")
            if len(keys) < 2:
                continue
            if common is None:
                common, first = keys, (task, row)
            elif set(keys) != set(common):
                raise ValueError(
                    f"marl-eval needs the same runs for every algorithm: per_task[{task!r}][{row!r}] has "
                    f"{keys}, per_task[{first[0]!r}][{first[1]!r}] has {common}"
                )
    return common or ["seed_0"]


def _check_names(names: Iterable[str], what: str) -> None:
    """marl-eval lower-cases every key and splits algorithm pairs on commas."""
    names = list(names)
    lower = {}
    for n in names:
        if not isinstance(n, str) or not n:
            raise ValueError(f"{what} names must be non-empty strings, got {n!r}")
        lower.setdefault(n.lower(), []).append(n)
    clash = [v for v in lower.values() if len(v) > 1]
    if clash:
        raise ValueError(f"{what} names {clash} differ only in case (marl-eval lower-cases them)")
    if what == "row":
        commas = [n for n in names if "," in n]
        if commas:
            raise ValueError(f"row names {commas} contain commas (marl-eval splits algorithm pairs on them)")


def marl_eval_json(
    per_task: Mapping[str, Mapping[str, Mapping]], step_count: Mapping[str, int], env_name: str = MARL_EVAL_ENV
) -> dict:
    """The leaderboard's evaluation episodes in marl-eval's raw-data JSON layout.

    The layout (marl-eval's README, "Data Structure for Raw Experiment data", and its
    ``JsonLogger``)::

        {env_name: {task: {row: {run: {
            "step_0": {"step_count": int, metric: [one value per evaluation episode], ...},
            "absolute_metrics": {metric: [one value per evaluation episode], ...}}}}}}

    The leaderboard evaluates only the final policy of a run, so there is one logging step,
    ``step_0``, and ``absolute_metrics`` (the final policy's evaluation) holds the same
    episodes. The metrics are :data:`MARL_EVAL_METRICS`: ``return`` (the episode's mean reward
    with the v0 weights) and the keys of :func:`~.metrics.episode_metrics`. A diverged episode's
    tracking errors stay NaN: ``json.dumps`` writes them as ``NaN``, which Python's ``json``
    (and so marl-eval) reads, strict JSON parsers do not.

    marl-eval needs the same algorithms, runs and steps everywhere, so: every task must have
    the same rows; the rows with several runs (trained seeds) must have the same run ids; a row
    with one run (an analytic, deterministic controller) is repeated under those run ids, which
    is exact for a controller that gives the same episodes whatever the training seed; and
    every run must have the same number of episodes.

    Parameters
    ----------
    per_task : mapping
        ``{task: {row: {run_id: [episode_metrics dict, ...]}}}``; a run id is a string, or an
        integer seed ``k`` written ``seed_k`` (marl-eval's ``JsonLogger`` naming).
    step_count : mapping of str to int
        Row -> its training steps (0 for an analytic row): the ``step_count`` of ``step_0``.
    env_name : str, default :data:`MARL_EVAL_ENV`
        The environment key.

    Returns
    -------
    dict
        The JSON object (write it with :func:`mas_quant_env.files.write_json`).

    Raises
    ------
    ValueError
        If the layout above cannot be met (rows differ between tasks, runs differ between
        multi-run rows, episode counts differ, a name clashes in lower case or a row name
        contains a comma, an episode lacks a metric), or a step count is not a
        non-negative integer.
    KeyError
        If a row has no ``step_count``.
    """
    if not per_task:
        raise ValueError("per_task is empty")
    _check_names(per_task, "task")
    rows = list(next(iter(per_task.values())))
    for task, task_rows in per_task.items():
        if set(task_rows) != set(rows):
            raise ValueError(f"every task needs the same rows: {task!r} has {list(task_rows)}, expected {rows}")
    if not rows:
        raise ValueError("per_task has no row")
    _check_names(rows, "row")
    missing = [r for r in rows if r not in step_count]
    if missing:
        raise KeyError(f"step_count has no entry for rows {missing}")
    for r in rows:
        s = step_count[r]
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ValueError(f"step_count[{r!r}] must be a non-negative integer, got {s!r}")
    common = _common_runs(per_task)
    n_episodes, out = None, {}
    for task, task_rows in per_task.items():
        out[task] = {}
        for row in rows:
            runs = {_run_key(k): v for k, v in task_rows[row].items()}
            if not runs:
                raise ValueError(f"per_task[{task!r}][{row!r}] has no run")
            if len(runs) == 1:  # deterministic: the same episodes under every run id
                (only,) = runs.values()
                runs = dict.fromkeys(common, only)
            out[task][row] = {}
            for run in common:
                values = _episode_values(runs[run], f"per_task[{task!r}][{row!r}][{run!r}]")
                n = len(values["return"])
                if n_episodes is None:
                    n_episodes = n
                elif n != n_episodes:
                    raise ValueError(
                        f"every run needs the same number of episodes: per_task[{task!r}][{row!r}][{run!r}] "
                        f"has {n}, expected {n_episodes}"
                    )
                out[task][row][run] = {
                    "step_0": {"step_count": int(step_count[row]), **values},
                    "absolute_metrics": {k: list(v) for k, v in values.items()},
                }
    return {env_name: out}
