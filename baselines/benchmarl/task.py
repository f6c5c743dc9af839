"""The v1 task suite as a BenchMARL task family: ``mas_quant/<task>``, one per suite task.

:class:`MasQuantTask` is BenchMARL's ``Task`` enum of the family and :class:`MasQuantClass`
its ``TaskClass``: the environment is :class:`~.env.ConsensusTorchRLEnv` with the task's
YAML (``conf/task/mas_quant/<task>.yaml``: the keywords of
``consensus_tracking_v1.parallel_env``), all agents in one group ``"agents"`` and the global
state ``"state"`` offered to centralized critics (MAPPO, MASAC). The evaluation rollouts are
``max_cycles`` decisions long, the training episodes' length.

BenchMARL 1.5.2 finds its tasks in ``benchmarl.environments.task_config_registry``;
:func:`register` (run on import of this module) adds the family there, so
``MasQuantTask.PAPER.get_from_yaml()`` works from Python and ``task=mas_quant/paper`` from
:mod:`.run`'s Hydra entry point. The YAMLs have no typed schema (BenchMARL warns "TaskConfig
python dataclass not found"): the env checks every keyword when it is built.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path

from benchmarl.environments import task_config_registry
from benchmarl.environments.common import Task, TaskClass
from benchmarl.utils import _read_yaml_config
from torchrl.data import Composite
from torchrl.envs import EnvBase

from .env import ConsensusTorchRLEnv

#: the folder of this family's Hydra configs (``config.yaml``, ``task/mas_quant/*.yaml``)
CONF_DIR = Path(__file__).parent / "conf"
#: BenchMARL's name of the family (``task=mas_quant/paper``)
ENV_NAME = "mas_quant"


class MasQuantClass(TaskClass):
    """One task of the family with its config (the env keywords)."""

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed, device) -> Callable[[], EnvBase]:
        config = copy.deepcopy(self.config)
        return lambda: ConsensusTorchRLEnv(num_envs=num_envs, seed=seed, device=device, **config)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return env.max_cycles

    def group_map(self, env: EnvBase) -> dict:
        return env.group_map

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        del spec["state"]
        return spec

    def state_spec(self, env: EnvBase) -> Composite:
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def info_spec(self, env: EnvBase) -> None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> None:
        return None

    @staticmethod
    def env_name() -> str:
        return ENV_NAME


class MasQuantTask(Task):
    """The tasks of ``consensus_tracking_v1`` (:mod:`mas_quant_env.tasks`)."""

    PAPER = None
    MIXED = None
    LARGE = None
    COARSE = None
    UNCERTAIN = None
    CYCLIC = None

    @staticmethod
    def associated_class():
        return MasQuantClass

    @staticmethod
    def env_name() -> str:
        return ENV_NAME

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        """The task with its config from ``path`` (default: this family's YAML of the task)."""
        path = path or str(CONF_DIR / "task" / ENV_NAME / f"{self.name.lower()}.yaml")
        return self.get_task(config=_read_yaml_config(path))


def register() -> None:
    """Add ``mas_quant/<task>`` to BenchMARL's task registry (idempotent)."""
    for t in MasQuantTask:
        task_config_registry[f"{ENV_NAME}/{t.name.lower()}"] = t


register()
