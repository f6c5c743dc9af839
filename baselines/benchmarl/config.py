"""One BenchMARL training run as a typed config, and the Hydra overrides it stands for.

:class:`BenchmarlConfig` holds what the leaderboard compares on (algorithm, task, seed, the
budget in agent-steps) and the PPO settings, named as in ``ppo_v1``. The defaults are
``ppo_v1``'s where BenchMARL has the same knob, so the learned rows differ in the critic
(MAPPO: one critic of the global state; IPPO: each agent's critic of its own observation) and
in BenchMARL's implementation, not in the budget or the batch:

=====================  ==================  ===========================================
here                   ppo_v1 (SB3)        BenchMARL option
=====================  ==================  ===========================================
``slots = 512``        128 copies x 4      ``on_policy_n_envs_per_worker = slots // N``
``n_steps = 128``      ``n_steps``         ``on_policy_collected_frames_per_batch = copies x n_steps``
``minibatches = 8``    batch 8192 of 65k   ``on_policy_minibatch_size = frames per batch // 8``
``epochs = 10``        ``n_epochs``        ``on_policy_n_minibatch_iters``
``lr = 3e-4``          ``learning_rate``   ``lr``
``gamma``, ``lmbda``   0.99, 0.98          ``gamma``, ``algorithm.lmbda``
``clip_epsilon``       ``clip_range`` 0.2  ``algorithm.clip_epsilon``
``initial_scale``      ``log_std_init``    ``algorithm.scale_mapping = biased_softplus_<s>``
``num_cells``          ``net_arch``        ``model.num_cells``, ``critic_model.num_cells``
=====================  ==================  ===========================================

Frames are env steps of BenchMARL: one frame is a decision of all N agents of a copy, so a
budget of ``total_timesteps`` agent-steps is ``total_timesteps / N`` frames, rounded up to
whole batches.

What stays BenchMARL's own: its gradient clipping (``clip_grad_val = 5``; SB3 clips the norm at
0.5), Adam's ``adam_eps = 1e-6`` (SB3 1e-5), ``critic_coef = 1`` (SB3's ``vf_coef`` 0.5),
advantages not normalized (SB3 normalizes per minibatch), and a state-dependent Gaussian scale
before the tanh squash (SB3: a state-independent log standard deviation, no squash, the env
clips); SB3's observation and reward normalization (``VecNormalize``) has no BenchMARL
counterpart. ``overrides`` sets any of them (``"experiment.clip_grad_val=0.5"``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from mas_quant_env.catalog import TASK_NAMES

from ..config import check_int, check_num, check_table
from ..errors import ConfigError

#: the on-policy algorithms of BenchMARL this family is run with
ALGORITHMS = ("mappo", "ippo")


def hydra_value(v) -> str:
    """``v`` as a Hydra override value: ``null``, ``true``/``false``, numbers, lists, and
    strings quoted (so that a path or a number-like string keeps its type and characters)."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(hydra_value(x) for x in v) + "]"
    if isinstance(v, str):
        return "'" + v.replace("\\", "\\\\").replace("'", "\\'") + "'"
    raise ConfigError(f"benchmarl.env: {v!r} has no Hydra override form (use numbers, strings, booleans, lists)")


