"""Command-line entry point: ``mas-quant-env <command> ...`` (also ``python -m mas_quant_env``).

Commands of this module: ``open-loop``, ``simulate``, ``tasks``. Other commands join through the
entry-point group ``mas_quant_env.commands`` (a function taking the argparse subparsers object):
``bench`` from :mod:`mas_quant_env.bench`, and this project's ``baselines`` adds ``train``,
``evaluate``, ``results`` and ``leaderboard``, so this module imports nothing above it.

Every bad option or input file is answered with one line, ``mas-quant-env <command>: error:
...``, and exit code 2, before any work starts.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np

from ._argparse import OneLineParser
from .files import os_error_text

COMMAND_GROUP = "mas_quant_env.commands"
#: what ``mas-quant-env --help`` says first
DESCRIPTION = (
    "mas_quant_env: consensus tracking of heterogeneous second-order agents under quantized "
    "input. Run `mas-quant-env COMMAND --help` for a command's options; every bad option or "
    "file is answered with one error line and exit code 2, before any work starts."
)


class CommandError(ValueError):
    """A bad input found by a command before it starts working (reported as a usage error)."""


def positive(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def output_path(text: str) -> str:
    """argparse type: a file path whose folder exists and that is not a folder itself."""
    p = Path(text)
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder; give a file name")
    if not p.parent.is_dir():
        raise argparse.ArgumentTypeError(f"folder {str(p.parent)!r} does not exist")
    return text


def _scenario_and_controller(args):
    """(Scenario, controller table) from ``--scenario FILE``, ``--task NAME`` or Section 4's defaults."""
    from .scenario import Scenario
    from .scenario_file import load_scenario
    from .tasks import get_task

    if args.scenario is not None and args.task is not None:
        raise CommandError("give either --scenario or --task, not both")
    if args.task is not None:
        return get_task(args.task).scenario, {"kind": "paper"}
    if args.scenario is None:
        return Scenario.paper(), {"kind": "paper"}
    try:
        return load_scenario(args.scenario)
    except ValueError as e:
        raise CommandError(f"--scenario: {e}") from None


def _cmd_open_loop(args) -> int:
    from .core import open_loop

    sc, _ = _scenario_and_controller(args)
    horizon = sc.horizon if args.horizon is None else args.horizon
    if horizon < sc.dt:
        raise CommandError(f"--horizon must be at least the control period dt = {sc.dt:g} s, got {horizon:g}")
    t, y = open_loop(sc, horizon)
    r = sc.reference.evaluate(t)[0]
    err = np.abs(y - r[:, None])
    print(f"{_source(args)}, zero input (open loop), {t[-1]:.1f} s at dt = {sc.dt} s")
    print("agent  y(0)     y(T)      max|y|   max|y - y_r|")
    for i in range(sc.n_agents):
        print(f"{i:5d}  {y[0, i]:6.3f}  {y[-1, i]:8.4f}  {np.abs(y[:, i]).max():7.4f}  {err[:, i].max():8.4f}")
    return 0


def _cmd_simulate(args) -> int:
    from .closed_loop import simulate
    from .controller import KFilterBackstepping

    if args.plot:
        _check_extras((("matplotlib", "plot"),), "simulate --plot")
    sc, table = _scenario_and_controller(args)
    kind = "practical" if args.practical else (args.controller or table["kind"])
    # the file's gains belong to the file's kind; another kind on the command line starts from its preset
    gains = {k: v for k, v in table.items() if k != "kind"} if kind == table["kind"] else {}
    if args.tau is not None:
        gains["tau"] = args.tau
    horizon = args.horizon
    if args.dt is not None and args.dt > horizon:
        raise CommandError(f"--dt must be at most --horizon ({horizon:g} s), got {args.dt:g}")
    out_dt = args.out_dt if args.dt is None else max(args.out_dt, args.dt)
    if out_dt > horizon:
        raise CommandError(f"--out-dt must be at most --horizon ({horizon:g} s), got {out_dt:g}")
    build = getattr(KFilterBackstepping, kind)  # a constructor named like the kind
    try:
        ctrl = build(sc, **gains)
    except (TypeError, ValueError) as e:  # unknown or bad gains, a graph it cannot serve (E28)
        raise CommandError(f"controller: {e}") from None
    res = simulate(sc, ctrl, horizon=horizon, dt=args.dt, tol=args.tol, out_dt=out_dt)
    mode = (
        f"fixed period dt = {args.dt:g} s" if args.dt is not None else f"faithful adaptive period (tol = {args.tol:g})"
    )
    print(f"{_source(args)}, {kind} gains, {ctrl!r}")
    print(f"{mode}: {res.status} at t = {res.t_end:.4g} s, {res.total_steps} samples, {res.wall_time:.1f} s wall")
    print(res.metrics_table())
    if args.csv:
        res.to_csv(args.csv)
        print(f"wrote {args.csv}")
    if args.plot:
        res.plot(args.plot, what="both", title=f"tau = {ctrl.params['tau'][0]:g}")
        print(f"wrote {args.plot}")
    return 0 if res.bounded else 1


