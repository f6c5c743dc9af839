"""Scale-out training with Ray RLlib: multi-agent PPO, one policy shared by every agent.

Training needs the optional extra ``rllib`` (``pip install ".[rllib]"``: ``ray[rllib]`` 2.61,
which pins ``gymnasium==1.2.2``, and torch); the evaluation (``--evaluate``,
``mas-quant-env evaluate``) also needs ``train`` (its batched env is an SB3 VecEnv) and
``plot`` (figures). Ray, RLlib and torch are imported lazily, so this module imports (and its
config checks run) without them.

How it works
------------
- The environment is registered with :func:`ray.tune.registry.register_env` under
  :data:`ENV_NAME`; the creator :func:`env_creator` wraps
  ``consensus_tracking_v0.parallel_env(**env_config)`` in RLlib's
  ``ParallelPettingZooEnv``. ``env_config`` holds the environment keywords of the config's
  ``env`` table plus ``scenario_spec`` (the ``scenario`` table, built on each env runner
  with :func:`baselines.scenarios.build_scenario`).
- PPO runs on RLlib's new API stack (RLModule + Learner, EnvRunner + ConnectorV2). All
  agents map to one module, :data:`POLICY_ID`, through
  ``multi_agent(policies=..., policy_mapping_fn=...)`` and a ``MultiRLModuleSpec``.
- ``num_env_runners = 0`` samples in the driver process; ``k > 0`` starts k EnvRunner actors
  on the Ray cluster. A local Ray instance is started unless ``RAY_ADDRESS`` (or
  ``address=``/``--address``) names an existing cluster.
- Before building the algorithm, :func:`check_env_runner_cpus` compares the CPUs the
  EnvRunners and the driver ask for with what the cluster has free: Ray would otherwise wait
  forever for actors it cannot place, with no error.

The run folder
--------------
``<out_dir>/<name>`` (``<name>-2``, ``-3``... if it exists), like the SB3 runs:

``config.toml``       the resolved :class:`RLlibTrainConfig` (feed it back with ``--config``)
``seed.txt``          the seed
``versions.json``     Python, packages, platform, CPU, git commit (:func:`baselines.train.versions`),
                      Ray version, address and the CPUs the cluster had and the run needed
``checkpoint/``       the final RLlib checkpoint (``Algorithm.save_to_path``; resume with
                      ``Algorithm.from_checkpoint``); the shared module is
                      ``checkpoint/learner_group/learner/rl_module/<POLICY_ID>``
``checkpoints/iter_<k>/``  intermediate checkpoints (``checkpoint_every > 0``)
``progress.csv``      one row per training iteration (:data:`PROGRESS_COLUMNS`)
``result.json``       the last iteration's RLlib result
``train_info.json``   env/agent steps, setup and training wall time, seconds per iteration
``tb/``               TensorBoard scalars (``tensorboardX``, a dependency of ``ray[rllib]``)
``eval/``             evaluation results (``--evaluate``, or ``mas-quant-env evaluate RUN``)

:class:`RLlibPolicy` loads such a folder (or a bare checkpoint) for the evaluation of
:mod:`baselines.evaluate`, on the same seeds and scenarios as the SB3 models.

Sharp edges
-----------
- ``train_batch_size`` counts *environment* steps (RLlib's multi-agent default
  ``count_steps_by="env_steps"``): one batch of B env steps holds N * B transitions of the
  shared module. ``minibatch_size`` counts transitions of that module (agent steps).
- RLlib's ``clip_actions`` defaults to False; its ``normalize_actions`` (default True) would
  unsquash and clip bounded Box actions. This script sets both False: the raw Gaussian
  sample goes to the environment, which clips to [-1, 1] and scales by ``u_max`` as
  specified. :class:`RLlibPolicy` (evaluation) clips its actions to the action space, like
  SB3's ``predict``.
- Asking for more EnvRunner CPUs than the cluster has free hangs Ray without an error;
  :func:`check_env_runner_cpus` refuses such a config up front.
"""

from __future__ import annotations

import argparse
import copy
import csv
import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from .config import ConfigError, apply_overrides, dump_toml, read_toml
from .policies import Policy

#: Name under which the environment is registered with Ray Tune's registry.
ENV_NAME = "mas_quant_env/consensus_tracking_v0"
#: Module (policy) id shared by every agent.
POLICY_ID = "shared_policy"
#: Columns of ``progress.csv``.
PROGRESS_COLUMNS = (
    "iteration", "env_steps", "env_steps_this_iter", "agent_steps", "episodes", "episode_return_mean",
    "episode_return_per_agent_mean", "episode_len_mean", "policy_loss", "vf_loss", "entropy",
    "mean_kl", "module_steps_trained", "time_this_iter_s", "time_total_s",
)
ACTIVATIONS = ("tanh", "relu", "silu", "elu", "linear")


# ---------------------------------------------------------------------------- configuration
def _where(name):
    return f"rllib.{name}"


def _int(name, v, lo, hi=None):
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ConfigError(f"{_where(name)} must be an integer {rng}, got {v!r}")


def _num(name, v, lo, strict=False, hi=None):
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    ok = ok and (v > lo if strict else v >= lo) and (hi is None or v <= hi)
    if not ok:
        rng = f"{'>' if strict else '>='} {lo}" + ("" if hi is None else f" and <= {hi}")
        raise ConfigError(f"{_where(name)} must be a finite number {rng}, got {v!r}")