@dataclass(frozen=True)
class BenchmarlConfig:
    """One training run (see the module docstring for each field's BenchMARL option).

    ``env`` holds the keywords of ``consensus_tracking_v1.parallel_env`` on top of the task's
    YAML (``conf/task/mas_quant/<task>.yaml``); ``overrides`` any further Hydra overrides
    (``"experiment.adam_eps=1e-5"``), applied last.
    """

    name: str = "mappo_v1"
    algorithm: str = "mappo"
    task: str = "paper"
    seed: int = 0
    total_timesteps: int = 5_000_000
    slots: int = 512
    n_steps: int = 128
    minibatches: int = 8
    epochs: int = 10
    lr: float = 3e-4
    gamma: float = 0.99
    lmbda: float = 0.98
    clip_epsilon: float = 0.2
    initial_scale: float = 0.22
    num_cells: tuple = (64, 64)
    evaluations: int = 5
    threads: int = 1
    env: dict = field(default_factory=dict)
    overrides: tuple = ()

    def __post_init__(self):
        w = "benchmarl"
        if self.algorithm not in ALGORITHMS:
            raise ConfigError(f"{w}.algorithm must be one of {list(ALGORITHMS)}, got {self.algorithm!r}")
        if self.task not in TASK_NAMES:
            raise ConfigError(f"{w}.task must be one of {list(TASK_NAMES)}, got {self.task!r}")
        check_int(w, "seed", self.seed, 0)
        for name in ("total_timesteps", "slots", "n_steps", "minibatches", "epochs", "evaluations", "threads"):
            check_int(w, name, getattr(self, name), 1)
        for name in ("lr", "gamma", "lmbda", "clip_epsilon"):
            check_num(w, name, getattr(self, name), 0, strict=True, hi=1)
        check_num(w, "initial_scale", self.initial_scale, 0, strict=True, hi=10)
        cells = self.num_cells
        if not isinstance(cells, (list, tuple)) or not cells:
            raise ConfigError(f"{w}.num_cells must be a non-empty list of integers >= 1, got {cells!r}")
        for c in cells:
            check_int(w, "num_cells[]", c, 1)
        object.__setattr__(self, "num_cells", tuple(cells))
        check_table(w, "env", self.env)
        if {"task", "render_mode"} & set(self.env):
            raise ConfigError(f"{w}.env must be a table of env keywords without task or render_mode, got {self.env!r}")
        if isinstance(self.overrides, str) or not all(isinstance(o, str) and "=" in o for o in self.overrides):
            raise ConfigError(f'{w}.overrides must be a list of Hydra overrides "key=value", got {self.overrides!r}')
        object.__setattr__(self, "overrides", tuple(self.overrides))
        if self.frames_per_batch // self.minibatches < 1:
            raise ConfigError(
                f"{w}.minibatches must be at most the frames per batch ({self.frames_per_batch}), got {self.minibatches}"
            )

    @classmethod
    def from_dict(cls, data: dict) -> BenchmarlConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"benchmarl: unknown keys {unknown}; allowed: {sorted(known)}")
        return cls(**data)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["num_cells"], d["overrides"] = list(self.num_cells), list(self.overrides)
        return d

    @property
    def n_agents(self) -> int:
        from mas_quant_env.tasks import get_task

        return get_task(self.task).scenario.n_agents

    @property
    def copies(self) -> int:
        """Batched copies of the task (``slots // N``, at least 1)."""
        return max(1, self.slots // self.n_agents)

    @property
    def frames_per_batch(self) -> int:
        return self.copies * self.n_steps

    @property
    def iterations(self) -> int:
        """Training iterations: the budget in whole batches (rounded up)."""
        return math.ceil(self.total_timesteps / (self.n_agents * self.frames_per_batch))

    @property
    def frames(self) -> int:
        return self.iterations * self.frames_per_batch

    @property
    def agent_steps(self) -> int:
        return self.frames * self.n_agents

    def hydra_overrides(self, save_folder) -> list:
        """The overrides of this family's ``config.yaml`` that make this run."""
        fpb = self.frames_per_batch
        cells = "[" + ",".join(map(str, self.num_cells)) + "]"
        out = [
            f"algorithm={self.algorithm}",
            f"task=mas_quant/{self.task}",
            f"seed={self.seed}",
            f"experiment.max_n_frames={self.frames}",
            f"experiment.on_policy_collected_frames_per_batch={fpb}",
            f"experiment.on_policy_n_envs_per_worker={self.copies}",
            f"experiment.on_policy_minibatch_size={fpb // self.minibatches}",
            f"experiment.on_policy_n_minibatch_iters={self.epochs}",
            f"experiment.lr={self.lr}",
            f"experiment.gamma={self.gamma}",
            f"experiment.evaluation_interval={fpb * math.ceil(self.iterations / self.evaluations)}",
            f"experiment.save_folder={hydra_value(str(save_folder))}",
            f"algorithm.lmbda={self.lmbda}",
            f"algorithm.clip_epsilon={self.clip_epsilon}",
            f"algorithm.scale_mapping=biased_softplus_{self.initial_scale}",
            f"model.num_cells={cells}",
            f"critic_model.num_cells={cells}",
        ]
        out += [f"++task.{k}={hydra_value(v)}" for k, v in self.env.items()]
        return out + list(self.overrides)
