"""SB3 training checkpoints: what a run needs to continue exactly where it stopped.

A checkpoint is the folder ``<run>/checkpoints/step-<agent-steps>`` (written under a temporary
name and renamed, so any folder of that name is complete), taken at a rollout boundary, after
the update of the rollout before and before the next one is collected. It holds

- ``model.zip``: SB3's save of the model (weights, optimizer state, counters, the last
  observations and episode starts); ``replay_buffer.pkl`` for SAC / TD3;
- ``state.pkl``: what SB3's save leaves out (RecurrentPPO's last LSTM states), the training
  environment (the batched VecEnv, pickled with every copy's state
  and random generator), VecMonitor's running episode sums, VecNormalize's statistics and
  running returns, the random generators of numpy, torch and Python and of the model's action
  space, the learning curve measured so far, and the training seconds spent.

Resumed from one (:func:`load`), a run continues bit for bit as it would have without the
interruption (tested on PPO, RecurrentPPO and SAC), except where SB3 draws new noise at the start
of each rollout (``use_sde = true``): that draw is repeated, so such a run continues from the
same state with other exploration noise.

Checkpoints are pickles: like the run folder they belong to, load only those you trust.
"""

from __future__ import annotations

import pickle
import random
import shutil
import signal
import sys
import threading
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from mas_quant_env.files import atomic_dir

from .errors import ConfigError, require

#: folder of a run's checkpoints
FOLDER = "checkpoints"
#: a checkpoint's name: this prefix and its agent-steps (RLlib's runs use ``iter_<iteration>``)
PREFIX = "step-"


class Interrupted(Exception):
    """Training stopped on Ctrl-C after writing a checkpoint at ``agent_steps``."""

    def __init__(self, run_dir, agent_steps: int):
        self.run_dir, self.agent_steps = Path(run_dir), int(agent_steps)
        super().__init__(
            f"interrupted at {self.agent_steps:,} agent-steps; a checkpoint is in "
            f"{self.run_dir / FOLDER}; continue with: mas-quant-env train --resume {self.run_dir}"
        )


@contextmanager
def stop_on_sigint(stop: dict):
    """While the block runs, the first Ctrl-C (SIGINT) sets ``stop["requested"]`` (the trainer
    finishes its rollout and update, writes a checkpoint and raises :class:`Interrupted`); a
    second one interrupts at once (KeyboardInterrupt). Outside the main thread, nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        if stop["requested"]:
            raise KeyboardInterrupt
        stop["requested"] = True
        print(
            "\n[train] Ctrl-C: stopping after this rollout and its update, once a checkpoint is "
            "written (Ctrl-C again to stop at once, losing the progress since the last checkpoint)",
            file=sys.stderr,
            flush=True,
        )

    old = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def checkpoints(run_dir, prefix: str = PREFIX) -> list:
    """The complete checkpoints ``checkpoints/<prefix><number>`` of a run folder, oldest first
    (each is renamed into place whole: a folder of that name is complete)."""
    d = Path(run_dir) / FOLDER
    if not d.is_dir():
        return []
    numbered = ((p.name[len(prefix) :], p) for p in d.iterdir() if p.is_dir() and p.name.startswith(prefix))
    return [p for _, p in sorted((int(k), p) for k, p in numbered if k.isdigit())]


def latest(run_dir, prefix: str = PREFIX) -> Path | None:
    """The newest complete checkpoint of a run folder (None if it has none)."""
    found = checkpoints(run_dir, prefix)
    return found[-1] if found else None


def remove_all(run_dir) -> None:
    """Remove a run's checkpoints (when the run is complete)."""
    shutil.rmtree(Path(run_dir) / FOLDER, ignore_errors=True)


def _layers(env):
    """(VecNormalize or None, VecMonitor, base VecEnv) of a training env."""
    norm = env if hasattr(env, "obs_rms") else None
    mon = env.venv if norm is not None else env
    return norm, mon, mon.venv


