"""Train one BenchMARL run into a run folder, and export its shared actor for the evaluation.

The run folder (:class:`mas_quant_baselines.runs.RunFolder`, back end ``benchmarl``):

``config.toml``       the resolved :class:`~.config.BenchmarlConfig` (with the task's env table)
``seed.txt``, ``backend.txt``, ``versions.json``
``benchmarl/``        BenchMARL's own experiment folder: CSV logs, checkpoints and its
                      marl-eval JSON (``<experiment>/<experiment>.json``)
``marl_eval.json``    a copy of that JSON
``policy.npz``        the actor, exported (:mod:`mas_quant_baselines.exported`)
``train_info.json``   frames, agent-steps, wall time; written last (a folder without it is an
                      interrupted run, which :func:`train` resumes from its last checkpoint)
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from mas_quant_env.files import copy_file

from ..errors import ConfigError
from ..exported import POLICY_FILE, save_mlp
from ..runs import RunFolder, cpu_name, prepare_dir, versions
from ..tomlio import read_toml
from .config import BenchmarlConfig
from .task import CONF_DIR, MasQuantTask

#: BenchMARL's folder inside the run folder
EXPERIMENT_DIR = "benchmarl"


def task_env(cfg: BenchmarlConfig) -> dict:
    """The env keywords of the run: the task's YAML, then ``cfg.env``."""
    return {**MasQuantTask[cfg.task.upper()].get_from_yaml().config, **cfg.env}


def build_experiment(cfg: BenchmarlConfig, save_folder, restore_file=None):
    """The BenchMARL ``Experiment`` of ``cfg`` (composed from this family's Hydra configs, as
    :mod:`.run` composes them), writing under ``save_folder``."""
    from benchmarl.hydra_config import load_experiment_from_hydra
    from hydra import compose, initialize_config_dir

    Path(save_folder).mkdir(parents=True, exist_ok=True)
    overrides = cfg.hydra_overrides(Path(save_folder).absolute())
    if restore_file is not None:
        overrides.append(f"experiment.restore_file={Path(restore_file).absolute()}")
    with initialize_config_dir(str(CONF_DIR), version_base=None):
        hcfg = compose("config", overrides=overrides)
    return load_experiment_from_hydra(hcfg, task_name=f"mas_quant/{cfg.task}")


def actor_layers(experiment) -> tuple[list, str]:
    """(layers, activation) of the experiment's shared actor MLP: (weight, bias) numpy arrays."""
    model = experiment.policy[0].module[0].module[0]  # ProbabilisticActor -> TensorDictSequential -> Mlp
    mlp = model.mlp
    if not mlp.share_params or mlp.centralized:
        raise ValueError("only a decentralized actor with shared parameters can be exported")
    params = dict(mlp.params.flatten_keys(".").items())
    ks = sorted({int(k.split(".")[0]) for k in params})
    layers = [(params[f"{k}.weight"].detach().numpy(), params[f"{k}.bias"].detach().numpy()) for k in ks]
    act = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu"}[mlp.activation_class]
    return layers, act


def _interrupted(run_dir: Path, config: dict) -> bool:
    """Whether ``run_dir`` holds an unfinished run of ``config`` (resumed, or restarted)."""
    if not (run_dir / "config.toml").is_file() or RunFolder(run_dir).complete:
        return False
    try:
        return read_toml(run_dir / "config.toml") == config
    except ConfigError:
        return False


def _latest_checkpoint(run_dir: Path):
    found = sorted(
        run_dir.glob(f"{EXPERIMENT_DIR}/*/checkpoints/checkpoint_*.pt"), key=lambda p: int(p.stem.split("_")[-1])
    )
    return found[-1] if found else None


def train(cfg: BenchmarlConfig, run_dir) -> RunFolder:
    """Train ``cfg`` into ``run_dir`` (new or empty; an interrupted run of the same config
    resumes from its last checkpoint) and export its actor; returns the complete run folder."""
    run_dir = Path(run_dir)
    config = {**cfg.to_dict(), "env": task_env(cfg)}
    restore, interrupted = None, _interrupted(run_dir, config)
    if interrupted:
        restore = _latest_checkpoint(run_dir)
    if restore is None:
        d = prepare_dir(run_dir, force=interrupted, what="run_dir", hint="choose another folder, or finish its run")
        run = RunFolder.create("benchmarl", config, cfg.seed, path=d)
        (run_dir / EXPERIMENT_DIR).mkdir()
    else:
        run = RunFolder(run_dir)
        print(f"[benchmarl] {cfg.name} {cfg.task} seed {cfg.seed} resumes from {restore}", flush=True)
    torch.set_num_threads(cfg.threads)
    exp = build_experiment(
        dataclasses.replace(cfg, overrides=(*cfg.overrides, f"experiment.checkpoint_interval={_every(cfg)}")),
        run_dir / EXPERIMENT_DIR,
        restore,
    )
    import benchmarl
    import tensordict
    import torchrl

    run.write_versions(
        {
            "versions": versions(),
            "benchmarl": benchmarl.__version__,
            "torchrl": torchrl.__version__,
            "tensordict": tensordict.__version__,
            "torch_threads": torch.get_num_threads(),
        }
    )
    t0 = time.perf_counter()
    exp.run()
    wall = time.perf_counter() - t0
    layers, activation = actor_layers(exp)
    save_mlp(run_dir / POLICY_FILE, layers, activation, squash="tanh")
    folder = Path(exp.folder_name)
    copy_file(folder / f"{folder.name}.json", run_dir / "marl_eval.json")
    run.write_train_info(
        {
            "frames": int(exp.total_frames),
            "agent_steps": int(exp.total_frames) * cfg.n_agents,
            "iterations": int(exp.n_iters_performed),
            "wall_seconds": wall,
            "agent_steps_per_second": int(exp.total_frames) * cfg.n_agents / wall,
            "resumed_from": None if restore is None else str(restore.relative_to(run_dir)),
            "cpu": cpu_name(),
        }
    )
    return run


def _every(cfg: BenchmarlConfig) -> int:
    """Checkpoint interval in frames: about a fifth of the run, in whole batches."""
    return cfg.frames_per_batch * max(1, -(-cfg.iterations // 5))


def deterministic_actions(experiment, observations: np.ndarray) -> np.ndarray:
    """The experiment's own policy on (M, N, D) observations, deterministic (for the export check)."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    obs = torch.as_tensor(observations, dtype=torch.float32)
    td = TensorDict({"agents": TensorDict({"observation": obs}, batch_size=obs.shape[:2])}, batch_size=obs.shape[:1])
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        return experiment.policy(td).get(("agents", "action")).numpy()
