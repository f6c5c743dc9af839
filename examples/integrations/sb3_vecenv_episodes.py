"""Stable-Baselines3 on ``ConsensusVecEnv``: what ``ep_rew_mean`` and the episode count mean
when every agent of every copy is a slot, checked against the team return of the same episodes.

    pip install torch==2.13.0 && pip install -e ".[train]"
    python examples/integrations/sb3_vecenv_episodes.py --steps 2048

Tested with stable-baselines3 2.9.2, torch 2.13.0 (see docs/integrations.md).
"""

from __future__ import annotations

import argparse

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

from mas_quant_env.vec_env import ConsensusVecEnv


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=16_384, help="PPO timesteps (agent transitions)")
    p.add_argument("--copies", type=int, default=4, help="B environment copies")
    p.add_argument("--max-cycles", type=int, default=64, help="episode length in control steps")
    args = p.parse_args(argv)
    venv = VecMonitor(ConsensusVecEnv(batch_size=args.copies, max_cycles=args.max_cycles))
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
    print(f"{args.copies} copies x {n_agents} agents = {slots} slots: one episode of each copy "
          f"gave {len(episodes)} Monitor episodes (length {episodes[0]['l']} = max_cycles)")
    print(f"ep_rew_mean = mean per-agent return {per_slot.mean():.3f}; team return (sum over the "
          f"agents of a copy) = {team_returns.mean():.3f} = {n_agents} x ep_rew_mean")
    model = PPO("MlpPolicy", venv, n_steps=max(8, args.steps // slots // 2), batch_size=64,
                n_epochs=2, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=args.steps)
    print(f"PPO: {model.num_timesteps} timesteps = agent transitions = "
          f"{model.num_timesteps // n_agents} control steps of the copies")
    return {"slots": slots, "episodes": len(episodes), "ep_rew_mean": float(per_slot.mean()),
            "team_return": float(team_returns.mean()), "timesteps": int(model.num_timesteps)}


if __name__ == "__main__":
    main()
