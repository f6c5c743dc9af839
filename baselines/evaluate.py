"""Evaluation: any set of policies on the same seeds and scenarios, measured at the plant period.

:func:`evaluate` runs every policy (:func:`~.rollout.rollout`) in the env it acts in, with
one copy per seed (copy b is seeded ``first_seed + b``, so each policy sees exactly the same
episode draws: parameters, initial states, disturbance phases), for ``horizon`` seconds.
Each policy decides at its own period (``action_repeat`` plant periods) and every plant
period is recorded, so the metrics (:mod:`.metrics`) compare across task versions. Analytic
controllers act on the raw input (env ``u_max=None``; with ``saturate_analytic`` their input
is clipped to the learners' ``u_max``), learned policies in their own run's task.

:func:`evaluate_config` builds the policies (:func:`build_policy`: the analytic controllers
by name, SB3 and RLlib run folders, each implementation imported only when asked for) and the
scenarios of an :class:`~mas_quant_baselines.config.EvalConfig`, evaluates, and writes the results
files of :func:`mas_quant_baselines.report.write_results`.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mas_quant_env.options import EnvOptions

from .config import EvalConfig
from .errors import ConfigError
from .exported import POLICY_FILE, ExportedPolicy, is_exported_run
from .metrics import METRICS, aggregate, episode_metrics, score_weights
from .policies import ANALYTIC, Policy, analytic_policy, env_kwargs
from .report import metrics_table, write_results
from .rllib.policy import RLlibPolicy, is_rllib_run
from .rollout import NotApplicable, policy_options, rollout
from .runs import RunFolder
from .sb3 import SB3Policy, is_sb3_run
from .scenarios import build_scenario, default_eval_scenarios
from .threads import set_threads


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
        return {
            "policies": self.policies,
            "scenarios": self.scenarios,
            "seeds": self.seeds,
            "settings": self.settings,
            "summary": self.summary,
            "per_seed": self.per_seed,
        }


def evaluate(
    policies: list,
    scenarios: dict,
    seeds: list,
    horizon: float = 10.0,
    settle: float = 5.0,
    env_options: dict | None = None,
    reward_weights: dict | None = None,
    saturate_u_max: float | None = None,
    threads: int = 1,
    progress: bool = False,
) -> EvalResult:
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
        ``tracking_weight`` / ``input_weight`` of the ``mean_reward`` metric, the same for
        every policy (default: the v0 defaults, :data:`~.metrics.SCORE_WEIGHTS`); each
        policy's own env reward is ``train_reward``.
    saturate_u_max : float, optional
        Clip the analytic controllers' input to this bound.
    threads : int
        torch threads for the learned policies' inference.
    progress : bool
        Print a line (stdout, flushed) before the first rollout and after each (policy,
        scenario) pair, with the elapsed time; the results are the same either way.
    """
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
    weights = score_weights(reward_weights or {})
    per_seed, summary, trajs, wall, skipped = {}, {}, {}, {}, {}
    n_pairs, done, t_start = len(policies) * len(scenarios), 0, time.perf_counter()
    if progress:
        print(
            f"[evaluate] {len(policies)} polic{'y' if len(policies) == 1 else 'ies'} x {len(scenarios)} "
            f"scenario{'' if len(scenarios) == 1 else 's'}, {len(seeds)} seed{'' if len(seeds) == 1 else 's'} "
            f"of {horizon:g} s each",
            flush=True,
        )
    for p in policies:
        per_seed[p.name], summary[p.name], trajs[p.name], wall[p.name] = {}, {}, {}, {}
        for sname, sc in scenarios.items():
            t0 = time.perf_counter()
            done += 1
            try:
                tr = rollout(p, sc, seeds, horizon, env_options, saturate_u_max)
            except NotApplicable as exc:  # reported as "n/a" in the tables
                skipped.setdefault(p.name, {})[sname] = str(exc)
                per_seed[p.name][sname] = []
                summary[p.name][sname] = {m: (float("nan"), float("nan")) for m in METRICS}
                trajs[p.name][sname] = []
                if progress:
                    print(
                        f"[evaluate] {done}/{n_pairs} {p.name} on {sname}: not applicable  "
                        f"[{time.perf_counter() - t_start:.1f} s elapsed]",
                        flush=True,
                    )
                continue
            wall[p.name][sname] = round(time.perf_counter() - t0, 2)
            ms = [episode_metrics(x, settle, weights) for x in tr]
            per_seed[p.name][sname] = ms
            summary[p.name][sname] = aggregate(ms)
            trajs[p.name][sname] = tr
            if progress:
                print(
                    f"[evaluate] {done}/{n_pairs} {p.name} on {sname}: {time.perf_counter() - t0:.1f} s  "
                    f"[{time.perf_counter() - t_start:.1f} s elapsed]",
                    flush=True,
                )
    dt = dts.pop()
    settings = {
        "horizon": horizon,
        "settle": settle,
        "dt": dt,
        "seeds": list(seeds),
        "env_options": env_options or {},
        "score_weights": list(weights),
        "decision_period": {p.name: dt * policy_options(p, env_options).action_repeat for p in policies},
        "saturate_u_max": saturate_u_max,
        "policies": [p.describe() for p in policies],
        "scenarios": {k: v.to_dict() for k, v in scenarios.items()},
        "rollout_wall_seconds": wall,
        "not_applicable": skipped,
    }
    return EvalResult(names, list(scenarios), per_seed, summary, trajs, list(seeds), settings)


