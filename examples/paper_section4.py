"""Reproduce Section 4 of the paper: tau = 6 and tau = 10 on Scenario.paper(), 30 s, faithful mode.

Writes (default ``docs/figures/section4/``, shown on the documentation site):

* ``fig3_outputs_tau6.png``   outputs with y_r and tracking errors, tau = 6   (paper Fig. 3)
* ``fig4_inputs_tau6.png``    quantized inputs, tau = 6                        (paper Fig. 4)
* ``fig5_outputs_tau10.png``  outputs and tracking errors, tau = 10            (paper Fig. 5)
* ``fig6_inputs_tau10.png``   quantized inputs, tau = 10                       (paper Fig. 6)
* ``metrics.md``              per-agent metrics table for both runs
* with ``--csv``: ``tau6.csv``, ``tau10.csv`` time series (t, y_r, y_1..y_4, u_1..u_4, Q_1..Q_4)

Usage::

    python examples/paper_section4.py [--out DIR] [--horizon 30] [--tol 0.4] [--csv]

Run time on 2 cores: about 7 s with a warm numba cache (tau = 6 1 s, tau = 10 4 to 5 s), 22 to 48 s
after a fresh install (compilation); each run prints a line when it ends.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from mas_quant_env import KFilterBackstepping, Scenario, simulate
from mas_quant_env.files import write_text


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="docs/figures/section4")
    p.add_argument("--csv", action="store_true", help="also write tau6.csv and tau10.csv")
    p.add_argument("--horizon", type=float, default=30.0)
    p.add_argument("--tol", type=float, default=0.4, help="adaptive-period tolerance (faithful mode)")
    p.add_argument("--no-plots", action="store_true")
    args = p.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    t_all = time.perf_counter()
    sc = Scenario.paper()
    results = {}
    for tau in (6.0, 10.0):
        ctrl = KFilterBackstepping.paper(sc, tau=tau)
        t0 = time.perf_counter()
        res = simulate(sc, ctrl, horizon=args.horizon, tol=args.tol)
        el = time.perf_counter() - t0
        results[tau] = res
        print(
            f"tau = {tau:g}: {res.status}, {res.total_steps} samples, "
            f"smallest period {np.nanmin(res.h_min):.2e} s, {el:.1f} s wall (incl. compile on first run)"
        )
        if args.csv:
            res.to_csv(os.path.join(args.out, f"tau{tau:g}.csv"))
    sim_wall = time.perf_counter() - t_all
    windows = ((0.0, None), (5.0, None), (10.0, None))
    lines = [f"Scenario.paper(), faithful adaptive sampling (tol = {args.tol}), horizon {args.horizon:g} s", ""]
    for tau, res in results.items():
        lines.append(res.metrics_table(title=f"tau = {tau:g}", windows=windows, rms_window=(10.0, None)))
        lines.append("")
    m6 = results[6.0].metrics(windows=windows)
    m10 = results[10.0].metrics(windows=windows)
    key = [k for k in m6 if k.startswith("max_err_10")][0]
    rkey = [k for k in m6 if k.startswith("rms_err")][0]
    lines.append(
        f"Remark 6 (larger tau, smaller error): max |y_i - y_r| on [10, {args.horizon:g}] s, "
        f"mean over agents: tau=6 {np.mean(m6[key]):.4g}, tau=10 {np.mean(m10[key]):.4g}; "
        f"RMS: tau=6 {np.mean(m6[rkey]):.4g}, tau=10 {np.mean(m10[rkey]):.4g} -> "
        + ("holds" if np.all(m10[key] < m6[key]) and np.all(m10[rkey] < m6[rkey]) else "does not hold for every agent")
    )
    text = "\n".join(lines)
    write_text(os.path.join(args.out, "metrics.md"), text + "\n")
    print(text)
    if not args.no_plots:
        names = {
            6.0: ("fig3_outputs_tau6.png", "fig4_inputs_tau6.png"),
            10.0: ("fig5_outputs_tau10.png", "fig6_inputs_tau10.png"),
        }
        for tau, res in results.items():
            fo, fi = names[tau]
            res.plot(os.path.join(args.out, fo), what="outputs", title=f"Outputs and tracking errors, tau = {tau:g}")
            res.plot(os.path.join(args.out, fi), what="inputs", title=f"Quantized inputs, tau = {tau:g}")
    print(
        f"simulation wall time (both runs, incl. compile if not cached): {sim_wall:.1f} s; "
        f"total {time.perf_counter() - t_all:.1f} s; files in {args.out}"
    )
    return 0 if all(res.bounded for res in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
