"""Benchmarks: ``python -m mas_quant_env.bench [--only SECTION ...] [--json out.json]``.

Sections (each figure the median over ``--repeats`` timing windows, with min and max):

``parallel``   ParallelEnv ``step`` (random actions, pre-sampled), N = 4 default settings and
               N = 16, 64, 256 on sparse random graphs (mean in-degree 2): env-steps/s.
``vec``        The batched SB3 VecEnv at B = 1, 64, 1024, 4096 (N = 4): agent-steps/s.
``core``       :class:`~mas_quant_env.core.BatchedSystem` alone at the same sizes, with 1 and 2
               (the default) RK4 substeps per control period.
``breakdown``  Where the VecEnv's time goes at B = 4096: the step with the disturbance, the
               quantizer or the second RK4 substep removed, on 1 thread and on all threads.
``controller`` The K-filter controller in the loop (practical tuning, as a policy on the VecEnv
               with ``u_max=None``), B = 1 and 1024; and the Section 4 faithful reproduction
               (tau = 6 and 10, 30 s each) wall time.
``sb3``        SB3 PPO training fps on the VecEnv against PPO on Gymnasium's Pendulum-v1 with
               DummyVecEnv(8), same hyperparameters, one torch thread.
``scaling``    Time per step as N grows (4 ... 1024 agents, mean in-degree 2), for the VecEnv
               step and for the controller; fitted exponent of time ~ (N + E)^p.
``memory``     Peak resident memory of a process that builds and steps the VecEnv at B = 4096.
``limit``      The VecEnv at B = 4096 (N = 4) against a model of the step's limit: the
               fraction of the agent-steps/s that the step's operation count allows on the cores
               used, with the code as first written (scalar, libm), vectorized, and for the
               arithmetic alone (:data:`LIMIT_MODEL`).
``parts``      Where a step's time goes: the ParallelEnv step at N = 4 against its kernel call,
               the building of the API's five dicts and the conversion of the actions; the
               VecEnv step at B = 4096 against its kernel call; one evaluation of the
               controller's right-hand side (the faithful loop's unit of work), in us.
``compare``    Same-run comparisons, if installed (``pip install mas_quant_env[bench]``): MPE2
               ``simple_spread`` (``simple_spread_v4`` from mpe2 1.2, ``_v3`` before; continuous
               actions) against the ParallelEnv, and VMAS ``simple_spread`` on CPU against the
               VecEnv at B = 1, 64, 1024, 4096, each at our N = 4 and at their default N = 3
               (VMAS at B = 4096 only), each row with the package's version. Ours and theirs
               are timed in windows taken in turn, and the ratios printed are the medians over
               those pairs: machines are shared and noisy.

Random actions are drawn before timing (``Box.sample()`` costs more than a step here);
numba compilation happens in an untimed warm-up.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .._argparse import OneLineParser, plain
from ..extras import MissingExtra, check_extras
from ..files import write_json
from .compare import ratios
from .machine import machine_info
from .sections import SECTION_NEEDS, SECTIONS


def _fmt(v):
    if isinstance(v, dict) and "median" in v:
        return f"{v['median']:,.4g} [{v['min']:,.4g}, {v['max']:,.4g}]"
    if isinstance(v, float):
        return f"{v:,.4g}"
    return str(v)


def main(argv=None, prog="python -m mas_quant_env.bench") -> int:
    p = OneLineParser(prog=prog, description=plain(__doc__.split("\n\n")[0]))
    p.add_argument(
        "--only",
        nargs="+",
        choices=list(SECTIONS),
        default=list(SECTIONS),
        metavar="SECTION",
        help=f"sections to run (default all): {', '.join(SECTIONS)}",
    )
    p.add_argument("--repeats", type=int, default=5, help="timing windows per figure (>= 1)")
    p.add_argument("--json", help="write the results to this JSON file")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error("--repeats must be >= 1")
    if args.json is not None:  # the output path is checked before hours of timing
        target = Path(args.json)
        if target.is_dir() or not target.absolute().parent.is_dir():
            p.error(
                f"--json {args.json!r}: "
                + (
                    "is a folder; give a file name"
                    if target.is_dir()
                    else f"folder {str(target.absolute().parent)!r} does not exist"
                )
            )
    for name in args.only:
        try:
            check_extras(SECTION_NEEDS.get(name, ()), f"bench section {name!r}")
        except MissingExtra as e:
            p.error(str(e))
    results = {"machine": machine_info(), "sections": {}}
    machine = dict(results["machine"])
    packages = machine.pop("packages")
    print(" ".join(f"{k}={v}" for k, v in machine.items()))
    print("packages: " + " ".join(f"{k}={v or 'not installed'}" for k, v in packages.items()))
    print("figures: median [min, max] over timing windows")
    for name in args.only:
        rows = SECTIONS[name](args.repeats)
        results["sections"][name] = rows
        for r in rows:
            print("  ".join(f"{k}={_fmt(v)}" for k, v in r.items()))
        sys.stdout.flush()
    results["ratios"] = ratios(results["sections"])
    for k, v in results["ratios"].items():
        print(f"ratio {k} = {v:.2f}")
    if args.json:
        write_json(args.json, results)  # never a half-written file
    return 0


def add_command(sub) -> None:
    """Add ``mas-quant-env bench`` to the subparsers ``sub`` (entry point of the group
    ``mas_quant_env.commands``); its options are those of :func:`main`."""
    bench = sub.add_parser(
        "bench",
        help="benchmarks (same as python -m mas_quant_env.bench; its options follow)",
        add_help=False,
        prefix_chars="\0",
    )
    bench.add_argument("bench_args", nargs=argparse.REMAINDER)
    bench.set_defaults(func=_cmd_bench)


def _cmd_bench(args) -> int:
    return main(args.bench_args, prog="mas-quant-env bench")
