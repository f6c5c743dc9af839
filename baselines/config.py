"""Configuration of training, evaluation and results runs: shared validators and dataclasses.

A config file is TOML (see :mod:`.tomlio`: reading, ``key=value`` overrides, writing, the
built-in configs); :func:`load_config` builds a dataclass from a file plus overrides. The
validators :func:`check_int`, :func:`check_num`, :func:`check_bool`, :func:`check_table` and
:func:`from_dict` are shared by every config class (the RLlib one included): each raises
:class:`~.errors.ConfigError` naming ``<where>.<field>`` and the allowed range.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from mas_quant_env.catalog import TASK_NAMES
from mas_quant_env.options import TASK_DEFAULTS, EnvOptions

from .errors import ConfigError
from .imitation import IMITATION_DEFAULTS
from .metrics import score_weights
from .policies import analytic_policy
from .tomlio import apply_overrides, deep_merge, dump_toml, parse_value, read_toml, resolve_config_path

ALGOS = ("ppo", "sac", "td3", "recurrent_ppo")
#: upper limit of ``train.n_copies`` (B copies x N agents slots are allocated up front)
MAX_COPIES = 1_000_000
#: numeric SB3 keyword arguments checked before training: name -> (integer?, lo, strict, hi);
#: others pass through to SB3, which checks them when the model is built
ALGO_KWARG_RANGES = {
    "learning_rate": (False, 0, True, None),
    "gamma": (False, 0, False, 1),
    "gae_lambda": (False, 0, False, 1),
    "clip_range": (False, 0, True, None),
    "vf_coef": (False, 0, False, None),
    "max_grad_norm": (False, 0, True, None),
    "tau": (False, 0, False, 1),
    "target_policy_noise": (False, 0, False, None),
    "target_noise_clip": (False, 0, False, None),
    "ent_coef": (False, 0, False, None),
    "n_steps": (True, 1, False, None),
    "batch_size": (True, 1, False, None),
    "n_epochs": (True, 1, False, None),
    "learning_starts": (True, 0, False, None),
    "buffer_size": (True, 1, False, None),
    "policy_delay": (True, 1, False, None),
}

# the TOML helpers of .tomlio are re-exported: they were defined here before
__all__ = [
    "ALGOS",
    "ConfigError",
    "EvalConfig",
    "ResultsConfig",
    "TrainConfig",
    "apply_overrides",
    "check_bool",
    "check_int",
    "check_num",
    "check_table",
    "dump_toml",
    "from_dict",
    "load_config",
    "parse_value",
    "read_toml",
    "resolve_config_path",
]


# ---------------------------------------------------------------------------- dataclasses
def from_dict(cls, data: dict, where: str):
    """``cls(**data)`` for a config dataclass, refusing unknown keys (a deep copy of ``data``)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must be a table, got {data!r}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {sorted(names)}")
    return cls(**copy.deepcopy(data))


def check_int(where: str, name: str, v, lo: int | None = None, hi: int | None = None) -> None:
    """``<where>.<name>`` must be an integer (not a bool) in [lo, hi]."""
    if isinstance(v, bool) or not isinstance(v, int) or (lo is not None and v < lo) or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ConfigError(f"{where}.{name} must be an integer {rng}, got {v!r}")


def check_num(where: str, name: str, v, lo: float | None = None, strict: bool = False, hi: float | None = None) -> None:
    """``<where>.<name>`` must be a finite number (not a bool) >= lo (> lo if strict), <= hi."""
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if ok and lo is not None:
        ok = v > lo if strict else v >= lo
    if ok and hi is not None:
        ok = v <= hi
    if not ok:
        rng = f"{'>' if strict else '>='} {lo}" + ("" if hi is None else f" and <= {hi}")
        raise ConfigError(f"{where}.{name} must be a finite number {rng}, got {v!r}")


def check_bool(where: str, name: str, v) -> None:
    """``<where>.<name>`` must be true or false."""
    if not isinstance(v, bool):
        raise ConfigError(f"{where}.{name} must be true or false, got {v!r}")


def check_table(where: str, name: str, v) -> None:
    """``<where>.<name>`` must be a table (dict)."""
    if not isinstance(v, dict):
        raise ConfigError(f"{where}.{name} must be a table, got {v!r}")


