"""Stability boundary of the Section 4 closed loop under fixed zero-order-hold sampling.

For each tau, the largest fixed sampling period at which the closed loop of Scenario.paper()
(Section 4 gains, only tau changed) stays bounded over the horizon (default 30 s): a scan
down a factor-2 grid from 1e-2 s until the first bounded run (up the grid if 1e-2 s is
already bounded), then ``--refine`` bisection
steps (in log scale) between that period and the diverging one above it. "Bounded" = every
plant state within ``scenario.state_bound`` and every controller state finite and below 1e12
for the whole horizon (``SimulationResult.bounded``).

Usage::

    python examples/stability_boundary.py [--taus 1 2 4 6 10] [--horizon 30] [--refine 3] [--jobs 2] [--ray]

Prints a markdown table (and writes it to ``--out``, default out/stability_boundary.md). One tau
per job (:func:`mas_quant_env.fanout.fan_out`): ``--jobs`` local processes (default: the
available cores), or Ray with ``--ray`` or ``$RAY_ADDRESS`` (``pip install "mas_quant_env[rllib]"``);
the search of each tau is deterministic, so every back end finds the same periods. The job of
tau = 10 (bounded only near 2e-6 s) takes most of the run time (36 min on a shared 2-core
machine): more than 5 cores do not help. Each simulation prints a progress line.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from mas_quant_env.fanout import available_cores, fan_out, ray_requested
from mas_quant_env.files import write_text


def _run(tau, dt, horizon, verbose=True):
    from mas_quant_env import KFilterBackstepping, Scenario, simulate

    sc = Scenario.paper()
    t0 = time.perf_counter()
    r = simulate(sc, KFilterBackstepping.paper(sc, tau=tau), horizon=horizon, dt=dt, out_dt=max(dt, 1e-2))
    if verbose:
        print(
            f"  tau={tau:g} dt={dt:.4g}: {'bounded' if r.bounded else f'diverged at t={r.t_end:.3g} s'}"
            f" ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    return r.bounded, r.t_end


def boundary(tau, horizon, refine, dt_start=1e-2, dt_floor=1e-8, dt_ceiling=1.0):
    t0 = time.perf_counter()
    log = []
    dt = dt_start
    above = None
    while dt >= dt_floor:
        ok, t_end = _run(tau, dt, horizon)
        log.append((dt, ok, t_end))
        if ok:
            break
        above = (dt, t_end)
        dt /= 2.0
    else:
        return dict(tau=tau, bounded=None, diverged=above, log=log, wall=time.perf_counter() - t0)
    lo = dt
    hi = above[0] if above else None
    hi_tend = above[1] if above else None
    while hi is None and lo < dt_ceiling:  # bounded at the first period tried: scan upward
        up = 2.0 * lo
        ok, t_end = _run(tau, up, horizon)
        log.append((up, ok, t_end))
        if ok:
            lo = up
        else:
            hi, hi_tend = up, t_end
    if hi is not None:
        for _ in range(refine):
            mid = float(np.sqrt(lo * hi))
            ok, t_end = _run(tau, mid, horizon)
            log.append((mid, ok, t_end))
            if ok:
                lo = mid
            else:
                hi, hi_tend = mid, t_end
    return dict(tau=tau, bounded=lo, diverged=(hi, hi_tend), log=log, wall=time.perf_counter() - t0)


def boundary_job(item):
    """:func:`boundary` of one ``(tau, horizon, refine)`` (a fan-out job)."""
    return boundary(*item)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--taus", type=float, nargs="+", default=[1.0, 2.0, 4.0, 6.0, 10.0])
    p.add_argument("--horizon", type=float, default=30.0)
    p.add_argument("--refine", type=int, default=3)
    p.add_argument("--jobs", type=int, default=available_cores(), help="local processes (default: the cores)")
    p.add_argument("--ray", action="store_true", default=None, help="one Ray task per tau (also with $RAY_ADDRESS)")
    p.add_argument("--out", default="out/stability_boundary.md")
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error(f"--jobs must be >= 1, got {args.jobs}")
    t0 = time.perf_counter()
    _run(1.0, 1e-2, 0.01, verbose=False)  # compile (and cache) once before the workers start
    items = [(tau, args.horizon, args.refine) for tau in sorted(args.taus, reverse=True)]  # longest first
    results = sorted(fan_out(boundary_job, items, jobs=args.jobs, use_ray=args.ray), key=lambda r: r["tau"])
    lines = [
        f"Fixed-period ZOH sampling, Scenario.paper(), Section 4 gains, horizon {args.horizon:g} s",
        "",
        "| tau | largest bounded period (s) | smallest diverging period tried above it (s) | diverged at t (s) | search wall (s) |",
        "|---|---|---|---|---|",
    ]
    for r in results:
        b = f"{r['bounded']:.3g}" if r["bounded"] else "none >= 1e-8"
        d, te = r["diverged"] if r["diverged"] else (None, None)
        lines.append(
            f"| {r['tau']:g} | {b} | {d:.3g} | {te:.3g} | {r['wall']:.0f} |"
            if d
            else f"| {r['tau']:g} | {b} | (none up to 1 s) | - | {r['wall']:.0f} |"
        )
    lines.append("")
    lines.append(
        "Runs: "
        + "; ".join(
            f"tau={r['tau']:g}: " + ", ".join(f"{dt:.3g}{'+' if ok else '-'}" for dt, ok, _ in r["log"])
            for r in results
        )
        + "  (+ bounded, - diverged)"
    )
    backend = "Ray" if ray_requested(args.ray) else f"{args.jobs} processes"
    lines.append(f"Total wall time {time.perf_counter() - t0:.0f} s with {backend}.")
    text = "\n".join(lines)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    write_text(args.out, text + "\n")
    print(text)


if __name__ == "__main__":
    main()
