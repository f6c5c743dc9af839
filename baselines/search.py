"""A hyperparameter search over PPO settings with Optuna: ``mas-quant-env search``.

The search follows the SB3 RL Zoo's (``rl_zoo3/hyperparams_opt.py``, ``exp_manager.py``): a
seeded TPE sampler (multivariate, random draws for the first ``n_startup_trials``) proposes
PPO settings from a space given in the config (``baselines/configs/ppo_search_v1.toml``:
learning rate on a log scale, ``n_steps``, ``batch_size``, ``n_epochs``, ``1 - gamma`` and
``1 - gae_lambda`` on log scales, ``clip_range``, ``ent_coef``, ``log_std_init``,
``net_arch``...), each trial trains the base config with that setting and is scored, and the
study lives in an Optuna journal file next to the results. Unlike the Zoo, a trial is
scored on the project's own evaluation protocol rather than on the training reward, with no
pruning (every trial trains its whole budget):

- each trial trains one run per tuning training seed (:func:`mas_quant_baselines.sb3.train`,
  ``agent_steps`` each, one run folder per seed under ``<out_dir>/trials``);
- each run is evaluated with its deterministic policy on the tuning evaluation episodes
  (seeds ``eval.first_seed ...``, ``eval.horizon`` seconds on the task's own distribution);
  its value is the mean over those episodes of the RMS tracking error over t >= ``settle``
  (:func:`~.metrics.episode_metrics`) capped at ``diverged_rms``, which is what a diverged
  episode counts as (and every episode of a run whose training broke down with a non-finite
  loss);
- the trial's objective, minimized, is the mean of those values over the training seeds.

The tuning seeds are kept apart from the leaderboard's (``baselines/configs/leaderboard.toml``),
so that a tuned config is not tuned on the episodes it is later ranked on: the training seeds
differ from the leaderboard's, the tuning episodes from its evaluation episodes, and no copy
of a tuning run (copy b of a run with seed s trains on the episodes of seed s + b) trains on
an evaluation episode of either. The base config's own setting is the first trial (``enqueue_base``),
so the best setting is never worse than the base on the search's own objective.

Faults: the study is an Optuna journal (``<out_dir>/study.log``, opened with
``load_if_exists``), so a search that is stopped (Ctrl-C, a kill, a crash) continues when the
same command runs again: finished trials are kept, and the trial that was running is marked
failed and run again with the same setting, its runs reused when complete and resumed from
their checkpoints otherwise (:func:`mas_quant_baselines.sb3.resume`). ``n_trials`` counts completed
trials and, with ``out_dir``, is a setting that may change between sessions (any other change is refused).
Each trial is sampled by a TPE sampler seeded from ``sampler_seed`` and the number of completed
trials, which is the whole history TPE reads, so a resumed search proposes what the
uninterrupted one would have. Results are written to a temporary name and renamed:
``search.json`` after every trial, ``best_config.toml`` (the base config with the best
setting merged in) at the end.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shlex
import shutil
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mas_quant_env.catalog import TASK_NAMES
from mas_quant_env.files import write_json, write_text
from mas_quant_env.tasks import get_task

from .checkpoint import Interrupted
from .config import TrainConfig, check_bool, check_int, check_num, check_table, from_dict
from .errors import ConfigError, require
from .leaderboard import LeaderboardConfig
from .metrics import episode_metrics
from .rollout import rollout
from .runs import check_folder_path, cpu_name
from .sb3 import SB3Policy, resume, run_complete, train
from .scenarios import build_scenario
from .threads import set_threads
from .tomlio import deep_merge, dump_toml, read_toml

#: the journal file of the study in ``out_dir`` (the Zoo's ``.log`` journal storage), its study name
STUDY_FILE, STUDY_NAME = "study.log", "search"
RESULTS_FILE, BEST_FILE, LOCK_FILE = "search.json", "best_config.toml", "search.lock"
#: searchable parameters -> where the value goes in ``algo_kwargs``; ``one_minus_<x>`` sets x = 1 - value
PARAMS = {
    "learning_rate": ("learning_rate",),
    "n_steps": ("n_steps",),
    "batch_size": ("batch_size",),
    "n_epochs": ("n_epochs",),
    "gamma": ("gamma",),
    "one_minus_gamma": ("gamma",),
    "gae_lambda": ("gae_lambda",),
    "one_minus_gae_lambda": ("gae_lambda",),
    "clip_range": ("clip_range",),
    "ent_coef": ("ent_coef",),
    "vf_coef": ("vf_coef",),
    "max_grad_norm": ("max_grad_norm",),
    "log_std_init": ("policy_kwargs", "log_std_init"),
    "net_arch": ("policy_kwargs", "net_arch"),
}
INTEGER_PARAMS = ("n_steps", "batch_size", "n_epochs")
#: SB3 PPO's defaults, the base setting of a parameter that the base config leaves out
PPO_DEFAULTS = {
    "learning_rate": 3e-4,
    "n_steps": 2048,
    "batch_size": 64,
    "n_epochs": 10,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
    "log_std_init": 0.0,
    "net_arch": [64, 64],
}
SPACE_KEYS = ("low", "high", "log", "choices")
EVAL_KEYS = ("first_seed", "n_seeds", "horizon", "settle")
#: TrainConfig fields that the search sets for every run (not allowed in ``overrides``)
SET_BY_SEARCH = ("name", "seed", "scenario", "total_timesteps", "progress_bar", "out_dir", "mixture")
#: SearchConfig fields that may change when a search is continued
RESUMABLE_CHANGES = ("n_trials", "out_dir")


# ---------------------------------------------------------------------------- the config
def leaderboard_seeds() -> tuple[list, list]:
    """(training seeds, evaluation seeds) of the built-in leaderboard config, which a search
    must not tune on."""
    lb = LeaderboardConfig.from_dict(read_toml("leaderboard"))
    ev = lb.eval_config
    return [int(s) for s in lb.learned["seeds"]], list(range(ev.first_seed, ev.first_seed + ev.n_seeds))


def net_arch_text(arch) -> str:
    """``[64, 64]`` as the choice name ``"64x64"``."""
    return "x".join(str(int(w)) for w in arch)


def parse_net_arch(text, where: str) -> list:
    """A choice name ``"64x64"`` as the layer widths ``[64, 64]``."""
    parts = text.split("x") if isinstance(text, str) else []
    if not parts or not all(p.isdigit() and int(p) >= 1 for p in parts):
        raise ConfigError(f"{where} must be layer widths joined by 'x' (e.g. '64x64'), got {text!r}")
    return [int(p) for p in parts]


def _span(where: str, spec: dict, integer: bool) -> None:
    """A ``{low, high, log}`` range: numbers (integers for an integer parameter), low < high,
    low > 0 on a log scale."""
    low, high = spec.get("low"), spec.get("high")
    check = check_int if integer else check_num
    check(where, "low", low)
    check(where, "high", high)
    if not low < high:
        raise ConfigError(f"{where}.high must be > {where}.low ({low}), got {high!r}")
    check_bool(where, "log", spec.get("log", False))
    if spec.get("log") and low <= 0:
        raise ConfigError(f"{where}.low must be > 0 on a log scale (log = true), got {low!r}")


def check_space(space: dict) -> None:
    """``search.space``: each key a parameter of :data:`PARAMS`, each value ``{choices = [...]}``
    or ``{low, high, log}``; ``x`` and ``one_minus_x`` not both."""
    check_table("search", "space", space)
    if not space:
        raise ConfigError(f"search.space must name at least one parameter of {sorted(PARAMS)}")
    for name, spec in space.items():
        where = f"search.space.{name}"
        if name not in PARAMS:
            raise ConfigError(f"search.space: unknown parameter {name!r}; searchable: {sorted(PARAMS)}")
        check_table("search.space", name, spec)
        unknown = set(spec) - set(SPACE_KEYS)
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {list(SPACE_KEYS)}")
        if "choices" in spec:
            choices = spec["choices"]
            if set(spec) != {"choices"}:
                raise ConfigError(f"{where}: give either choices or low/high (log), not both")
            if (
                not isinstance(choices, list)
                or not choices
                or not all(isinstance(c, (int, float, str)) and not isinstance(c, bool) for c in choices)
                or len({json.dumps(c) for c in choices}) != len(choices)
            ):
                raise ConfigError(
                    f"{where}.choices must be a nonempty list of distinct numbers or names, got {choices!r}"
                )
            for c in choices:
                if name == "net_arch":
                    parse_net_arch(c, f"{where}.choices[]")
                elif name in INTEGER_PARAMS:
                    check_int(where, "choices[]", c, 1)
                else:
                    check_num(where, "choices[]", c)
        elif name == "net_arch":
            raise ConfigError(f"{where} needs choices = [...] (layer widths such as '64x64')")
        else:
            _span(where, spec, name in INTEGER_PARAMS)
    for x in ("gamma", "gae_lambda"):
        if x in space and f"one_minus_{x}" in space:
            raise ConfigError(f"search.space: give {x} or one_minus_{x}, not both")


def space_values(spec: dict) -> list:
    """The values of a space entry that are checked up front: its choices, or low and high."""
    return list(spec["choices"]) if "choices" in spec else [spec["low"], spec["high"]]


def setting_of(params: dict) -> dict:
    """The ``algo_kwargs`` table of sampled parameters (``one_minus_gamma`` as ``gamma``,
    ``"64x64"`` as ``[64, 64]``, ``log_std_init`` and ``net_arch`` under ``policy_kwargs``)."""
    out: dict = {}
    for name, v in params.items():
        path = PARAMS[name]
        if name.startswith("one_minus_"):
            v = 1.0 - v
        elif name == "net_arch":
            v = parse_net_arch(v, "net_arch")
        node = out
        for k in path[:-1]:
            node = node.setdefault(k, {})
        node[path[-1]] = v
    return out


def base_params(algo_kwargs: dict, space: dict) -> dict:
    """The base config's own values of the searched parameters (SB3's default where it sets
    none), in the space's terms (``one_minus_gamma = 1 - gamma``, ``net_arch = "64x64"``)."""
    out = {}
    for name in space:
        node: dict = algo_kwargs
        for k in PARAMS[name][:-1]:
            node = node.get(k) or {}
        key = PARAMS[name][-1]
        v = node.get(key, PPO_DEFAULTS[key])
        if name.startswith("one_minus_"):
            v = 1.0 - v
        elif name == "net_arch":
            if not isinstance(v, list):
                raise ConfigError(
                    f"search.space.net_arch: the base config's net_arch {v!r} is not a list of layer widths "
                    "(a shared actor-critic net); set enqueue_base = false or leave net_arch out of the space"
                )
            v = net_arch_text(v)
        out[name] = v
    return out


