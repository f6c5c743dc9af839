"""Search gains for which the K-filter backstepping controller works at a practical control period.

The Section 4 gains need sampling periods of ~1e-5 s (see examples/stability_boundary.py). This
script keeps the controller structure (eqs. 3-33) and searches its design parameters for the
environments' control period (default dt = 0.01 s) on ``Scenario.paper()``:

1. random search (the log-uniform ranges of ``mas_quant_env.controller.tuning.RANGES``), then
   local perturbations of the best three, with
   the compiled fixed-period closed loop ``simulate(..., dt=dt)``, 30 s; score = mean over
   agents of max |y_i - y_r| on [10, 30] s, counted only if the run is bounded at dt and also
   at ``margin * dt`` (default 2, a robustness margin on the period);
2. the best candidates are re-run as a sampled policy on the environments' plant
   (``rollout_policy``: BatchedSystem, dt, 4 RK4 substeps, the measurements the environments
   publish), and on the same scenario with randomized theta (+-30 %) and disturbance phases.

Usage::

    python examples/practical_tuning.py [--dt 0.01] [--samples 400] [--seed 0]

Run time on 2 cores: about 3 min for the search and 5 min for the policy re-runs at the
defaults; a progress line every 50 candidates.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mas_quant_env import Disturbance, KFilterBackstepping, Scenario, simulate
from mas_quant_env.closed_loop import rollout_policy
from mas_quant_env.controller.tuning import draw, perturb, rounded


def score(res):
    if not res.bounded:
        return np.inf
    m = res.metrics(windows=((10.0, None),))
    return float(np.mean(m[[k for k in m if k.startswith("max_err_10")][0]]))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dt", type=float, default=0.01)
    p.add_argument("--samples", type=int, default=400)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--horizon", type=float, default=30.0)
    p.add_argument("--top", type=int, default=5)
    p.add_argument("--refine", type=int, default=200, help="local perturbations of the best 3")
    p.add_argument(
        "--margin", type=float, default=2.0, help="a candidate must also stay bounded at margin * dt (robustness)"
    )
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    sc = Scenario.paper(dt=args.dt)
    rng = np.random.default_rng(args.seed)
    cands = [dict(KFilterBackstepping.PRACTICAL)] + [draw(rng) for _ in range(args.samples)]
    scored = []

    def evaluate(kw):
        ctrl = KFilterBackstepping(sc, **kw)
        s_ = score(simulate(sc, ctrl, horizon=args.horizon, dt=args.dt, out_dt=args.dt))
        if np.isfinite(s_) and args.margin > 1:
            dt2 = args.margin * args.dt
            if not simulate(sc, ctrl, horizon=args.horizon, dt=dt2, out_dt=dt2).bounded:
                return np.inf
        return s_

    def progress(k, total):
        if (k + 1) % 50 == 0 or k + 1 == total:
            best = min(s for s, _ in scored)
            print(
                f"  {k + 1}/{total} candidates, best score {best:.4g}  [{time.perf_counter() - t0:.0f} s]", flush=True
            )

    total = len(cands) + args.refine
    for k, kw in enumerate(cands):
        scored.append((evaluate(kw), kw))
        progress(k, total)
    scored.sort(key=lambda x: x[0])
    n_glob = len(cands)
    for r in range(args.refine):  # local refinement around the current best three
        kw = rounded(perturb(scored[r % 3][1], rng))
        scored.append((evaluate(kw), kw))
        scored.sort(key=lambda x: x[0])
        progress(n_glob + r, total)
    cands = cands + [None] * args.refine
    n_ok = sum(np.isfinite(s) for s, _ in scored)
    print(
        f"{n_glob} global + {args.refine} local candidates at dt = {args.dt} s: {n_ok} bounded over {args.horizon:g} s "
        f"and at {args.margin:g} x dt ({time.perf_counter() - t0:.1f} s)"
    )
    rand = sc.replace(theta_spread=0.3, disturbance=Disturbance("paper", randomize_phase=True))
    print(
        "| rank | score sim | policy max err [10,30] per agent | policy RMS [10,30] | max abs Q | randomized (8 draws): bounded, mean max err | gains |"
    )
    print("|---|---|---|---|---|---|---|")
    for rank, (s, kw) in enumerate(scored[: args.top]):
        ctrl = KFilterBackstepping(sc, **kw)
        r = rollout_policy(sc, ctrl, args.horizon)
        m = r.metrics(windows=((10.0, None),))
        ke = [k for k in m if k.startswith("max_err")][0]
        kr = [k for k in m if k.startswith("rms")][0]
        rr = rollout_policy(rand, KFilterBackstepping(rand, **kw), args.horizon, batch_size=8, rng=args.seed)
        okr = [x for x in rr if x.bounded]
        mr = np.mean([np.mean(x.metrics(windows=((10.0, None),))[ke]) for x in okr]) if okr else np.nan
        gains = ", ".join(f"{k}={v:.3g}" for k, v in kw.items())
        print(
            f"| {rank + 1} | {s:.4f} | {np.array2string(m[ke], precision=4)} | "
            f"{np.array2string(m[kr], precision=4)} | {np.nanmax(m['max_q']):.3g} | "
            f"{len(okr)}/8, {mr:.4f} | {gains} |"
        )
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
