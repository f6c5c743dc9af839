"""BenchMARL's Hydra entry point with the ``mas_quant`` task family registered.

``python -m mas_quant_baselines.benchmarl.run algorithm=mappo task=mas_quant/paper`` runs one
BenchMARL experiment, as ``python benchmarl/run.py`` does for BenchMARL's own tasks (which
work here too: ``task=vmas/balance``); any BenchMARL option follows (``seed=1``,
``experiment.max_n_frames=1_250_000``, ``task.u_max=5``, ``-m`` for a multirun sweep).
BenchMARL writes its outputs (CSV logs, the marl-eval JSON) under Hydra's run folder.
"""

from __future__ import annotations

import hydra
from benchmarl.hydra_config import load_experiment_from_hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from . import task as _task  # noqa: F401  (registers mas_quant/<task>)


@hydra.main(version_base=None, config_path="conf", config_name="config")
def main(cfg: DictConfig) -> None:
    """Build the experiment the Hydra config describes and run it."""
    task_name = HydraConfig.get().runtime.choices.task
    load_experiment_from_hydra(cfg, task_name=task_name).run()


if __name__ == "__main__":
    main()
