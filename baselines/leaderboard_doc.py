"""The leaderboard's documents: ``leaderboard.md``, its JSON, the marl-eval export, the
performance-profile figures and the README block, from the output of
:func:`~.leaderboard.run_leaderboard` (:func:`publish`) or a recorded ``leaderboard.json``
(:func:`render_recorded`)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from mas_quant_env.files import copy_file, write_json, write_text
from mas_quant_env.tasks import get_task

from .aggregate import marl_eval_json, performance_profile_figure
from .errors import ConfigError
from .leaderboard import (
    LEARNED_KINDS,
    NO_STABLE_TUNING,
    README_MARKERS,
    TRACKS,
    LeaderboardConfig,
    entry_scenario,
    period_text,
    ranked_analytic,
    run_name,
    track_rows,
)
from .metrics import METRIC_LABELS
from .study import check_block, fmt_cell, fmt_value, study_finished, write_block

#: the metrics of an entry's table
TABLE_METRICS = ("rms_error", "max_error", "mean_reward", "energy", "diverged")
TRACK_TITLES = {"same_rate": "same rate", "best_rate": "best rate"}
#: what each track compares
TRACK_TEXT = {
    "same_rate": "every row decides at the learned rows' period, from the information the environment gives",
    "best_rate": "the analytic rows decide at the plant period, where they do best, against the same learned rows",
}
#: file names beside ``leaderboard.md``
MARL_EVAL = "leaderboard_marl_eval.json"
PROFILE = "leaderboard_profile_{track}.png"


def _training_note(out: dict) -> str:
    """How long training took: elapsed in this invocation and summed over the runs' own records."""
    summed = f"{out['wall']['train_runs'] / 60:.1f} min summed over the runs"
    if not out["trained"]:
        return f"all {out['reused']} runs reused from an earlier invocation ({summed} when they were trained)"
    reused = f", {out['reused']} reused" if out["reused"] else ""
    return f"{out['wall']['train'] / 60:.1f} min elapsed ({out['trained']} runs trained{reused}; {summed})"


def _runs_by_task(runs: list, total: int) -> str:
    """``k/total`` for the k ``(training task, seed)`` pairs ``runs``, and their tasks."""
    count: dict = {}
    for task, _ in runs:
        count[task] = count.get(task, 0) + 1
    where = ", ".join(f"{n} `{t}`" for t, n in count.items())
    return f"{len(runs)}/{total}" + (f" ({where})" if where else "")


def _best(rows: list, metric: str, pick) -> str:
    """The best finite value of ``metric`` among ``rows`` and its row's label, or a dash."""
    rows = [r for r in rows if math.isfinite(r["summary"][metric]["mean"])]
    if not rows:
        return "—"
    best = pick(rows, key=lambda r: r["summary"][metric]["mean"])
    return f"{fmt_value(best['summary'][metric]['mean'])} ({best['label']})"


def _protocol(cfg: LeaderboardConfig, out: dict) -> str:
    lab, ev, ps, ks = cfg.learned["label"], cfg.eval_config, cfg.pd_search, cfg.kfilter_search
    seeds = f"{ev.first_seed}–{ev.first_seed + ev.n_seeds - 1}"
    return (
        f"Protocol: every row runs on the same {ev.n_seeds} evaluation seeds {seeds} (paired: the same "
        f"parameter draws, initial states and disturbances), {ev.horizon:g} s episodes, RMS and max tracking "
        f"error |y_i − y_r| over t ≥ {ev.settle:g} s, **reward** −(e² + 0.01 Q²) (the default v0 weights, every "
        "plant period), control energy (1/N) Σ_i ∫Q_i² dt, divergence rate; every row is recorded at the plant "
        f"period dt = 0.01 s whatever its decision period. **{lab}**: `{cfg.learned['config']}` trained on the "
        f"task's own distribution, {cfg.learned['total_timesteps']:,} agent-steps per run, n_copies = "
        f"{cfg.learned['slots']} // N, training seeds {cfg.learned['seeds']}; cells give the mean over training "
        "seeds with a 95 % percentile-bootstrap interval. **Open loop**: the nominal model's inverse dynamics "
        "along the reference (no measurement; errors come from the quantizer, the disturbance, the initial "
        f"state and the drawn parameters), clipped to ±{ps['u_max']:g}. **PD consensus**: u_i = −(kp z_i + kd "
        f"ż_i)/(d_i + h_i), clipped to ±{ps['u_max']:g}, with the (kp, kd) of the grid kp ∈ {ps['kp']}, kd ∈ "
        f"{ps['kd']} (grown past an edge at most {ps['widen']} times, x2 or /2) that has the best reward on the tuning "
        f"seeds {ps['first_seed']}–{ps['first_seed'] + ps['n_seeds'] - 1} without divergence, searched at each "
        f"track's period. **K-filter**: the paper's controller, unsaturated; at the best rate with "
        f"`KFilterBackstepping.{cfg.kfilter['tuning']}` gains, at the same rate with the gains of the "
        f"practical-tuning search run on the task at that period (`{ks['start']}` and {ks['samples']} random "
        f"draws, {ks['refine']} refinements, search seed {ks['seed']}; same tuning seeds and criterion as PD). "
        "A run beats a row if it never diverges and is strictly better on the criterion's metrics than each "
        "row that never diverged (a row that diverges on some episode counts as beaten, a refused row is left "
        "out): `mas_quant_baselines.study.beats`, the rule of the results tables too."
    )


