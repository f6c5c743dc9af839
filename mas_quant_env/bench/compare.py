"""Same-run comparisons with other multi-agent environments: MPE2 ``simple_spread`` and VMAS
``simple_spread`` on CPU (the ``bench`` extra), and the ratios of our figures over theirs."""

from __future__ import annotations

import importlib
import os

from .machine import package_version
from .timing import BATCHES, paired_rates, parallel_run, steps_for, vec, vec_run

#: MPE2's simple_spread modules, newest first (mpe2 1.2 renamed v3 to v4)
SIMPLE_SPREAD_MODULES = ("simple_spread_v4", "simple_spread_v3")


def simple_spread_module():
    """MPE2's simple_spread module, whichever of :data:`SIMPLE_SPREAD_MODULES` exists.

    Returns
    -------
    (module, str) or (None, None)
        The module and its name; (None, None) if mpe2 is not installed.

    Raises
    ------
    ImportError
        If mpe2 is installed but has none of those modules (a renamed release).
    """
    try:
        importlib.import_module("mpe2")
    except ImportError:
        return None, None
    for name in SIMPLE_SPREAD_MODULES:
        try:
            return importlib.import_module(f"mpe2.{name}"), name
        except ModuleNotFoundError as e:
            if e.name != f"mpe2.{name}":
                raise  # the module exists but one of its own imports failed
    raise ImportError(
        f"mpe2 {package_version('mpe2')} has none of {list(SIMPLE_SPREAD_MODULES)}; "
        "add its simple_spread module name to mas_quant_env.bench.compare.SIMPLE_SPREAD_MODULES"
    )


#: the agent counts the comparisons run at: ours (the default task's N = 4, the ratios' basis)
#: and their own default (N = 3, at the largest B only for VMAS), 1.5 times cheaper per step
AGENTS = (4, 3)


def bench_compare(repeats, batches=BATCHES, steps=2000, agent_steps=2e4, our_agent_steps=8e5, our_passes=40):
    """MPE2 simple_spread (``steps`` ParallelEnv steps per window) and VMAS simple_spread on CPU
    at each B (about ``agent_steps`` agent-steps per window), each at N = 4 and N = 3 (VMAS at
    N = 3 for the largest B only); a row saying "not installed" for a package that is absent.

    Each row times ours in windows taken in turn with theirs (:func:`~.timing.paired_rates`),
    each window of either side lasting a similar time: the ParallelEnv at N = 4 against MPE2
    (``our_passes`` times ``steps`` steps per window), the VecEnv at the same B (about
    ``our_agent_steps`` agent-steps per window) against VMAS; ``ratio`` is ours over theirs
    within each pair of windows. Rows carry the package's version.
    """
    rows = []
    spread, spread_name = simple_spread_module()
    if spread is None:
        rows.append({"bench": "compare", "mpe2": "not installed"})
    else:
        ours = parallel_run(4, steps, our_passes)
        for n in AGENTS:
            env = spread.parallel_env(N=n, continuous_actions=True, max_cycles=10**9)
            env.reset(seed=0)
            dicts = [{a: env.action_space(a).sample() for a in env.agents} for _ in range(steps)]

            def theirs(env=env, dicts=dicts):
                for d in dicts:
                    env.step(d)

            our_rate, their_rate, ratio = paired_rates(ours, theirs, (our_passes * steps, steps), repeats)
            rows.append(
                {
                    "bench": "compare",
                    "env": f"mpe2 {spread_name} N={n}",
                    "N": n,
                    "mpe2_version": package_version("mpe2"),
                    "env_steps_per_s": their_rate,
                    "ours": "ParallelEnv N=4",
                    "ours_env_steps_per_s": our_rate,
                    "ratio": ratio,
                }
            )
    try:
        import torch
        import vmas
    except ImportError:
        rows.append({"bench": "compare", "vmas": "not installed"})
    else:
        torch.set_num_threads(os.cpu_count() or 1)
        for b in batches:
            ours, our_units = vec_run(vec(b), our_agent_steps)
            for n in AGENTS if b == batches[-1] else AGENTS[:1]:
                env = vmas.make_env(
                    "simple_spread", num_envs=b, device="cpu", continuous_actions=True, seed=0, n_agents=n
                )
                if len(env.agents) != n:  # the units below count n agents
                    raise RuntimeError(f"vmas simple_spread made {len(env.agents)} agents, asked for {n}")
                env.reset()
                acts = [torch.rand(b, 2) * 2 - 1 for _ in env.agents]
                n_steps = steps_for(agent_steps, b, n, minimum=10)

                def theirs(env=env, acts=acts, n_steps=n_steps):
                    for _ in range(n_steps):
                        env.step(acts)

                our_rate, their_rate, ratio = paired_rates(ours, theirs, (our_units, n_steps * b * n), repeats)
                rows.append(
                    {
                        "bench": "compare",
                        "env": f"vmas simple_spread (cpu) N={n}",
                        "B": b,
                        "N": n,
                        "vmas_version": package_version("vmas"),
                        "agent_steps_per_s": their_rate,
                        "ours": f"VecEnv B={b} N=4",
                        "ours_agent_steps_per_s": our_rate,
                        "ratio": ratio,
                    }
                )
    return rows


def ratios(sections: dict) -> dict:
    """Ours over theirs, the median over the compare section's pairs of windows: at N = 4 for
    both sides (``parallel_N4_over_mpe2``, ``vec_B{B}_over_vmas``), and against their N = 3
    (the same keys ending in ``_N3``)."""
    out = {}
    for r in sections.get("compare", []):
        if "ratio" in r:
            key = "parallel_N4_over_mpe2" if r["env"].startswith("mpe2") else f"vec_B{r['B']}_over_vmas"
            out[key + ("" if r["N"] == 4 else f"_N{r['N']}")] = r["ratio"]["median"]
    return out
