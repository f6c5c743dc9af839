"""What the results study and the leaderboard share: planning runs, summaries, cells, blocks.

:mod:`.run_results` (``mas-quant-env results``) and :mod:`.leaderboard`
(``mas-quant-env leaderboard``) are two studies of the same shape: plan the training runs
(keep finished ones, resume interrupted ones), train, evaluate, summarize every row over its
runs, and write Markdown documents and a README block. This module holds what both use, so
that neither imports the other:

- planning: :func:`plan_runs` (with :func:`reusable` and :func:`resumable`),
  :func:`fresh_run_dir`, and the ``in_progress.json`` marker of an unfinished invocation
  (:func:`study_started`, :func:`study_finished`);
- summaries: :func:`run_summary` (mean, bootstrap interval and IQM over runs) and
  :func:`beats`, the one rule of what "a run beats a reference" means;
- cells: :func:`fmt_value`, :func:`fmt_cell`;
- README blocks: :func:`readme_block`, :func:`check_block`, :func:`write_block`.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

from mas_quant_env.files import write_json, write_text

from . import checkpoint
from .errors import ConfigError
from .metrics import METRICS, aggregate
from .sb3 import read_run_config, run_complete
from .stats import seed_summary

#: the lines around the results README block (the default markers of the block helpers)
README_BEGIN, README_END = "<!-- results: begin -->", "<!-- results: end -->"
#: the file a study keeps in its output folder while it runs (removed when it finishes)
IN_PROGRESS = "in_progress.json"


# ---------------------------------------------------------------------------- planning runs
def fresh_run_dir(path: Path) -> Path:
    """Remove a previous run folder at ``path`` (only if it is one) so the run is fresh."""
    if path.exists():
        if not (path / "config.toml").is_file():
            raise FileExistsError(f"{path} exists and is not a run folder; refusing to replace it")
        shutil.rmtree(path)
    return path


def _same_config(run_dir: Path, config) -> bool:
    """``run_dir`` was started with exactly ``config`` (where it was written, the progress bar
    and how often it checkpoints aside)."""
    try:
        trained = read_run_config(run_dir).to_dict()
    except ConfigError:  # no config.toml, or written by an older version whose keys no longer all exist
        return False
    ignored = {"progress_bar": None, "out_dir": None, "checkpoint_every": None}
    return {**trained, **ignored} == {**config.to_dict(), **ignored}


def reusable(run_dir: Path, config) -> bool:
    """A finished run folder (:func:`~.sb3.run_complete`) trained with exactly ``config``."""
    return run_complete(run_dir) and _same_config(run_dir, config)


def resumable(run_dir: Path, config) -> bool:
    """An interrupted run folder started with exactly ``config`` that has a checkpoint."""
    return not run_complete(run_dir) and checkpoint.latest(run_dir) is not None and _same_config(run_dir, config)


def study_started(out: Path, config: dict, tag: str) -> bool:
    """Record that a study with ``config`` runs in ``out``; True if the last invocation there
    was the same study and did not finish (its finished runs are then kept and its interrupted
    ones resumed, whatever ``reuse_trained`` says)."""
    marker = out / IN_PROGRESS
    try:
        previous = json.loads(marker.read_text())
    except (OSError, ValueError):
        previous = None
    cont = previous == json.loads(json.dumps(config, default=str))
    if cont:
        print(
            f"[{tag}] continuing the interrupted invocation in {out}: finished runs are kept, "
            f"interrupted ones resume from their last checkpoint",
            flush=True,
        )
    write_json(marker, config, default=str)
    return cont


def study_finished(out: Path) -> None:
    """The study in ``out`` is complete: the next invocation starts anew."""
    (out / IN_PROGRESS).unlink(missing_ok=True)


def plan_runs(configs: dict, reuse: bool, tag: str) -> tuple[dict, list]:
    """Row -> its run folders (``<out_dir>/seed<k>`` of each config), and the ``(row, config,
    folder, resume)`` of the runs to train: all of them, but with ``reuse`` those
    :func:`reusable` ones are kept and the :func:`resumable` ones resume from their checkpoint
    (each reuse or resume is printed with ``[tag]``)."""
    run_dirs = {row: [Path(tc.out_dir) / f"seed{tc.seed}" for tc in tcs] for row, tcs in configs.items()}
    todo = []
    for row, tcs in configs.items():
        for tc, d in zip(tcs, run_dirs[row]):
            if reuse and reusable(d, tc):
                print(f"[{tag}] reusing trained {row} seed {tc.seed} in {d}", flush=True)
            elif reuse and resumable(d, tc):
                print(f"[{tag}] {row} seed {tc.seed} resumes from {checkpoint.latest(d)}", flush=True)
                todo.append((row, tc, d, True))
            else:
                todo.append((row, tc, d, False))
    return run_dirs, todo


# ---------------------------------------------------------------------------- summaries
def run_summary(per_seed: dict, names: list) -> dict:
    """``metric -> {mean, ci, iqm, n_runs}`` (:func:`~.stats.seed_summary`) over the runs ``names``,
    from ``per_seed[name]``, each run's per-episode metrics. A run's value is its
    :func:`~.metrics.aggregate` mean (over the episodes that did not diverge); the IQM pools
    those episodes of all runs; ``diverged`` is the rate over all episodes."""
    means = [aggregate(per_seed.get(p, [])) for p in names]
    out = {}
    for m in METRICS:
        eps = [e[m] for p in names for e in per_seed.get(p, []) if m == "diverged" or not e["diverged"]]
        out[m] = seed_summary([a[m][0] for a in means], eps)
    return out


#: what "lower is better" means for :func:`beats`; every other metric is better higher
LOWER_IS_BETTER = ("rms_error", "max_error", "energy", "diverged")


def beats(run: dict, references: list, metrics=("rms_error", "mean_reward")) -> bool:
    """Whether one run beats every reference on every metric of ``metrics``.

    The single rule of the results tables and the leaderboard. ``run`` and each reference
    are :func:`run_summary` results over one run (``metric -> {"mean", ...}``; the mean is
    that run's mean over its evaluation episodes). The run beats them if it never diverged
    (its ``diverged`` mean is 0; NaN, no episode, is not 0) and, against each reference that
    never diverged, is strictly better on each metric: lower ``rms_error`` (and the other
    :data:`LOWER_IS_BETTER` metrics), higher ``mean_reward``. A reference that diverged on
    some episode is beaten by any run that never did (its means average only the episodes
    that survived, so comparing them would reward the divergence). A NaN on either side is
    not better, so a run with a NaN metric beats no one. A reference that did not run (a
    refused design) is not in ``references``.
    """
    if run["diverged"]["mean"] != 0:
        return False
    for ref in references:
        if ref["diverged"]["mean"] > 0:
            continue
        for m in metrics:
            mine, theirs = run[m]["mean"], ref[m]["mean"]
            if not (mine < theirs if m in LOWER_IS_BETTER else mine > theirs):
                return False
    return True


# ---------------------------------------------------------------------------- cells
def fmt_value(v: float) -> str:
    """Three significant digits (two-digit exponent below 1e-3); a dash when not finite."""
    if not math.isfinite(v):
        return "—"
    return f"{v:.3g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.2e}"


def fmt_cell(s: dict, metric: str, n_runs: int = 1) -> str:
    """Mean [95 % interval]; ``(k/n runs)`` when only k of the row's n runs have a value (the
    others diverged on every evaluation episode)."""
    if metric == "diverged":
        return f"{s['mean']:.0%}" if math.isfinite(s["mean"]) else "—"
    cell = (
        fmt_value(s["mean"])
        if s["n_runs"] <= 1
        else f"{fmt_value(s['mean'])} [{fmt_value(s['ci'][0])}, {fmt_value(s['ci'][1])}]"
    )
    return cell + (f" ({s['n_runs']}/{n_runs} runs)" if 0 < s["n_runs"] < n_runs else "")


# ---------------------------------------------------------------------------- README blocks
def readme_block(
    path: Path, text: str, markers: tuple = (README_BEGIN, README_END), key: str = "results.readme"
) -> str:
    """``path``'s content with the lines between the begin line and the end line of ``markers``
    replaced by ``text``; ConfigError (naming ``key``) unless each marker is a whole line once,
    in that order."""
    begin_mark, end_mark = markers
    with open(path, encoding="utf-8", newline="") as f:  # keep the file's line endings
        lines = f.read().splitlines(keepends=True)
    begin = [k for k, line in enumerate(lines) if line.strip() == begin_mark]
    end = [k for k, line in enumerate(lines) if line.strip() == end_mark]
    if len(begin) != 1 or len(end) != 1 or end[0] < begin[0]:
        raise ConfigError(
            f"{key}: {path} needs one line {begin_mark!r} followed by one line {end_mark!r} around the block to replace"
        )
    nl = "\r\n" if lines[begin[0]].endswith("\r\n") else "\n"
    body = nl.join(text.rstrip("\n").split("\n")) + nl
    return "".join(lines[: begin[0] + 1]) + body + "".join(lines[end[0] :])


def check_block(path: Path, markers: tuple = (README_BEGIN, README_END), key: str = "results.readme") -> None:
    """Before any work: ConfigError (naming ``key``) if ``path`` exists without its markers."""
    if path.is_file():
        readme_block(path, "", markers, key)


def write_block(
    path: Path, text: str, tag: str, markers: tuple = (README_BEGIN, README_END), key: str = "results.readme"
) -> None:
    """Replace ``path``'s marked block by ``text`` (:func:`readme_block`), keeping the rest and
    its line endings; a missing file (a run outside a checkout) is reported with ``[tag]``."""
    if not path.is_file():
        print(f"[{tag}] {path} not found: its {tag} block is not updated", flush=True)
        return
    doc = readme_block(path, text, markers, key)
    write_text(path, doc, newline="")
    print(f"[{tag}] README block replaced in {path}", flush=True)