def _summary_table(cfg: LeaderboardConfig, out: dict, track: str) -> list:
    lab, n = cfg.learned["label"], len(cfg.learned["seeds"])
    lines = [
        f"| task | best closed-loop analytic RMS | best closed-loop analytic reward | {lab} RMS | {lab} reward "
        "| own runs beating every analytic row: RMS / reward / both | runs of any task beating every analytic row on both |",
        "|---|---|---|---|---|---|---|",
    ]
    for task in cfg.tasks:
        e = out["tasks"][task]
        rows = track_rows(e, track)
        ok = ranked_analytic(rows)
        own = next(r for r in rows if r["kind"] == "learned")["summary"]
        b = e["tracks"][track]["beats_all"]
        lines.append(
            f"| `{task}` | {_best(ok, 'rms_error', min)} | {_best(ok, 'mean_reward', max)} | "
            f"{fmt_cell(own['rms_error'], 'rms_error')} | {fmt_cell(own['mean_reward'], 'mean_reward')} | "
            f"{b['rms']}/{n} / {b['reward']}/{n} / {b['both']}/{n} | "
            f"{_runs_by_task(b['any_task'], n * len(cfg.tasks))} |"
        )
    return lines


def _entries_of(agg: dict, row: str) -> str:
    """How many of the aggregate's entries a row is aggregated over."""
    return str(len(agg.get("entries_of", {}).get(row, agg["entries"])))


def _left_out(agg: dict) -> list:
    """A note naming the entries the cross-task statistics leave out, and why."""
    if not agg.get("left_out"):
        return []
    why = "; ".join(f"`{e}`: {reason}" for e, reason in agg["left_out"].items())
    return ["", f"Left out of these statistics (the normalized score is undefined there): {why}."]


def _aggregate_section(cfg: LeaderboardConfig, out: dict, track: str, figure: str | None) -> list:
    agg = out.get("aggregate", {}).get(track)
    if not agg or not agg["entries"]:
        return _left_out(agg or {})
    lines = [
        f"Across the {len(agg['entries'])} tasks, {TRACK_TITLES[track]}: interquartile mean (IQM) of the "
        "normalized score (RMS_zero − RMS) / (RMS_zero − RMS_best), where RMS_zero is the task's zero-input row "
        "and RMS_best its best closed-loop analytic row (PD or K-filter) of the track: 0 is no input, 1 as good "
        "as the best closed-loop analytic row, above 1 better (the open loop can score above 1 where the "
        "closed-loop rows track worse than it). A run that diverges on some episode, or a row whose search "
        "found no stable tuning, scores 0; a row the design refuses on a task (the K-filter on a cyclic "
        "graph) is aggregated over the other tasks and compared there only. Intervals: 95 % stratified "
        f"bootstrap over runs within tasks ({agg['reps']} resamples, rliable); a deterministic analytic row "
        "has one run, so its interval is its value. P(> row): probability that a run of the learned row has "
        "a higher normalized score than the analytic row on a task drawn at random (ties count half).",
        "",
        "| row | tasks | runs per task | IQM normalized score [95 % CI] | "
        + " | ".join(f"P(> {a})" for a in agg["analytic"])
        + " |",
        "|---|---|---|---|" + "---|" * len(agg["analytic"]),
    ]
    for row, v in agg["iqm"].items():
        cells = []
        for a in agg["analytic"]:
            p = agg["improvement"].get(row, {}).get(a)
            cells.append("—" if p is None else _interval(p, ".2f"))
        lines.append(
            f"| {row} | {_entries_of(agg, row)} | {agg['runs'][row]} | {_interval(v)} | " + " | ".join(cells) + " |"
        )
    lines += _left_out(agg)
    if figure:
        lines += ["", f"![performance profile, {TRACK_TITLES[track]}]({figure})"]
    return lines