@dataclass
class RLlibTrainConfig:
    """One RLlib PPO training run (shared policy, new API stack).

    Attributes
    ----------
    name : str
        Run name; the run folder is ``<out_dir>/<name>`` (``<name>-<n>`` if it exists).
    seed : int
        ``config.debugging(seed=)``: seeds torch, numpy and every env runner's environments.
    iterations : int
        Number of ``Algorithm.train()`` calls (each samples ``train_batch_size`` env steps).
    num_env_runners : int
        Remote EnvRunner actors (0: sample in the driver process).
    num_envs_per_env_runner : int
        Environment copies per EnvRunner.
    num_cpus_per_env_runner : float
        Logical CPUs Ray reserves per EnvRunner actor (> 0; fractions allowed, e.g. 0.5 to
        place 2 runners next to the driver on 2 cores).
    num_cpus_for_main_process : float
        CPUs counted for the driver (the algorithm and its local learner) by
        :func:`check_env_runner_cpus`.
    sample_timeout_s : float
        How long the driver waits for the remote EnvRunners' samples in one iteration (> 0).
        RLlib discards samples that arrive later and the iteration trains on nothing; its
        default of 60 s is raised to 300 s here (slow or CPU-starved runners).
    train_batch_size : int
        Environment steps per training iteration (``train_batch_size_per_learner``), NOT
        agent steps: the shared module trains on N times as many transitions.
    minibatch_size : int
        SGD minibatch size in transitions (agent steps) of the shared module.
    num_epochs : int
        Passes over each train batch.
    lr, gamma, lambda_, clip_param, vf_clip_param, vf_loss_coeff, entropy_coeff, grad_clip
        PPO hyper-parameters (``grad_clip = 0``: no clipping).
    hiddens : list of int
        Hidden layer sizes of the policy and value networks (``fcnet_hiddens``).
    activation : str
        Hidden activation, one of :data:`ACTIVATIONS`.
    threads : int
        ``torch.set_num_threads`` in the driver (the learner).
    checkpoint_every : int
        Also save ``checkpoints/iter_<k>`` every k iterations (0: final checkpoint only).
    env : dict
        Environment keywords besides the scenario (``max_cycles``, ``u_max``, reward
        weights, ``observation``, ``history``), passed to ``parallel_env`` and validated there.
    scenario : dict
        Scenario spec, see :func:`baselines.scenarios.build_scenario`.
    out_dir : str
        Parent folder of run folders.
    eval : dict
        An :class:`baselines.config.EvalConfig` table, used by ``--evaluate``.
    """

    name: str = "rllib_ppo"
    seed: int = 0
    iterations: int = 100
    num_env_runners: int = 0
    num_envs_per_env_runner: int = 1
    num_cpus_per_env_runner: float = 1.0
    num_cpus_for_main_process: float = 1.0
    sample_timeout_s: float = 300.0
    train_batch_size: int = 4000
    minibatch_size: int = 512
    num_epochs: int = 10
    lr: float = 3e-4
    gamma: float = 0.99
    lambda_: float = 0.95
    clip_param: float = 0.2
    vf_clip_param: float = 1e4
    vf_loss_coeff: float = 0.5
    entropy_coeff: float = 0.0
    grad_clip: float = 0.5
    hiddens: list = field(default_factory=lambda: [64, 64])
    activation: str = "tanh"
    threads: int = 1
    checkpoint_every: int = 0
    env: dict = field(default_factory=dict)
    scenario: dict = field(default_factory=dict)
    out_dir: str = "runs"
    eval: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise ConfigError(f"rllib.name must be a non-empty string without '/', got {self.name!r}")
        _int("seed", self.seed, 0)
        _int("iterations", self.iterations, 1)
        _int("num_env_runners", self.num_env_runners, 0)
        _int("num_envs_per_env_runner", self.num_envs_per_env_runner, 1)
        _num("num_cpus_per_env_runner", self.num_cpus_per_env_runner, 0, strict=True)
        _num("num_cpus_for_main_process", self.num_cpus_for_main_process, 0)
        _num("sample_timeout_s", self.sample_timeout_s, 0, strict=True)
        _int("train_batch_size", self.train_batch_size, 1)
        _int("minibatch_size", self.minibatch_size, 1)
        if self.minibatch_size > self.train_batch_size:  # RLlib's PPO refuses it too
            raise ConfigError(f"rllib.minibatch_size must be in [1, train_batch_size = "
                              f"{self.train_batch_size}], got {self.minibatch_size}")
        _int("num_epochs", self.num_epochs, 1)
        _num("lr", self.lr, 0, strict=True)
        _num("gamma", self.gamma, 0, hi=1)
        _num("lambda_", self.lambda_, 0, hi=1)
        _num("clip_param", self.clip_param, 0, strict=True)
        _num("vf_clip_param", self.vf_clip_param, 0, strict=True)
        _num("vf_loss_coeff", self.vf_loss_coeff, 0)
        _num("entropy_coeff", self.entropy_coeff, 0)
        _num("grad_clip", self.grad_clip, 0)
        if (not isinstance(self.hiddens, list) or not self.hiddens
                or not all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in self.hiddens)):
            raise ConfigError(f"rllib.hiddens must be a non-empty list of integers >= 1, got {self.hiddens!r}")
        if self.activation not in ACTIVATIONS:
            raise ConfigError(f"rllib.activation must be one of {list(ACTIVATIONS)}, got {self.activation!r}")
        _int("threads", self.threads, 1)
        _int("checkpoint_every", self.checkpoint_every, 0)
        for t in ("env", "scenario", "eval"):
            if not isinstance(getattr(self, t), dict):
                raise ConfigError(f"rllib.{t} must be a table, got {getattr(self, t)!r}")
        if "scenario" in self.env or "scenario_spec" in self.env:
            raise ConfigError("rllib.env must not contain 'scenario'/'scenario_spec': put the "
                              "scenario spec in the [scenario] table")
        from .config import EvalConfig
        EvalConfig.from_dict(self.eval)  # validate early

    @classmethod
    def from_dict(cls, data: dict) -> "RLlibTrainConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ConfigError(f"rllib: unknown key(s) {sorted(unknown)}; allowed: {sorted(names)}")
        return cls(**copy.deepcopy(data))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def env_config(self) -> dict:
        """The ``env_config`` handed to :func:`env_creator` on every env runner."""
        return {**copy.deepcopy(self.env), "scenario_spec": copy.deepcopy(self.scenario)}


