"""RLlib PPO training into a run folder (shared policy, new API stack).

:func:`train` validates the env keywords, starts or joins Ray (:mod:`.cluster`), refuses
EnvRunner CPUs the cluster cannot place, builds the ``PPOConfig`` of :func:`build_algo_config`
and writes the run folder described in :mod:`mas_quant_baselines.rllib`: one ``progress.csv`` row per
iteration (:func:`progress_row`), TensorBoard scalars, checkpoints, ``train_info.json``.
Ray, RLlib, torch and tensorboardX (the ``rllib`` extra) are imported when training starts.
"""

from __future__ import annotations

import csv
import math
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from mas_quant_env.files import atomic_dir, atomic_path, write_json

from .. import checkpoint
from ..errors import ConfigError, require
from ..runs import RunFolder, check_empty_or_absent, jsonable, versions
from ..tomlio import read_toml
from .cluster import check_env_runner_cpus, init_ray
from .config import RLlibTrainConfig
from .env import POLICY_ID, make_parallel_env, register, shared_policy_mapping

#: name of an intermediate checkpoint: this prefix and its iteration (``checkpoints/iter_<k>``)
CHECKPOINT_PREFIX = "iter_"

#: Columns of ``progress.csv``.
PROGRESS_COLUMNS = (
    "iteration",
    "env_steps",
    "env_steps_this_iter",
    "agent_steps",
    "episodes",
    "episode_return_mean",
    "episode_return_per_agent_mean",
    "episode_len_mean",
    "policy_loss",
    "vf_loss",
    "entropy",
    "mean_kl",
    "module_steps_trained",
    "time_this_iter_s",
    "time_total_s",
)


def build_algo_config(cfg: RLlibTrainConfig):
    """The ``PPOConfig`` of a run (new API stack, one shared module)."""
    require("ray.rllib", "rllib", "RLlib training")
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    model = DefaultModelConfig(
        fcnet_hiddens=list(cfg.hiddens), fcnet_activation=cfg.activation, head_fcnet_hiddens=[], vf_share_layers=False
    )
    return (
        PPOConfig()
        .api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)
        .environment(register(), env_config=cfg.env_config(), normalize_actions=False, clip_actions=False)
        .framework("torch")
        .env_runners(
            num_env_runners=cfg.num_env_runners,
            num_envs_per_env_runner=cfg.num_envs_per_env_runner,
            num_cpus_per_env_runner=cfg.num_cpus_per_env_runner,
            sample_timeout_s=cfg.sample_timeout_s,
            rollout_fragment_length="auto",
        )
        .learners(num_learners=0, num_gpus_per_learner=0)
        .multi_agent(policies={POLICY_ID}, policy_mapping_fn=shared_policy_mapping, count_steps_by="env_steps")
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={POLICY_ID: RLModuleSpec(model_config=model)}))
        .training(
            train_batch_size_per_learner=cfg.train_batch_size,
            minibatch_size=cfg.minibatch_size,
            num_epochs=cfg.num_epochs,
            lr=cfg.lr,
            gamma=cfg.gamma,
            lambda_=cfg.lambda_,
            clip_param=cfg.clip_param,
            vf_clip_param=cfg.vf_clip_param,
            vf_loss_coeff=cfg.vf_loss_coeff,
            entropy_coeff=cfg.entropy_coeff,
            grad_clip=cfg.grad_clip or None,
        )
        .debugging(seed=cfg.seed, log_level="WARN")
    )


def run_versions(ray_info: dict) -> dict:
    """``versions.json`` content: :func:`mas_quant_baselines.runs.versions` plus Ray and its resources."""
    torch = require("torch", "rllib", "RLlib training")
    v = versions(extra_packages=("ray",))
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
    return (
        f"warning: iteration {row.get('iteration')} sampled no env steps: the EnvRunners did "
        f"not return within sample_timeout_s={cfg.sample_timeout_s:g} s and RLlib discarded "
        f"their samples (CPU-starved or slow runners); raise sample_timeout_s or lower "
        f"train_batch_size / num_env_runners"
    )


def train(
    cfg: RLlibTrainConfig,
    *,
    address: str | None = None,
    ray_tmp_dir: str | None = None,
    num_cpus: int | None = None,
    run_dir=None,
    quiet: bool = True,
    progress: bool = False,
) -> Path:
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
    if run_dir is not None:  # refuse a file or a non-empty folder before Ray starts
        check_empty_or_absent(run_dir, "run_dir")
    return _run(cfg, run_dir, None, address, ray_tmp_dir, num_cpus, quiet, progress)


def resume(
    run_dir,
    *,
    address: str | None = None,
    ray_tmp_dir: str | None = None,
    num_cpus: int | None = None,
    quiet: bool = True,
    progress: bool = False,
) -> Path:
    """Continue an interrupted run in its folder from its newest ``checkpoints/iter_<k>`` (from
    the start when it has none), with the configuration it was started with.

    RLlib restores the algorithm's state from the checkpoint (module weights, optimizer,
    connector and counter states); the EnvRunners are built anew, so their environments start
    new episodes and draw other random numbers: the resumed run is not the uninterrupted one bit
    for bit. ``progress.csv`` keeps the rows up to the checkpoint. A complete run folder
    (``train_info.json``) is left as it is. Options as in :func:`train`.
    """
    run_dir = Path(run_dir)
    cfg = RLlibTrainConfig.from_dict(read_toml(run_dir / "config.toml"))
    if RunFolder(run_dir).complete:
        print(f"[train] {run_dir} is complete (train_info.json): nothing to resume", flush=True)
        return run_dir
    ckpt = checkpoint.latest(run_dir, CHECKPOINT_PREFIX)
    if ckpt is None:
        print(f"[train] {run_dir} has no checkpoint yet: training it from the start", flush=True)
    else:
        print(f"[train] resuming {run_dir} from {ckpt.name}", flush=True)
    return _run(cfg, run_dir, ckpt, address, ray_tmp_dir, num_cpus, quiet, progress)


