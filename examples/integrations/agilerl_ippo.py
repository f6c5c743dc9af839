"""AgileRL: IPPO on the ``consensus_tracking_v1`` ParallelEnv with AgileRL's own on-policy
training loop (a population of one agent; no evolution). AgileRL groups ``agent_0 ...
agent_{N-1}`` into one group ("agent") that shares one actor and one critic.

AgileRL pins pettingzoo to 1.26.x and imports ``peft`` without declaring it; give it its own
environment:

    python -m venv .venv-agilerl && . .venv-agilerl/bin/activate
    pip install torch==2.13.0 && pip install agilerl==2.58.0 peft && pip install -e .
    python examples/integrations/agilerl_ippo.py --steps 512

Run time on 2 shared CPU cores (torch 2.13.0): about 80 s with the defaults (20,000 env steps,
trained to 20,480), about 14 s for ``--steps 512``, most of that imports; AgileRL prints its own
progress bar.
Tested with agilerl 2.58.0 (pettingzoo 1.26.1, peft 0.22.0, tensordict 0.13.0), torch 2.13.0
(docs/integrations.md).
"""

from __future__ import annotations

import argparse

import torch
from agilerl.algorithms import IPPO
from agilerl.training.train_multi_agent_on_policy import train_multi_agent_on_policy

from mas_quant_env import consensus_tracking_v1


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=20_000, help="env steps (decisions) in all")
    p.add_argument("--learn-step", type=int, default=256, help="env steps per update")
    p.add_argument("--max-cycles", type=int, default=200, help="episode length in decisions (0.05 s each)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.set_num_threads(1)  # small networks: more threads only contend on a shared CPU (2x slower on 2 cores)
    env = consensus_tracking_v1.parallel_env(max_cycles=args.max_cycles)
    env.reset(seed=args.seed)
    agent_ids = env.possible_agents
    agent = IPPO(
        observation_spaces=[env.observation_space(a) for a in agent_ids],
        action_spaces=[env.action_space(a) for a in agent_ids],
        agent_ids=agent_ids,
        net_config={"encoder_config": {"hidden_size": [64, 64]}},
        batch_size=64,
        lr=3e-4,
        learn_step=args.learn_step,
        device="cpu",
    )
    pop, fitnesses = train_multi_agent_on_policy(
        env,
        "consensus_tracking_v1",
        "IPPO",
        [agent],
        sum_scores=True,
        max_steps=args.steps,
        evo_steps=args.learn_step * 2,
        eval_steps=args.max_cycles,
        eval_loop=1,
        verbose=False,
    )
    trained = pop[0]
    steps = trained.steps[-1] if isinstance(trained.steps, list) else trained.steps
    print(
        f"IPPO trained {steps} env steps; groups {sorted(trained.shared_agent_ids)}; "
        f"evaluation return (sum over agents) {fitnesses}"
    )
    env.close()
    return {"steps": int(steps), "fitness": fitnesses}


if __name__ == "__main__":
    main()