def _in_space(v, spec: dict) -> bool:
    if "choices" in spec:
        return v in spec["choices"]
    return isinstance(v, (int, float)) and spec["low"] <= v <= spec["high"]


@dataclass
class SearchConfig:
    """A hyperparameter search (``baselines/configs/ppo_search_v1.toml`` documents every key).

    Attributes
    ----------
    base : str
        The PPO training config whose settings are searched (built-in name or path).
    task : str
        The task of the suite every trial trains and is evaluated on (``scenario = {task}``).
    n_trials : int
        Completed trials the search ends with (trial 0 is the base's setting with ``enqueue_base``).
    agent_steps : int
        Training budget of each run (``total_timesteps``).
    train_seeds : list of int
        Tuning training seeds: one run per seed per trial; not the leaderboard's, and no copy's
        episodes (seed s + b for copy b) among the evaluation episodes.
    eval : dict
        The tuning episodes: ``first_seed``, ``n_seeds`` (consecutive seeds, disjoint from the
        leaderboard's evaluation seeds), ``horizon`` and ``settle`` (seconds).
    diverged_rms : float
        The RMS error a diverged episode counts as, and the cap of every episode's RMS.
    sampler_seed : int
        Seeds the TPE sampler.
    n_startup_trials : int
        Completed trials (the base's included) before TPE takes over from random draws.
    enqueue_base : bool
        Trial 0 is the base config's own setting (its values must lie in the space).
    space : dict
        Parameter -> ``{low, high, log}`` or ``{choices = [...]}`` (:data:`PARAMS`).
    overrides : dict
        TrainConfig fields on top of the base for every run (not those of :data:`SET_BY_SEARCH`).
    out_dir : str
        The study, the trials' run folders and the results.
    """

    base: str = "ppo_v1"
    task: str = "paper"
    n_trials: int = 20
    agent_steps: int = 1_048_576
    train_seeds: list = field(default_factory=lambda: [100, 101])
    eval: dict = field(default_factory=dict)
    diverged_rms: float = 1.0
    sampler_seed: int = 0
    n_startup_trials: int = 5
    enqueue_base: bool = True
    space: dict = field(default_factory=dict)
    overrides: dict = field(default_factory=dict)
    out_dir: str = "runs/search"

    def __post_init__(self):
        w = "search"
        if not isinstance(self.base, str) or not self.base:
            raise ConfigError(f"search.base must be a training config name or path, got {self.base!r}")
        if self.task not in TASK_NAMES:
            raise ConfigError(f"search.task must be one of {list(TASK_NAMES)}, got {self.task!r}")
        check_int(w, "n_trials", self.n_trials, 1, 10_000)
        check_int(w, "agent_steps", self.agent_steps, 1)
        check_num(w, "diverged_rms", self.diverged_rms, 0, strict=True)
        check_int(w, "sampler_seed", self.sampler_seed, 0)
        check_int(w, "n_startup_trials", self.n_startup_trials, 0)
        check_bool(w, "enqueue_base", self.enqueue_base)
        if not isinstance(self.out_dir, str) or not self.out_dir:
            raise ConfigError(f"search.out_dir must be a folder path, got {self.out_dir!r}")
        self._check_seeds()
        check_space(self.space)
        check_table(w, "overrides", self.overrides)
        taken = sorted(set(self.overrides) & set(SET_BY_SEARCH))
        if taken:
            raise ConfigError(
                f"search.overrides: {taken} are set by the search for every run; allowed: other TrainConfig fields"
            )
        self._check_base()

    def _check_seeds(self) -> None:
        seeds = self.train_seeds
        if not isinstance(seeds, list) or not seeds or len({json.dumps(s) for s in seeds}) != len(seeds):
            raise ConfigError(f"search.train_seeds must be a nonempty list of distinct integers >= 0, got {seeds!r}")
        for s in seeds:
            check_int("search", "train_seeds[]", s, 0)
        check_table("search", "eval", self.eval)
        unknown = set(self.eval) - set(EVAL_KEYS)
        if unknown:
            raise ConfigError(f"search.eval: unknown key(s) {sorted(unknown)}; allowed: {list(EVAL_KEYS)}")
        self.eval = {"first_seed": 3000, "n_seeds": 10, "horizon": 20.0, "settle": 5.0, **self.eval}
        ev, we = self.eval, "search.eval"
        check_int(we, "first_seed", ev["first_seed"], 0)
        check_int(we, "n_seeds", ev["n_seeds"], 1, 10_000)
        check_num(we, "horizon", ev["horizon"], 0, strict=True)
        check_num(we, "settle", ev["settle"], 0)
        if not ev["settle"] < ev["horizon"]:
            raise ConfigError(f"search.eval.settle must be < search.eval.horizon ({ev['horizon']}), got {ev['settle']}")
        lb_train, lb_eval = leaderboard_seeds()
        both = sorted(set(seeds) & set(lb_train))
        if both:
            raise ConfigError(
                f"search.train_seeds must be disjoint from the leaderboard's training seeds {lb_train} "
                f"(leaderboard.toml, learned.seeds), got {seeds!r} (shared: {both})"
            )
        both = sorted(set(self.eval_seeds) & set(lb_eval))
        if both:
            raise ConfigError(
                f"search.eval seeds [{self.eval_seeds[0]}, {self.eval_seeds[-1]}] must be disjoint from the "
                f"leaderboard's evaluation seeds [{lb_eval[0]}, {lb_eval[-1]}] (leaderboard.toml, eval), "
                f"shared: {both[0]}{'' if len(both) == 1 else f' ... {both[-1]}'}"
            )

    def _check_base(self) -> None:
        """The base resolves with the overrides, is PPO, and every value of the space (and the
        base's own setting, with ``enqueue_base``) makes a valid TrainConfig."""
        try:
            base = self.trial_config({}, self.train_seeds[0])
        except ConfigError as exc:
            raise ConfigError(f"search.base {self.base!r} (with search.overrides): {exc}") from None
        if base.algo != "ppo":
            raise ConfigError(f"search.base must be a PPO config (algo = 'ppo'), got {base.algo!r} in {self.base!r}")
        for name, spec in self.space.items():
            for v in space_values(spec):
                try:
                    self.trial_config({name: v}, self.train_seeds[0])
                except ConfigError as exc:
                    raise ConfigError(f"search.space.{name}: the value {v!r}: {exc}") from None
        rollout_steps = (
            min(space_values(self.space["n_steps"]))
            if "n_steps" in self.space
            else base.algo_kwargs.get("n_steps", PPO_DEFAULTS["n_steps"])
        )
        batch = (
            max(space_values(self.space["batch_size"]))
            if "batch_size" in self.space
            else base.algo_kwargs.get("batch_size", PPO_DEFAULTS["batch_size"])
        )
        self._check_copy_seeds(base.n_copies)
        slots = base.n_copies * get_task(self.task).scenario.n_agents
        if batch > rollout_steps * slots:
            raise ConfigError(
                f"search.space.batch_size: the largest batch ({batch:,}) exceeds the smallest rollout "
                f"(n_steps {rollout_steps} x {slots} slots = {rollout_steps * slots:,} transitions)"
            )
        if self.enqueue_base:
            for name, v in base_params(base.algo_kwargs, self.space).items():
                if not _in_space(v, self.space[name]):
                    spec = self.space[name]
                    shown = spec["choices"] if "choices" in spec else f"[{spec['low']}, {spec['high']}]"
                    raise ConfigError(
                        f"search.space.{name}: the base config's value {v!r} lies outside {shown}; "
                        "widen the space or set enqueue_base = false"
                    )

    def _check_copy_seeds(self, n_copies: int) -> None:
        """A run with seed s trains copy b on the episodes of seed s + b: none of them may be an
        evaluation episode, the search's or the leaderboard's."""
        _, lb_eval = leaderboard_seeds()
        for s in self.train_seeds:
            for what, ev in (("search.eval", self.eval_seeds), ("the leaderboard's evaluation", lb_eval)):
                both = sorted(set(range(s, s + n_copies)) & set(ev))
                if both:
                    raise ConfigError(
                        f"search.train_seeds: a run with seed {s} trains its {n_copies} copies on the episodes "
                        f"of seeds {s}-{s + n_copies - 1}, which include {what} seeds {both[0]}"
                        f"{'' if len(both) == 1 else f'-{both[-1]}'}; choose training seeds whose copies "
                        f"miss {ev[0]}-{ev[-1]}"
                    )

    @property
    def eval_seeds(self) -> list:
        return list(range(self.eval["first_seed"], self.eval["first_seed"] + self.eval["n_seeds"]))

    def base_data(self) -> dict:
        """The base config's table with the overrides on top."""
        return deep_merge(read_toml(self.base), self.overrides)

    def trial_config(self, params: dict, seed: int, name: str = "search") -> TrainConfig:
        """The TrainConfig of one run: the base, the overrides, the sampled parameters, the task,
        the budget and the seed."""
        data = deep_merge(self.base_data(), {"algo_kwargs": setting_of(params)})
        data.update(name=name, seed=seed, scenario={"task": self.task}, total_timesteps=self.agent_steps)
        data["progress_bar"] = False
        return TrainConfig.from_dict(data)

    @classmethod
    def from_dict(cls, data: dict) -> SearchConfig:
        return from_dict(cls, data, "search")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def identity(self) -> dict:
        """What a continued search must share with the one in ``out_dir`` (all but
        :data:`RESUMABLE_CHANGES`), the base config's resolved table included."""
        d = {k: v for k, v in self.to_dict().items() if k not in RESUMABLE_CHANGES}
        d["base_config"] = self.base_data()
        return json.loads(json.dumps(d))


