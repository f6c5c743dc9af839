"""Benchmarks: ``python -m mas_quant_env.bench [--only core ...] [--json out.json]``.

Every figure is the median over ``--repeats`` timed runs, with min and max; inputs are
pre-sampled so that the timed loop measures the simulation only. Compilation happens in a
warm-up run that is not timed.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import numpy as np


def _stats(samples):
    a = np.asarray(samples, dtype=float)
    return {"median": float(np.median(a)), "min": float(a.min()), "max": float(a.max())}


def _time(fn, repeats):
    fn()  # warm-up (numba compilation, caches)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def bench_core(repeats=5, batch_sizes=(1, 1024), n_agents=4, substeps=1, n_steps=None):
    """The core alone: :meth:`BatchedSystem.step` per control step (N agents, RK4 substeps)."""
    from .core import BatchedSystem
    from .scenario import Scenario
    from .topology import Graph

    graph = Graph.paper() if n_agents == 4 else Graph.random(n_agents, 0, mean_in_degree=2.0)
    sc = Scenario(graph=graph, substeps=substeps)
    rows = []
    for b in batch_sizes:
        steps = n_steps or max(200, int(2e6 // (b * n_agents)))
        sys = BatchedSystem(sc, b)
        u = np.random.default_rng(0).uniform(-1, 1, (steps, b, n_agents))

        def run():
            sys.reset()
            for k in range(steps):
                sys.step(u[k])

        per_step = [s / steps for s in _time(run, repeats)]
        st = _stats(per_step)
        rows.append({"bench": "core", "B": b, "N": n_agents, "substeps": substeps,
                     "us_per_step": {k: v * 1e6 for k, v in st.items()},
                     "agent_steps_per_s": b * n_agents / st["median"]})
    return rows


SECTIONS = {"core": bench_core}


def machine_info() -> dict:
    import os

    return {"python": platform.python_version(), "machine": platform.machine(),
            "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
            "numpy": np.__version__}


def _print_rows(rows):
    for r in rows:
        us = r.get("us_per_step")
        extra = "  ".join(f"{k}={v}" for k, v in r.items() if k not in ("us_per_step", "bench")
                          and not isinstance(v, dict))
        if us:
            print(f"{r['bench']:>6}  {extra}  us/step median {us['median']:.2f} "
                  f"(min {us['min']:.2f}, max {us['max']:.2f})")
        else:
            print(f"{r['bench']:>6}  {extra}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m mas_quant_env.bench", description=__doc__)
    p.add_argument("--only", nargs="*", choices=sorted(SECTIONS), default=sorted(SECTIONS))
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--json", help="write results to this JSON file")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error("--repeats must be >= 1")
    results = {"machine": machine_info(), "sections": {}}
    for name in args.only:
        rows = SECTIONS[name](repeats=args.repeats)
        results["sections"][name] = rows
        _print_rows(rows)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