_MONITOR = ("episode_returns", "episode_lengths", "episode_count")
#: model attributes SB3's save leaves out (RecurrentPPO: the LSTM states of the last step)
_MODEL = ("_last_lstm_states",)
_NORMALIZE = ("obs_rms", "ret_rms", "returns", "old_obs", "old_reward")


def save(run_dir, model, env, extra: dict) -> Path:
    """Write a checkpoint of ``model`` training on ``env`` (VecNormalize(VecMonitor(venv)) or
    VecMonitor(venv)); ``extra`` (callback states, seconds spent) is kept beside. Older
    checkpoints are removed once the new one is in place. Returns its folder."""
    torch = require("torch", "train", "SB3 checkpoints")
    norm, mon, venv = _layers(env)
    state = {
        "agent_steps": int(model.num_timesteps),
        "venv": venv,
        "model": {k: getattr(model, k) for k in _MODEL if hasattr(model, k)},
        "monitor": {k: getattr(mon, k) for k in _MONITOR},
        "normalize": None if norm is None else {k: getattr(norm, k) for k in _NORMALIZE},
        "rng": {
            "numpy": np.random.get_state(),  # noqa: NPY002  # the global generator SB3 draws from
            "torch": torch.get_rng_state(),
            "python": random.getstate(),
            "action_space": model.action_space.np_random.bit_generator.state,
        },
        "extra": extra,
    }
    folder = Path(run_dir) / FOLDER
    folder.mkdir(exist_ok=True)
    target = folder / f"{PREFIX}{int(model.num_timesteps)}"
    if target.exists():  # already taken at this step (a resumed run passing its own checkpoint)
        return target
    with atomic_dir(target) as tmp:
        model.save(tmp / "model.zip")
        if getattr(model, "replay_buffer", None) is not None:
            model.save_replay_buffer(tmp / "replay_buffer.pkl")
        with open(tmp / "state.pkl", "wb") as fh:
            pickle.dump(state, fh, protocol=pickle.HIGHEST_PROTOCOL)
    for old in checkpoints(run_dir)[:-1]:
        shutil.rmtree(old, ignore_errors=True)
    return target


def load(ckpt, algo_cls, config, wrap_env):
    """(model, base VecEnv, training env, extra) from a checkpoint folder, ready for
    ``model.learn(..., reset_num_timesteps=False)``.

    ``wrap_env(venv)`` builds the training wrappers (VecMonitor, VecNormalize) around the
    restored VecEnv; their running state is then restored, and the random generators last
    (SB3's ``load`` reseeds them).
    """
    torch = require("torch", "train", "SB3 checkpoints")
    ckpt = Path(ckpt)
    try:
        with open(ckpt / "state.pkl", "rb") as fh:
            state = pickle.load(fh)
        model = algo_cls.load(ckpt / "model.zip", device=config.device)
        if (ckpt / "replay_buffer.pkl").is_file():
            model.load_replay_buffer(ckpt / "replay_buffer.pkl")
    except Exception as exc:  # a foreign or damaged file: pickle, zipfile, torch or SB3 errors
        raise ConfigError(f"{ckpt}: cannot load the checkpoint: {type(exc).__name__}: {exc}") from exc
    venv = state["venv"]
    env = wrap_env(venv)
    norm, mon, _ = _layers(env)
    for k, v in state["monitor"].items():
        setattr(mon, k, v)
    if norm is not None:
        for k, v in state["normalize"].items():
            setattr(norm, k, v)
    model.set_env(env, force_reset=False)  # keeps the saved last observations
    for k, v in state["model"].items():
        setattr(model, k, v)
    rng = state["rng"]
    np.random.set_state(rng["numpy"])  # noqa: NPY002  # the global generator SB3 draws from
    torch.set_rng_state(rng["torch"])
    random.setstate(rng["python"])
    model.action_space.np_random.bit_generator.state = rng["action_space"]
    return model, venv, env, state["extra"]
