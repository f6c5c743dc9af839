"""Stable-Baselines3 on ``consensus_tracking_v1.vec_env`` (a ``ConsensusVecEnv`` with the v1
defaults): what ``ep_rew_mean`` and the episode count mean when every agent of every copy is a
slot, checked against the team return of the same episodes; then a short PPO run.

    pip install torch==2.13.0 && pip install -e ".[train]"
    python examples/integrations/sb3_vecenv_episodes.py --steps 2048

Run time on 2 shared CPU cores (torch 2.13.0): about 9 s with the defaults (16,384 timesteps),
about 7 s for ``--steps 2048``, most of it imports; it prints one line per PPO rollout.
Tested with stable-baselines3 2.9.2, torch 2.13.0 (see docs/integrations.md).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecMonitor

from mas_quant_env import consensus_tracking_v1


class Progress(BaseCallback):
    """One line per PPO rollout: timesteps so far and the Monitor's mean per-agent return."""

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        eps = self.model.ep_info_buffer
        mean = np.mean([e["r"] for e in eps]) if eps else float("nan")
        print(f"  timesteps {self.num_timesteps}  Monitor episodes {len(eps)}  ep_rew_mean {mean:.3f}", flush=True)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=16_384, help="PPO timesteps (agent transitions)")
    p.add_argument("--copies", type=int, default=4, help="B environment copies")
    p.add_argument("--max-cycles", type=int, default=64, help="episode length in decisions (0.05 s each)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)  # small networks: more threads only contend on a shared CPU
    venv = VecMonitor(consensus_tracking_v1.vec_env(batch_size=args.copies, max_cycles=args.max_cycles))
    n_agents, slots = venv.unwrapped.n_agents, venv.num_envs
    venv.seed(0)
    venv.reset()
    # one episode of every copy by hand, zero actions: what VecMonitor records
    team_returns = np.zeros(args.copies)
    for _ in range(args.max_cycles):
        _, rewards, dones, infos = venv.step(np.zeros((slots, 1), np.float32))
        team_returns += rewards.reshape(args.copies, n_agents).sum(axis=1)
    episodes = [i["episode"] for i in infos if "episode" in i]
    per_slot = np.array([e["r"] for e in episodes])
    print(
        f"{args.copies} copies x {n_agents} agents = {slots} slots: one episode of each copy "
        f"gave {len(episodes)} Monitor episodes (length {episodes[0]['l']} = max_cycles)"
    )
    print(
        f"ep_rew_mean = mean per-agent return {per_slot.mean():.3f}; team return (sum over the "
        f"agents of a copy) = {team_returns.mean():.3f} = {n_agents} x ep_rew_mean"
    )
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=max(8, args.steps // slots // 2),
        batch_size=64,
        n_epochs=2,
        seed=0,
        device="cpu",
        verbose=0,
    )
    model.learn(total_timesteps=args.steps, callback=Progress())
    print(
        f"PPO: {model.num_timesteps} timesteps = agent transitions = "
        f"{model.num_timesteps // n_agents} decisions of the copies"
    )
    return {
        "slots": slots,
        "episodes": len(episodes),
        "ep_rew_mean": float(per_slot.mean()),
        "team_return": float(team_returns.mean()),
        "timesteps": int(model.num_timesteps),
    }


if __name__ == "__main__":
    main()
