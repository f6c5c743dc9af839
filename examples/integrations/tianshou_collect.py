"""Tianshou: the AEC form through ``tianshou.env.PettingZooEnv(env())``, vectorised with
``DummyVectorEnv`` and collected with a ``Collector`` by a ``MultiAgentPolicy`` (one policy
per agent; random actions here, any Tianshou ``Policy`` plugs in the same way).

    pip install torch==2.13.0 tianshou                # CPU torch first
    python examples/integrations/tianshou_collect.py --steps 400

Tested with tianshou 2.1.0, torch 2.13.0 (see docs/integrations.md).
"""

from __future__ import annotations

import argparse

import numpy as np
from tianshou.algorithm.algorithm_base import RandomActionPolicy
from tianshou.algorithm.multiagent.marl import MultiAgentPolicy
from tianshou.data import Collector
from tianshou.env import DummyVectorEnv, PettingZooEnv

from mas_quant_env import consensus_tracking_v0


def make_env(max_cycles: int):
    # PettingZooEnv takes the AEC form: agents act in turn, and each step reports one agent
    return PettingZooEnv(consensus_tracking_v0.env(max_cycles=max_cycles))


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=4000, help="agent turns to collect (all copies)")
    p.add_argument("--envs", type=int, default=2, help="copies in the DummyVectorEnv")
    p.add_argument("--max-cycles", type=int, default=50, help="episode length in control steps")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    probe = make_env(args.max_cycles)
    envs = DummyVectorEnv([lambda: make_env(args.max_cycles) for _ in range(args.envs)])
    envs.seed(args.seed)
    policy = MultiAgentPolicy({a: RandomActionPolicy(probe.action_space) for a in probe.agents})
    policy.agent_idx = probe.agent_idx  # what MARLDispatcher sets when an algorithm is built
    collector = Collector(policy, envs)
    collector.reset()
    stats = collector.collect(n_step=args.steps)
    # rewards are per agent: an (episodes, N) array of returns
    returns = np.asarray(stats.returns)
    print(f"turns {stats.n_collected_steps}  episodes {stats.n_collected_episodes}  "
          f"episode length (turns) {np.mean(stats.lens) if len(stats.lens) else float('nan'):.0f}  "
          f"mean return per agent {returns.mean(axis=0) if returns.size else 'n/a'}")
    envs.close()
    return {"steps": int(stats.n_collected_steps), "episodes": int(stats.n_collected_episodes),
            "lens": [int(x) for x in stats.lens]}


if __name__ == "__main__":
    main()