def load_rllib_config(path=None, overrides=()) -> RLlibTrainConfig:
    """An :class:`RLlibTrainConfig` from an optional TOML file plus ``key=value`` overrides."""
    data = read_toml(path) if path is not None else {}
    return RLlibTrainConfig.from_dict(apply_overrides(data, overrides))


# ---------------------------------------------------------------------------- env, mapping
def make_parallel_env(env_config: dict | None = None):
    """``consensus_tracking_v0.parallel_env`` from an RLlib ``env_config`` (see :func:`env_creator`)."""
    from mas_quant_env import consensus_tracking_v0

    from .scenarios import build_scenario

    kwargs = dict(env_config or {})
    spec = kwargs.pop("scenario_spec", None)
    if spec is not None:
        kwargs["scenario"] = build_scenario(spec)
    return consensus_tracking_v0.parallel_env(**kwargs)


def env_creator(env_config):
    """Env creator registered with Ray: ``ParallelPettingZooEnv(parallel_env(**env_config))``.

    Parameters
    ----------
    env_config : dict or ray.rllib.env.env_context.EnvContext
        Environment keywords of ``consensus_tracking_v0.parallel_env``; an optional
        ``scenario_spec`` entry is turned into ``scenario=build_scenario(spec)``.
    """
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    return ParallelPettingZooEnv(make_parallel_env(env_config))


def register() -> str:
    """Register :func:`env_creator` as :data:`ENV_NAME` with Ray Tune's registry; return the name."""
    from ray.tune.registry import register_env

    register_env(ENV_NAME, env_creator)
    return ENV_NAME


def shared_policy_mapping(agent_id, episode=None, **kwargs) -> str:
    """``policy_mapping_fn``: every agent maps to :data:`POLICY_ID` (parameter sharing)."""
    return POLICY_ID


# ---------------------------------------------------------------------------- resources
def check_env_runner_cpus(num_env_runners: int, num_cpus_per_env_runner: float,
                          available_cpus: float, num_cpus_for_main_process: float = 1.0,
                          cluster: bool = False) -> float:
    """Refuse a config whose EnvRunners cannot all be placed (Ray would hang without an error).

    The EnvRunner actors ask Ray for ``num_env_runners * num_cpus_per_env_runner`` CPUs; the
    driver (the algorithm and its local learner) needs ``num_cpus_for_main_process`` more.
    With the default one CPU per runner and per driver this is the rule
    ``num_env_runners < available CPUs``.

    Parameters
    ----------
    num_env_runners : int
        Requested remote EnvRunners (>= 0).
    num_cpus_per_env_runner : float
        CPUs per EnvRunner (> 0).
    available_cpus : float
        Free CPUs of the Ray cluster (``ray.available_resources()["CPU"]``).
    num_cpus_for_main_process : float
        CPUs counted for the driver.
    cluster : bool
        True when connected to an existing cluster (changes only the advice in the error).

    Returns
    -------
    float
        The CPUs the run needs.

    Raises
    ------
    ConfigError
        If the run needs more CPUs than are available, naming the largest
        ``num_env_runners`` that fits.
    """
    if num_env_runners == 0:
        return num_cpus_for_main_process
    need = num_env_runners * num_cpus_per_env_runner + num_cpus_for_main_process
    if need > available_cpus + 1e-9:
        fit = max(0, math.floor((available_cpus - num_cpus_for_main_process) / num_cpus_per_env_runner + 1e-9))
        raise ConfigError(
            f"num_env_runners={num_env_runners} needs {num_env_runners} x {num_cpus_per_env_runner:g} "
            f"CPU (num_cpus_per_env_runner) + {num_cpus_for_main_process:g} CPU for the driver = "
            f"{need:g} CPUs, but the Ray cluster has {available_cpus:g} CPUs available; Ray would "
            f"wait for the missing CPUs forever without an error. Use num_env_runners in "
            f"[0, {fit}] (with one CPU per runner: num_env_runners < available CPUs), lower "
            f"num_cpus_per_env_runner (e.g. 0.5), or "
            + ("add nodes to the cluster (ray start --address=<head>:6379 on each)."
               if cluster else "start the local Ray with more logical CPUs (--num-cpus), which "
               "oversubscribes the cores."))
    return need


