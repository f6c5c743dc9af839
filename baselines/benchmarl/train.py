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
from ..exported import POLICY_FILE, mlp_actions, save_mlp
from ..runs import RunFolder, cpu_name, prepare_dir, versions
from ..tomlio import read_toml
from .config import BenchmarlConfig, hydra_value
from .task import CONF_DIR

#: BenchMARL's folder inside the run folder
EXPERIMENT_DIR = "benchmarl"


def compose(cfg: BenchmarlConfig, save_folder, restore_file=None):
    """The Hydra config of ``cfg`` (this family's ``config.yaml`` with
    :meth:`~.config.BenchmarlConfig.hydra_overrides`), as :mod:`.run` composes it."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    overrides = cfg.hydra_overrides(Path(save_folder).absolute())
    if restore_file is not None:
        overrides.append(f"experiment.restore_file={hydra_value(str(Path(restore_file).absolute()))}")
    with initialize_config_dir(str(CONF_DIR), version_base=None):
        return hydra_compose("config", overrides=overrides)


def task_env(cfg: BenchmarlConfig) -> dict:
    """The env keywords the run trains with: the task's YAML under ``cfg.env`` and any
    ``task.*`` override, read from the composed config."""
    from omegaconf import OmegaConf

    return OmegaConf.to_container(compose(cfg, ".").task, resolve=True)


def build_experiment(cfg: BenchmarlConfig, save_folder, restore_file=None):
    """The BenchMARL ``Experiment`` of ``cfg``, writing under ``save_folder``."""
    from benchmarl.hydra_config import load_experiment_from_hydra

    Path(save_folder).mkdir(parents=True, exist_ok=True)
    return load_experiment_from_hydra(compose(cfg, save_folder, restore_file), task_name=f"mas_quant/{cfg.task}")


def actor_layers(experiment) -> tuple[list, str, str]:
    """(layers, activation, squash) of the experiment's shared actor: its MLP's (weight, bias)
    numpy arrays, and how the output's location becomes the deterministic action (TanhNormal:
    ``"tanh"``; Normal: ``"clip"``, the env clips). ValueError for an actor this cannot export."""
    model = experiment.policy[0].module[0].module[0]  # ProbabilisticActor -> TensorDictSequential -> Mlp
    mlp = getattr(model, "mlp", None)
    if mlp is None or not mlp.share_params or mlp.centralized:
        raise ValueError("only a decentralized MLP actor with shared parameters can be exported")
    acts = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu"}
    if mlp.activation_class not in acts:
        raise ValueError(f"the actor's activation must be one of {list(acts)}, got {mlp.activation_class}")
    params = dict(mlp.params.flatten_keys(".").items())
    ks = sorted({int(k.split(".")[0]) for k in params})
    if set(params) != {f"{k}.{p}" for k in ks for p in ("weight", "bias")}:
        raise ValueError(f"the actor must be Linear layers and activations only, got parameters {sorted(params)}")
    layers = [(params[f"{k}.weight"].detach().numpy(), params[f"{k}.bias"].detach().numpy()) for k in ks]
    squash = "tanh" if experiment.algorithm_config.use_tanh_normal else "clip"
    return layers, acts[mlp.activation_class], squash


def check_exportable(experiment) -> None:
    """Refuse, before training, a run whose actor cannot be exported or that writes no marl-eval JSON."""
    actor_layers(experiment)
    if not (experiment.config.evaluation and experiment.config.create_json):
        raise ConfigError("benchmarl: experiment.evaluation and experiment.create_json must stay true (marl-eval JSON)")


def export(experiment, path: Path) -> None:
    """Write the experiment's actor to ``path`` (``policy.npz``) and check, on random
    observations, that :class:`~mas_quant_baselines.exported.ExportedPolicy`'s forward pass
    gives BenchMARL's deterministic actions (ValueError otherwise; nothing is written)."""
    layers, activation, squash = actor_layers(experiment)
    n, d = experiment.test_env.n_agents, experiment.observation_spec["agents", "observation"].shape[-1]
    obs = np.random.default_rng(0).normal(0.0, 2.0, (64, n, d)).astype(np.float32)
    ours = mlp_actions([(w.T, b) for w, b in layers], activation, squash, obs.reshape(-1, d))
    theirs = np.clip(deterministic_actions(experiment, obs).reshape(-1, 1), -1, 1)
    if not np.allclose(ours, theirs, rtol=0, atol=1e-5):
        raise ValueError(f"the exported actor differs from BenchMARL's by {np.abs(ours - theirs).max():.3g}")
    save_mlp(path, layers, activation, squash)


def _interrupted(run_dir: Path, config: dict) -> bool:
    """Whether ``run_dir`` holds an unfinished run of ``config`` (resumed, or restarted)."""
    if not (run_dir / "config.toml").is_file() or RunFolder(run_dir).complete:
        return False
    try:
        return read_toml(run_dir / "config.toml") == config
    except ConfigError:
        return False


def _latest_checkpoint(run_dir: Path):
    """The newest of the run's BenchMARL checkpoints that loads (a run killed while saving one
    leaves a truncated file), or None."""
    found = sorted(
        run_dir.glob(f"{EXPERIMENT_DIR}/*/checkpoints/checkpoint_*.pt"), key=lambda p: int(p.stem.split("_")[-1])
    )
    for path in reversed(found):
        try:
            torch.load(path, map_location="cpu", weights_only=False)
            return path
        except Exception as exc:  # any unreadable checkpoint is skipped
            print(f"[benchmarl] skipping the unreadable checkpoint {path}: {type(exc).__name__}", flush=True)
    return None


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
    else:
        run = RunFolder(run_dir)
        print(f"[benchmarl] {cfg.name} {cfg.task} seed {cfg.seed} resumes from {restore}", flush=True)
    torch.set_num_threads(cfg.threads)
    exp = build_experiment(
        dataclasses.replace(cfg, overrides=(*cfg.overrides, f"experiment.checkpoint_interval={_every(cfg)}")),
        run_dir / EXPERIMENT_DIR,
        restore,
    )
    check_exportable(exp)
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
    session = time.perf_counter() - t0
    export(exp, run_dir / POLICY_FILE)
    folder = Path(exp.folder_name)
    copy_file(folder / f"{folder.name}.json", run_dir / "marl_eval.json")
    wall = float(exp.total_time) if restore is not None else session  # BenchMARL's sum over the sessions
    run.write_train_info(
        {
            "frames": int(exp.total_frames),
            "agent_steps": int(exp.total_frames) * cfg.n_agents,
            "iterations": int(exp.n_iters_performed),
            "wall_seconds": wall,
            "session_seconds": session,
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
