"""Evaluation: any set of policies on the same seeds, scenarios and control period.

:func:`evaluate` runs every policy through :class:`mas_quant_env.vec_env.ConsensusVecEnv`
with one copy per seed (copy b is seeded ``first_seed + b``, so each policy sees exactly the
same episode draws: parameters, initial states, disturbance phases), for ``horizon`` seconds
at the scenario's control period. Analytic controllers act on the raw input (env
``u_max=None``; with ``saturate_analytic`` their input is clipped to the learners' ``u_max``),
learned policies through their own observation options. Reward weights are the same for all.

:func:`write_results` writes ``results.md`` (Markdown tables), ``results.json`` (per-seed and
aggregated metrics), ``tracking_error.png`` and ``metrics.png`` into a folder.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import ConfigError, EvalConfig, cli_errors
from .metrics import HIGHER_IS_BETTER, METRIC_LABELS, METRICS, Trajectory, aggregate, episode_metrics
from .policies import Policy, build_policy, describe
from .scenarios import build_scenario, default_eval_scenarios

REWARD_KEYS = ("tracking_weight", "input_weight")


class NotApplicable(ValueError):
    """A policy refuses a scenario (e.g. the K-filter design on a cyclic graph, errata E28)."""


@dataclass
class EvalResult:
    """Everything an evaluation produced.

    Attributes
    ----------
    policies : list of str
        Row names, in order.
    scenarios : list of str
        Column names, in order.
    per_seed : dict
        ``per_seed[policy][scenario]`` = list of metric dicts, one per seed.
    summary : dict
        ``summary[policy][scenario][metric]`` = (mean, std) over seeds.
    trajectories : dict
        ``trajectories[policy][scenario]`` = list of :class:`Trajectory`, one per seed.
    seeds : list of int
    settings : dict
        Horizon, settle window, dt, env options, policy descriptions, wall times.
    """

    policies: list
    scenarios: list
    per_seed: dict
    summary: dict
    trajectories: dict
    seeds: list
    settings: dict = field(default_factory=dict)

    def table(self, scenario: str) -> str:
        return metrics_table(self, scenario)

    def to_json(self) -> dict:
        return {"policies": self.policies, "scenarios": self.scenarios, "seeds": self.seeds,
                "settings": self.settings, "summary": self.summary, "per_seed": self.per_seed}


def rollout(policy: Policy, scenario, seeds: list, horizon: float, env_options: dict | None = None,
            reward_weights: dict | None = None, saturate_u_max: float | None = None) -> list:
    """Run ``policy`` on one copy per seed for ``horizon`` seconds; one Trajectory per seed.

    Seeds must be consecutive (copy b is seeded ``seeds[0] + b``). An episode ends early only
    if it diverges, or if the policy returns a non-finite input (counted as divergence).
    """
    from mas_quant_env.vec_env import ConsensusVecEnv

    seeds = list(seeds)
    if seeds != list(range(seeds[0], seeds[0] + len(seeds))):
        raise ValueError(f"seeds must be consecutive integers, got {seeds}")
    b, n, dt = len(seeds), scenario.n_agents, scenario.dt
    n_steps = int(round(horizon / dt))
    if n_steps < 1:
        raise ValueError(f"horizon must cover at least one control period ({dt} s), got {horizon}")
    opts = dict(env_options or {})
    if policy.raw:
        opts.pop("observation", None)
        opts.pop("history", None)
        opts["u_max"] = None
    for k in ("observation", "history", "u_max"):
        if k in policy.env_options and not policy.raw:
            opts[k] = policy.env_options[k]
    opts.update(reward_weights or {})
    try:
        policy.reset(scenario, b)
    except ValueError as exc:
        raise NotApplicable(f"{policy.name}: {exc}") from exc
    venv = ConsensusVecEnv(b, scenario=scenario, max_cycles=n_steps + 1, **opts)
    venv.seed(seeds[0])
    obs = venv.reset()
    policy.reset(scenario, b)
    t = np.arange(n_steps) * dt
    y = np.full((b, n_steps, n), np.nan)
    q = np.full((b, n_steps, n), np.nan)
    rew = np.full((b, n_steps, n), np.nan)
    length = np.full(b, n_steps)
    alive = np.ones(b, dtype=bool)
    for k in range(n_steps):
        meas = venv.measurements()
        y[alive, k] = meas["y"][alive]
        a = np.asarray(policy.act(obs, meas), dtype=np.float64).reshape(b, n)
        if policy.raw and saturate_u_max is not None:
            a = np.clip(a, -saturate_u_max, saturate_u_max)
        bad = alive & ~np.all(np.isfinite(a), axis=1)
        if bad.any():  # controller blew up: the episode counts as diverged at this step
            length[bad] = k
            alive &= ~bad
        a = np.where(alive[:, None] & np.isfinite(a), a, 0.0)
        obs, r, done, _ = venv.step(a.reshape(b * n, 1))
        sm = venv.step_metrics()
        q[alive, k] = sm["quantized_input"][alive]
        rew[alive, k] = r.reshape(b, n)[alive]
        ended = alive & done.reshape(b, n).any(axis=1)
        length[ended] = k + 1
        alive &= ~ended
        if not alive.any():
            break
    ref = scenario.reference.evaluate(t)[0]
    out = []
    for c in range(b):
        m = length[c]
        out.append(Trajectory(t[:m], y[c, :m], ref[:m], q[c, :m], rew[c, :m], dt,
                              diverged=bool(m < n_steps)))
    venv.close()
    return out


def evaluate(policies: list, scenarios: dict, seeds: list, horizon: float = 10.0, settle: float = 5.0,
             env_options: dict | None = None, reward_weights: dict | None = None,
             saturate_u_max: float | None = None, threads: int = 1) -> EvalResult:
    """Evaluate every policy on every scenario and seed.

    Parameters
    ----------
    policies : list of Policy
        Names must be unique (they label the rows).
    scenarios : dict
        Column name -> :class:`mas_quant_env.Scenario`. All must have the same dt.
    seeds : list of int
        Consecutive episode seeds, the same for every policy and scenario.
    horizon, settle : float
        Episode length and settling window (seconds).
    env_options : dict
        Environment options for the learned policies not set by the policy itself.
    reward_weights : dict
        ``tracking_weight`` / ``input_weight`` for every policy (mean reward comparable).
    saturate_u_max : float, optional
        Clip the analytic controllers' input to this bound.
    threads : int
        torch threads for the learned policies' inference.
    """
    from .train import set_threads

    set_threads(threads)
    names = [p.name for p in policies]
    if len(set(names)) != len(names):
        raise ValueError(f"policy names must be unique, got {names}")
    if not scenarios:
        raise ValueError("need at least one scenario")
    dts = {sc.dt for sc in scenarios.values()}
    if len(dts) != 1:
        raise ValueError(f"every scenario must use the same control period dt, got {sorted(dts)}")
    if not 0 <= settle < horizon:
        raise ValueError(f"settle must be in [0, horizon={horizon}), got {settle}")
    per_seed, summary, trajs, wall, skipped = {}, {}, {}, {}, {}
    for p in policies:
        per_seed[p.name], summary[p.name], trajs[p.name], wall[p.name] = {}, {}, {}, {}
        for sname, sc in scenarios.items():
            t0 = time.perf_counter()
            try:
                tr = rollout(p, sc, seeds, horizon, env_options, reward_weights, saturate_u_max)
            except NotApplicable as exc:  # reported as "n/a" in the tables
                skipped.setdefault(p.name, {})[sname] = str(exc)
                per_seed[p.name][sname] = []
                summary[p.name][sname] = {m: (float("nan"), float("nan")) for m in METRICS}
                trajs[p.name][sname] = []
                continue
            wall[p.name][sname] = round(time.perf_counter() - t0, 2)
            ms = [episode_metrics(x, settle) for x in tr]
            per_seed[p.name][sname] = ms
            summary[p.name][sname] = aggregate(ms)
            trajs[p.name][sname] = tr
    settings = {"horizon": horizon, "settle": settle, "dt": dts.pop(), "seeds": list(seeds),
                "env_options": env_options or {}, "reward_weights": reward_weights or {},
                "saturate_u_max": saturate_u_max, "policies": [describe(p) for p in policies],
                "scenarios": {k: v.to_dict() for k, v in scenarios.items()},
                "rollout_wall_seconds": wall, "not_applicable": skipped}
    return EvalResult(names, list(scenarios), per_seed, summary, trajs, list(seeds), settings)


# ---------------------------------------------------------------------------- tables
def _num(v: float, digits: int) -> str:
    a = abs(v)
    if a == 0:
        return "0"
    if a >= 1e5 or a < 1e-3:
        return f"{v:.{max(digits - 1, 0)}e}"
    return f"{v:.{digits}g}" if a < 10 ** digits else f"{v:.0f}"


def _fmt(mean: float, std: float, metric: str) -> str:
    """``mean ± std`` with 3 significant digits for the mean and 2 for the spread."""
    if not math.isfinite(mean):
        return "—"
    if metric == "diverged":
        return f"{mean:.0%}"
    return f"{_num(mean, 3)} ± {_num(std, 2)}"


def metrics_table(result: EvalResult, scenario: str) -> str:
    """Markdown table for one scenario: rows policies, columns metrics (mean ± std over seeds).

    The best mean of each column (lowest; highest for the reward) is in bold.
    """
    head = "| policy | " + " | ".join(METRIC_LABELS[m] for m in METRICS) + " |"
    lines = [head, "|" + "---|" * (len(METRICS) + 1)]
    best = {}
    for m in METRICS:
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


def generalization_table(result: EvalResult, metric: str = "rms_error") -> str:
    """Markdown table: rows policies, one column per scenario, cell = metric mean ± std
    (and the divergence rate when nonzero)."""
    lines = ["| policy | " + " | ".join(result.scenarios) + " |",
             "|" + "---|" * (len(result.scenarios) + 1)]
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


def results_markdown(result: EvalResult, title: str = "Evaluation") -> str:
    st = result.settings
    seeds = result.seeds
    out = [f"# {title}", "",
           f"Seeds {seeds[0]}–{seeds[-1]} ({len(seeds)} episodes per policy and scenario), "
           f"horizon {st['horizon']:g} s at dt = {st['dt']:g} s, RMS / max error over "
           f"t ≥ {st['settle']:g} s; mean ± std over seeds (divergence: rate over seeds; other "
           f"metrics over non-diverged seeds). Best mean per column in bold.", ""]
    out += [f"## Generalization: RMS tracking error per scenario", "", generalization_table(result), ""]
    for s in result.scenarios:
        out += [f"## Scenario `{s}`", "", metrics_table(result, s), ""]
    for p, d in result.settings.get("not_applicable", {}).items():
        for s, why in d.items():
            out.append(f"- n/a: `{p}` on `{s}`: {why}")
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------- plots
def plot_tracking_error(result: EvalResult, path, scenario: str | None = None, seed: int | None = None):
    """Tracking error y_i - y_r over time, one panel per policy, on one seed.

    Each panel has its own y range (errors differ by orders of magnitude between policies);
    the panel title gives the episode's RMS error after the settling window.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    fig.suptitle(f"Tracking error, scenario '{scenario}', seed {seed} (note the different y ranges)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_metrics(result: EvalResult, path, metrics=("rms_error", "max_error", "energy", "switch_rate",
                                                    "mean_reward", "diverged")):
    """Bar chart: one panel per metric, grouped by scenario, one bar per policy (± std)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_m = len(metrics)
    cols = 3
    rows = math.ceil(n_m / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    n_p, n_s = len(result.policies), len(result.scenarios)
    width = 0.8 / n_p
    x = np.arange(n_s)
    for ax, m in zip(axes.ravel(), metrics):
        for k, p in enumerate(result.policies):
            mean = np.array([result.summary[p][s][m][0] for s in result.scenarios])
            std = np.array([result.summary[p][s][m][1] for s in result.scenarios])
            ax.bar(x + (k - (n_p - 1) / 2) * width, np.nan_to_num(mean), width,
                   yerr=None if m == "diverged" else np.nan_to_num(std), label=p, capsize=2,
                   color=f"C{k}")
        ax.set_xticks(x, result.scenarios, fontsize=8)
        scale = {"rms_error": "log", "max_error": "log", "energy": "symlog",
                 "mean_reward": "symlog"}.get(m, "linear")
        ax.set_title(METRIC_LABELS[m] + (f" ({scale})" if scale != "linear" else ""), fontsize=9)
        if scale == "log":
            ax.set_yscale("log")
        elif scale == "symlog":
            ax.set_yscale("symlog", linthresh=1.0 if m == "energy" else 0.1)
        if m == "diverged":
            ax.set_ylim(0, 1)
        ax.grid(alpha=0.3, axis="y")
    for ax in axes.ravel()[n_m:]:
        ax.axis("off")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(n_p, 4), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.04 + 0.03 * math.ceil(n_p / 4), 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_results(result: EvalResult, out_dir, title: str = "Evaluation", plot_scenario=None,
                  plot_seed=None) -> Path:
    """results.md, results.json, tracking_error.png, metrics.png into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.md").write_text(results_markdown(result, title))
    (out / "results.json").write_text(json.dumps(result.to_json(), indent=1, default=_json_default))
    plot_tracking_error(result, out / "tracking_error.png", plot_scenario, plot_seed)
    plot_metrics(result, out / "metrics.png")
    return out


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


