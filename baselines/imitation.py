"""Imitation warm start: DAgger of an analytic controller into a PPO actor, before PPO trains.

``train.imitation = {expert = "pd", gains = {...}, ...}`` makes :func:`mas_quant_baselines.sb3.train`
start from a clone instead of a random actor:

1. **DAgger** (Ross, Gordon and Bagnell 2011) on the batched training VecEnv. Round r rolls
   out ``steps_per_round`` decisions of every slot under the mixture that lets the expert act
   with probability ``beta_decay ** r`` (per copy and decision; round 0 is the expert alone,
   plain behaviour cloning) and the clone's deterministic action otherwise. The expert labels
   every visited state, whoever acted: its input u divided by the env's ``u_max`` and clipped
   to [-1, 1], the learner's action. The actor (the policy network and ``action_net``) is then
   fitted by least squares to every label collected so far, for ``epochs`` passes of
   ``batch_size`` minibatches with Adam at ``learning_rate``.
2. **Critic warm-up** (``critic_warmup`` agent-steps, :func:`~.sb3.warm_up_critic`): the value
   network alone is fitted to the returns of the clone's own deterministic rollouts, so that
   PPO's first advantages are not a cold critic's noise.
3. **PPO** then trains as usual, its action spread starting at the policy's ``log_std_init``
   (the config sets it small, and the learning rate low, so that PPO's first updates keep the
   clone: ``docs/baselines.md``, "Imitation warm start", has the measurements).

The expert is an analytic policy (:func:`~.policies.analytic_policy`) deciding at the
learner's own period (the env's ``action_repeat``) from the VecEnv's measurements; one that
keeps state (the K-filter's filters, PD's previous error) keeps it along the rollout whoever
acts, as it would if it were in the loop. The observations are stored unnormalized and
normalized with the training env's VecNormalize statistics (which DAgger's rollouts update)
when the actor is fitted, so every round fits in the statistics of the states visited so far.
A critic warm-up after it updates them further, on the clone's own states, before PPO starts.
Needs torch and stable-baselines3 (the ``train`` extra).
"""

from __future__ import annotations

import time

import numpy as np

from .errors import require
from .policies import analytic_policy

#: the second word of the seed of DAgger's expert-or-clone draws (the training seed is the first),
#: so that they are not the stream of any copy's episode draws (copy b: ``default_rng(seed + b)``)
DAGGER_STREAM = 0xDA66E2

#: keys of ``train.imitation`` and their defaults (``expert`` has none)
IMITATION_DEFAULTS = {
    "gains": {},
    "rounds": 5,
    "steps_per_round": 256,
    "beta_decay": 0.5,
    "epochs": 10,
    "batch_size": 8192,
    "learning_rate": 1e-3,
    "critic_warmup": 0,
}


def expert_policy(spec: dict, action_repeat: int):
    """The expert of ``train.imitation`` deciding every ``action_repeat`` plant periods."""
    return analytic_policy(spec["expert"], spec.get("gains"), action_repeat=action_repeat)


def _actor(policy, obs):
    """The actor's mean action (the deterministic action before the clip to [-1, 1]), through
    SB3's own distribution, as ``predict_values`` is the critic's."""
    return policy.get_distribution(obs).distribution.mean