def _entry_table(e: dict, tracks=TRACKS) -> list:
    lines = [
        "| policy | decision period | track | " + " | ".join(METRIC_LABELS[m] for m in TABLE_METRICS) + " |",
        "|" + "---|" * (len(TABLE_METRICS) + 3),
    ]
    for row in e["rows"]:
        reason = row.get("not_applicable")
        cells = (
            [("no stable tuning" if reason.startswith(NO_STABLE_TUNING) else "refused")] * len(TABLE_METRICS)
            if reason
            else [fmt_cell(row["summary"][m], m) for m in TABLE_METRICS]
        )
        where = " + ".join(TRACK_TITLES[t] for t in tracks if t in row["tracks"])
        lines.append(f"| {row['label']} | {row['period']:g} s | {where} | " + " | ".join(cells) + " |")
    return lines


def _entry_notes(out: dict, entry: str, e: dict) -> list:
    lines = []
    for track in TRACKS:
        pd = out["pd_search"][entry][track]
        how = (
            "every grid point diverged on some tuning seed: these diverged least"
            if pd.get("all_diverged")
            else "interior to the searched grid"
            if pd.get("interior")
            else "on the searched grid's edge after the allowed widening"
        )
        lines.append(
            f"PD gains at the {TRACK_TITLES[track]}, (kp, kd) = ({pd['kp']:g}, {pd['kd']:g}): {how} "
            f"(kp ∈ {pd['kp_grid']}, kd ∈ {pd['kd_grid']})."
        )
    kf = out["kfilter_search"][entry]
    if kf.get("gains"):
        lines.append(
            f"K-filter search at the same rate: {kf['bounded']} of {kf['tried']} candidates stayed bounded on "
            f"the tuning seeds; chosen: " + ", ".join(f"{k} = {v:.3g}" for k, v in kf["gains"].items()) + "."
        )
    for row in e["rows"]:
        reason = row.get("not_applicable")
        if reason and reason.startswith(NO_STABLE_TUNING):
            lines.append(f"{row['label']}: {reason}.")
        elif reason:
            # the controller's message ends with an option for direct users; the config has none
            reason = reason.split(": ", 1)[-1].split("; pass allow_cyclic")[0]
            lines.append(f"{row['label']} at {row['period']:g} s is refused on this task: {reason}.")
        elif row["summary"]["diverged"]["mean"] > 0:
            lines.append(
                f"{row['label']} at {row['period']:g} s diverges on {row['summary']['diverged']['mean']:.0%} of "
                "the episodes (its other cells average the episodes that did not)."
            )
    return [x for line in lines for x in ("", line)]


