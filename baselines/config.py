"""Configuration of training, evaluation and results runs: dataclasses, TOML files, overrides.

A config file is TOML (``tomllib`` is in the standard library, no dependency). Every field
can be overridden from the command line with ``key=value``; dotted keys reach into tables
(``algo_kwargs.learning_rate=1e-3``, ``scenario.theta_spread=0.3``) and values are read as
TOML values (``seeds=[1,2,3]``, ``normalize=false``), falling back to a plain string.

Built-in configs live in ``baselines/configs/``; :func:`resolve_config_path` accepts a path
or a bare name such as ``ppo``.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
ALGOS = ("ppo", "sac", "td3", "recurrent_ppo")


class ConfigError(ValueError):
    """A configuration value is missing, unknown or out of range."""


# ---------------------------------------------------------------------------- files, overrides
def resolve_config_path(name_or_path: str | Path) -> Path:
    """A config file path, or a built-in name (``"ppo"`` -> ``baselines/configs/ppo.toml``)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    builtin = CONFIG_DIR / (p.name if p.suffix == ".toml" else f"{p.name}.toml")
    if builtin.is_file():
        return builtin
    names = sorted(f.stem for f in CONFIG_DIR.glob("*.toml"))
    raise ConfigError(f"config {str(name_or_path)!r} is neither a file nor a built-in config; "
                      f"built-in: {names}")