# ---------------------------------------------------------------------------- sampling
def sampler_seed(seed: int, completed: int) -> int:
    """The TPE sampler's seed for the trial that follows ``completed`` completed trials."""
    return int(np.random.SeedSequence([seed, completed]).generate_state(1)[0])


def make_sampler(cfg: SearchConfig, completed: int):
    """The seeded TPE sampler (multivariate, as the Zoo's) for the next trial."""
    optuna = require("optuna", "search", "the hyperparameter search")
    return optuna.samplers.TPESampler(
        n_startup_trials=cfg.n_startup_trials, seed=sampler_seed(cfg.sampler_seed, completed), multivariate=True
    )


def suggest(trial, space: dict) -> dict:
    """The parameters of one trial, drawn from ``space`` (or the values it was enqueued with)."""
    params = {}
    for name, spec in space.items():
        if "choices" in spec:
            params[name] = trial.suggest_categorical(name, spec["choices"])
        elif name in INTEGER_PARAMS:
            params[name] = trial.suggest_int(name, spec["low"], spec["high"], log=spec.get("log", False))
        else:
            params[name] = trial.suggest_float(
                name, float(spec["low"]), float(spec["high"]), log=spec.get("log", False)
            )
    return params


# ---------------------------------------------------------------------------- one trial
def episode_rms(metrics: dict, diverged_rms: float) -> float:
    """An episode's RMS error over t >= settle, capped at ``diverged_rms``, which is also what an
    episode that diverged (or has no finite tracking error) counts as: divergence is the worst
    outcome, and one wild episode does not outweigh the others without bound."""
    v = metrics["rms_error"]
    return diverged_rms if metrics["diverged"] or not np.isfinite(v) else min(float(v), diverged_rms)