# ---------------------------------------------------------------------------- config-driven
def evaluate_config(cfg: EvalConfig, policy_specs: list, out_dir=None, title="Evaluation"):
    """Build policies and scenarios from an EvalConfig, evaluate, optionally write results.

    ``policy_specs``: names (``zero``, ``pd``, ``kfilter``...) or run folders. Learned
    policies take env options from their own run config; ``cfg.env`` applies on top for
    reward weights. The ``train`` scenario column comes from ``cfg.train_scenario``, else
    from the first run folder's training scenario.
    """
    policies = [build_policy(s, cfg) for s in policy_specs]
    train_spec = dict(cfg.train_scenario)
    runs = [p for p in policies if not p.raw]
    if not train_spec and runs:
        train_spec = dict(runs[0].config.scenario)
    specs = cfg.scenarios or default_eval_scenarios(train_spec)
    scenarios = {k: build_scenario(v) for k, v in specs.items()}
    env = dict(cfg.env)
    weights = {k: env.pop(k) for k in REWARD_KEYS if k in env}
    u_max = None
    if cfg.saturate_analytic:
        caps = {p.env_options.get("u_max", 10.0) for p in runs} or {env.get("u_max", 10.0)}
        if len(caps) != 1:
            raise ConfigError(f"eval.saturate_analytic needs one u_max for all learned policies, got {caps}")
        u_max = caps.pop()
    res = evaluate(policies, scenarios, cfg.seeds, cfg.horizon, cfg.settle, env, weights, u_max)
    res.settings["scenario_specs"] = specs
    if out_dir is not None:
        write_results(res, out_dir, title, cfg.plot_scenario, cfg.plot_seed)
    return res