def check_algo_kwargs(algo: str, kwargs: dict) -> None:
    """The numeric entries of ``train.algo_kwargs`` listed in :data:`ALGO_KWARG_RANGES`.

    SAC's ``ent_coef`` may also be ``"auto"`` or ``"auto_<initial value>"``.
    """
    where = "train.algo_kwargs"
    for name, (integer, lo, strict, hi) in ALGO_KWARG_RANGES.items():
        if name not in kwargs:
            continue
        v = kwargs[name]
        if name == "ent_coef" and algo == "sac" and isinstance(v, str) and v.startswith("auto"):
            continue
        if integer:
            check_int(where, name, v, lo, hi)
        else:
            check_num(where, name, v, lo, strict, hi)


RESIDUAL_KEYS = ("base", "gains", "zero_init", "critic_warmup", "base_at_decisions")
#: algorithms whose actor's last layer :func:`~.sb3.zero_residual` can zero
ZERO_INIT_ALGOS = ("ppo", "recurrent_ppo")


def check_residual(spec: dict, algo: str = "ppo") -> None:
    """``train.residual``: ``base`` an analytic controller other than zero input, ``gains`` a
    table, ``zero_init`` a bool (PPO and RecurrentPPO only), ``critic_warmup`` agent-steps >= 0
    (needs ``zero_init``: the warm-up's transitions are the base's own), ``base_at_decisions`` a
    bool (the base decides with the learner instead of every plant period)."""
    unknown = set(spec) - set(RESIDUAL_KEYS)
    if unknown:
        raise ConfigError(f"train.residual: unknown key(s) {sorted(unknown)}; allowed: {list(RESIDUAL_KEYS)}")
    base, gains = spec.get("base"), spec.get("gains", {})
    check_table("train.residual", "gains", gains)
    check_bool("train.residual", "zero_init", spec.get("zero_init", False))
    check_bool("train.residual", "base_at_decisions", spec.get("base_at_decisions", False))
    check_int("train.residual", "critic_warmup", spec.get("critic_warmup", 0), 0)
    if spec.get("zero_init") and algo not in ZERO_INIT_ALGOS:
        raise ConfigError(f"train.residual.zero_init needs algo in {list(ZERO_INIT_ALGOS)}, got {algo!r}")
    if spec.get("critic_warmup") and algo != "ppo":
        raise ConfigError(f"train.residual.critic_warmup needs algo 'ppo', got {algo!r}")
    if spec.get("critic_warmup") and not spec.get("zero_init"):
        raise ConfigError(
            "train.residual.critic_warmup needs zero_init = true (the warm-up fits the critic to the "
            "returns of the base controller alone, which is the policy only when the residual starts at zero)"
        )
    if not isinstance(base, str) or base == "zero":
        raise ConfigError(f"train.residual.base must be 'pd', 'kfilter' or 'kfilter:<tuning>', got {base!r}")
    try:
        analytic_policy(base, gains)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"train.residual ({base!r} with gains {gains}): {exc}") from exc


def check_imitation(spec: dict, config) -> None:
    """``train.imitation`` (:mod:`mas_quant_baselines.imitation`): ``expert`` an analytic controller
    other than zero input, ``gains`` a table, integers ``rounds`` in [1, 1000],
    ``steps_per_round`` (decisions per slot), ``epochs`` and ``batch_size`` >= 1,
    ``critic_warmup`` >= 0, ``beta_decay`` in [0, 1], ``learning_rate`` > 0; PPO only, on one
    task (no residual, no mixture), with ``env.u_max`` set (the labels are u / u_max)."""
    w = "train.imitation"
    unknown = set(spec) - {"expert", *IMITATION_DEFAULTS}
    if unknown:
        raise ConfigError(f"{w}: unknown key(s) {sorted(unknown)}; allowed: {['expert', *IMITATION_DEFAULTS]}")
    spec = {**IMITATION_DEFAULTS, **spec}
    check_table(w, "gains", spec["gains"])
    check_int(w, "rounds", spec["rounds"], 1, 1000)
    for key in ("steps_per_round", "epochs", "batch_size"):
        check_int(w, key, spec[key], 1)
    check_int(w, "critic_warmup", spec["critic_warmup"], 0)
    check_num(w, "beta_decay", spec["beta_decay"], 0, hi=1)
    check_num(w, "learning_rate", spec["learning_rate"], 0, strict=True)
    expert = spec.get("expert")
    if not isinstance(expert, str) or expert == "zero":
        raise ConfigError(f"{w}.expert must be 'pd', 'kfilter' or 'kfilter:<tuning>', got {expert!r}")
    try:
        analytic_policy(expert, spec["gains"])
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{w} ({expert!r} with gains {spec['gains']}): {exc}") from exc
    if config.algo != "ppo":
        raise ConfigError(f"{w} needs algo 'ppo', got {config.algo!r}")
    if config.residual or config.mixture:
        raise ConfigError(f"{w} cannot be combined with train.residual or train.mixture")
    if config.options.u_max is None:
        raise ConfigError(f"{w} needs train.env.u_max, a number > 0 (the expert's labels are u / u_max), got None")