def score_run(cfg: SearchConfig, run_dir: Path) -> dict:
    """The tuning value of one trained run: the mean episode RMS (:func:`episode_rms`) of its
    deterministic policy on the tuning episodes (``value``), the number of episodes that
    diverged, and the uncapped mean RMS of those that did not."""
    policy = SB3Policy(run_dir, deterministic=True)
    ev = cfg.eval
    trajs = rollout(policy, build_scenario({"task": cfg.task}), cfg.eval_seeds, ev["horizon"])
    ms = [episode_metrics(tr, ev["settle"]) for tr in trajs]
    rms = [episode_rms(m, cfg.diverged_rms) for m in ms]
    bounded = [m["rms_error"] for m in ms if not m["diverged"] and np.isfinite(m["rms_error"])]
    return {
        "value": float(np.mean(rms)),
        "diverged": int(sum(m["diverged"] for m in ms)),
        "rms_bounded_episodes": float(np.mean(bounded)) if bounded else None,  # uncapped, for the record
    }


def train_run(tc: TrainConfig, run_dir: Path) -> str:
    """Train (or finish) one run into ``run_dir``: a complete run is kept, a started one
    resumes from its checkpoint; returns which of ``trained``, ``resumed``, ``reused``."""
    if run_complete(run_dir):
        return "reused"
    if (run_dir / "config.toml").is_file():
        resume(run_dir, verbose=False)
        return "resumed"
    if run_dir.is_dir():  # made by a session killed before it wrote the run's config
        shutil.rmtree(run_dir)
    train(tc, run_dir=run_dir, verbose=False)
    return "trained"


