"""Tianshou: the AEC form of ``consensus_tracking_v1`` through
``tianshou.env.PettingZooEnv(env())``, vectorised with ``DummyVectorEnv`` and collected with a
``Collector`` by a ``MultiAgentPolicy`` (one policy per agent; random actions here, any
Tianshou ``Policy`` plugs in the same way).

    pip install torch==2.13.0 tianshou                # CPU torch first
    python examples/integrations/tianshou_collect.py --steps 400

Run time on 2 shared CPU cores (torch 2.13.0): about 21 s with the defaults (4000 agent turns,
20 episodes of 50 decisions), about 15 s for ``--steps 400``: about 6 s go to imports and about
8 s to Tianshou's own numba compilation when the ``Collector`` builds its buffers. It prints one
line per chunk of ``--chunk`` turns.
Tested with tianshou 2.1.0, torch 2.13.0 (see docs/integrations.md).
"""

from __future__ import annotations

import argparse

import numpy as np
from tianshou.algorithm.algorithm_base import RandomActionPolicy
from tianshou.algorithm.multiagent.marl import MultiAgentPolicy
from tianshou.data import Collector
from tianshou.env import DummyVectorEnv, PettingZooEnv

from mas_quant_env import consensus_tracking_v1


def make_env(max_cycles: int):
    # PettingZooEnv takes the AEC form: agents act in turn, and each step reports one agent
    return PettingZooEnv(consensus_tracking_v1.env(max_cycles=max_cycles))


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=4000, help="agent turns to collect (all copies)")
    p.add_argument("--envs", type=int, default=2, help="copies in the DummyVectorEnv")
    p.add_argument("--max-cycles", type=int, default=50, help="episode length in decisions (0.05 s each)")
    p.add_argument("--chunk", type=int, default=1000, help="agent turns per collect call (one progress line each)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    probe = make_env(args.max_cycles)
    envs = DummyVectorEnv([lambda: make_env(args.max_cycles) for _ in range(args.envs)])
    envs.seed(args.seed)
    policy = MultiAgentPolicy({a: RandomActionPolicy(probe.action_space) for a in probe.agents})
    policy.agent_idx = probe.agent_idx  # what MARLDispatcher sets when an algorithm is built
    collector = Collector(policy, envs)
    collector.reset()
    steps, episodes, lens, returns = 0, 0, [], []
    while steps < args.steps:
        stats = collector.collect(n_step=min(args.chunk, args.steps - steps))
        steps += stats.n_collected_steps
        episodes += stats.n_collected_episodes
        lens += [int(x) for x in stats.lens]
        returns += [np.asarray(r) for r in stats.returns]  # rewards are per agent: (N,) returns
        print(f"  turns {steps}  episodes {episodes}", flush=True)
    returns = np.asarray(returns)
    print(
        f"turns {steps}  episodes {episodes}  "
        f"episode length (turns) {np.mean(lens) if lens else float('nan'):.0f}  "
        f"mean return per agent {returns.mean(axis=0) if returns.size else 'n/a'}"
    )
    envs.close()
    return {"steps": int(steps), "episodes": int(episodes), "lens": lens}


if __name__ == "__main__":
    main()