def check_mixture(spec: dict) -> None:
    """``train.mixture``: ``tasks`` two or more distinct task names, ``slots`` an integer >= 1."""
    unknown, missing = set(spec) - {"tasks", "slots"}, {"tasks", "slots"} - set(spec)
    if unknown or missing:
        raise ConfigError(
            f"train.mixture needs exactly the keys ['slots', 'tasks']; unknown {sorted(unknown)}, missing {sorted(missing)}"
        )
    check_task_names("train.mixture.tasks", spec["tasks"], at_least=2)
    check_int("train.mixture", "slots", spec["slots"], 1, MAX_COPIES)


def check_task_names(where: str, tasks, at_least: int = 1) -> None:
    """``where`` must be a list of ``at_least`` or more distinct task names of the suite."""
    if (
        not isinstance(tasks, list)
        or len(tasks) < at_least
        or not all(isinstance(t, str) and t in TASK_NAMES for t in tasks)
        or len(set(tasks)) != len(tasks)
    ):
        what = {1: "a nonempty list of distinct names", 2: "two or more distinct names"}.get(
            at_least, f"{at_least} or more distinct names"
        )
        raise ConfigError(f"{where} must be {what} from {list(TASK_NAMES)}, got {tasks!r}")


@dataclass
class TrainConfig:
    """One training run.

    Attributes
    ----------
    name : str
        Run name; the run folder is ``<out_dir>/<name>`` (``<name>-<n>`` if it exists).
    algo : {"ppo", "sac", "td3", "recurrent_ppo"}
    version : {"v0", "v1"}
        Task version whose option defaults (``mas_quant_env.options.TASK_DEFAULTS``) lie under
        ``env``: "v1" is ``consensus_tracking_v1`` (a decision per 5 plant periods, consensus
        reward, z_i1 history).
    seed : int
        Seeds torch, numpy and the environment.
    total_timesteps : int
        Training budget in agent-steps: transitions summed over all agent slots of the VecEnv
        (``n_copies * n_agents`` slots advance per environment step). SB3 rounds it up to whole
        rollouts (``n_steps`` x slots; SAC/TD3: ``train_freq`` x slots), which ``train`` says
        (``train_info.json`` records both numbers).
    n_copies : int
        B, the number of system copies in the batched VecEnv (one slot per agent per copy,
        one policy shared by all agents).
    threads : int
        ``torch.set_num_threads`` for the run.
    normalize : bool
        Wrap the VecEnv in VecNormalize (observations); ``norm_reward`` adds rewards.
    progress_bar : bool
        A tqdm progress bar of the agent-steps trained (``sb3.progress_callback``).
    policy : str
        SB3 policy name (``MlpPolicy``; ``MlpLstmPolicy`` for recurrent_ppo).
    algo_kwargs : dict
        Keyword arguments of the SB3 algorithm (``learning_rate``, ``n_steps``,
        ``policy_kwargs = {net_arch = [64, 64]}``...).
    env : dict
        Keyword arguments of the environment besides the scenario (``max_cycles``, ``u_max``,
        reward weights, observation mode...), on top of the ``version`` defaults; passed
        through and validated by the env.
    scenario : dict
        Scenario spec, see :func:`mas_quant_baselines.scenarios.build_scenario`.
    out_dir : str
        Parent folder of run folders.
    device : str
        Torch device (``"cpu"``).
    eval : dict
        Evaluation settings (an :class:`EvalConfig` table) used by ``train --evaluate``.
    curve_points : int
        Evaluations of the model during training, evenly spaced in agent-steps (plus one at
        the start), with the ``eval`` protocol on the training scenario: the learning curve
        (``learning_curve.json``); 0: none.
    residual : dict
        Empty, or ``{base = "pd" | "kfilter" | "kfilter:<tuning>", gains = {...}}``: learn a
        correction on top of that analytic controller (:mod:`mas_quant_baselines.residual`; ``u_max``
        then scales the correction). ``zero_init = true`` zeroes the actor's last layer, so that
        the deterministic policy starts as the base controller exactly; ``critic_warmup = n``
        then first fits the critic alone to the returns of n agent-steps of the base
        controller (:func:`~.sb3.warm_up_critic`), on top of the training budget.
        ``base_at_decisions = true`` makes the base decide with the learner (every
        ``env.action_repeat`` plant periods, its input held) instead of every plant period.
    mixture : dict
        Empty, or ``{tasks = [...], slots = S}``: train on a mixture of tasks of the suite
        (:mod:`mas_quant_baselines.mixture`), about S slots in all, split equally between the
        tasks; ``n_copies`` and ``scenario`` are then not used for training (the learning
        curves still evaluate on ``scenario``).
    imitation : dict
        Empty, or ``{expert = "pd" | "kfilter" | "kfilter:<tuning>", gains = {...}, ...}``: start
        PPO from a DAgger clone of that analytic controller, deciding at the env's period, and
        optionally a critic fitted to the clone's rollouts (:mod:`mas_quant_baselines.imitation`:
        the keys, their defaults and the records in ``train_info.json``), on top of the training
        budget.
    checkpoint_every : int
        Agent-steps between the checkpoints that ``train --resume`` continues from (taken at the
        first rollout boundary past each multiple); 0: a tenth of ``total_timesteps``. The
        checkpoints are removed when the run completes; how often they are taken does not change
        the result.
    """

    name: str = ""
    algo: str = "ppo"
    version: str = "v0"
    seed: int = 0
    total_timesteps: int = 100_000
    n_copies: int = 4
    threads: int = 1
    normalize: bool = True
    norm_reward: bool = True
    progress_bar: bool = True
    policy: str = ""
    algo_kwargs: dict = field(default_factory=dict)
    env: dict = field(default_factory=dict)
    scenario: dict = field(default_factory=dict)
    out_dir: str = "runs"
    device: str = "cpu"
    eval: dict = field(default_factory=dict)
    curve_points: int = 0
    residual: dict = field(default_factory=dict)
    checkpoint_every: int = 0
    mixture: dict = field(default_factory=dict)
    imitation: dict = field(default_factory=dict)

    def __post_init__(self):
        w = "train"
        if self.algo not in ALGOS:
            raise ConfigError(f"train.algo must be one of {list(ALGOS)}, got {self.algo!r}")
        if self.version not in TASK_DEFAULTS:
            raise ConfigError(f"train.version must be one of {sorted(TASK_DEFAULTS)}, got {self.version!r}")
        if not self.name:
            self.name = self.algo
        if not isinstance(self.name, str) or "/" in self.name:
            raise ConfigError(f"train.name must be a string without '/', got {self.name!r}")
        if not self.policy:
            self.policy = "MlpLstmPolicy" if self.algo == "recurrent_ppo" else "MlpPolicy"
        check_int(w, "seed", self.seed, 0)
        check_int(w, "total_timesteps", self.total_timesteps, 1)
        check_int(w, "n_copies", self.n_copies, 1, MAX_COPIES)
        check_int(w, "threads", self.threads, 1)
        check_int(w, "curve_points", self.curve_points, 0, 1000)
        check_int(w, "checkpoint_every", self.checkpoint_every, 0)
        for b in ("normalize", "norm_reward", "progress_bar"):
            check_bool(w, b, getattr(self, b))
        for t in ("algo_kwargs", "env", "scenario", "eval"):
            check_table(w, t, getattr(self, t))
        check_algo_kwargs(self.algo, self.algo_kwargs)
        check_table(w, "residual", self.residual)
        if self.residual:
            check_residual(self.residual, self.algo)
        check_table(w, "mixture", self.mixture)
        if self.mixture:
            check_mixture(self.mixture)
        check_table(w, "imitation", self.imitation)
        if self.imitation:
            check_imitation(self.imitation, self)
        if self.device not in ("cpu", "cuda", "auto"):
            raise ConfigError(f"train.device must be cpu, cuda or auto, got {self.device!r}")
        EvalConfig.from_dict(self.eval)  # validate early

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        return from_dict(cls, data, "train")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def env_options(self) -> dict:
        """The environment keywords of the task: the ``version`` defaults under ``env``."""
        return {**TASK_DEFAULTS[self.version], **self.env}

    @property
    def options(self) -> EnvOptions:
        """:attr:`env_options` as validated :class:`~mas_quant_env.options.EnvOptions` (the one
        place a config's ``env`` table becomes typed options; ConfigError naming ``train.env``)."""
        try:
            return EnvOptions(**self.env_options)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"train.env {self.env_options}: {exc}") from exc

    @property
    def checkpoint_period(self) -> int:
        """Agent-steps between checkpoints (``checkpoint_every``, or a tenth of the budget)."""
        return self.checkpoint_every or max(self.total_timesteps // 10, 1)


@dataclass
class EvalConfig:
    """Evaluation: every policy on the same seeds, scenarios and control period.

    Attributes
    ----------
    first_seed, n_seeds : int
        Episode seeds ``first_seed + b`` for b in [0, n_seeds): each (policy, scenario) pair
        runs exactly these episodes (copy b of the evaluation VecEnv reproduces
        ``parallel_env().reset(seed=first_seed + b)``).
    horizon : float
        Evaluation episode length in seconds (> settle).
    settle : float
        Settling window in seconds: RMS and max tracking error use t >= settle.
    scenarios : dict
        Column name -> scenario spec (see :func:`mas_quant_baselines.scenarios.build_scenario`).
        Empty: the defaults of :func:`mas_quant_baselines.scenarios.default_eval_scenarios`.
    train_scenario : dict
        The training scenario spec, used for the ``train`` column when ``scenarios`` is
        empty (filled in from the run's config).
    env : dict
        Environment keyword arguments for learned policies that their run does not set
        (each run's own task options come first); ``tracking_weight`` / ``input_weight`` here
        set the weights of the ``mean_reward`` metric instead (default: the v0 weights).
    pd : dict
        Gains of the PD consensus controller (``kp``, ``kd``).
    kfilter : dict
        Keyword arguments of the K-filter controller constructor (practical tuning).
    saturate_analytic : bool
        Clip the analytic controllers' input to the learners' ``u_max`` (default false: the
        analytic controllers act on the raw input, the learners through ``u_max * a``).
    plot_seed : int
        Seed of the time-series plot (default: first_seed).
    plot_scenario : str
        Scenario column of the time-series plot (default: first column).
    deterministic : bool
        Deterministic actions for the learned policies.
    """

    first_seed: int = 1000
    n_seeds: int = 5
    horizon: float = 10.0
    settle: float = 5.0
    scenarios: dict = field(default_factory=dict)
    train_scenario: dict = field(default_factory=dict)
    env: dict = field(default_factory=dict)
    pd: dict = field(default_factory=dict)
    kfilter: dict = field(default_factory=dict)
    saturate_analytic: bool = False
    plot_seed: int | None = None
    plot_scenario: str | None = None
    deterministic: bool = True

    def __post_init__(self):
        w = "eval"
        check_int(w, "first_seed", self.first_seed, 0)
        check_int(w, "n_seeds", self.n_seeds, 1)
        check_num(w, "horizon", self.horizon, 0, strict=True)
        check_num(w, "settle", self.settle, 0)
        if self.settle >= self.horizon:
            raise ConfigError(f"eval.settle must be < eval.horizon ({self.horizon}), got {self.settle}")
        for t in ("scenarios", "train_scenario", "env", "pd", "kfilter"):
            check_table(w, t, getattr(self, t))
        for name, spec in self.scenarios.items():
            check_table(w, f"scenarios.{name}", spec)
        check_bool(w, "saturate_analytic", self.saturate_analytic)
        check_bool(w, "deterministic", self.deterministic)
        if self.plot_seed is not None and self.plot_seed not in self.seeds:
            raise ConfigError(
                f"eval.plot_seed must be one of the evaluation seeds "
                f"[{self.first_seed}, {self.first_seed + self.n_seeds - 1}], got {self.plot_seed}"
            )
        if self.plot_scenario is not None and self.scenarios and self.plot_scenario not in self.scenarios:
            raise ConfigError(f"eval.plot_scenario must be one of {sorted(self.scenarios)}, got {self.plot_scenario!r}")

    @property
    def seeds(self) -> list[int]:
        return list(range(self.first_seed, self.first_seed + self.n_seeds))

    def split_env(self) -> tuple[dict, tuple]:
        """(env options for learned policies, (tracking, input) weights of ``mean_reward``)."""
        weights = score_weights(self.env)
        return {k: v for k, v in self.env.items() if k not in ("tracking_weight", "input_weight")}, weights

    @classmethod
    def from_dict(cls, data: dict) -> EvalConfig:
        return from_dict(cls, data, "eval")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class ResultsConfig:
    """The documented results run: several trainings, one evaluation, docs output.

    Attributes
    ----------
    train : dict
        Row name -> table with ``config`` (a built-in name or path), ``seeds`` (training
        seeds, default ``[<the row's or its config's seed>]``) and field overrides. Each seed
        is one run.
    baselines : list of str
        Analytic rows (:func:`~.policies.analytic_policy` names, ``@k`` for a decision every
        k plant periods).
    eval : dict
        An :class:`EvalConfig` table (also the protocol of the learning curves).
    out_dir : str
        Folder of the results run (training runs go below it).
    docs_dir : str
        Where the results section and images are copied (``<docs_dir>/results.md``,
        ``<docs_dir>/img/*.png``); empty string: do not copy.
    readme : str
        A Markdown file whose block between the lines
        ``<!-- results: begin -->`` and ``<!-- results: end -->`` is replaced by the section
        (images under ``docs_dir``); empty string (the default): leave it alone. A file that
        does not exist (a run outside the checkout) is skipped with a message; one without the
        two marker lines is refused before training.
    reuse_trained : bool
        Keep existing finished run folders trained with the same resolved config instead of
        retraining them (a run whose config differs is retrained); only the
        evaluation and the documents are redone. The check compares configs, not code: a
        reused run was trained by the code of the commit in its ``versions.json``.
    jobs : int
        Training runs at a time, each in its own process (each run uses ``threads`` torch
        threads: jobs x threads should not exceed the cores).
    """

    train: dict = field(default_factory=dict)
    jobs: int = 1
    baselines: list = field(default_factory=lambda: ["kfilter", "pd", "zero"])
    eval: dict = field(default_factory=dict)
    out_dir: str = "runs/results"
    docs_dir: str = "docs"
    readme: str = ""
    reuse_trained: bool = False

    def __post_init__(self):
        check_table("results", "train", self.train)
        if not self.train:
            raise ConfigError("results.train must name at least one training run")
        for name, spec in self.train.items():
            check_table("results", f"train.{name}", spec)
            if "config" not in spec:
                raise ConfigError(f'results.train.{name} needs config = "<built-in name or path>"')
            seeds = spec.get("seeds", [0])
            if not isinstance(seeds, list) or not seeds or len(set(map(str, seeds))) != len(seeds):
                raise ConfigError(
                    f"results.train.{name}.seeds must be a nonempty list of distinct integers >= 0, got {seeds!r}"
                )
            for s in seeds:
                check_int(f"results.train.{name}", "seeds[]", s, 0)
        if not isinstance(self.baselines, list) or not all(isinstance(b, str) for b in self.baselines):
            raise ConfigError(f"results.baselines must be a list of analytic policy names, got {self.baselines!r}")
        EvalConfig.from_dict(self.eval)
        check_bool("results", "reuse_trained", self.reuse_trained)
        check_int("results", "jobs", self.jobs, 1, 256)
        if not isinstance(self.readme, str):
            raise ConfigError(f"results.readme must be a path string ('' for none), got {self.readme!r}")
        if self.readme and not self.docs_dir:
            raise ConfigError("results.readme needs results.docs_dir (where its images are copied)")

    @classmethod
    def from_dict(cls, data: dict) -> ResultsConfig:
        return from_dict(cls, data, "results")

    def train_configs(self) -> dict[str, list[TrainConfig]]:
        """Row name -> one resolved TrainConfig per training seed (base file + overrides,
        ``name`` = row name, ``eval`` = the results' eval table under the row's own)."""
        out = {}
        for name, spec in self.train.items():
            spec = dict(spec)
            base = read_toml(spec.pop("config"))
            seeds = spec.pop("seeds", [spec.get("seed", base.get("seed", 0))])
            merged = deep_merge(base, spec)
            merged["name"] = name
            merged["out_dir"] = str(Path(self.out_dir) / "train" / slug(name))
            merged["eval"] = deep_merge(self.eval, spec.get("eval", {}))
            out[name] = [TrainConfig.from_dict({**merged, "seed": s}) for s in seeds]
        return out


def slug(name: str) -> str:
    """A folder name for a row name: lowercase letters, digits and single dashes."""
    out = "".join(c if c.isalnum() else "-" for c in name.lower())
    return "-".join(p for p in out.split("-") if p) or "row"


def load_config(cls, path=None, overrides=()):
    """Build ``cls`` (TrainConfig, EvalConfig or ResultsConfig) from a TOML file + overrides."""
    data = read_toml(path) if path is not None else {}
    return cls.from_dict(apply_overrides(data, overrides))