def run_trial(cfg: SearchConfig, params: dict, folder: Path, log=print) -> dict:
    """Train and score one setting on every tuning training seed (run folders
    ``<folder>/seed<s>``); returns the trial's record (per seed, objective, wall seconds)."""
    t0 = time.perf_counter()
    per_seed = []
    for s in cfg.train_seeds:
        d = folder / f"seed{s}"
        tc = cfg.trial_config(params, s, name=folder.name)
        t_run = time.perf_counter()
        try:
            how = train_run(tc, d)
        except ConfigError:
            raise
        except ValueError as exc:  # a non-finite loss or action (torch's distributions refuse NaN)
            per_seed.append(
                {
                    "seed": s,
                    "value": cfg.diverged_rms,
                    "diverged": cfg.eval["n_seeds"],
                    "error": f"{type(exc).__name__}: {exc}"[:500],
                    "wall_seconds": round(time.perf_counter() - t_run, 2),
                    "run_dir": str(d),
                }
            )
            log(f"[search]   seed {s}: training failed ({type(exc).__name__}), counted as diverged")
            continue
        info = json.loads((d / "train_info.json").read_text())
        score = score_run(cfg, d)
        per_seed.append(
            {
                "seed": s,
                **score,
                "agent_steps": info["agent_steps"],
                "train_seconds": info["wall_seconds"],
                "wall_seconds": round(time.perf_counter() - t_run, 2),
                "run": how,
                "run_dir": str(d),
            }
        )
        log(
            f"[search]   seed {s}: RMS {score['value']:.4g} ({score['diverged']} diverged), "
            f"{how} in {info['wall_seconds']:.1f} s"
        )
    return {
        "per_seed": per_seed,
        "objective": float(np.mean([r["value"] for r in per_seed])),
        "wall_seconds": round(time.perf_counter() - t0, 2),
    }