# ---------------------------------------------------------------------------- policies by name


#: where the leaderboard's trained policies ship (``leaderboard.ship``), and how they are named
ZOO = Path(__file__).resolve().parent / "zoo"
ZOO_PREFIX = "zoo:"


def shipped_policies() -> list:
    """The names of the shipped policies: ``<config>/<task>/seed<k>`` (e.g. ``ppo_v1/paper/seed0``),
    or ``<config>/seed<k>`` for a policy of every task (``ppo_mixture_v1/seed0``)."""
    found = [*ZOO.glob("*/*/*/model.zip"), *ZOO.glob(f"*/*/*/{POLICY_FILE}")]  # SB3, or an exported actor
    found += ZOO.glob("*/seed*/model.zip")
    return sorted(p.parent.relative_to(ZOO).as_posix() for p in found)


def shipped_policy(name: str) -> Path:
    """The run folder of the shipped policy ``name`` (:func:`shipped_policies`); ConfigError
    listing the names otherwise."""
    path = ZOO / name
    if ".." in Path(name).parts or not ((path / "model.zip").is_file() or is_exported_run(path)):
        names = shipped_policies()
        shown = ", ".join(names[:8]) + (f", ... ({len(names)} in all)" if len(names) > 8 else "")
        raise ConfigError(f"policy '{ZOO_PREFIX}{name}': no shipped policy of that name; shipped: {shown or 'none'}")
    return path


def build_policy(spec, eval_cfg=None) -> Policy:
    """A policy from a name or a run folder.

    ``"zero"``, ``"pd"``, ``"kfilter"`` (practical tuning), ``"kfilter:<tuning>"``, the path
    of an SB3 run folder (with ``model.zip``) or of an RLlib run folder or checkpoint, or
    a run folder with an exported network (``policy.npz``, :mod:`.exported`: the BenchMARL
    runs), or ``"zoo:<config>/<task>/seed<k>"``, a policy of the leaderboard shipped with the package
    (:func:`shipped_policies`). An
    analytic name may end in ``@k``: a decision every k plant periods (``"pd@5"``), the row
    named with the suffix. Gains come from ``eval_cfg.pd`` / ``eval_cfg.kfilter``; a Policy
    object is returned as is.
    SB3 and RLlib load only when a run folder of theirs is asked for.
    """
    if isinstance(spec, Policy):
        return spec
    s = str(spec)
    name, at, repeat = s.partition("@")
    if name in ANALYTIC or name.startswith("kfilter:"):
        try:
            k = int(repeat) if at else None
        except ValueError:
            raise ConfigError(
                f"policy {s!r}: the number after '@' is the decision period in plant "
                f"periods (an integer in [1, 1000]), got {repeat!r}"
            ) from None
        gains = dict(getattr(eval_cfg, "pd" if name == "pd" else "kfilter", {}) or {}) if name != "zero" else {}
        try:
            return analytic_policy(name, gains, k)
        except (TypeError, ValueError) as exc:  # unknown or out-of-range gains in eval.pd / eval.kfilter
            raise ConfigError(f"policy {s!r} (eval.pd / eval.kfilter): {exc}") from exc
    p = shipped_policy(s[len(ZOO_PREFIX) :]) if s.startswith(ZOO_PREFIX) else Path(s)
    det = getattr(eval_cfg, "deterministic", True)
    if is_sb3_run(p):
        return SB3Policy(p, deterministic=det)
    if (p / "config.toml").is_file():  # an RLlib run folder (SB3Policy checks its own the same way)
        RunFolder(p).require_complete()
    if is_rllib_run(p):
        return RLlibPolicy(p, deterministic=det)
    if is_exported_run(p):
        return ExportedPolicy(p)
    if not p.exists():
        raise ConfigError(
            f"policy {s!r} must be one of {list(ANALYTIC)}, 'kfilter:<tuning>', or the "
            f"path of a run folder (no such file or folder)"
        )
    raise ConfigError(
        f"policy {s!r} is neither an SB3 run folder (no model.zip) nor an RLlib run "
        f"folder or checkpoint (no rllib_checkpoint.json)"
    )


