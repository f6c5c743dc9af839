"""CleanRL-style single-file PPO on the PettingZoo parallel API (needs only torch).

Task: ``consensus_tracking_v1`` (9 observation entries per agent, a decision every 0.05 s, 600
decisions per episode). One actor-critic shared by all agents (parameter sharing): each decision
the N agents' observations form one batch, so a rollout of T decisions gives T x N transitions.
Time-limit ends are bootstrapped with the critic (truncation is not termination).

    pip install torch==2.13.0                          # CPU torch
    python examples/integrations/cleanrl_ppo.py --steps 2000

Run time on 2 shared CPU cores (torch 2.13.0): about 23 s with the defaults (20,480 env steps,
80 updates, 34 episodes), about 6 s for ``--steps 2000``; it prints one line per update.
Tested with torch 2.13.0 (see docs/integrations.md).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from torch import nn
from torch.distributions import Normal

from mas_quant_env import consensus_tracking_v1


def layer(n_in, n_out, std=2**0.5):
    lin = nn.Linear(n_in, n_out)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.zeros_(lin.bias)
    return lin


class Agent(nn.Module):
    def __init__(self, obs_dim, act_dim, hidden=64):
        super().__init__()
        self.critic = nn.Sequential(
            layer(obs_dim, hidden), nn.Tanh(), layer(hidden, hidden), nn.Tanh(), layer(hidden, 1, 1.0)
        )
        self.actor_mean = nn.Sequential(
            layer(obs_dim, hidden), nn.Tanh(), layer(hidden, hidden), nn.Tanh(), layer(hidden, act_dim, 0.01)
        )
        self.actor_logstd = nn.Parameter(torch.full((1, act_dim), -0.5))

    def value(self, x):
        return self.critic(x).squeeze(-1)

    def act(self, x, action=None):
        mean = self.actor_mean(x)
        dist = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action).sum(-1), dist.entropy().sum(-1), self.value(x)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=20_480, help="total env steps = decisions (x N agent transitions)")
    p.add_argument("--num-steps", type=int, default=256, help="env steps per rollout")
    p.add_argument(
        "--max-cycles", type=int, default=None, help="episode length in decisions (default: the task's 600 = 30 s)"
    )
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--minibatches", type=int, default=4)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--clip", type=float, default=0.2)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)

    env = consensus_tracking_v1.parallel_env(max_cycles=args.max_cycles)
    agents = env.possible_agents
    n, obs_dim = len(agents), env.observation_space(agents[0]).shape[0]
    act_space = env.action_space(agents[0])
    low, high = torch.as_tensor(act_space.low), torch.as_tensor(act_space.high)
    model = Agent(obs_dim, act_space.shape[0])
    optim = torch.optim.Adam(model.parameters(), lr=args.lr, eps=1e-5)

    T = args.num_steps
    obs_b = torch.zeros(T, n, obs_dim)
    act_b = torch.zeros(T, n, act_space.shape[0])
    logp_b, rew_b, val_b = torch.zeros(T, n), torch.zeros(T, n), torch.zeros(T, n)
    ended_b = torch.zeros(T)  # 1 if the episode ended after step t
    boot_b = torch.zeros(T, n)  # V(final observation) if it ended by the time limit, else 0

    obs, _ = env.reset(seed=args.seed)
    next_obs = torch.as_tensor(np.stack([obs[a] for a in agents]))
    episode_returns, ret, t0, updates = [], np.zeros(n), time.perf_counter(), 0
    global_step = 0
    while global_step < args.steps:
        for t in range(T):
            obs_b[t] = next_obs
            with torch.no_grad():
                action, logp, _, value = model.act(next_obs)
            act_b[t], logp_b[t], val_b[t] = action, logp, value
            clipped = torch.clamp(action, low, high).numpy()
            obs, rew, term, trunc, _ = env.step(dict(zip(agents, clipped)))
            global_step += 1
            r = np.array([rew[a] for a in agents], dtype=np.float32)
            rew_b[t] = torch.as_tensor(r)
            ret += r
            next_obs = torch.as_tensor(np.stack([obs[a] for a in agents]))
            boot_b[t] = 0.0
            ended_b[t] = float(not env.agents)  # every agent ends together
            if not env.agents:
                if not any(term.values()):  # time limit: bootstrap from the final observation
                    with torch.no_grad():
                        boot_b[t] = model.value(next_obs)
                episode_returns.append(ret.mean())
                ret = np.zeros(n)
                obs, _ = env.reset()
                next_obs = torch.as_tensor(np.stack([obs[a] for a in agents]))
        # GAE over the rollout, per agent
        with torch.no_grad():
            next_value = model.value(next_obs)
            adv = torch.zeros(T, n)
            last = torch.zeros(n)
            for t in reversed(range(T)):
                done = ended_b[t]
                nv = next_value if t == T - 1 else val_b[t + 1]
                target_next = (1.0 - done) * nv + boot_b[t]  # at an end: 0, or V(final) if truncated
                delta = rew_b[t] + args.gamma * target_next - val_b[t]
                last = delta + args.gamma * args.gae_lambda * (1.0 - done) * last
                adv[t] = last
            returns = adv + val_b
        b_obs, b_act = obs_b.reshape(T * n, obs_dim), act_b.reshape(T * n, -1)
        b_logp, b_adv, b_ret = logp_b.reshape(-1), adv.reshape(-1), returns.reshape(-1)
        size = T * n
        mb = size // args.minibatches
        for _ in range(args.epochs):
            perm = torch.randperm(size)
            for start in range(0, size, mb):
                idx = perm[start : start + mb]
                _, logp, entropy, value = model.act(b_obs[idx], b_act[idx])
                ratio = (logp - b_logp[idx]).exp()
                a = b_adv[idx]
                a = (a - a.mean()) / (a.std() + 1e-8)
                pg = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip, 1 + args.clip)).mean()
                v_loss = 0.5 * (value - b_ret[idx]).pow(2).mean()
                loss = pg + 0.5 * v_loss - 1e-3 * entropy.mean()
                optim.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(model.parameters(), 0.5)
                optim.step()
        updates += 1
        recent = np.mean(episode_returns[-5:]) if episode_returns else float("nan")
        print(
            f"update {updates}  env steps {global_step}  agent transitions {global_step * n}  "
            f"episodes {len(episode_returns)}  mean return/agent (last 5) {recent:.1f}  "
            f"sps {global_step / (time.perf_counter() - t0):.0f}"
        )
    env.close()
    return {"updates": updates, "env_steps": global_step, "episode_returns": episode_returns, "obs_dim": obs_dim}


if __name__ == "__main__":
    main()