# ---------------------------------------------------------------------------- the study
class SearchInterrupted(Interrupted):
    """The search stopped on Ctrl-C; running the same command again continues it."""

    def __init__(self, out_dir, trial: int, command: str):
        self.run_dir, self.agent_steps = Path(out_dir), 0
        Exception.__init__(
            self,
            f"search interrupted in trial {trial}; its runs keep their checkpoints; continue with: {command}",
        )


def _lock_exclusive(fd: int) -> None:
    """The operating system's exclusive lock on the open file ``fd``, without waiting (OSError
    when another open file holds it); it goes with the file's closing or its process's end."""
    try:
        import fcntl
    except ImportError:  # Windows
        import msvcrt

        msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
    else:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)


@contextlib.contextmanager
def search_lock(out_dir: Path):
    """One search at a time per ``out_dir``: the search holds the operating system's exclusive
    lock on ``search.lock`` (released when it ends, by a kill too, so no lock is ever stale)
    and writes its pid there for the message another search gets. The file stays."""
    path = out_dir / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            _lock_exclusive(fd)
        except OSError:
            try:
                pid = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
            except OSError:
                pid = "unknown"
            raise ConfigError(f"another search (pid {pid}) is running in {str(out_dir)!r}") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        os.close(fd)


def open_study(cfg: SearchConfig, command: str):
    """The study in ``out_dir`` (created, or loaded with ``load_if_exists``), checked to be a
    search with the same settings, with the base's setting enqueued when new."""
    optuna = require("optuna", "search", "the hyperparameter search")
    out = Path(cfg.out_dir)
    journal = optuna.storages.journal
    storage = optuna.storages.JournalStorage(journal.JournalFileBackend(str(out / STUDY_FILE)))
    study = optuna.create_study(
        storage=storage,
        study_name=STUDY_NAME,
        direction="minimize",
        load_if_exists=True,
        sampler=make_sampler(cfg, 0),
    )
    identity = json.loads(json.dumps(cfg.identity()))  # as the journal gives it back
    recorded = study.user_attrs.get("search")
    if recorded is None:
        # Set up in three steps, each safe to repeat after a kill: the settings being set up,
        # the base trial (only into a study without trials), then the settings as set up.
        pending = study.user_attrs.get("search_pending")
        if pending is None:
            study.set_user_attr("search_pending", identity)
        else:
            _same_search(cfg, pending, identity)
        if cfg.enqueue_base and not study.get_trials(deepcopy=False):
            base = cfg.trial_config({}, cfg.train_seeds[0])
            study.enqueue_trial(base_params(base.algo_kwargs, cfg.space), user_attrs={"base": True})
        study.set_user_attr("command", command)
        study.set_user_attr("search", identity)
    else:
        _same_search(cfg, recorded, identity)
    return study


