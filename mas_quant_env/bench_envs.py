"""Throughput of the environments: ``python -m mas_quant_env.bench_envs``.

Prints env-steps/s of the ParallelEnv (N = 4, default settings, random actions) and
agent-steps/s of the SB3 VecEnv at several batch sizes B (N = 4, B * N slots). Random actions
are drawn before timing (sampling a gymnasium Box costs more than a step). Auto-resets at the
end of episodes are included in the timings. Each figure is the best of ``--repeats`` timing
windows (like :mod:`timeit`), which filters out time lost to other processes on a shared
machine; the median window is printed too.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _windows(step_fn, steps: int, repeats: int) -> np.ndarray:
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        step_fn(steps)
        rates.append(steps / (time.perf_counter() - t0))
    return np.array(rates)


def bench_parallel(steps: int, repeats: int = 5, seed: int = 0) -> np.ndarray:
    """env-steps/s of each timing window (N = 4, default settings)."""
    from .consensus_tracking_v0 import parallel_env

    env = parallel_env()
    env.reset(seed=seed)
    agents = env.possible_agents
    acts = np.random.default_rng(seed).uniform(-1, 1, (steps, len(agents), 1)).astype(np.float32)
    dicts = [dict(zip(agents, a)) for a in acts]
    env.step(dicts[0])  # compile / warm up

    def run(n):
        for d in dicts[:n]:
            env.step(d)
            if not env.agents:
                env.reset()

    return _windows(run, steps, repeats)


def bench_vec(batch: int, steps: int, repeats: int = 5, seed: int = 0) -> np.ndarray:
    """agent-steps/s of each timing window (N = 4, B copies)."""
    from .vec_env import ConsensusVecEnv

    env = ConsensusVecEnv(batch_size=batch)
    env.seed(seed)
    env.reset()
    acts = np.random.default_rng(seed).uniform(-1, 1, (min(steps, 16), env.num_envs, 1)).astype(np.float32)
    env.step(acts[0])  # compile / warm up

    def run(n):
        for k in range(n):
            env.step(acts[k % len(acts)])

    return _windows(run, steps, repeats) * env.num_envs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parallel-steps", type=int, default=1000, help="steps per timing window")
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 4096])
    ap.add_argument("--agent-steps", type=float, default=4e4,
                    help="agent-steps per VecEnv timing window (steps = this / (B N), >= 10)")
    ap.add_argument("--repeats", type=int, default=5, help="timing windows per figure")
    args = ap.parse_args(argv)
    from numba import get_num_threads

    print(f"numba threads: {get_num_threads()}; best (median) of {args.repeats} windows")
    r = bench_parallel(args.parallel_steps, args.repeats)
    print(f"ParallelEnv  N=4:   {r.max():12,.0f} env-steps/s   ({np.median(r):,.0f})")
    for b in args.batches:
        steps = max(10, int(args.agent_steps / (4 * b)))
        r = bench_vec(b, steps, args.repeats)
        print(f"VecEnv B={b:<5d} N=4: {r.max():12,.0f} agent-steps/s ({np.median(r):,.0f})")


if __name__ == "__main__":
    main()
