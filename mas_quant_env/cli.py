"""Command-line entry point: ``mas-quant-env <command> ...`` (also ``python -m mas_quant_env``)."""

from __future__ import annotations

import argparse
import sys

import numpy as np


def _cmd_open_loop(args) -> int:
    from .core import open_loop
    from .scenario import Scenario

    sc = Scenario.paper()
    t, y = open_loop(sc, args.horizon)
    r = sc.reference.evaluate(t)[0]
    err = np.abs(y - r[:, None])
    print(f"Scenario.paper(), zero input (open loop), {t[-1]:.1f} s at dt = {sc.dt} s")
    print("agent  y(0)     y(T)      max|y|   max|y - y_r|")
    for i in range(sc.n_agents):
        print(f"{i:5d}  {y[0, i]:6.3f}  {y[-1, i]:8.4f}  {np.abs(y[:, i]).max():7.4f}  {err[:, i].max():8.4f}")
    return 0


def _cmd_simulate(args) -> int:
    from .closed_loop import simulate
    from .controller import KFilterBackstepping
    from .scenario import Scenario

    sc = Scenario.paper()
    if args.practical:
        ctrl = KFilterBackstepping.practical(sc) if args.tau is None else KFilterBackstepping.practical(sc, tau=args.tau)
    else:
        ctrl = KFilterBackstepping.paper(sc, tau=6.0 if args.tau is None else args.tau)
    res = simulate(sc, ctrl, horizon=args.horizon, dt=args.dt, tol=args.tol,
                   out_dt=args.out_dt if args.dt is None else max(args.out_dt, args.dt))
    mode = f"fixed period dt = {args.dt:g} s" if args.dt is not None else f"faithful adaptive period (tol = {args.tol:g})"
    print(f"Scenario.paper(), {'practical' if args.practical else 'Section 4'} gains, {ctrl!r}")
    print(f"{mode}: {res.status} at t = {res.t_end:.4g} s, {res.total_steps} samples, {res.wall_time:.1f} s wall")
    print(res.metrics_table())
    if args.csv:
        res.to_csv(args.csv)
        print(f"wrote {args.csv}")
    if args.plot:
        res.plot(args.plot, what="both", title=f"tau = {ctrl.params['tau'][0]:g}")
        print(f"wrote {args.plot}")
    return 0 if res.bounded else 1


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mas-quant-env", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    ol = sub.add_parser("open-loop", help="simulate Scenario.paper() with zero input and print a summary")
    ol.add_argument("--horizon", type=float, default=30.0)
    ol.set_defaults(func=_cmd_open_loop)
    sim = sub.add_parser("simulate", help="closed loop of Scenario.paper() under the K-filter backstepping "
                         "controller (faithful adaptive sampling by default)")
    sim.add_argument("--tau", type=float, default=None, help="tau_i for every agent (default 6; practical: its preset)")
    sim.add_argument("--horizon", type=float, default=30.0)
    sim.add_argument("--dt", type=float, default=None, help="fixed sampling period (s); omit for the faithful mode")
    sim.add_argument("--tol", type=float, default=0.4, help="adaptive-period tolerance")
    sim.add_argument("--out-dt", type=float, default=1e-3, help="output grid spacing (s)")
    sim.add_argument("--practical", action="store_true", help="use KFilterBackstepping.practical gains")
    sim.add_argument("--csv", default=None, help="write t, y_r, y_i, u_i, Q_i to this CSV file")
    sim.add_argument("--plot", default=None, help="write outputs, errors and quantized inputs to this PNG")
    sim.set_defaults(func=_cmd_simulate)
    bench = sub.add_parser("bench", help="benchmarks (same as python -m mas_quant_env.bench)",
                           add_help=False)
    bench.set_defaults(func=None)
    try:
        from baselines.cli import add_commands  # train, evaluate, results
    except ImportError:  # the baselines package is not installed next to this one
        pass
    else:
        add_commands(sub)
    return p


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["bench"]:  # forward everything to the benchmark's own parser
        from .bench import main as bench_main

        return bench_main(argv[1:], prog="mas-quant-env bench")
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