# ---------------------------------------------------------------------------- config-driven
def unique_names(policies: list) -> list:
    """``policies`` with the learned ones that share a name (runs of one config on several
    seeds) told apart by their folder, ``name (folder)``; ConfigError if names still repeat."""
    counts = Counter(p.name for p in policies)
    for p in policies:
        if counts[p.name] > 1 and getattr(p, "run_dir", None) is not None:
            p.name = f"{p.name} ({Path(p.run_dir).name})"
    names = [p.name for p in policies]
    if len(set(names)) != len(names):
        raise ConfigError(f"policy names must be unique, got {names}")
    return policies


def evaluate_config(cfg: EvalConfig, policy_specs: list, out_dir=None, title="Evaluation", progress: bool = False):
    """Build policies and scenarios from an EvalConfig, evaluate, optionally write results.

    ``policy_specs``: names (``zero``, ``pd``, ``kfilter``, ``pd@5``...), run folders or
    Policy objects. Learned policies act in their own run's task (version, options);
    ``cfg.env`` fills options a run leaves out, and its reward weights are those of the
    ``mean_reward`` metric. The ``train`` scenario column comes from ``cfg.train_scenario``,
    else from the first run folder's training scenario. ``progress``: progress lines (see
    :func:`evaluate`).
    """
    policies = unique_names([build_policy(s, cfg) for s in policy_specs])
    train_spec = dict(cfg.train_scenario)
    runs = [p for p in policies if not p.raw]
    if not train_spec and runs:
        train_spec = runs[0].train_scenario
    specs = cfg.scenarios or default_eval_scenarios(train_spec)
    scenarios = {k: build_scenario(v) for k, v in specs.items()}
    env, (w_track, w_input) = cfg.split_env()
    weights = {"tracking_weight": w_track, "input_weight": w_input}
    u_max = None
    if cfg.saturate_analytic:
        caps = {p.u_max for p in runs} or {env.get("u_max", EnvOptions().u_max)}
        if len(caps) != 1:
            raise ConfigError(f"eval.saturate_analytic needs one u_max for all learned policies, got {caps}")
        u_max = caps.pop()
    res = evaluate(policies, scenarios, cfg.seeds, cfg.horizon, cfg.settle, env, weights, u_max, progress=progress)
    res.settings["scenario_specs"] = specs
    if out_dir is not None:
        write_results(res, out_dir, title, cfg.plot_scenario, cfg.plot_seed)
    return res


def record_video(policy: Policy, scenario, path, seed: int, horizon: float, every: int | None = None) -> dict:
    """One episode of ``policy`` on ``scenario`` (seed ``seed``, ``horizon`` seconds) written to
    the video ``path`` by :func:`mas_quant_env.video.record_episode`; returns its summary."""
    from mas_quant_env import consensus_tracking_v0
    from mas_quant_env.video import record_episode

    if getattr(getattr(policy, "config", None), "residual", None):
        raise ConfigError(
            f"{policy.name}: videos of residual policies are not supported (their "
            "observation is built by the residual VecEnv, not by the ParallelEnv)"
        )
    opts = policy_options(policy)
    n_dec = max(int(round(horizon / (scenario.dt * opts.action_repeat))), 1)
    env = consensus_tracking_v0.parallel_env(
        render_mode="rgb_array", scenario=scenario, max_cycles=n_dec, **env_kwargs(opts)
    )
    agents = env.possible_agents
    policy.reset(scenario, 1)

    def act(obs):
        m = env.measurements()
        meas = {"t": np.array([m["t"]]), "y": m["y"][None], "q": m["q"][None], "reference": m["reference"][None]}
        a = np.asarray(policy.act(np.stack([obs[ag] for ag in agents]), meas), dtype=np.float64)
        return np.where(np.isfinite(a), a, 0.0).reshape(len(agents), 1)

    try:
        return record_episode(env, act, path, every=every, seed=seed)
    finally:
        env.close()


def evaluate_runs(
    run_dirs: list,
    eval_table: dict | EvalConfig,
    out_dir=None,
    baselines=("kfilter", "pd", "zero"),
    title="Evaluation",
    progress: bool = False,
):
    """Evaluate training runs side by side with the analytic baselines."""
    cfg = eval_table if isinstance(eval_table, EvalConfig) else EvalConfig.from_dict(eval_table)
    return evaluate_config(cfg, [str(r) for r in run_dirs] + list(baselines), out_dir, title, progress)
