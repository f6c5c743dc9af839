"""Timing windows and the environments the benchmark sections time.

Every figure is the median over ``repeats`` timing windows, with min and max, after one untimed
run (numba compilation, first-call costs).
"""

from __future__ import annotations

import time

import numpy as np

BATCHES = (1, 64, 1024, 4096)


def stats(samples) -> dict:
    """Median, min and max of ``samples``."""
    a = np.asarray(samples, dtype=float)
    return {"median": float(np.median(a)), "min": float(a.min()), "max": float(a.max())}


def rate(run, units, repeats):
    """Run ``run()`` once untimed, then ``repeats`` times; return stats of units/s."""
    run()
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        rates.append(units / (time.perf_counter() - t0))
    return stats(rates)


def paired_rates(ours, theirs, units, repeats) -> tuple:
    """Windows of ``ours()`` and ``theirs()`` in turn, after one untimed run of each.

    ``units`` is (our units, their units) per run. Returns the stats of our units/s, of theirs,
    and of the ratio within each pair of windows: the two sides meet the same state of a shared
    machine, whose speed can change by half within a minute.
    """
    ours()
    theirs()
    a, b = [], []
    for _ in range(repeats):
        for run, n, out in ((ours, units[0], a), (theirs, units[1], b)):
            t0 = time.perf_counter()
            run()
            out.append(n / (time.perf_counter() - t0))
    return stats(a), stats(b), stats(np.divide(a, b))


def sparse_graph(n):
    """The paper's graph for N = 4, else a random graph of mean in-degree 2 (seed 0)."""
    from ..topology import Graph

    return Graph.paper() if n == 4 else Graph.random(n, 0, mean_in_degree=min(2.0, n - 1))


def steps_for(agent_steps, b, n, minimum=20) -> int:
    """Steps of a B x N batch that make about ``agent_steps`` agent-steps (at least ``minimum``)."""
    return max(minimum, int(agent_steps // (b * n)))


def vec(b, n=4, **kw):
    """A seeded, reset ConsensusVecEnv of B copies on :func:`sparse_graph` (N agents)."""
    from ..vec_env import ConsensusVecEnv

    env = ConsensusVecEnv(batch_size=b, graph=sparse_graph(n), **kw)
    env.seed(0)
    env.reset()
    return env


def vec_run(env, agent_steps) -> tuple:
    """(run, agent-steps per run): about ``agent_steps`` agent-steps of ``env.step`` with 16
    pre-sampled random action rows, cycled."""
    steps = steps_for(agent_steps, env.batch_size, env.n_agents)
    acts = np.random.default_rng(0).uniform(-1, 1, (16, env.num_envs, 1)).astype(np.float32)

    def run():
        for k in range(steps):
            env.step(acts[k % 16])

    return run, steps * env.num_envs


def vec_rate(env, agent_steps, repeats):
    """agent-steps/s of ``env.step`` with 16 pre-sampled random action rows, cycled."""
    run, units = vec_run(env, agent_steps)
    return rate(run, units, repeats)


def parallel_run(n, steps, passes=1):
    """``passes`` times ``steps`` ParallelEnv steps of ``consensus_tracking_v0`` with N = n on
    :func:`sparse_graph`, with ``steps`` pre-sampled random actions (reset with seed 0)."""
    from ..consensus_tracking_v0 import parallel_env

    env = parallel_env(graph=sparse_graph(n), max_cycles=10**9)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (steps, n, 1)).astype(np.float32)
    dicts = [dict(zip(env.possible_agents, a)) for a in acts]

    def run():
        for _ in range(passes):
            for d in dicts:
                env.step(d)

    return run


def us_per_call(run, calls, repeats):
    """Median us per call of ``run()``, which makes ``calls`` calls."""
    return 1e6 / rate(run, calls, repeats)["median"]