def _source(args) -> str:
    return args.scenario or (f"task {args.task!r}" if args.task else "Scenario.paper()")


def _cmd_tasks(args) -> int:
    from .scenario_file import write_task_files
    from .tasks import all_tasks

    print("| task | N | graph depth | K-filter | Gymnasium id | purpose |\n|---|---|---|---|---|---|")
    for name, t in all_tasks().items():
        depth = t.scenario.graph.depth()
        kf = "applicable" if t.kfilter == "applicable" else "ill-posed (E28)"
        print(
            f"| {name} | {t.scenario.n_agents} | {'cyclic' if depth < 0 else depth} | {kf} | {t.gym_id} | {t.purpose} |"
        )
    if args.write:
        try:
            paths = write_task_files(args.write)
        except OSError as e:
            raise CommandError(f"--write {args.write!r}: {e.strerror or e}") from None
        for p in paths:
            print(f"wrote {p}")
    return 0


def _check_extras(needs, what: str) -> None:
    """A missing extra as a usage error, before any work."""
    from .extras import MissingExtra, check_extras

    try:
        check_extras(needs, what)
    except MissingExtra as e:
        raise CommandError(str(e)) from None


def _add_scenario_option(p) -> None:
    from .catalog import TASK_NAMES

    p.add_argument(
        "--scenario",
        metavar="FILE",
        default=None,
        help="scenario file (.json as Scenario.to_json writes, or .toml with the same keys; "
        "default: Scenario.paper(), Section 4)",
    )
    p.add_argument(
        "--task",
        choices=TASK_NAMES,
        default=None,
        help="a task of the v1 suite instead of a file (see `mas-quant-env tasks`)",
    )


def folder_path(text: str) -> str:
    """argparse type: a folder path that is not a file (created when written)."""
    p = Path(text)
    for q in (p, *p.absolute().parents):
        if q.exists():
            if not q.is_dir():
                raise argparse.ArgumentTypeError(f"{str(q)!r} is a file, not a folder")
            break
    return text


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    from .catalog import CONTROLLER_KINDS

    p = OneLineParser(prog="mas-quant-env", description=DESCRIPTION)
    p.add_argument("--version", action="version", version=f"mas-quant-env {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    ol = sub.add_parser("open-loop", help="simulate a scenario with zero input and print a summary")
    _add_scenario_option(ol)
    ol.add_argument("--horizon", type=positive, default=None, help="seconds (default: the scenario's)")
    ol.set_defaults(func=_cmd_open_loop)
    sim = sub.add_parser(
        "simulate",
        help="closed loop of a scenario under the K-filter backstepping "
        "controller (faithful adaptive sampling by default)",
    )
    _add_scenario_option(sim)
    sim.add_argument(
        "--controller",
        choices=CONTROLLER_KINDS,
        default=None,
        help="gain set: the paper's Section 4 gains, practical (tuned for a 0.01 s period) or "
        "practical_v1 (for 0.05 s, consensus_tracking_v1's decision period); default: the "
        "scenario file's [controller] kind, else paper",
    )
    sim.add_argument("--practical", action="store_true", help="same as --controller practical")
    sim.add_argument(
        "--tau", type=positive, default=None, help="tau_i for every agent (default 6; practical: its preset)"
    )
    sim.add_argument("--horizon", type=positive, default=30.0, help="seconds")
    sim.add_argument("--dt", type=positive, default=None, help="fixed sampling period (s); omit for the faithful mode")
    sim.add_argument("--tol", type=positive, default=0.4, help="adaptive-period tolerance")
    sim.add_argument("--out-dt", type=positive, default=1e-3, help="output grid spacing (s)")
    sim.add_argument("--csv", type=output_path, default=None, help="write t, y_r, y_i, u_i, Q_i to this CSV file")
    sim.add_argument(
        "--plot", type=output_path, default=None, help="write outputs, errors and quantized inputs to this PNG"
    )
    sim.set_defaults(func=_cmd_simulate)
    tk = sub.add_parser("tasks", help="list the task suite of consensus_tracking_v1 (and write its scenario files)")
    tk.add_argument(
        "--write",
        metavar="DIR",
        type=folder_path,
        default=None,
        help="write <DIR>/<task>.toml for every task (the files in examples/scenarios/tasks)",
    )
    tk.set_defaults(func=_cmd_tasks)
    # this package's own (bench) first, then the other packages' in their order
    for ep in sorted(entry_points(group=COMMAND_GROUP), key=lambda ep: ep.module.partition(".")[0] != __package__):
        ep.load()(sub)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    try:
        return args.func(args)
    except CommandError as e:
        parser.exit(2, f"{parser.prog} {args.command}: error: {e}\n")
    except BrokenPipeError:  # the reader went away (``mas-quant-env tasks | head``): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no error at interpreter exit
        return 141  # 128 + SIGPIPE, as a shell reports it
    except OSError as e:  # a full disk, a read-only or vanished folder: one line naming the file
        print(f"{parser.prog} {args.command}: error: {os_error_text(e)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{parser.prog} {args.command}: interrupted", file=sys.stderr)
        return 130  # 128 + SIGINT


if __name__ == "__main__":
    sys.exit(main())