def dagger(model, venv, env, spec: dict, options, seed: int) -> dict:
    """Clone ``spec["expert"]`` into ``model``'s actor by DAgger (see the module docstring).

    Parameters
    ----------
    model : stable_baselines3.PPO
        A new model; its actor is trained in place (critic and action spread untouched).
    venv : ConsensusVecEnv
        The raw training VecEnv (the expert reads its ``measurements()``).
    env : VecEnv
        ``venv`` wrapped as SB3 trains it (VecMonitor, then VecNormalize or not); the rollouts
        step it.
    spec : dict
        ``train.imitation`` with :data:`IMITATION_DEFAULTS` filled in.
    options : EnvOptions
        The env's options: ``action_repeat`` (the expert's decision period) and ``u_max`` (the
        scale of the learner's action).
    seed : int
        Seeds the expert-or-learner draws and the minibatch order.

    Returns
    -------
    dict
        The record for ``train_info.json``: ``expert`` (its description), ``agent_steps`` (all
        rounds), ``seconds``, and per round ``beta``, ``expert_share`` (of the copies'
        decisions the expert made), ``labels`` (collected so far), ``gap_before`` (the clone's
        mean squared action error on the round's states before it is fitted: how far it is from
        the expert where it goes, DAgger's measure) and ``loss_last_epoch``.
    """
    torch = require("torch", "train", "the imitation warm start")
    t0 = time.perf_counter()
    policy = model.policy
    n_envs, b, n = env.num_envs, venv.batch_size, venv.n_agents
    normalizing = hasattr(env, "normalize_obs")  # VecNormalize
    expert = expert_policy(spec, options.action_repeat)
    expert.reset(venv.scenario, b)
    params = [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()]
    opt = torch.optim.Adam(params, lr=spec["learning_rate"])
    rng = np.random.default_rng([seed, DAGGER_STREAM])  # not copy 0's stream, default_rng(seed)
    gen = torch.Generator().manual_seed(seed)

    def normalized(raw):
        return torch.as_tensor(env.normalize_obs(raw) if normalizing else raw, device=model.device)

    obs = env.reset()
    obs_all, lab_all, rounds = [], [], []
    for r in range(spec["rounds"]):
        beta = spec["beta_decay"] ** r
        obs_r, lab_r, expert_acts = [], [], 0
        for _ in range(spec["steps_per_round"]):
            u = np.asarray(expert.act(None, venv.measurements()), dtype=np.float64)  # (B, N)
            label = np.clip(np.nan_to_num(u / options.u_max), -1.0, 1.0).reshape(n_envs, 1).astype(np.float32)
            use_expert = rng.random(b) < beta
            expert_acts += int(use_expert.sum())
            act = label
            if not use_expert.all():
                learner, _ = model.predict(obs, deterministic=True)
                act = np.where(np.repeat(use_expert, n)[:, None], label, learner).astype(np.float32)
            obs_r.append(env.get_original_obs() if normalizing else obs)
            lab_r.append(label)
            obs, _, _, _ = env.step(act)
        x_r, y_r = np.concatenate(obs_r), np.concatenate(lab_r)
        obs_all.append(x_r)
        lab_all.append(y_r)
        with torch.no_grad():
            pred = torch.clamp(_actor(policy, normalized(x_r)), -1.0, 1.0)
            gap = float(torch.mean((pred - torch.as_tensor(y_r, device=model.device)) ** 2))
        x, y = normalized(np.concatenate(obs_all)), torch.as_tensor(np.concatenate(lab_all), device=model.device)
        policy.set_training_mode(True)
        last = float("nan")
        for _ in range(spec["epochs"]):
            order = torch.randperm(len(x), generator=gen)
            losses = []
            for start in range(0, len(x), spec["batch_size"]):
                idx = order[start : start + spec["batch_size"]]
                loss = torch.nn.functional.mse_loss(_actor(policy, x[idx]), y[idx])
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, model.max_grad_norm)
                opt.step()
                losses.append(loss.item())
            last = float(np.mean(losses))
        policy.set_training_mode(False)
        rounds.append(
            {
                "beta": beta,
                "expert_share": expert_acts / (b * spec["steps_per_round"]),
                "labels": len(x),
                "gap_before": gap,
                "loss_last_epoch": last,
            }
        )
    return {
        "expert": expert.describe(),
        "agent_steps": spec["rounds"] * spec["steps_per_round"] * n_envs,
        "seconds": round(time.perf_counter() - t0, 2),
        "rounds": rounds,
    }