# ---------------------------------------------------------------------------- algorithm
def build_algo_config(cfg: RLlibTrainConfig):
    """The ``PPOConfig`` of a run (new API stack, one shared module)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    model = DefaultModelConfig(fcnet_hiddens=list(cfg.hiddens), fcnet_activation=cfg.activation,
                               head_fcnet_hiddens=[], vf_share_layers=False)
    return (
        PPOConfig()
        .api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)
        .environment(register(), env_config=cfg.env_config(),
                     normalize_actions=False, clip_actions=False)
        .framework("torch")
        .env_runners(num_env_runners=cfg.num_env_runners,
                     num_envs_per_env_runner=cfg.num_envs_per_env_runner,
                     num_cpus_per_env_runner=cfg.num_cpus_per_env_runner,
                     sample_timeout_s=cfg.sample_timeout_s, rollout_fragment_length="auto")
        .learners(num_learners=0, num_gpus_per_learner=0)
        .multi_agent(policies={POLICY_ID}, policy_mapping_fn=shared_policy_mapping,
                     count_steps_by="env_steps")
        .rl_module(rl_module_spec=MultiRLModuleSpec(
            rl_module_specs={POLICY_ID: RLModuleSpec(model_config=model)}))
        .training(train_batch_size_per_learner=cfg.train_batch_size,
                  minibatch_size=cfg.minibatch_size, num_epochs=cfg.num_epochs, lr=cfg.lr,
                  gamma=cfg.gamma, lambda_=cfg.lambda_, clip_param=cfg.clip_param,
                  vf_clip_param=cfg.vf_clip_param, vf_loss_coeff=cfg.vf_loss_coeff,
                  entropy_coeff=cfg.entropy_coeff, grad_clip=cfg.grad_clip or None)
        .debugging(seed=cfg.seed, log_level="WARN")
    )


def run_versions(ray_info: dict) -> dict:
    """``versions.json`` content: :func:`baselines.train.versions` plus Ray and its resources."""
    from importlib import metadata

    import torch

    from .train import versions

    v = versions()
    for pkg in ("ray",):
        try:
            v[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:  # pragma: no cover
            v[pkg] = None
    return {"versions": v, "torch_threads": torch.get_num_threads(), "ray": ray_info}


def _g(d, *keys, default=float("nan")):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def _sum(x):
    """A per-agent dict of counts summed (RLlib reports agent steps per agent id)."""
    if isinstance(x, dict):
        return sum(x.values()) if x else float("nan")
    return x


def progress_row(result: dict, n_agents: int) -> dict:
    """One ``progress.csv`` row (:data:`PROGRESS_COLUMNS`) from an ``Algorithm.train()`` result."""
    er, lr = result.get("env_runners", {}), _g(result, "learners", POLICY_ID, default={})
    ret = _g(er, "episode_return_mean")
    return {
        "iteration": result.get("training_iteration"),
        "env_steps": result.get("num_env_steps_sampled_lifetime", _g(er, "num_env_steps_sampled_lifetime")),
        "env_steps_this_iter": _g(er, "num_env_steps_sampled", default=0),
        "agent_steps": _sum(_g(er, "num_agent_steps_sampled_lifetime")),
        "episodes": _g(er, "num_episodes_lifetime"),
        "episode_return_mean": ret,
        "episode_return_per_agent_mean": ret / n_agents if isinstance(ret, (int, float)) else float("nan"),
        "episode_len_mean": _g(er, "episode_len_mean"),
        "policy_loss": _g(lr, "policy_loss"),
        "vf_loss": _g(lr, "vf_loss"),
        "entropy": _g(lr, "entropy"),
        "mean_kl": _g(lr, "mean_kl_loss"),
        "module_steps_trained": _g(lr, "num_module_steps_trained"),
        "time_this_iter_s": result.get("time_this_iter_s"),
        "time_total_s": result.get("time_total_s"),
    }


def empty_iteration_warning(row: dict, cfg: RLlibTrainConfig) -> str | None:
    """The warning for an iteration that sampled nothing (RLlib only logs it), else None."""
    if row.get("env_steps_this_iter"):
        return None
    return (f"warning: iteration {row.get('iteration')} sampled no env steps: the EnvRunners did "
            f"not return within sample_timeout_s={cfg.sample_timeout_s:g} s and RLlib discarded "
            f"their samples (CPU-starved or slow runners); raise sample_timeout_s or lower "
            f"train_batch_size / num_env_runners")


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (str, bool, type(None))):
        return x
    if isinstance(x, int):
        return int(x)
    try:
        f = float(x)
    except (TypeError, ValueError):
        return repr(x)
    return f if math.isfinite(f) else None


def _init_ray(address, ray_tmp_dir, num_cpus, quiet):
    """Connect to ``address`` (or ``RAY_ADDRESS``) or start a local instance; True if we started it."""
    import logging

    import ray

    if ray.is_initialized():
        return False
    address = address or os.environ.get("RAY_ADDRESS") or None
    kw = {"include_dashboard": False, "logging_level": logging.WARNING if quiet else logging.INFO,
          "log_to_driver": not quiet}
    if address:
        if num_cpus is not None:
            raise ConfigError("--num-cpus only applies to a local Ray instance; the CPUs of an "
                              "existing cluster are set by `ray start --num-cpus` on its nodes")
        if ray_tmp_dir is not None:
            raise ConfigError("--ray-tmp-dir only applies to a local Ray instance; a cluster's "
                              "temp folder is set by `ray start --temp-dir` on its nodes")
        kw.pop("include_dashboard")
        ray.init(address=address, **kw)
    else:
        if ray_tmp_dir is not None:
            Path(ray_tmp_dir).mkdir(parents=True, exist_ok=True)
            kw["_temp_dir"] = str(Path(ray_tmp_dir).resolve())
        ray.init(num_cpus=num_cpus, **kw)
    return True


def train(cfg: RLlibTrainConfig, *, address: str | None = None, ray_tmp_dir: str | None = None,
          num_cpus: int | None = None, run_dir=None, quiet: bool = True, progress: bool = False,
          evaluate: bool = False) -> Path:
    """Train RLlib PPO (shared policy) into a run folder; return the folder.

    Parameters
    ----------
    cfg : RLlibTrainConfig
    address : str, optional
        Ray cluster address (``"auto"``, ``"<head-ip>:6379"``, ``"ray://<head-ip>:10001"``);
        default ``$RAY_ADDRESS``; if neither is set, a local Ray instance is started (and shut
        down at the end). If Ray is already initialized in this process, it is used as is.
    ray_tmp_dir : str, optional
        Ray's session/log/spill folder for a local instance (Ray's default ``/tmp/ray``). A
        cluster's is set on its nodes by ``ray start --temp-dir``.
    num_cpus : int, optional
        Logical CPUs of a local Ray instance (default: detected).
    run_dir : path, optional
        Use this (new or empty) folder instead of ``<out_dir>/<name>``.
    quiet : bool
        Keep Ray's INFO logs and the EnvRunners' output off the console.
    progress : bool
        Print one line per iteration.
    evaluate : bool
        Afterwards evaluate the final checkpoint with the analytic baselines (``cfg.eval``,
        see :func:`evaluate_run`) into ``<run>/eval``.

    Returns
    -------
    pathlib.Path
        The run folder (layout in the module docstring).

    Raises
    ------
    ConfigError
        Invalid environment keywords, a non-empty ``run_dir``, or more EnvRunner CPUs than the
        cluster has free (see :func:`check_env_runner_cpus`), before any actor starts.
    """
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import numpy as np
    import ray
    import torch

    from .train import new_run_dir

    # validate the environment keywords before any Ray process starts
    try:
        probe = make_parallel_env(cfg.env_config())
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"rllib.env {cfg.env} / rllib.scenario {cfg.scenario}: {exc}") from exc
    n_agents = len(probe.possible_agents)
    probe.close()

    if run_dir is not None and Path(run_dir).is_dir() and any(Path(run_dir).iterdir()):
        raise ConfigError(f"run_dir {run_dir} is not empty")

    torch.set_num_threads(cfg.threads)
    np.random.seed(cfg.seed)
    t_setup = time.perf_counter()
    started = _init_ray(address, ray_tmp_dir, num_cpus, quiet)
    algo = tb = None
    try:
        # refuse what Ray could never place before anything is written or started
        available = float(ray.available_resources().get("CPU", 0.0))
        where = address or os.environ.get("RAY_ADDRESS") or "local"
        need = check_env_runner_cpus(cfg.num_env_runners, cfg.num_cpus_per_env_runner, available,
                                     cfg.num_cpus_for_main_process, cluster=where != "local")
        if run_dir is None:
            run_dir = new_run_dir(cfg.out_dir, cfg.name)
        else:
            run_dir = Path(run_dir)
            run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "config.toml").write_text(dump_toml(cfg.to_dict()))
        (run_dir / "seed.txt").write_text(f"{cfg.seed}\n")
        ray_info = {"address": where,
                    "cluster_cpus": float(ray.cluster_resources().get("CPU", 0.0)),
                    "available_cpus": available, "cpus_needed": need,
                    "nodes": len([n for n in ray.nodes() if n.get("Alive")])}
        (run_dir / "versions.json").write_text(json.dumps(run_versions(ray_info), indent=2))

        with _results_dir_in(run_dir):
            algo = build_algo_config(cfg).build_algo()
        setup_s = time.perf_counter() - t_setup
        from tensorboardX import SummaryWriter  # a dependency of ray[rllib]

        tb = SummaryWriter(str(run_dir / "tb"))
        result, iter_s = {}, []
        t0 = time.perf_counter()
        with open(run_dir / "progress.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=PROGRESS_COLUMNS)
            w.writeheader()
            for it in range(1, cfg.iterations + 1):
                ti = time.perf_counter()
                result = algo.train()
                iter_s.append(round(time.perf_counter() - ti, 3))
                row = progress_row(result, n_agents)
                w.writerow(row)
                fh.flush()
                for k, v in row.items():
                    if k not in ("iteration", "env_steps") and isinstance(v, (int, float)) and math.isfinite(v):
                        tb.add_scalar(f"rllib/{k}", v, row["env_steps"])
                warn = empty_iteration_warning(row, cfg)
                if warn:
                    print(warn, file=sys.stderr, flush=True)
                if progress:
                    print(f"iter {it:4d}  env steps {row['env_steps']:.0f}  return/agent "
                          f"{row['episode_return_per_agent_mean']:.4g}  {iter_s[-1]:.2f} s", flush=True)
                if cfg.checkpoint_every and it % cfg.checkpoint_every == 0 and it < cfg.iterations:
                    algo.save_to_path(str((run_dir / "checkpoints" / f"iter_{it}").resolve()))
        wall = time.perf_counter() - t0
        algo.save_to_path(str((run_dir / "checkpoint").resolve()))
        (run_dir / "result.json").write_text(json.dumps(_jsonable(
            {k: v for k, v in result.items() if k != "config"}), indent=2))
        last = progress_row(result, n_agents)
        info = {
            "algo": "rllib_ppo", "seed": cfg.seed, "iterations": cfg.iterations,
            "env_steps": last["env_steps"], "agent_steps": last["agent_steps"],
            "n_agents": n_agents, "num_env_runners": cfg.num_env_runners,
            "healthy_env_runners": _g(result, "fault_tolerance", "num_healthy_workers", default=None),
            "setup_seconds": round(setup_s, 2), "wall_seconds": round(wall, 2),
            "iteration_seconds": iter_s,
            "env_steps_per_second": round(last["env_steps"] / wall, 1) if wall > 0 else None,
            "ray_address": ray_info["address"],
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        (run_dir / "train_info.json").write_text(json.dumps(_jsonable(info), indent=2))
    finally:
        if tb is not None:
            tb.close()
        if algo is not None:
            algo.stop()
        if started:
            ray.shutdown()
        if run_dir is not None:
            _remove_empty_tree(Path(run_dir) / "ray_logdir")
    if evaluate:
        evaluate_run(run_dir)
    return run_dir


def _remove_empty_tree(p: Path) -> None:
    """Remove ``p`` if it holds nothing but empty folders."""
    if not p.is_dir() or any(f.is_file() or f.is_symlink() for f in p.rglob("*")):
        return
    for d in sorted(p.rglob("*"), key=lambda x: len(x.parts), reverse=True):
        d.rmdir()
    p.rmdir()


class _results_dir_in:
    """Point the Trainable's own log folder (an empty ``~/ray_results/<date>...``) into the run.

    ``Algorithm`` (a Ray Tune ``Trainable``) makes that folder under
    ``ray.tune.trainable.trainable.DEFAULT_STORAGE_PATH`` when built outside Tune; it stays
    empty with this script, so it is put under ``<run>/ray_logdir`` and removed if empty.
    """

    def __init__(self, run_dir: Path):
        self.target = str((run_dir / "ray_logdir").resolve())

    def __enter__(self):
        try:
            import ray.tune.trainable.trainable as tt
        except ImportError:  # pragma: no cover
            self.tt = None
            return self
        self.tt = tt if hasattr(tt, "DEFAULT_STORAGE_PATH") else None
        if self.tt is not None:
            self.old = tt.DEFAULT_STORAGE_PATH
            tt.DEFAULT_STORAGE_PATH = self.target
        return self

    def __exit__(self, *exc):
        if self.tt is not None:
            self.tt.DEFAULT_STORAGE_PATH = self.old
        return False


def evaluate_run(run_dir, baselines=("kfilter", "pd", "zero"), out_dir=None):
    """Evaluate a run's final checkpoint next to analytic baselines, like ``train --evaluate``.

    Uses :func:`baselines.evaluate.evaluate_config` with the run's ``eval`` table: the same
    seeds, scenarios and metrics as the SB3 runs. Results (``results.md``, ``results.json``,
    plots) go to ``<run>/eval`` unless ``out_dir`` is given.

    Returns
    -------
    baselines.evaluate.EvalResult
    """
    from .config import EvalConfig
    from .evaluate import evaluate_config

    policy = RLlibPolicy(run_dir)
    cfg = EvalConfig.from_dict(policy.config.eval)
    out = Path(run_dir) / "eval" if out_dir is None else Path(out_dir)
    return evaluate_config(cfg, [policy, *baselines], out)


# ---------------------------------------------------------------------------- inference
def find_checkpoint(path) -> Path:
    """The RLlib checkpoint folder of ``path``: a checkpoint itself or a run folder holding one."""
    p = Path(path)
    for cand in (p, p / "checkpoint"):
        if (cand / "rllib_checkpoint.json").is_file():
            return cand
    raise FileNotFoundError(f"{str(path)!r} is neither an RLlib checkpoint folder (with "
                            f"rllib_checkpoint.json) nor a run folder with checkpoint/")


class RLlibPolicy(Policy):
    """The shared RLModule of an RLlib checkpoint, as an evaluation policy and an SB3-style predictor.

    Loads only the module (``RLModule.from_checkpoint`` on
    ``<checkpoint>/learner_group/learner/rl_module/<module_id>``): no Ray instance is started.
    It implements the :class:`baselines.policies.Policy` interface that
    :func:`baselines.evaluate.evaluate` drives (``act`` on the VecEnv observations, normalized
    actions in [-1, 1]), SB3's ``predict(obs, state, episode_start, deterministic)`` and a
    PettingZoo helper :meth:`act_dict`.

    Parameters
    ----------
    path : path
        A run folder of :func:`train` or an RLlib checkpoint folder (``<run>/checkpoint``,
        ``<run>/checkpoints/iter_<k>`` or a bare checkpoint).
    deterministic : bool
        Deterministic actions (the Gaussian mean) in :meth:`act`.
    name : str, optional
        Row label (default: the run's ``name``).
    module_id : str
        The module to load (default :data:`POLICY_ID`).

    Attributes
    ----------
    config : RLlibTrainConfig
        The run's config (the defaults for a bare checkpoint outside a run folder).
    env_options : dict
        ``observation`` / ``history`` / ``u_max`` of the run's ``env`` table: the evaluation
        builds this policy's env with them.
    observation_space, action_space : gymnasium.spaces.Box
        The spaces of one agent.
    checkpoint : pathlib.Path
    run_dir : pathlib.Path or None
    """

    raw = False

    def __init__(self, path, deterministic: bool = True, name: str | None = None,
                 module_id: str = POLICY_ID):
        self.checkpoint = find_checkpoint(path)
        try:
            import torch
            from ray.rllib.core import COMPONENT_LEARNER, COMPONENT_LEARNER_GROUP, COMPONENT_RL_MODULE
            from ray.rllib.core.rl_module.rl_module import RLModule
        except ImportError as exc:
            raise ImportError(f"loading the RLlib checkpoint {str(self.checkpoint)!r} needs the rllib "
                              f"extra (pip install \".[rllib]\"): {exc}") from exc
        mdir = self.checkpoint / COMPONENT_LEARNER_GROUP / COMPONENT_LEARNER / COMPONENT_RL_MODULE / module_id
        if not mdir.is_dir():
            found = sorted(d.name for d in mdir.parent.iterdir() if d.is_dir()) if mdir.parent.is_dir() else []
            raise FileNotFoundError(f"checkpoint {str(self.checkpoint)!r} has no module {module_id!r}; "
                                    f"modules: {found}")
        self.module = RLModule.from_checkpoint(mdir)
        self.module.eval()
        self.module_id = module_id
        self.observation_space = self.module.observation_space
        self.action_space = self.module.action_space
        self._dist_cls = self.module.get_inference_action_dist_cls()
        self._torch = torch
        # <run>/checkpoint or <run>/checkpoints/iter_<k>
        runs = [d for d in (self.checkpoint.parent, self.checkpoint.parent.parent)
                if (d / "config.toml").is_file()]
        self.run_dir = runs[0] if runs else None
        self.config = (load_rllib_config(self.run_dir / "config.toml") if self.run_dir is not None
                       else RLlibTrainConfig(name="rllib"))
        self.name = name or self.config.name
        self.deterministic = deterministic
        env = dict(self.config.env)
        self.env_options = {k: env[k] for k in ("observation", "history", "u_max") if k in env}

    @classmethod
    def load(cls, path, **kwargs) -> "RLlibPolicy":
        """Same as the constructor (SB3-style ``load``)."""
        return cls(path, **kwargs)

    def describe(self) -> dict:
        """JSON-ready description (for the evaluation's results files)."""
        return {"name": self.name, "class": type(self).__name__, "raw": self.raw,
                "run_dir": None if self.run_dir is None else str(self.run_dir),
                "checkpoint": str(self.checkpoint), "algo": "rllib_ppo", "module_id": self.module_id}

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions for a batch of observations, like SB3's ``BasePolicy.predict``.

        Parameters
        ----------
        observation : array_like, shape (obs_dim,) or (B, obs_dim)
            One agent's observation, or one row per agent (any batch).
        state, episode_start
            Ignored (the module is not recurrent); accepted for SB3 compatibility.
        deterministic : bool
            True: the Gaussian mean; False: a sample.

        Returns
        -------
        actions : numpy.ndarray, float32, shape (1,) or (B, 1)
            Clipped to the action space (as SB3 clips).
        state : None
        """
        import numpy as np
        from ray.rllib.core.columns import Columns

        torch = self._torch
        obs = np.asarray(observation, dtype=np.float32)
        shape = self.observation_space.shape
        single = obs.shape == shape
        if single:
            obs = obs[None]
        if obs.ndim != len(shape) + 1 or obs.shape[1:] != shape:
            raise ValueError(f"observation must have shape {shape} or (B, {', '.join(map(str, shape))}) "
                             f"for this policy, got {np.shape(observation)}; were the env options "
                             f"(observation, history) the same as in training ({self.env_options})?")
        with torch.no_grad():
            out = self.module.forward_inference({Columns.OBS: torch.from_numpy(obs)})
            dist = self._dist_cls.from_logits(out[Columns.ACTION_DIST_INPUTS])
            act = (dist.to_deterministic() if deterministic else dist).sample()
        act = act.cpu().numpy().astype(np.float32).reshape((len(obs),) + self.action_space.shape)
        act = np.clip(act, self.action_space.low, self.action_space.high)
        return (act[0] if single else act), None

    def act(self, obs, meas):
        """(B, N) normalized actions from the VecEnv observations (B*N, D) (evaluation interface)."""
        import numpy as np

        a, _ = self.predict(np.asarray(obs), deterministic=self.deterministic)
        return np.asarray(a, dtype=np.float64).reshape(np.shape(meas["y"]))

    def act_dict(self, observations: dict, deterministic: bool | None = None) -> dict:
        """PettingZoo helper: ``{agent: obs}`` -> ``{agent: action}``, all agents in one batch."""
        import numpy as np

        det = self.deterministic if deterministic is None else deterministic
        agents = list(observations)
        acts, _ = self.predict(np.stack([observations[a] for a in agents]), deterministic=det)
        return dict(zip(agents, acts))


def is_rllib_run(path) -> bool:
    """True if ``path`` is an RLlib checkpoint or a run folder holding one (for ``build_policy``)."""
    try:
        find_checkpoint(path)
        return True
    except FileNotFoundError:
        return False


# ---------------------------------------------------------------------------- command line
#: dest -> default of the options only the RLlib backend has (see :func:`add_backend_options`)
RLLIB_ONLY_OPTIONS = {"num_env_runners": None, "address": None, "ray_tmp_dir": None,
                      "num_cpus": None, "verbose": False}


def _add_ray_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--num-env-runners", type=int, default=None,
                   help="remote EnvRunner actors (0: sample in the driver); overrides the config")
    p.add_argument("--address", default=None,
                   help="existing Ray cluster to join, e.g. <head-ip>:6379 or auto (default: "
                        "$RAY_ADDRESS; neither set: start a local Ray instance)")
    p.add_argument("--ray-tmp-dir", default=None,
                   help="temp/session/log folder of a local Ray instance (Ray's default /tmp/ray)")
    p.add_argument("--num-cpus", type=int, default=None,
                   help="logical CPUs of a local Ray instance (default: detected)")
    p.add_argument("--verbose", action="store_true", help="show Ray's INFO logs and EnvRunner output")


def add_rllib_train_args(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add every option of ``python -m baselines.rllib_ppo`` to ``p`` (a standalone command)."""
    p.add_argument("--config", default=None,
                   help="TOML file with RLlibTrainConfig fields (default: the built-in defaults)")
    p.add_argument("overrides", nargs="*", metavar="key=value",
                   help="config overrides, e.g. iterations=20 env.max_cycles=500 scenario.theta_spread=0.2")
    p.add_argument("--iterations", type=int, default=None, help="training iterations; overrides the config")
    p.add_argument("--seed", type=int, default=None, help="overrides the config")
    p.add_argument("--name", default=None, help="run name; overrides the config")
    p.add_argument("--out-dir", default=None, help="parent folder of the run folder; overrides the config")
    p.add_argument("--run-dir", default=None, help="write into this folder instead of <out_dir>/<name>")
    p.add_argument("--evaluate", action="store_true",
                   help="evaluate the final checkpoint with the analytic baselines into <run>/eval")
    _add_ray_options(p)
    p.set_defaults(func=run_from_args)
    return p


def add_backend_options(train_parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Give the SB3 ``train`` command a ``--backend {sb3,rllib}`` switch and the Ray options.

    For ``mas-quant-env train --backend rllib [--config FILE] [key=value ...]
    [--num-env-runners K] [--address ADDR] ...``: call it on the parser returned by
    :func:`baselines.train.add_train_command`. It shares that command's ``--config``,
    ``--run-dir``, ``--evaluate`` and ``key=value`` overrides (RLlibTrainConfig fields with
    ``--backend rllib``, where ``--config`` defaults to the built-in defaults rather than
    ``ppo``); the Ray options are refused with ``--backend sb3``.
    """
    sb3_func = train_parser.get_default("func")
    sb3_config = train_parser.get_default("config")
    train_parser.add_argument("--backend", choices=("sb3", "rllib"), default="sb3",
                              help="sb3 (default): Stable-Baselines3 on one machine; rllib: Ray "
                                   "RLlib PPO, local or on a Ray cluster (needs the rllib extra)")
    _add_ray_options(train_parser)
    train_parser.set_defaults(config=None)

    def dispatch(args) -> int:
        if args.backend == "rllib":
            return run_from_args(args)
        used = [k for k, d in RLLIB_ONLY_OPTIONS.items() if getattr(args, k, d) != d]
        if used:
            flags = ", ".join("--" + k.replace("_", "-") for k in used)
            print(f"error: {flags} only apply to --backend rllib", file=sys.stderr)
            return 2
        if args.config is None:
            args.config = sb3_config
        return sb3_func(args)

    train_parser.set_defaults(func=dispatch)
    return train_parser


def config_from_args(args) -> RLlibTrainConfig:
    """The :class:`RLlibTrainConfig` of parsed options (flags override ``key=value`` overrides)."""
    overrides = list(getattr(args, "overrides", None) or [])
    for key in ("num_env_runners", "iterations", "seed"):
        v = getattr(args, key, None)
        if v is not None:
            overrides.append(f"{key}={v}")
    for key in ("name", "out_dir"):
        v = getattr(args, key, None)
        if v is not None:
            overrides.append(f"{key}={json.dumps(v)}")
    return load_rllib_config(getattr(args, "config", None), overrides)


def run_from_args(args) -> int:
    """Run :func:`train` for parsed options; print the run folder, train info (and results)."""
    try:
        cfg = config_from_args(args)
        t0 = time.perf_counter()
        run = train(cfg, address=getattr(args, "address", None),
                    ray_tmp_dir=getattr(args, "ray_tmp_dir", None),
                    num_cpus=getattr(args, "num_cpus", None), run_dir=getattr(args, "run_dir", None),
                    quiet=not getattr(args, "verbose", False), progress=True,
                    evaluate=getattr(args, "evaluate", False))
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"run folder: {run}  ({time.perf_counter() - t0:.1f} s)")
    print((run / "train_info.json").read_text())
    if getattr(args, "evaluate", False):
        print((run / "eval" / "results.md").read_text())
    return 0


def main(argv=None) -> int:
    """``python -m baselines.rllib_ppo [--config FILE] [key=value ...] [--num-env-runners K] ...``."""
    p = argparse.ArgumentParser(prog="python -m baselines.rllib_ppo", description=__doc__.split("\n")[0])
    add_rllib_train_args(p)
    args = p.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
