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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mas-quant-env", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    ol = sub.add_parser("open-loop", help="simulate Scenario.paper() with zero input and print a summary")
    ol.add_argument("--horizon", type=float, default=30.0)
    ol.set_defaults(func=_cmd_open_loop)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