def evaluate_runs(run_dirs: list, eval_table: dict | EvalConfig, out_dir=None,
                  baselines=("kfilter", "pd", "zero"), title="Evaluation"):
    """Evaluate training runs side by side with the analytic baselines."""
    cfg = eval_table if isinstance(eval_table, EvalConfig) else EvalConfig.from_dict(eval_table)
    return evaluate_config(cfg, [str(r) for r in run_dirs] + list(baselines), out_dir, title)


# ---------------------------------------------------------------------------- CLI
def add_evaluate_command(subparsers):
    """Register ``evaluate``: ``mas-quant-env evaluate RUN_DIR ... [--baselines ...] [key=value]``."""
    p = subparsers.add_parser(
        "evaluate", help="evaluate trained models and analytic controllers on the same seeds",
        description="Evaluate any set of policies (training run folders and the built-in "
                    "kfilter, pd, zero controllers) on the same seeds and scenarios; writes a "
                    "Markdown table, a JSON file and plots to --out.")
    p.add_argument("runs", nargs="*", metavar="RUN_DIR_OR_POLICY",
                   help="training run folders (containing model.zip) or policy names")
    p.add_argument("--config", default=None, help="TOML file with an [eval] table (or a bare EvalConfig table)")
    p.add_argument("--baselines", default="kfilter,pd,zero",
                   help="comma-separated analytic policies to add (kfilter, kfilter:<tuning>, pd, zero; "
                        "'' for none)")
    p.add_argument("--out", default=None, help="output folder (default: <first run>/eval or runs/eval)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="key=value",
                   help="override an eval setting (repeatable), e.g. --set horizon=20")
    p.set_defaults(func=_cmd_evaluate)
    return p


@cli_errors
def _cmd_evaluate(args) -> int:
    from .config import apply_overrides, read_toml

    data = read_toml(args.config) if args.config else {}
    data = data.get("eval", data)
    cfg = EvalConfig.from_dict(apply_overrides(data, args.overrides))
    specs = list(args.runs) + [s for s in args.baselines.split(",") if s.strip()]
    if not specs:
        raise ConfigError("nothing to evaluate: give run folders or --baselines")
    out = args.out or (str(Path(args.runs[0]) / "eval") if args.runs and Path(args.runs[0]).is_dir()
                       else "runs/eval")
    evaluate_config(cfg, specs, out)
    print((Path(out) / "results.md").read_text())
    print(f"written to {out}")
    return 0
