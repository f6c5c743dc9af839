"""SuperSuit on ``consensus_tracking_v1``: observation/action wrappers on the ParallelEnv, what
``normalize_obs_v0`` does to observations whose Box bounds are huge (and a normalization with
explicit bounds that works), and SuperSuit's vector path to SB3 with the two fixes its SB3
adapter needs (seeding and time-limit truncation).

    pip install torch==2.13.0 supersuit stable-baselines3   # CPU torch first
    python examples/integrations/supersuit_sb3.py --steps 256

Run time on 2 shared CPU cores (torch 2.13.0): about 9 s with the defaults (2048 PPO
timesteps), about 6 s for ``--steps 256``; it prints one line per stage.
Tested with SuperSuit 3.11.0, stable-baselines3 2.9.2, torch 2.13.0 (docs/integrations.md).
For SB3 the project's own ``consensus_tracking_v1.vec_env`` (a ``ConsensusVecEnv``) needs no
SuperSuit: it is compiled, seeds every copy and reports truncations as SB3 expects.
"""

from __future__ import annotations

import argparse

import numpy as np
import supersuit as ss
from pettingzoo.test import parallel_api_test
from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

from mas_quant_env import consensus_tracking_v1

#: wrappers checked with PettingZoo's parallel_api_test on this env (docs/integrations.md)
WRAPPERS = {
    "clip_actions_v0": lambda e: ss.clip_actions_v0(e),
    # passes the API test, but see normalized_spread(): with the Box bounds of y and z1 (1e6,
    # 4e6) these entries come out as 0.5 +- 1e-6; give explicit bounds first (bounded_obs)
    "normalize_obs_v0": lambda e: ss.normalize_obs_v0(e),
    "frame_stack_v1": lambda e: ss.frame_stack_v1(e, 3),
    "delay_observations_v0": lambda e: ss.delay_observations_v0(e, 2),
    "dtype_v0": lambda e: ss.dtype_v0(e, np.float64),
    "clip_reward_v0": lambda e: ss.clip_reward_v0(e, -1.0, 1.0),
    "agent_indicator_v0": lambda e: ss.agent_indicator_v0(e),
    "frame_skip_v0": lambda e: ss.frame_skip_v0(e, 2),
    "sticky_actions_v0": lambda e: ss.sticky_actions_v0(e, 0.25),
}


class SeededSB3VecEnv(SB3VecEnvWrapper):
    """SuperSuit's SB3 adapter with two fixes.

    * ``seed(s)`` (which SB3 calls when a model gets ``seed=``) raised AttributeError: the
      vector env below it has no ``seed``. Here it is kept for the next ``reset``, which seeds
      copy i with s + i.
    * Time-limit ends came back as plain ``dones``, so SB3 did not bootstrap them; here they
      carry ``info["TimeLimit.truncated"] = True`` as SB3 expects.
    """

    def __init__(self, venv):
        super().__init__(venv)
        self._seed = None

    def seed(self, seed=None):
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def reset(self, seed=None, options=None):
        seed, self._seed = (self._seed if seed is None else seed), None
        observations, self.reset_infos = self.venv.reset(seed=seed, options=options)
        return observations

    def step_wait(self):
        observations, rewards, terminations, truncations, infos = self.venv.step_wait()
        for i in np.flatnonzero(np.asarray(truncations) & ~np.asarray(terminations)):
            infos[i]["TimeLimit.truncated"] = True
        return observations, rewards, np.asarray(terminations) | np.asarray(truncations), infos


#: explicit bounds for the entries whose Box bounds come from state_bound (1e6 and 4e6); clipped
LIMITS = {"y": 5.0, "z1": 10.0, "z1_prev_1": 10.0, "z1_prev_2": 10.0}


def bounded_obs(env, limits=LIMITS):
    """``env`` with the named observation entries clipped to +-limit (the Box shrinks with them),
    then ``normalize_obs_v0`` to [-1, 1]: every entry keeps a usable spread."""
    bound = np.array([limits.get(n, np.inf) for n in env.observation_names], dtype=np.float32)
    env = ss.observation_lambda_v0(
        env, lambda obs, space: np.clip(obs, np.maximum(space.low, -bound), np.minimum(space.high, bound))
    )
    return ss.normalize_obs_v0(env, env_min=-1.0, env_max=1.0)


def normalized_spread(env, seed: int = 0) -> np.ndarray:
    """Standard deviation of every observation entry over one episode of random actions."""
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    rows = []
    while env.agents:
        rows += [obs[a] for a in env.agents]
        obs, *_ = env.step({a: rng.uniform(-1, 1, 1).astype(np.float32) for a in env.agents})
    return np.array(rows).std(axis=0)


