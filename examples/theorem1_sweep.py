"""Theorem 1 in practice: the Section 4 controller on many randomized heterogeneous scenarios.

Each scenario: 3-6 agents, ship and manipulator models mixed, parameters +-50 % around nominal,
a random digraph with a spanning tree rooted at a pinned agent, random bounded disturbances
(||w_i|| <= 0.5, 3 sinusoids per component up to 3 rad/s), random y_i(0) in [-0.5, 0.5]. The
controller is the paper's (Section 4 gains, tau = 2 by default) in the faithful (adaptive-period) mode.
Acyclic graphs are the main sweep; cyclic graphs are reported separately (errata E28).

Usage::

    python examples/theorem1_sweep.py [--n 20] [--n-cyclic 5] [--tau 6] [--horizon 30] [--seed 0]
                                      [--jobs K] [--ray]

One scenario per job (:func:`mas_quant_env.fanout.fan_out`): ``--jobs`` local processes (default:
the available cores), or Ray with ``--ray`` or ``$RAY_ADDRESS`` (``pip install
"mas_quant_env[rllib]"``); every back end prints the same table. Run time on 2 cores at the
defaults: about 5 s, in one process (``--jobs 1``) or two (warm numba cache).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mas_quant_env.closed_loop import theorem1_sweep
from mas_quant_env.fanout import available_cores


def table(rows):
    lines = [
        "| # | N | edges | depth | families | status | t_end (s) | max err, last third | RMS, last third | max abs u | samples |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['index']} | {r['n_agents']} | {r['n_edges']} | {r['depth']} | {r['families']} | "
            f"{r['status']} | {r['t_end']:.3g} | {r['max_err_late']:.4g} | "
            f"{r['rms_late']:.4g} | {r['max_u']:.3g} | {r['steps']} |"
        )
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--n-cyclic", type=int, default=5)
    p.add_argument("--tau", type=float, default=2.0)
    p.add_argument("--horizon", type=float, default=20.0)
    p.add_argument("--max-steps", type=int, default=4_000_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=available_cores(), help="local processes (default: the cores)")
    p.add_argument(
        "--ray", action="store_true", default=None, help="one Ray task per scenario (also with $RAY_ADDRESS)"
    )
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error(f"--jobs must be >= 1, got {args.jobs}")
    fan = dict(jobs=args.jobs, use_ray=args.ray)
    t0 = time.perf_counter()
    rows = theorem1_sweep(args.n, seed=args.seed, tau=args.tau, horizon=args.horizon, max_steps=args.max_steps, **fan)
    ok = [r for r in rows if r["bounded"]]
    lim = sum(r["status"] == "step limit" for r in rows)
    print(
        f"Acyclic graphs (tau = {args.tau:g}, {args.horizon:g} s): {len(ok)}/{len(rows)} bounded, "
        f"{sum(r['status'] == 'diverged' for r in rows)} diverged, {lim} unresolved (step limit)"
    )
    if ok:
        e = np.array([r["max_err_late"] for r in ok])
        print(
            f"worst-agent max |y_i - y_r| over the last third: median {np.median(e):.4g}, "
            f"max {e.max():.4g}; RMS median {np.median([r['rms_late'] for r in ok]):.4g}"
        )
    print(table(rows))
    if args.n_cyclic:
        cyc = theorem1_sweep(
            args.n_cyclic,
            seed=args.seed + 1000,
            tau=args.tau,
            horizon=args.horizon,
            acyclic=False,
            max_steps=args.max_steps,
            **fan,
        )
        okc = [r for r in cyc if r["bounded"]]
        print(f"\nCyclic graphs (errata E28): {len(okc)}/{len(cyc)} bounded")
        print(table(cyc))
    print(f"\ntotal wall time {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