def _imported_protocol(cfg: LeaderboardConfig, out: dict) -> str:
    """One sentence per imported row: what trained it, on what budget and seeds."""
    parts = []
    for row in cfg.imported:
        recs = list(out.get("imported", {}).get(row["label"], {}).values())
        if not recs:
            continue
        c, v = recs[0]["config"], recs[0]["versions"]
        walls = [r["wall_seconds"] / 60 for r in recs]
        trained = (
            f"on {', '.join(f'`{t}`' for t in row['tasks'])}, training seeds {row['seeds']}, "
            f"{_budget(out, row['label'])} agent-steps per run ({min(walls):.1f} to {max(walls):.1f} min each)"
        )
        if recs[0]["backend"] == "benchmarl":
            parts.append(
                f"**{row['label']}**: `{c.get('name')}` ({c.get('algorithm', '').upper()}, BenchMARL "
                f"{v.get('benchmarl')}, torchrl {v.get('torchrl')}) trained outside this command in its own "
                f"environment {trained}, its shared actor exported and evaluated deterministically by the same "
                f"protocol (BenchMARL's own marl-eval JSON of each run: "
                f"`{row['runs']}/<task>/seed<k>/marl_eval.json`)."
            )
            continue
        res = c.get("residual") or {}
        what = f", a residual on `{res['base']}`{_base_gains(res.get('gains') or {})}" if res else ""
        if res.get("base_at_decisions"):
            what += " deciding with the learner"
        if res.get("zero_init"):
            what += ", starting at exactly zero"
        if c.get("mixture"):
            what += (
                f", one policy trained on a mixture of {', '.join(f'`{t}`' for t in c['mixture']['tasks'])} "
                f"({c['mixture']['slots']} slots split equally) and evaluated on every task"
                + (" and the held-out split" if out.get("heldout") else "")
            )
        warm = [r.get("critic_warmup") for r in recs if r.get("critic_warmup")]
        clone = [r.get("imitation") for r in recs if r.get("imitation")]
        if clone:
            what += (
                f", starting from a DAgger clone of `{c['imitation']['expert']}` ({_gains(clone[0]['expert'])}; "
                f"{len(clone[0]['rounds'])} rounds, {clone[0]['agent_steps']:,} agent-steps)"
            )
        if warm:
            of = "the clone" if clone else "the base alone"
            what += f", its critic first fitted on {warm[0]['agent_steps']:,} agent-steps of {of}"
        parts.append(
            f"**{row['label']}**: `{c.get('name')}` (SB3 {str(c.get('algo', '')).upper()}{what}) trained by "
            f"`mas-quant-env train` {trained}, evaluated deterministically by the same protocol."
        )
    return " ".join(parts)


def _gains(expert: dict) -> str:
    """A controller's gains from its description or its config's gains (PD: kp and kd; the
    K-filter: its tuning)."""
    return f"kp {expert['kp']:g}, kd {expert['kd']:g}" if "kp" in expert else f"tuning {expert.get('tuning')}"


def _base_gains(gains: dict) -> str:
    """A residual's base gains as the config gives them (PD: kp and kd; the K-filter's: set in
    the config, named in its file)."""
    if "kp" in gains:
        return f" ({_gains(gains)})"
    return " (with gains set in its config)" if set(gains) - {"max_substep"} else ""


def _budget(out: dict, label: str) -> str:
    """The agent-steps of an imported row's runs (a range if they differ)."""
    steps = sorted({r["agent_steps"] for r in out.get("imported", {}).get(label, {}).values()})
    return " to ".join(f"{n:,}" for n in steps) if steps else "?"


def _imported_section(cfg: LeaderboardConfig, out: dict) -> list:
    """The imported learned rows against the leaderboard's own learned row, per task and across tasks."""
    if not cfg.imported:
        return []
    lab, n = cfg.learned["label"], len(cfg.learned["seeds"])
    lines = [
        "## Learned rows trained outside this command",
        "",
        _imported_protocol(cfg, out),
        "",
        f"Per task: each row's mean over its training seeds [95 % interval], beside {lab} ({n} seeds), "
        "and how many of its runs beat every analytic row of each track on RMS / reward / both.",
        "",
        "| task | row | runs | RMS | reward | beating every analytic row, same rate | beating every analytic row, best rate |",
        "|---|---|---|---|---|---|---|",
    ]
    for task in cfg.tasks:
        e = out["tasks"][task]
        for r in e["rows"]:
            if r["kind"] not in LEARNED_KINDS or not any(task in x["tasks"] for x in cfg.imported):
                continue
            k = len(r["runs"])
            cells = []
            for track in TRACKS:
                t = e["tracks"][track]
                b = t["beats_all"] if r["kind"] == "learned" else t["beats_all_imported"][r["row"]]
                cells.append(f"{b['rms']}/{k} / {b['reward']}/{k} / {b['both']}/{k}")
            s = r["summary"]
            lines.append(
                f"| `{task}` | {r['label']} | {k} | {fmt_cell(s['rms_error'], 'rms_error')} | "
                f"{fmt_cell(s['mean_reward'], 'mean_reward')} | " + " | ".join(cells) + " |"
            )
    agg = out.get("aggregate", {}).get("same_rate", {})
    got = []
    for x in cfg.imported:
        p = agg.get("improvement", {}).get(x["label"], {}).get(lab)
        mine, theirs = agg.get("iqm", {}).get(x["label"]), agg.get("learned_iqm_on_entries_of", {}).get(x["label"])
        if p and mine and theirs:
            period = _row_of(out["tasks"][x["tasks"][0]], x["label"])["period"]
            got.append(
                f"{x['label']} (deciding every {period:g} s) {_interval(mine)} against {lab} {_interval(theirs)} "
                f"on the same {_entries_of(agg, x['label'])} tasks, P({x['label']} > {lab}) = {_interval(p, '.2f')}"
            )
    if got:
        lines += [
            "",
            "Across tasks: IQM of the normalized score of the same-rate track [95 % stratified-bootstrap interval] "
            f"and the probability of improvement over {lab} (deciding every "
            f"{period_text(cfg.tracks['same_rate'])}), as above: " + "; ".join(got) + ".",
        ]
    return lines