def _same_search(cfg: SearchConfig, recorded: dict, identity: dict) -> None:
    if recorded != identity:
        changed = sorted(k for k in set(recorded) | set(identity) if recorded.get(k) != identity.get(k))
        raise ConfigError(
            f"search.out_dir {cfg.out_dir!r} holds a search with other settings (they differ in: "
            f"{', '.join(changed)}); only {' and '.join(RESUMABLE_CHANGES)} may change when a search "
            "continues: choose another out_dir"
        )


def recover_interrupted(study, log=print) -> None:
    """A trial left running by a killed search is marked failed; the newest failed trial (killed,
    stopped by Ctrl-C or crashed) is enqueued again with its setting, unless a trial waits
    already or a later one completed. Its runs are reused or resumed (``rerun_of``)."""
    optuna = require("optuna", "search", "the hyperparameter search")
    state = optuna.trial.TrialState
    for t in study.get_trials(deepcopy=False, states=(state.RUNNING,)):
        study.tell(t.number, state=state.FAIL)
        log(f"[search] trial {t.number} was left running by an earlier session: marked failed")
    trials = study.get_trials(deepcopy=False)
    if not trials or any(t.state == state.WAITING for t in trials) or trials[-1].state != state.FAIL:
        return
    last = trials[-1]
    attrs = {"rerun_of": last.user_attrs.get("rerun_of", last.number)}
    if last.user_attrs.get("base"):
        attrs["base"] = True
    study.enqueue_trial(last.params, user_attrs=attrs)
    log(f"[search] trial {last.number} did not finish: running its setting again")


def completed(study) -> list:
    optuna = require("optuna", "search", "the hyperparameter search")
    return study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))