def check_wrappers(max_cycles: int) -> list:
    ok = []
    for name, wrap in WRAPPERS.items():
        parallel_api_test(wrap(consensus_tracking_v1.parallel_env(max_cycles=max_cycles)), num_cycles=2 * max_cycles)
        ok.append(name)
    return ok


def sb3_vec_env(copies: int, max_cycles: int, fixed: bool):
    """One SB3 slot per agent per copy: MarkovVectorEnv (agents as slots) x ConcatVecEnv."""
    # y0_spread: random initial outputs, so that seeding matters
    env = consensus_tracking_v1.parallel_env(max_cycles=max_cycles, y0_spread=0.05)
    per_copy = ss.pettingzoo_env_to_vec_env_v1(env)
    if fixed:
        return SeededSB3VecEnv(ss.concat_vec_envs_v1(per_copy, copies, num_cpus=0, base_class="gymnasium"))
    return ss.concat_vec_envs_v1(per_copy, copies, num_cpus=0, base_class="stable_baselines3")


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=2048, help="PPO timesteps (agent slots x steps)")
    p.add_argument("--copies", type=int, default=2)
    p.add_argument("--max-cycles", type=int, default=20, help="episode length in decisions (0.05 s each)")
    args = p.parse_args(argv)
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)  # small networks: more threads only contend on a shared CPU

    wrappers = check_wrappers(args.max_cycles)
    print("wrappers passing parallel_api_test:", ", ".join(wrappers), flush=True)
    parallel_api_test(
        bounded_obs(consensus_tracking_v1.parallel_env(max_cycles=args.max_cycles)), num_cycles=2 * args.max_cycles
    )
    names = consensus_tracking_v1.parallel_env().observation_names
    # one whole episode (600 decisions) each
    squashed = normalized_spread(ss.normalize_obs_v0(consensus_tracking_v1.parallel_env()))
    bounded = normalized_spread(bounded_obs(consensus_tracking_v1.parallel_env()))
    print(
        "std of each entry over a 600-decision episode of random actions, normalize_obs_v0 with the "
        "Box bounds / with explicit bounds (bounded_obs):"
    )
    for name, a, b in zip(names, squashed, bounded):
        print(f"  {name:10s} {a:9.2e}  {b:6.3f}")

    # the unfixed adapter: seed() raises, truncation is a plain done
    raw = sb3_vec_env(args.copies, args.max_cycles, fixed=False)
    try:
        raw.seed(0)
        seed_error = None
    except AttributeError as e:
        seed_error = str(e)
    raw.reset()
    zero = np.zeros((raw.num_envs, 1), np.float32)
    for _ in range(args.max_cycles):
        _, _, dones, infos = raw.step(zero)
    unfixed_truncated = any("TimeLimit.truncated" in i for i in infos)
    print(
        f"SuperSuit's adapter: seed() -> {seed_error!r}; dones at the time limit {dones.all()}, "
        f"TimeLimit.truncated set: {unfixed_truncated}",
        flush=True,
    )

    venv = sb3_vec_env(args.copies, args.max_cycles, fixed=True)
    venv.seed(3)
    first = venv.reset()
    venv.seed(3)
    assert np.array_equal(first, venv.reset()), "seeded resets must repeat"
    venv.seed(4)
    assert not np.array_equal(first, venv.reset()), "other seeds must give other episodes"
    for _ in range(args.max_cycles):
        _, _, dones, infos = venv.step(zero)
    fixed_truncated = all(i.get("TimeLimit.truncated") for i in infos)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=max(8, args.steps // venv.num_envs // 2),
        batch_size=64,
        n_epochs=2,
        seed=0,
        device="cpu",
        verbose=0,
    )
    model.learn(total_timesteps=args.steps)
    print(
        f"fixed adapter: seeded resets repeat (and differ between seeds), TimeLimit.truncated set: {fixed_truncated}; "
        f"PPO(seed=0) trained {model.num_timesteps} timesteps on {venv.num_envs} slots"
    )
    return {
        "wrappers": wrappers,
        "seed_error": seed_error,
        "unfixed_truncated": unfixed_truncated,
        "fixed_truncated": fixed_truncated,
        "timesteps": int(model.num_timesteps),
        "names": list(names),
        "squashed_std": squashed.tolist(),
        "bounded_std": bounded.tolist(),
    }


if __name__ == "__main__":
    main()