def _row_of(entry_out: dict, row: str) -> dict | None:
    """The row named ``row`` of an entry's results (None if the entry has no such row)."""
    return next((r for r in entry_out["rows"] if r["row"] == row), None)


def _rms_cell(summary: dict) -> str:
    """The RMS cell of a row's summary, with its divergence rate when > 0."""
    d = summary["diverged"]["mean"]
    return fmt_cell(summary["rms_error"], "rms_error") + (f" ({d:.0%} div.)" if d > 0 else "")


def _interval(v: list, fmt: str = "") -> str:
    """``value [low, high]``."""
    f = (lambda x: format(x, fmt)) if fmt else fmt_value
    return f"{f(v[0])} [{f(v[1])}, {f(v[2])}]"


def _heldout_section(cfg: LeaderboardConfig, out: dict) -> list:
    from mas_quant_env.heldout import describe

    if not out.get("heldout"):
        return []
    lab = cfg.learned["label"]
    shared = [row["label"] for row in cfg.imported if row.get("shared")]  # a policy for every task
    lines = [
        "## Held-out split",
        "",
        f"{len(out['heldout'])} scenario{'s' if len(out['heldout']) != 1 else ''} drawn by `mas_quant_env.heldout` "
        "(random acyclic graphs with N from 3 to 12, mixed ship and manipulator agents, parameters, quantizer, "
        "disturbance and per-reset spreads from stated ranges) on which no row trains or is tuned: the analytic "
        f"rows are those of `{cfg.heldout_tuned_on}` (its searched gains) applied unchanged, every learned run "
        f"is used as trained. Same rate, RMS error: the best closed-loop analytic row and {lab} trained on each "
        "task"
        + "".join(f", and {label}" for label in shared)
        + " (mean over its training seeds [95 % interval]; divergence rate when > 0).",
        "",
        "| scenario | N | depth | ships / manipulators | best closed-loop analytic RMS | "
        + " | ".join([*(f"trained on `{t}`" for t in cfg.tasks), *shared])
        + " |",
        "|---|---|---|---|---|" + "---|" * (len(cfg.tasks) + len(shared)),
    ]
    for entry, e in out["heldout"].items():
        d = describe(entry_scenario(entry))
        ok = ranked_analytic(track_rows(e, "same_rate"))
        summaries = [out["generalization"][src][entry] for src in cfg.tasks]
        summaries += [_row_of(e, label)["summary"] for label in shared]
        cells = [_rms_cell(s) for s in summaries]
        lines.append(
            f"| `{entry}` | {d['n_agents']} | {d['graph_depth']} | {d['n_ships']} / {d['n_manipulators']} | "
            f"{_best(ok, 'rms_error', min)} | " + " | ".join(cells) + " |"
        )
    agg = out.get("aggregate", {}).get("heldout")
    if agg and agg["entries"]:
        lines += [
            "",
            "Across the held-out scenarios (same rate): IQM of the normalized score [95 % stratified-bootstrap "
            "interval] of each row, as across the tasks.",
            "",
            "| row | scenarios | runs per scenario | IQM normalized score [95 % CI] |",
            "|---|---|---|---|",
        ]
        for row, v in agg["iqm"].items():
            lines.append(f"| {row} | {_entries_of(agg, row)} | {agg['runs'][row]} | {_interval(v)} |")
    return lines + _left_out(agg or {})