def _save(algo, path: Path) -> None:
    """``algo.save_to_path`` into a temporary folder renamed to ``path`` (never a partial one)."""
    if path.exists():  # an earlier try's, before its run was complete
        shutil.rmtree(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_dir(path) as tmp:
        algo.save_to_path(str(tmp.resolve()))


def _run(cfg, run_dir, ckpt, address, ray_tmp_dir, num_cpus, quiet, progress) -> Path:
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray = require("ray", "rllib", "RLlib training")
    torch = require("torch", "rllib", "RLlib training")

    # validate the environment keywords before any Ray process starts
    try:
        probe = make_parallel_env(cfg.env_config())
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"rllib.env {cfg.env} / rllib.scenario {cfg.scenario}: {exc}") from exc
    n_agents = len(probe.possible_agents)
    probe.close()

    torch.set_num_threads(cfg.threads)
    np.random.seed(cfg.seed)  # noqa: NPY002  # numpy's global generator, seeded as SB3 runs are
    t_setup = time.perf_counter()
    started = init_ray(address, ray_tmp_dir, num_cpus, quiet)
    algo = tb = None
    resuming = ckpt is not None or (run_dir is not None and (Path(run_dir) / "config.toml").is_file())
    try:
        # refuse what Ray could never place before anything is written or started
        available = float(ray.available_resources().get("CPU", 0.0))
        where = address or os.environ.get("RAY_ADDRESS") or "local"
        need = check_env_runner_cpus(
            cfg.num_env_runners,
            cfg.num_cpus_per_env_runner,
            available,
            cfg.num_cpus_for_main_process,
            cluster=where != "local",
        )
        if resuming:
            run = RunFolder(run_dir)
            run.write_config("rllib", cfg.to_dict(), cfg.seed)
        else:
            run = RunFolder.create("rllib", cfg.to_dict(), cfg.seed, out_dir=cfg.out_dir, name=cfg.name, path=run_dir)
        run_dir = run.path
        ray_info = {
            "address": where,
            "cluster_cpus": float(ray.cluster_resources().get("CPU", 0.0)),
            "available_cpus": available,
            "cpus_needed": need,
            "nodes": len([n for n in ray.nodes() if n.get("Alive")]),
        }
        run.write_versions(run_versions(ray_info))

        with _results_dir_in(run_dir):
            algo = build_algo_config(cfg).build_algo()
        first = 1
        rows = []
        if ckpt is not None:
            algo.restore_from_path(str(ckpt.resolve()))
            first = int(ckpt.name[len(CHECKPOINT_PREFIX) :]) + 1
            rows = _progress_rows(run_dir / "progress.csv", first - 1)
        setup_s = time.perf_counter() - t_setup
        tb = require("tensorboardX", "rllib", "RLlib training's TensorBoard log").SummaryWriter(str(run_dir / "tb"))
        result, iter_s = {}, []
        every = cfg.checkpoint_period
        t0 = time.perf_counter()
        with atomic_path(run_dir / "progress.csv") as tmp, open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=PROGRESS_COLUMNS)
            w.writeheader()
            w.writerows(rows)  # a resumed run's rows up to its checkpoint
        with open(run_dir / "progress.csv", "a", newline="") as fh:  # a log: one row per iteration
            w = csv.DictWriter(fh, fieldnames=PROGRESS_COLUMNS)
            for it in range(first, cfg.iterations + 1):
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
                    print(
                        f"iter {it:4d}  env steps {row['env_steps']:.0f}  return/agent "
                        f"{row['episode_return_per_agent_mean']:.4g}  {iter_s[-1]:.2f} s",
                        flush=True,
                    )
                if it % every == 0 and it < cfg.iterations:
                    _save(algo, run_dir / checkpoint.FOLDER / f"{CHECKPOINT_PREFIX}{it}")
        wall = time.perf_counter() - t0
        _save(algo, run_dir / "checkpoint")
        write_json(run_dir / "result.json", jsonable({k: v for k, v in result.items() if k != "config"}))
        last = progress_row(result, n_agents)
        info = {
            "algo": "rllib_ppo",
            "seed": cfg.seed,
            "iterations": cfg.iterations,
            "env_steps": last["env_steps"],
            "agent_steps": last["agent_steps"],
            "n_agents": n_agents,
            "num_env_runners": cfg.num_env_runners,
            "healthy_env_runners": _g(result, "fault_tolerance", "num_healthy_workers", default=None),
            "setup_seconds": round(setup_s, 2),
            "wall_seconds": round(wall, 2),
            "iteration_seconds": iter_s,
            "env_steps_per_second": round(last["env_steps"] / wall, 1) if wall > 0 else None,
            "ray_address": ray_info["address"],
            "resumed_from_iteration": None if ckpt is None else first - 1,
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        run.write_train_info(jsonable(info))  # last: the run is complete
    finally:
        if tb is not None:
            tb.close()
        if algo is not None:
            algo.stop()
        if started:
            ray.shutdown()
        if run_dir is not None:
            _remove_empty_tree(Path(run_dir) / "ray_logdir")
    return run_dir


def _progress_rows(path: Path, last_iteration: int) -> list:
    """The rows of ``progress.csv`` up to ``last_iteration`` (as read back: strings)."""
    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return [
            r for r in csv.DictReader(fh) if r.get("iteration", "").isdigit() and int(r["iteration"]) <= last_iteration
        ]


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