def read_toml(path: str | Path) -> dict:
    path = resolve_config_path(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from exc


def parse_value(text: str):
    """A TOML value (``3``, ``1e-3``, ``true``, ``[1, 2]``, ``"x"``), else the raw string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides) -> dict:
    """Return a copy of ``data`` with ``key=value`` strings applied (dotted keys nest)."""
    out = copy.deepcopy(data)
    for item in overrides or ():
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like key=value (e.g. seed=3)")
        key, value = item.split("=", 1)
        parts = [k.strip() for k in key.strip().split(".")]
        if not all(parts):
            raise ConfigError(f"override {item!r}: empty key component")
        node = out
        for k in parts[:-1]:
            nxt = node.setdefault(k, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"override {item!r}: {k!r} is not a table")
            node = nxt
        node[parts[-1]] = parse_value(value.strip())
    return out


def dump_toml(data: dict) -> str:
    """Serialize nested dicts of str/int/float/bool/lists (the config subset) to TOML."""
    lines: list[str] = []

    def scalar(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            if math.isnan(v):
                return "nan"
            if math.isinf(v):
                return "inf" if v > 0 else "-inf"
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{_key(k)} = {scalar(x)}" for k, x in v.items()) + "}"
        if v is None:
            raise ConfigError("TOML has no null: leave the key out instead of None")
        raise ConfigError(f"cannot write {type(v).__name__} to TOML")

    def table(prefix, d):
        plain = {k: v for k, v in d.items() if not isinstance(v, dict)}
        sub = {k: v for k, v in d.items() if isinstance(v, dict)}
        if prefix and (plain or not sub):
            lines.append(f"[{prefix}]")
        for k, v in plain.items():
            lines.append(f"{_key(k)} = {scalar(v)}")
        if plain:
            lines.append("")
        for k, v in sub.items():
            table(f"{prefix}.{_key(k)}" if prefix else _key(k), v)

    table("", _drop_none(data))
    return "\n".join(lines).rstrip() + "\n"


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def _drop_none(d):
    if isinstance(d, dict):
        return {k: _drop_none(v) for k, v in d.items() if v is not None}
    return d


def cli_errors(fn):
    """Decorator for CLI handlers: a ConfigError prints ``error: ...`` and returns exit code 2."""
    import functools
    import sys

    @functools.wraps(fn)
    def wrapper(args):
        try:
            return fn(args)
        except ConfigError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2

    return wrapper


# ---------------------------------------------------------------------------- dataclasses
def _from_dict(cls, data: dict, where: str):
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {sorted(names)}")
    return cls(**data)


def _check_int(where, name, v, lo=None):
    if isinstance(v, bool) or not isinstance(v, int) or (lo is not None and v < lo):
        raise ConfigError(f"{where}.{name} must be an integer >= {lo}, got {v!r}")


def _check_num(where, name, v, lo=None, strict=False):
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if ok and lo is not None:
        ok = v > lo if strict else v >= lo
    if not ok:
        rel = ">" if strict else ">="
        raise ConfigError(f"{where}.{name} must be a finite number {rel} {lo}, got {v!r}")


def _check_bool(where, name, v):
    if not isinstance(v, bool):
        raise ConfigError(f"{where}.{name} must be true or false, got {v!r}")


def _check_table(where, name, v):
    if not isinstance(v, dict):
        raise ConfigError(f"{where}.{name} must be a table, got {v!r}")


@dataclass
class TrainConfig:
    """One training run.

    Attributes
    ----------
    name : str
        Run name; the run folder is ``<out_dir>/<name>`` (``<name>-<n>`` if it exists).
    algo : {"ppo", "sac", "td3", "recurrent_ppo"}
    seed : int
        Seeds torch, numpy and the environment.
    total_timesteps : int
        Training budget in agent-steps: transitions summed over all agent slots of the VecEnv
        (``n_copies * n_agents`` slots advance per environment step).
    n_copies : int
        B, the number of system copies in the batched VecEnv (one slot per agent per copy,
        one policy shared by all agents).
    threads : int
        ``torch.set_num_threads`` for the run.
    normalize : bool
        Wrap the VecEnv in VecNormalize (observations); ``norm_reward`` adds rewards.
    progress_bar : bool
        SB3 progress bar (tqdm/rich).
    policy : str
        SB3 policy name (``MlpPolicy``; ``MlpLstmPolicy`` for recurrent_ppo).
    algo_kwargs : dict
        Keyword arguments of the SB3 algorithm (``learning_rate``, ``n_steps``,
        ``policy_kwargs = {net_arch = [64, 64]}``...).
    env : dict
        Keyword arguments of the environment besides the scenario (``max_cycles``, ``u_max``,
        reward weights, observation mode...); passed through and validated by the env.
    scenario : dict
        Scenario spec, see :func:`baselines.scenarios.build_scenario`.
    out_dir : str
        Parent folder of run folders.
    device : str
        Torch device (``"cpu"``).
    eval : dict
        Evaluation settings (an :class:`EvalConfig` table) used by ``train --evaluate``.
    """

    name: str = ""
    algo: str = "ppo"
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

    def __post_init__(self):
        w = "train"
        if self.algo not in ALGOS:
            raise ConfigError(f"train.algo must be one of {list(ALGOS)}, got {self.algo!r}")
        if not self.name:
            self.name = self.algo
        if not isinstance(self.name, str) or "/" in self.name:
            raise ConfigError(f"train.name must be a string without '/', got {self.name!r}")
        if not self.policy:
            self.policy = "MlpLstmPolicy" if self.algo == "recurrent_ppo" else "MlpPolicy"
        _check_int(w, "seed", self.seed, 0)
        _check_int(w, "total_timesteps", self.total_timesteps, 1)
        _check_int(w, "n_copies", self.n_copies, 1)
        _check_int(w, "threads", self.threads, 1)
        for b in ("normalize", "norm_reward", "progress_bar"):
            _check_bool(w, b, getattr(self, b))
        for t in ("algo_kwargs", "env", "scenario", "eval"):
            _check_table(w, t, getattr(self, t))
        if self.device not in ("cpu", "cuda", "auto"):
            raise ConfigError(f"train.device must be cpu, cuda or auto, got {self.device!r}")
        EvalConfig.from_dict(self.eval)  # validate early

    @classmethod
    def from_dict(cls, data: dict) -> "TrainConfig":
        return _from_dict(cls, data, "train")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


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
        Column name -> scenario spec (see :func:`baselines.scenarios.build_scenario`).
        Empty: the defaults of :func:`baselines.scenarios.default_eval_scenarios`.
    train_scenario : dict
        The training scenario spec, used for the ``train`` column when ``scenarios`` is
        empty (filled in from the run's config).
    env : dict
        Environment keyword arguments for the learned policies (u_max, observation mode...),
        taken from the run's training config when empty.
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
        _check_int(w, "first_seed", self.first_seed, 0)
        _check_int(w, "n_seeds", self.n_seeds, 1)
        _check_num(w, "horizon", self.horizon, 0, strict=True)
        _check_num(w, "settle", self.settle, 0)
        if self.settle >= self.horizon:
            raise ConfigError(f"eval.settle must be < eval.horizon ({self.horizon}), got {self.settle}")
        for t in ("scenarios", "train_scenario", "env", "pd", "kfilter"):
            _check_table(w, t, getattr(self, t))
        for name, spec in self.scenarios.items():
            _check_table(w, f"scenarios.{name}", spec)
        _check_bool(w, "saturate_analytic", self.saturate_analytic)
        _check_bool(w, "deterministic", self.deterministic)
        if self.plot_seed is not None and self.plot_seed not in self.seeds:
            raise ConfigError(f"eval.plot_seed must be one of the evaluation seeds "
                              f"[{self.first_seed}, {self.first_seed + self.n_seeds - 1}], got {self.plot_seed}")
        if self.plot_scenario is not None and self.scenarios and self.plot_scenario not in self.scenarios:
            raise ConfigError(f"eval.plot_scenario must be one of {sorted(self.scenarios)}, "
                              f"got {self.plot_scenario!r}")

    @property
    def seeds(self) -> list[int]:
        return list(range(self.first_seed, self.first_seed + self.n_seeds))

    @classmethod
    def from_dict(cls, data: dict) -> "EvalConfig":
        return _from_dict(cls, data, "eval")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class ResultsConfig:
    """The documented README run: several trainings, one evaluation, docs output.

    Attributes
    ----------
    train : dict
        Row name -> table with ``config`` (a built-in name or path) plus field overrides.
    eval : dict
        An :class:`EvalConfig` table.
    out_dir : str
        Folder of the results run (training runs go below it).
    docs_dir : str
        Where the README table and images are copied (``<docs_dir>/results.md``,
        ``<docs_dir>/img/*.png``); empty string: do not copy.
    reuse_trained : bool
        Keep existing trained run folders (with ``model.zip``) instead of retraining; only the
        evaluation and the documents are redone.
    """

    train: dict = field(default_factory=dict)
    eval: dict = field(default_factory=dict)
    out_dir: str = "runs/results"
    docs_dir: str = "docs"
    reuse_trained: bool = False

    def __post_init__(self):
        _check_table("results", "train", self.train)
        if not self.train:
            raise ConfigError("results.train must name at least one training run")
        for name, spec in self.train.items():
            _check_table("results", f"train.{name}", spec)
            if "config" not in spec:
                raise ConfigError(f"results.train.{name} needs config = \"<built-in name or path>\"")
        EvalConfig.from_dict(self.eval)
        _check_bool("results", "reuse_trained", self.reuse_trained)

    @classmethod
    def from_dict(cls, data: dict) -> "ResultsConfig":
        return _from_dict(cls, data, "results")

    def train_configs(self) -> dict[str, TrainConfig]:
        """Row name -> resolved TrainConfig (base file + overrides, ``name`` = row name)."""
        out = {}
        for name, spec in self.train.items():
            spec = dict(spec)
            base = read_toml(spec.pop("config"))
            merged = _deep_merge(base, spec)
            merged["name"] = name
            merged["out_dir"] = str(Path(self.out_dir) / "train")
            out[name] = TrainConfig.from_dict(merged)
        return out


def _deep_merge(a: dict, b: dict) -> dict:
    out = copy.deepcopy(a)
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def load_config(cls, path=None, overrides=()):
    """Build ``cls`` (TrainConfig, EvalConfig or ResultsConfig) from a TOML file + overrides."""
    data = read_toml(path) if path is not None else {}
    return cls.from_dict(apply_overrides(data, overrides))