def plural(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def params_text(params: dict) -> str:
    return " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in params.items())


def run_search(cfg: SearchConfig, command: str = "", log=print) -> dict:
    """Run (or continue) the search until ``n_trials`` trials completed; write ``search.json``
    after every trial and ``best_config.toml`` at the end. Returns the results (``search.json``)."""
    optuna = require("optuna", "search", "the hyperparameter search")
    optuna.logging.set_verbosity(optuna.logging.ERROR)  # a failed trial is reported by the search itself
    out = Path(cfg.out_dir)
    check_folder_path(out, "search.out_dir")
    out.mkdir(parents=True, exist_ok=True)
    base = cfg.trial_config({}, cfg.train_seeds[0])
    set_threads(base.threads)  # also for the evaluation of runs trained in an earlier session
    with search_lock(out):
        study = open_study(cfg, command)
        recover_interrupted(study, log)
        log(
            f"[search] {cfg.n_trials} trials of {len(cfg.train_seeds)} x {cfg.agent_steps:,} agent-steps on "
            f"{cfg.task} ({len(completed(study))} done) in {out}"
        )

        def objective(trial):
            params = suggest(trial, cfg.space)
            k = trial.user_attrs.get("rerun_of", trial.number)
            log(
                f"[search] trial {trial.number}{' (base)' if trial.user_attrs.get('base') else ''}: {params_text(params)}"
            )
            record = run_trial(cfg, params, out / "trials" / f"trial{k:03d}", log)
            trial.set_user_attr("setting", setting_of(params))
            for key in ("per_seed", "wall_seconds"):
                trial.set_user_attr(key, record[key])
            return record["objective"]

        while len(done := completed(study)) < cfg.n_trials:
            study.sampler = make_sampler(cfg, len(done))
            trials = study.get_trials(deepcopy=False)
            waiting = [t.number for t in trials if t.state == optuna.trial.TrialState.WAITING]
            number = waiting[0] if waiting else len(trials)  # the trial optimize runs next
            try:
                study.optimize(objective, n_trials=1)
            except (Interrupted, KeyboardInterrupt):
                raise SearchInterrupted(out, number, command or "the same search command") from None
            t = study.get_trials(deepcopy=False)[number]
            best = study.best_trial
            log(
                f"[search] trial {t.number}: objective {t.value:.4g} in {t.user_attrs['wall_seconds']:.1f} s; "
                f"best {best.value:.4g} (trial {best.number}); {len(completed(study))}/{cfg.n_trials} done"
            )
            write_json(out / RESULTS_FILE, results(cfg, study, command, finished=False))
        res = results(cfg, study, command, finished=True)
        write_json(out / RESULTS_FILE, res)
        write_text(out / BEST_FILE, best_config_text(cfg, res))
    return res


# ---------------------------------------------------------------------------- results
def objective_text(cfg: SearchConfig) -> str:
    ev = cfg.eval
    return (
        f"mean over the training seeds {cfg.train_seeds} of the mean RMS tracking error over t >= "
        f"{ev['settle']:g} s of the deterministic policy on {plural(ev['n_seeds'], 'episode')} (seeds "
        f"{cfg.eval_seeds[0]}-{cfg.eval_seeds[-1]}, {ev['horizon']:g} s each) of task {cfg.task!r}; a "
        f"diverged episode counts as RMS {cfg.diverged_rms:g}, the cap of every episode's RMS (lower is better)"
    )


def trial_record(t) -> dict:
    return {
        "number": t.number,
        "state": t.state.name,
        "base": bool(t.user_attrs.get("base", False)),
        "rerun_of": t.user_attrs.get("rerun_of"),
        "params": dict(t.params),
        "setting": t.user_attrs.get("setting", setting_of(t.params)),
        "objective": t.value,
        "per_seed": t.user_attrs.get("per_seed", []),
        "wall_seconds": t.user_attrs.get("wall_seconds"),
    }


def results(cfg: SearchConfig, study, command: str, finished: bool) -> dict:
    """What ``search.json`` holds: the settings, every trial (params, the ``algo_kwargs`` they
    set, per-seed values, objective, wall seconds), the best trial and the base's."""
    optuna = require("optuna", "search", "the hyperparameter search")
    trials = [trial_record(t) for t in study.get_trials(deepcopy=False)]
    done = [t for t in trials if t["state"] == "COMPLETE"]
    best = min(done, key=lambda t: (t["objective"], t["number"])) if done else None
    base = next((t for t in done if t["base"]), None)
    first = study.user_attrs.get("command", command)
    return {
        "finished": finished,
        "command": first,
        "continued_with": command if command and command != first else None,
        "objective": objective_text(cfg),
        "budget": {
            "trials": cfg.n_trials,
            "training_seeds": list(cfg.train_seeds),
            "agent_steps_per_run": cfg.agent_steps,
            "runs": cfg.n_trials * len(cfg.train_seeds),
        },
        "wall_seconds": round(sum(t["wall_seconds"] or 0 for t in trials), 1),
        "machine": {"cpu": cpu_name(), "optuna": optuna.__version__},
        "search": cfg.to_dict(),
        "trials": trials,
        "best": best,
        "base": base,
    }


def best_config(cfg: SearchConfig, best: dict) -> dict:
    """The base config's table (with the overrides) with the best setting merged into
    ``algo_kwargs``, on the searched task, named ``<base name>_searched``; the base's own
    ``total_timesteps``. Checked to be a valid TrainConfig."""
    data = deep_merge(cfg.base_data(), {"algo_kwargs": best["setting"]})
    data["name"] = f"{TrainConfig.from_dict(cfg.base_data()).name}_searched"
    data["scenario"] = {"task": cfg.task}
    TrainConfig.from_dict(data)
    return data


def best_config_text(cfg: SearchConfig, res: dict) -> str:
    """``best_config.toml``: a header naming the search and its result, then the config."""
    best, base = res["best"], res["base"]
    b = res["budget"]
    lines = [
        f"# The best setting of `{res['command'] or 'mas-quant-env search'}`:",
        f"# trial {best['number']} of {b['trials']}, objective {best['objective']:.4g}"
        + ("" if base is None else f" (the base {cfg.base!r}, trial {base['number']}: {base['objective']:.4g})")
        + ".",
        f"# Budget: {b['trials']} trials x {plural(len(b['training_seeds']), 'training seed')} x "
        f"{b['agent_steps_per_run']:,} agent-steps, {res['wall_seconds'] / 60:.1f} min on {res['machine']['cpu']}.",
        *textwrap.wrap(f"Objective: {res['objective']}.", 96, initial_indent="# ", subsequent_indent="# "),
        "# The base config with the best algo_kwargs merged in; total_timesteps is the base's.",
        "",
    ]
    return "\n".join(lines) + dump_toml(best_config(cfg, best))


def results_table(res: dict) -> str:
    """A Markdown table of the completed trials: number, objective, per-seed values, parameters."""
    names = list(res["search"]["space"])
    head = "| trial | objective | " + " | ".join(f"seed {s}" for s in res["budget"]["training_seeds"])
    head += " | " + " | ".join(names) + " | wall (s) |"
    rows = [head, "|" + "---|" * (head.count("|") - 1)]
    for t in res["trials"]:
        if t["state"] != "COMPLETE":
            continue
        mark = " (base)" if t["base"] else ""
        mark += " **best**" if res["best"] and t["number"] == res["best"]["number"] else ""
        cells = [f"{t['number']}{mark}", f"{t['objective']:.4g}"]
        cells += [f"{r['value']:.4g}" for r in t["per_seed"]]
        cells += [f"{t['params'][n]:.3g}" if isinstance(t["params"][n], float) else str(t["params"][n]) for n in names]
        cells.append(f"{t['wall_seconds']:.0f}")
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def command_line(config: str, overrides) -> str:
    """The command that runs (and continues) a search."""
    return shlex.join(["mas-quant-env", "search", "--config", str(config), *overrides])


__all__ = [
    "PARAMS",
    "SearchConfig",
    "best_config",
    "results_table",
    "run_search",
]