def leaderboard_markdown(cfg: LeaderboardConfig, out: dict, figures: dict | None = None) -> str:
    """The leaderboard page; ``figures``: track -> the performance-profile file to show."""
    v, lab = out["versions"], cfg.learned["label"]
    wall = out["wall"]
    figures = figures or {}
    lines = [
        "# Task-suite leaderboard (consensus_tracking_v1)",
        "",
        f"Written by `{out['command']}`; do not edit by hand. Every number below comes from that run.",
        "",
        f"Machine: {v['cpu']}, {v['cpu_count']} cores; torch {v['torch']} CPU, stable-baselines3 "
        f"{v['stable-baselines3']}. Back end: {out['backend']}. Wall time: searches {wall['search'] / 60:.1f} min, "
        f"training {_training_note(out)}, evaluation {wall['eval'] / 60:.1f} min.",
        "",
        _protocol(cfg, out),
        "",
        "Two tracks: **same rate** ("
        + TRACK_TEXT["same_rate"]
        + ") and **best rate** ("
        + TRACK_TEXT["best_rate"]
        + ").",
        "",
        "| task | N | graph depth | purpose |",
        "|---|---|---|---|",
    ]
    for task in cfg.tasks:
        t = get_task(task)
        depth = t.scenario.graph.depth()
        lines.append(f"| `{task}` | {t.scenario.n_agents} | {'cyclic' if depth < 0 else depth} | {t.purpose} |")
    n = len(cfg.learned["seeds"])
    for track in TRACKS:
        lines += [
            "",
            f"## Summary, {TRACK_TITLES[track]}",
            "",
            f"Best closed-loop analytic row of the track by RMS error and by reward (rows that diverge on some "
            f"episode excluded), {lab} trained on the task, how many of the task's {n} training runs beat every "
            "analytic row of the track on RMS error, on reward, and on both, and how many runs of any training "
            "task beat every analytic row on both.",
            "",
            *_summary_table(cfg, out, track),
            "",
            *_aggregate_section(cfg, out, track, figures.get(track)),
        ]
    for task in cfg.tasks:
        e = out["tasks"][task]
        lines += [
            "",
            f"## `{task}`",
            "",
            get_task(task).purpose + ".",
            "",
            *_entry_table(e),
            *_entry_notes(out, task, e),
        ]
    lines += ["", *_imported_section(cfg, out)] if cfg.imported else []
    lines += ["", *_heldout_section(cfg, out)]
    lines += [
        "",
        "## Generalization",
        "",
        f"RMS tracking error of {lab} trained on the row's task and evaluated on the column's task "
        "(mean over training seeds [95 % interval]; divergence rate in parentheses when > 0). The diagonal "
        "is the leaderboard's own row.",
        "",
        "| trained on \\ evaluated on | " + " | ".join(f"`{t}`" for t in cfg.tasks) + " |",
        "|" + "---|" * (len(cfg.tasks) + 1),
    ]
    for src in cfg.tasks:
        lines.append(
            f"| `{src}` | " + " | ".join(_rms_cell(out["generalization"][src][dst]) for dst in cfg.tasks) + " |"
        )
    for row in cfg.imported:  # one policy for every task (trained on a mixture): a row of its own
        if row.get("shared"):
            rows = [_row_of(out["tasks"][dst], row["label"]) for dst in cfg.tasks]
            cells = ["" if r is None else _rms_cell(r["summary"]) for r in rows]
            lines.append(f"| {row['label']} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Reproducing a row",
        "",
        "`leaderboard.json` beside this file records every run's resolved config and its SHA-256, seed, "
        "commit, package versions, CPU, wall time and agent-steps, the searches' every point, and every "
        f"episode's metrics; `{MARL_EVAL}` holds the episodes in marl-eval's format (every row that runs "
        "on every entry: marl-eval needs the same rows everywhere, so the K-filter rows, refused on cyclic "
        "graphs, are not in it). `mas-quant-env leaderboard --only TASK:ROW` re-runs one row of one task "
        "(its search, or its training on every seed) and compares its numbers with this recording, e.g. "
        f'`mas-quant-env leaderboard --only "paper:{lab}"`. The rows\' ids: '
        + ", ".join(f"`{r['row']}`" for r in out["tasks"][cfg.tasks[0]]["rows"])
        + ".",
        "",
    ]
    return "\n".join(lines)


