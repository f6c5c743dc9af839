"""Same-run comparisons with other multi-agent environments: MPE2 ``simple_spread`` and VMAS
``simple_spread`` on CPU (the ``bench`` extra), and the ratios of our figures over theirs."""

from __future__ import annotations

import importlib
import os

from .machine import package_version
from .timing import BATCHES, rate, steps_for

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


def bench_compare(repeats, batches=BATCHES, steps=2000, agent_steps=2e4):
    """MPE2 simple_spread (N = 3, ``steps`` ParallelEnv steps per window) and VMAS
    simple_spread on CPU at each B (about ``agent_steps`` agent-steps per window); a row saying
    "not installed" for a package that is absent. Rows carry the package's version."""
    rows = []
    spread, spread_name = simple_spread_module()
    if spread is None:
        rows.append({"bench": "compare", "mpe2": "not installed"})
    else:
        env = spread.parallel_env(N=3, continuous_actions=True, max_cycles=10**9)
        env.reset(seed=0)
        dicts = [{a: env.action_space(a).sample() for a in env.agents} for _ in range(steps)]

        def run():
            for d in dicts:
                env.step(d)

        rows.append(
            {
                "bench": "compare",
                "env": f"mpe2 {spread_name} N=3",
                "mpe2_version": package_version("mpe2"),
                "env_steps_per_s": rate(run, steps, repeats),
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
            env = vmas.make_env("simple_spread", num_envs=b, device="cpu", continuous_actions=True, seed=0)
            env.reset()
            acts = [torch.rand(b, 2) * 2 - 1 for _ in env.agents]
            n_steps = steps_for(agent_steps, b, len(env.agents), minimum=10)

            def run():
                for _ in range(n_steps):
                    env.step(acts)

            rows.append(
                {
                    "bench": "compare",
                    "env": "vmas simple_spread (cpu)",
                    "B": b,
                    "N": len(env.agents),
                    "vmas_version": package_version("vmas"),
                    "agent_steps_per_s": rate(run, n_steps * b * len(env.agents), repeats),
                }
            )
    return rows


def ratios(sections: dict) -> dict:
    """Our figures over the comparison figures measured in the same run."""
    out = {}
    get = {
        (r["bench"], r.get("N"), r.get("B")): r for rows in sections.values() for r in rows if r.get("substeps", 2) == 2
    }
    mpe = next((r for r in sections.get("compare", []) if "mpe2" in str(r.get("env"))), None)
    par = get.get(("parallel", 4, None))
    if mpe and par:
        out["parallel_N4_over_mpe2"] = par["env_steps_per_s"]["median"] / mpe["env_steps_per_s"]["median"]
    for b in BATCHES:
        vm = next((r for r in sections.get("compare", []) if r.get("B") == b and "vmas" in str(r.get("env"))), None)
        ve = get.get(("vec", 4, b))
        if vm and ve:
            out[f"vec_B{b}_over_vmas"] = ve["agent_steps_per_s"]["median"] / vm["agent_steps_per_s"]["median"]
    return out
