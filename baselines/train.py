"""Training entry point: ``train(config) -> run_dir`` (CLI ``mas-quant-env train``).

A run folder holds everything needed to reproduce and reuse the run::

    config.toml          resolved configuration (feed it back to ``train --config``)
    versions.json        Python, packages, platform, CPU, git commit, torch threads
    model.zip            the trained SB3 model
    vecnormalize.pkl     VecNormalize statistics (when ``normalize = true``)
    tb/                  TensorBoard logs
    train_info.json      budget, wall time, throughput
    eval/                evaluation results (``train --evaluate`` or ``evaluate --out``)
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from .config import ConfigError, TrainConfig, cli_errors, dump_toml, read_toml
from .scenarios import build_scenario

ALGO_CLASSES = {
    "ppo": ("stable_baselines3", "PPO"),
    "sac": ("stable_baselines3", "SAC"),
    "td3": ("stable_baselines3", "TD3"),
    "recurrent_ppo": ("sb3_contrib", "RecurrentPPO"),
}
PACKAGES = ("numpy", "numba", "gymnasium", "pettingzoo", "torch", "stable-baselines3", "sb3-contrib",
            "tensorboard", "mas_quant_env")


def algo_class(algo: str):
    import importlib

    if algo not in ALGO_CLASSES:
        raise ConfigError(f"algo must be one of {sorted(ALGO_CLASSES)}, got {algo!r}")
    mod, cls = ALGO_CLASSES[algo]
    return getattr(importlib.import_module(mod), cls)


def set_threads(n: int) -> None:
    """``torch.set_num_threads(n)`` that survives the environment's first step.

    numba's OpenMP threading layer, launched lazily on the first env step, resets the OpenMP
    thread count that torch reads, so torch silently went back to all cores (measured 2x-5x
    slower on 2 shared cores). Launching numba's pool first makes the torch setting stick.
    """
    import numba
    import torch

    numba.get_num_threads()  # launches numba's threading layer now
    torch.set_num_threads(int(n))


def make_vec_env(config: TrainConfig, scenario=None, n_copies=None, **env_overrides):
    """The batched ConsensusVecEnv of a config (one slot per agent per copy), seeded."""
    from mas_quant_env.vec_env import ConsensusVecEnv

    sc = build_scenario(config.scenario) if scenario is None else scenario
    kw = {**config.env, **env_overrides}
    try:
        venv = ConsensusVecEnv(n_copies or config.n_copies, scenario=sc, **kw)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"train.env {kw}: {exc}") from exc
    venv.seed(config.seed)
    return venv


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def versions() -> dict:
    """Package versions, platform and git commit, for the run folder."""
    out = {"python": sys.version.split()[0], "platform": platform.platform(), "cpu": cpu_name(),
           "cpu_count": os.cpu_count()}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    try:
        root = Path(__file__).resolve().parent.parent
        out["git_commit"] = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"],
                                           capture_output=True, text=True, timeout=10).stdout.strip() or None
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain"],
                               capture_output=True, text=True, timeout=10).stdout
        out["git_dirty"] = bool(dirty.strip())
    except (OSError, subprocess.SubprocessError):
        out["git_commit"] = None
    return out


def new_run_dir(out_dir, name: str) -> Path:
    """``<out_dir>/<name>``, or ``<name>-2``, ``-3``... if it exists."""
    base = Path(out_dir)
    base.mkdir(parents=True, exist_ok=True)
    d = base / name
    k = 2
    while d.exists():
        d = base / f"{name}-{k}"
        k += 1
    d.mkdir()
    return d


def read_run_config(run_dir) -> TrainConfig:
    """The TrainConfig saved in a run folder."""
    path = Path(run_dir) / "config.toml"
    if not path.is_file():
        raise ConfigError(f"{run_dir} is not a run folder (no config.toml)")
    return TrainConfig.from_dict(read_toml(path))


class ObsNormalizer:
    """The observation part of saved VecNormalize statistics (identity when absent)."""

    def __init__(self, obs_rms=None, clip_obs: float = 10.0, epsilon: float = 1e-8):
        self.obs_rms, self.clip_obs, self.epsilon = obs_rms, float(clip_obs), float(epsilon)

    def __call__(self, obs):
        import numpy as np

        if self.obs_rms is None:
            return obs
        return np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon),
                       -self.clip_obs, self.clip_obs)


def load_model(run_dir):
    """(model, ObsNormalizer) from a run folder, on CPU."""
    run_dir = Path(run_dir)
    cfg = read_run_config(run_dir)
    model = algo_class(cfg.algo).load(run_dir / "model.zip", device="cpu")
    vn = run_dir / "vecnormalize.pkl"
    if vn.is_file():
        import pickle

        with open(vn, "rb") as fh:
            norm = pickle.load(fh)
        return model, ObsNormalizer(norm.obs_rms, norm.clip_obs, norm.epsilon)
    return model, ObsNormalizer()


PROBE_SEED = 12345


def probe_actions(config: TrainConfig, model, normalizer) -> list:
    """Deterministic actions on the first observations of 2 copies seeded PROBE_SEED.

    Stored in ``train_info.json`` right after training; a reloaded model must reproduce them
    exactly (tested).
    """
    venv = make_vec_env(config, n_copies=2)
    venv.seed(PROBE_SEED)
    obs = normalizer(venv.reset())
    kw = {"episode_start": np.ones(len(obs), dtype=bool)} if config.algo == "recurrent_ppo" else {}
    a, _ = model.predict(obs, deterministic=True, **kw)
    return [float(v) for v in np.asarray(a).ravel()]


def build_model(config: TrainConfig, venv, tb_dir=None):
    cls = algo_class(config.algo)
    kw = dict(config.algo_kwargs)
    try:
        return cls(config.policy, venv, seed=config.seed, device=config.device, verbose=0,
                   tensorboard_log=None if tb_dir is None else str(tb_dir), **kw)
    except TypeError as exc:
        raise ConfigError(f"train.algo_kwargs for {config.algo}: {exc}") from exc


def train(config: TrainConfig, run_dir=None, evaluate: bool = False) -> Path:
    """Train one model; returns the run folder (see the module docstring for its layout).

    Parameters
    ----------
    config : TrainConfig
    run_dir : path, optional
        Use this (new or empty) folder instead of ``<out_dir>/<name>``.
    evaluate : bool
        Afterwards evaluate the model with the analytic baselines (``config.eval``) into
        ``<run_dir>/eval``.
    """
    import torch
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    set_threads(config.threads)
    np.random.seed(config.seed)
    venv = make_vec_env(config)  # validates env options and algo_kwargs before any folder is made
    mon = VecMonitor(venv)  # episode returns/lengths per slot -> rollout/ep_rew_mean in TensorBoard
    env = VecNormalize(mon, norm_obs=True, norm_reward=config.norm_reward) if config.normalize else mon
    model = build_model(config, env)
    if run_dir is None:
        run_dir = new_run_dir(config.out_dir, config.name)
    else:
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        if any(run_dir.iterdir()):
            raise ConfigError(f"run_dir {run_dir} is not empty")
    (run_dir / "config.toml").write_text(dump_toml(config.to_dict()))
    info = {"versions": versions(), "torch_threads": torch.get_num_threads()}
    (run_dir / "versions.json").write_text(json.dumps(info, indent=2))

    model.tensorboard_log = str(run_dir / "tb")  # read by learn()
    t0 = time.perf_counter()
    model.learn(total_timesteps=config.total_timesteps, progress_bar=config.progress_bar,
                tb_log_name=config.name)
    wall = time.perf_counter() - t0
    model.save(run_dir / "model.zip")
    if config.normalize:
        env.save(str(run_dir / "vecnormalize.pkl"))
    steps = int(model.num_timesteps)
    slots = venv.num_envs
    train_info = {
        "algo": config.algo, "seed": config.seed, "agent_steps": steps,
        "env_steps": steps // slots, "slots": slots,
        "simulated_seconds_per_copy": steps / slots * venv_dt(venv),
        "wall_seconds": round(wall, 2), "agent_steps_per_second": round(steps / wall, 1),
        "torch_threads": torch.get_num_threads(), "cpu": cpu_name(),
        "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "probe": {"seed": PROBE_SEED, "n_copies": 2, "actions": probe_actions(
            config, model, ObsNormalizer(env.obs_rms, env.clip_obs, env.epsilon)
            if config.normalize else ObsNormalizer())},
    }
    (run_dir / "train_info.json").write_text(json.dumps(train_info, indent=2))
    env.close()
    if evaluate:
        from .evaluate import evaluate_runs

        evaluate_runs([run_dir], config.eval, out_dir=run_dir / "eval")
    return run_dir


def venv_dt(venv) -> float:
    sc = getattr(venv, "scenario", None)
    return float(sc.dt) if sc is not None else float("nan")


# ---------------------------------------------------------------------------- CLI
def add_train_command(subparsers):
    """Register ``train``: ``mas-quant-env train --config ppo [key=value ...]``."""
    p = subparsers.add_parser(
        "train", help="train an SB3 baseline into a run folder",
        description="Train a PPO / SAC / TD3 / RecurrentPPO policy shared by all agents. "
                    "Config: a TOML file or a built-in name (ppo, sac, td3, recurrent_ppo), "
                    "overridden by key=value arguments (dotted keys nest: "
                    "algo_kwargs.learning_rate=1e-3).")
    p.add_argument("--config", default="ppo", help="TOML file or built-in config name (default ppo)")
    p.add_argument("--run-dir", default=None, help="write into this folder instead of <out_dir>/<name>")
    p.add_argument("--evaluate", action="store_true",
                   help="evaluate the trained model with the analytic baselines afterwards")
    p.add_argument("overrides", nargs="*", metavar="key=value")
    p.set_defaults(func=_cmd_train)
    return p


@cli_errors
def _cmd_train(args) -> int:
    from .config import load_config

    cfg = load_config(TrainConfig, args.config, args.overrides)
    run_dir = train(cfg, run_dir=args.run_dir, evaluate=args.evaluate)
    print(f"run folder: {run_dir}")
    print((run_dir / "train_info.json").read_text())
    if args.evaluate:
        print((run_dir / "eval" / "results.md").read_text())
    return 0
