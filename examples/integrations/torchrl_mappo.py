"""TorchRL: the ``consensus_tracking_v1`` ParallelEnv through ``PettingZooWrapper`` with one
agent group, a collector, and a few MAPPO updates (shared decentralised actor, centralised
critic).

    pip install torch==2.13.0 torchrl tensordict      # CPU torch first
    python examples/integrations/torchrl_mappo.py --steps 400 --frames 200

Run time on 2 shared CPU cores (torch 2.13.0): about 40 s with the defaults (6000 env steps in
6 batches, 10 episodes of 600 decisions), about 10 s for ``--steps 400 --frames 200``; it prints
one line per batch.
Tested with torchrl 0.15.0, tensordict 0.15.7, torch 2.13.0 (see docs/integrations.md).
"""

from __future__ import annotations

import argparse

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule

try:
    from torchrl.collectors import Collector  # torchrl >= 0.15
except ImportError:  # older releases
    from torchrl.collectors import SyncDataCollector as Collector
from torchrl.envs import RewardSum, TransformedEnv
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import MarlGroupMapType, check_env_specs
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from mas_quant_env import consensus_tracking_v1

GROUP = "agents"  # MarlGroupMapType.ALL_IN_ONE_GROUP puts every agent in this one group


def make_env(max_cycles: int | None, seed: int):
    # Wrap an env instance: PettingZooEnv(task=...) looks the task up in PettingZoo's own
    # families (mpe, sisl, ...) and does not know this one.
    pz = consensus_tracking_v1.parallel_env(max_cycles=max_cycles)
    env = PettingZooWrapper(
        env=pz, group_map=MarlGroupMapType.ALL_IN_ONE_GROUP, return_state=True, seed=seed, device="cpu"
    )
    # episode return per agent, for logging
    return TransformedEnv(env, RewardSum(in_keys=[env.reward_key], out_keys=[(GROUP, "episode_reward")]))


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=6000, help="env steps (decisions) in all")
    p.add_argument(
        "--frames", type=int, default=1000, help="env steps per collector batch (one PPO update of 4 epochs each)"
    )
    p.add_argument(
        "--max-cycles", type=int, default=None, help="episode length in decisions (default: the task's 600 = 30 s)"
    )
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)  # small networks: more threads only contend on a shared CPU (2x slower on 2 cores)
    env = make_env(args.max_cycles, args.seed)
    check_env_specs(env)
    n_agents = len(env.group_map[GROUP])
    obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
    action_spec = env.full_action_spec_unbatched[GROUP, "action"]

    actor_net = torch.nn.Sequential(
        MultiAgentMLP(
            n_agent_inputs=obs_dim,
            n_agent_outputs=2 * action_spec.shape[-1],
            n_agents=n_agents,
            centralised=False,
            share_params=True,
            depth=2,
            num_cells=64,
            activation_class=torch.nn.Tanh,
        ),
        NormalParamExtractor(),
    )
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")]),
        spec=action_spec,
        in_keys=[(GROUP, "loc"), (GROUP, "scale")],
        out_keys=[(GROUP, "action")],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=True,
        log_prob_key=(GROUP, "action_log_prob"),
    )
    critic = TensorDictModule(
        MultiAgentMLP(
            n_agent_inputs=obs_dim,
            n_agent_outputs=1,
            n_agents=n_agents,
            centralised=True,
            share_params=True,
            depth=2,
            num_cells=64,
            activation_class=torch.nn.Tanh,
        ),
        in_keys=[(GROUP, "observation")],
        out_keys=[(GROUP, "state_value")],
    )

    collector = Collector(
        env, actor, frames_per_batch=args.frames, total_frames=max(args.steps, args.frames), device="cpu"
    )
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, entropy_coeff=1e-3, normalize_advantage=False)
    loss.set_keys(
        reward=env.reward_key,
        action=env.action_key,
        value=(GROUP, "state_value"),
        sample_log_prob=(GROUP, "action_log_prob"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), lr=3e-4)

    returns = []
    for batch in collector:
        # the group's done flags are per agent; the env-level ones are at the root
        with torch.no_grad():
            loss.value_estimator(
                batch, params=loss.critic_network_params, target_params=loss.target_critic_network_params
            )
        flat = batch.reshape(-1)
        for _ in range(4):  # epochs over the batch, one minibatch each
            out = loss(flat)
            total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
            optim.zero_grad()
            total.backward()
            torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
            optim.step()
        collector.update_policy_weights_()
        done = batch.get(("next", GROUP, "done"))
        ep = batch.get(("next", GROUP, "episode_reward"))[done]
        r = batch.get(("next", GROUP, "reward")).mean().item()
        returns.append(r)
        print(
            f"batch {len(returns)}: frames {batch.numel()}  mean reward/agent/step {r:.3f}  "
            f"episodes ended {int(done.any(-2).sum())}  mean episode return {ep.mean().item() if ep.numel() else float('nan'):.1f}",
            flush=True,
        )
    collector.shutdown()
    env.close()
    return {"batches": len(returns), "mean_reward": returns, "obs_shape": tuple(batch[GROUP, "observation"].shape[-2:])}


if __name__ == "__main__":
    main()
