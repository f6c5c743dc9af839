"""The configuration of an RLlib PPO run: :class:`RLlibTrainConfig`, on the shared validators.

Every field is checked at construction by the validators of :mod:`mas_quant_baselines.config`
(``rllib.<field>`` and its allowed range in the message); :func:`load_rllib_config` reads a
TOML file (or the built-in ``rllib_ppo``) plus ``key=value`` overrides.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field

from ..config import EvalConfig, check_int, check_num, check_table, from_dict
from ..errors import ConfigError
from ..tomlio import apply_overrides, read_toml

#: activations RLlib's default model accepts
ACTIVATIONS = ("tanh", "relu", "silu", "elu", "linear")
W = "rllib"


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
        Also save ``checkpoints/iter_<k>`` every k iterations, the points ``train --resume``
        continues from (0: every tenth of ``iterations``).
    env : dict
        Environment keywords besides the scenario (``max_cycles``, ``u_max``, reward
        weights, ``observation``, ``history``), passed to ``parallel_env`` and validated there.
    scenario : dict
        Scenario spec, see :func:`mas_quant_baselines.scenarios.build_scenario`.
    out_dir : str
        Parent folder of run folders.
    eval : dict
        An :class:`mas_quant_baselines.config.EvalConfig` table, used by ``--evaluate``.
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
        check_int(W, "seed", self.seed, 0)
        check_int(W, "iterations", self.iterations, 1)
        check_int(W, "num_env_runners", self.num_env_runners, 0)
        check_int(W, "num_envs_per_env_runner", self.num_envs_per_env_runner, 1)
        check_num(W, "num_cpus_per_env_runner", self.num_cpus_per_env_runner, 0, strict=True)
        check_num(W, "num_cpus_for_main_process", self.num_cpus_for_main_process, 0)
        check_num(W, "sample_timeout_s", self.sample_timeout_s, 0, strict=True)
        check_int(W, "train_batch_size", self.train_batch_size, 1)
        check_int(W, "minibatch_size", self.minibatch_size, 1)
        if self.minibatch_size > self.train_batch_size:  # RLlib's PPO refuses it too
            raise ConfigError(
                f"rllib.minibatch_size must be in [1, train_batch_size = "
                f"{self.train_batch_size}], got {self.minibatch_size}"
            )
        check_int(W, "num_epochs", self.num_epochs, 1)
        check_num(W, "lr", self.lr, 0, strict=True)
        check_num(W, "gamma", self.gamma, 0, hi=1)
        check_num(W, "lambda_", self.lambda_, 0, hi=1)
        check_num(W, "clip_param", self.clip_param, 0, strict=True)
        check_num(W, "vf_clip_param", self.vf_clip_param, 0, strict=True)
        check_num(W, "vf_loss_coeff", self.vf_loss_coeff, 0)
        check_num(W, "entropy_coeff", self.entropy_coeff, 0)
        check_num(W, "grad_clip", self.grad_clip, 0)
        if (
            not isinstance(self.hiddens, list)
            or not self.hiddens
            or not all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in self.hiddens)
        ):
            raise ConfigError(f"rllib.hiddens must be a non-empty list of integers >= 1, got {self.hiddens!r}")
        if self.activation not in ACTIVATIONS:
            raise ConfigError(f"rllib.activation must be one of {list(ACTIVATIONS)}, got {self.activation!r}")
        check_int(W, "threads", self.threads, 1)
        check_int(W, "checkpoint_every", self.checkpoint_every, 0)
        for t in ("env", "scenario", "eval"):
            check_table(W, t, getattr(self, t))
        if "scenario" in self.env or "scenario_spec" in self.env:
            raise ConfigError(
                "rllib.env must not contain 'scenario'/'scenario_spec': put the scenario spec in the [scenario] table"
            )
        EvalConfig.from_dict(self.eval)  # validate early

    @classmethod
    def from_dict(cls, data: dict) -> RLlibTrainConfig:
        return from_dict(cls, data, W)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def checkpoint_period(self) -> int:
        """Iterations between checkpoints (``checkpoint_every``, or a tenth of ``iterations``)."""
        return self.checkpoint_every or max(self.iterations // 10, 1)

    def env_config(self) -> dict:
        """The ``env_config`` handed to :func:`env_creator` on every env runner."""
        return {**copy.deepcopy(self.env), "scenario_spec": copy.deepcopy(self.scenario)}


def load_rllib_config(path=None, overrides=()) -> RLlibTrainConfig:
    """An :class:`RLlibTrainConfig` from an optional TOML file plus ``key=value`` overrides."""
    data = read_toml(path) if path is not None else {}
    return RLlibTrainConfig.from_dict(apply_overrides(data, overrides))