def leaderboard_readme(cfg: LeaderboardConfig, out: dict) -> str:
    """The per-task summary table for a README: per track the best analytic row and the learned
    row of each task, with the command, machine and budget they come from."""
    lab, n, v, ev = cfg.learned["label"], len(cfg.learned["seeds"]), out["versions"], cfg.eval_config
    same, best = period_text(cfg.tracks["same_rate"]), period_text(cfg.tracks["best_rate"])
    lines = [
        f"<!-- written by `{out['command']}`; edit baselines/leaderboard_doc.py, not this block -->",
        "",
        f"| task | N | what makes it hard | {lab} RMS [95 % CI] | best closed-loop analytic RMS, same rate | "
        f"runs beating every analytic row on both, same rate | best closed-loop analytic RMS, best rate | "
        f"runs beating every analytic row on both, best rate |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for task in cfg.tasks:
        t, e = get_task(task), out["tasks"][task]
        own = next(r for r in e["rows"] if r["kind"] == "learned")["summary"]
        cells = []
        for track in TRACKS:
            ok = ranked_analytic(track_rows(e, track))
            cells += [_best(ok, "rms_error", min), f"{e['tracks'][track]['beats_all']['both']}/{n}"]
        lines.append(
            f"| `{task}` | {t.scenario.n_agents} | {t.purpose} | {fmt_cell(own['rms_error'], 'rms_error')} | "
            + " | ".join(cells)
            + " |"
        )
    lines += [
        "",
        f"RMS tracking error over t ≥ {ev.settle:g} s, {ev.n_seeds} evaluation seeds; {lab} is "
        f"`{cfg.learned['config']}` trained on the task ({cfg.learned['total_timesteps']:,} agent-steps per run, "
        f"{n} training seeds: mean and 95 % bootstrap interval), deciding every "
        f"{same}; the analytic rows decide every {same} (same rate) or {best} (best rate); a run beats every analytic row "
        "of a track when it never diverges and has a lower RMS error and a higher reward −(e² + 0.01 Q²) "
        f"than its zero input, open loop, PD and K-filter; measured on {v['cpu']}, {v['cpu_count']} cores.",
    ]
    if cfg.imported:
        lines += [
            "",
            "| other learned row (trained outside this command) | decides every | agent-steps per run | "
            "RMS per task (runs beating every analytic row of the track at its rate, on both; a residual "
            "row whose base acts every plant period: the best-rate track) |",
            "|---|---|---|---|",
        ]
    for row in cfg.imported:
        cells = []
        for task in row["tasks"]:
            r = _row_of(out["tasks"][task], row["label"])
            track = own_track(cfg, r["period"], _base_every_plant_period(out, row["label"]))
            b = out["tasks"][task]["tracks"][track]["beats_all_imported"][row["label"]]["both"]
            cells.append(f"`{task}` {fmt_value(r['summary']['rms_error']['mean'])} ({b}/{len(row['seeds'])})")
        lines.append(
            f"| {row['label']} | {r['period']:g} s | {_budget(out, row['label'])} | " + ", ".join(cells) + " |"
        )
    return "\n".join(lines)


def _base_every_plant_period(out: dict, label: str) -> bool:
    """Whether imported row ``label`` is a residual whose analytic base acts every plant period
    (not only at the learner's decisions, ``base_at_decisions``), from its records."""
    return any(
        (res := (r.get("config") or {}).get("residual")) and not res.get("base_at_decisions")
        for r in out.get("imported", {}).get(label, {}).values()
    )


def own_track(cfg: LeaderboardConfig, period: float, base_every_plant_period: bool = False) -> str:
    """The track whose analytic rows decide at ``period`` (s): a learned row's like-for-like
    comparison (the same-rate track when neither does). A residual row whose base acts every
    plant period changes its input there: the best-rate track."""
    if base_every_plant_period:
        return "best_rate"
    for track in ("best_rate", "same_rate"):
        if abs(period - cfg.tracks[track] * 0.01) < 1e-9:
            return track
    return "same_rate"


def marl_eval_export(cfg: LeaderboardConfig, out: dict) -> dict:
    """The episodes of every row on every entry in marl-eval's JSON format
    (:func:`~.aggregate.marl_eval_json`): the analytic rows by their names (one run) and
    ``<label> [trained on <task>]`` for the learned runs of each task (one run per training
    seed). marl-eval needs the same rows on every task, so a row refused on some entry (the
    K-filter on a cyclic graph) is left out."""
    lab = cfg.learned["label"]
    entries = {**out["tasks"], **out.get("heldout", {})}
    ran = [
        {r["row"] for r in e["rows"] if r["kind"] not in LEARNED_KINDS and not r.get("not_applicable")}
        for e in entries.values()
    ]
    common = set.intersection(*ran)
    per_entry = {}
    for entry, e in entries.items():
        rows = {r["row"]: {0: e["per_seed"][r["row"]]} for r in e["rows"] if r["row"] in common}
        for src in cfg.tasks:
            runs = {s: e["per_seed"][run_name(lab, src, s)] for s in cfg.learned["seeds"]}
            rows[f"{lab} [trained on {src}]"] = runs
        per_entry[entry] = rows
    steps = {name: 0 for name in per_entry[next(iter(per_entry))]}
    for src in cfg.tasks:  # the agent-steps each task's runs trained (whole rollouts, the same for every seed)
        steps[f"{lab} [trained on {src}]"] = max(
            out["runs"][f"{src}/seed{s}"]["agent_steps"] for s in cfg.learned["seeds"]
        )
    return marl_eval_json(per_entry, steps)


def write_documents(cfg: LeaderboardConfig, out: dict) -> str:
    """Write ``leaderboard.md``, ``leaderboard.json``, the marl-eval export and the
    performance-profile figures under ``cfg.out_dir``, their copies beside ``cfg.docs`` and the
    README block at ``cfg.readme``; returns the Markdown page."""
    out_dir = Path(cfg.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "leaderboard.json", out, indent=1, default=float)
    write_json(out_dir / MARL_EVAL, marl_eval_export(cfg, out), indent=None, default=float)  # a data file
    figures = {}
    for track in TRACKS:
        agg = out.get("aggregate", {}).get(track)
        name = PROFILE.format(track=track)
        if agg and agg["entries"]:
            scores = {row: np.asarray(v) for row, v in agg["scores"].items()}
            scores = {row: v[:, np.isfinite(v).all(axis=0)] for row, v in scores.items()}  # its own tasks
            performance_profile_figure(scores, out_dir / name, reps=agg["reps"], seed=cfg.stats["seed"])
            figures[track] = name
    text = leaderboard_markdown(cfg, out, figures)
    write_text(out_dir / "leaderboard.md", text)
    if cfg.docs:
        docs = Path(cfg.docs)
        docs.parent.mkdir(parents=True, exist_ok=True)
        write_text(docs, text)
        for name in ("leaderboard.json", MARL_EVAL, *figures.values()):
            copy_file(out_dir / name, docs.parent / (docs.stem + name[len("leaderboard") :]))
        print(f"[leaderboard] wrote {docs} and {docs.with_suffix('.json')}", flush=True)
    if cfg.readme:
        write_block(Path(cfg.readme), leaderboard_readme(cfg, out), "leaderboard", README_MARKERS, "leaderboard.readme")
    return text


def publish(cfg: LeaderboardConfig, out: dict) -> str:
    """Write the documents of a finished :func:`~.leaderboard.run_leaderboard`, mark its output
    folder finished and print the page; returns it."""
    text = write_documents(cfg, out)
    study_finished(Path(cfg.out_dir))
    print(text)
    return text


def render_recorded(cfg: LeaderboardConfig, path) -> dict:
    """Rewrite the documents of a recorded ``leaderboard.json`` without training or evaluating:
    the numbers and the protocol are the recording's, the output paths (``out_dir``, ``docs``,
    ``readme``, ``ship``) ``cfg``'s."""
    try:
        out = json.loads(Path(path).read_text(encoding="utf-8"))
        recorded = LeaderboardConfig.from_dict(
            {**out["config"], "out_dir": cfg.out_dir, "docs": cfg.docs, "readme": cfg.readme, "ship": ""}
        )
        for key in ("command", "versions", "tasks", "generalization", "pd_search", "kfilter_search", "wall", "runs"):
            out[key]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"--from-json: {path} is not a leaderboard.json ({type(exc).__name__}: {exc})") from None
    if cfg.readme:
        check_block(Path(cfg.readme), README_MARKERS, "leaderboard.readme")  # before anything is written
    write_documents(recorded, out)
    return out
