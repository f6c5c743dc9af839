"""``python -m mas_quant_baselines.benchmarl``: train BenchMARL runs on tasks x seeds.

``--config`` names a built-in config (``benchmarl_mappo_v1``, ``benchmarl_ippo_v1``) or a TOML
file of :class:`~.config.BenchmarlConfig` fields; ``--set key=value`` overrides one field.
Each run trains into ``<out-dir>/<task>/seed<k>`` (:func:`~.train.train`); a complete run of
the same config is kept, an interrupted one resumes from its last checkpoint. ``--jobs`` runs
that many at once in worker processes (one torch thread each).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mas_quant_env.catalog import TASK_NAMES
from mas_quant_env.fanout import fan_out

from ..errors import ConfigError
from ..runs import RunFolder
from ..tomlio import apply_overrides, read_toml


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m mas_quant_baselines.benchmarl", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="benchmarl_mappo_v1", help="built-in config name or TOML file")
    p.add_argument(
        "--tasks", nargs="+", default=["paper"], choices=TASK_NAMES, metavar="TASK", help=f"of {list(TASK_NAMES)}"
    )
    p.add_argument("--seeds", nargs="+", type=int, default=[0], metavar="SEED")
    p.add_argument("--out-dir", required=True, help="runs go to <out-dir>/<task>/seed<k>")
    p.add_argument("--jobs", type=int, default=1, help="runs at once (worker processes)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field")
    return p


def configs(args) -> list:
    """The :class:`BenchmarlConfig` of every (task, seed), checked before any run starts."""
    from .config import BenchmarlConfig

    base = apply_overrides(read_toml(args.config), args.set)
    return [BenchmarlConfig.from_dict({**base, "task": t, "seed": s}) for t in args.tasks for s in args.seeds]


def train_job(item: tuple) -> str:
    cfg_dict, run_dir = item
    from .config import BenchmarlConfig
    from .train import train

    cfg = BenchmarlConfig.from_dict(cfg_dict)
    info = train(cfg, run_dir).path / "train_info.json"
    return str(info)


def main(argv=None) -> int:
    p = parser()
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error(f"--jobs must be an integer >= 1, got {args.jobs}")
    if any(s < 0 for s in args.seeds):
        p.error(f"--seeds must be integers >= 0, got {args.seeds}")
    try:
        cfgs = configs(args)
    except ConfigError as exc:
        p.error(str(exc))
    todo = []
    for cfg in cfgs:
        d = Path(args.out_dir) / cfg.task / f"seed{cfg.seed}"
        if RunFolder(d).complete and read_toml(d / "config.toml").get("total_timesteps") == cfg.total_timesteps:
            print(f"[benchmarl] keeping the complete run {d}", flush=True)
            continue
        todo.append((cfg.to_dict(), str(d)))
    print(f"[benchmarl] training {len(todo)} runs ({args.jobs} at once)", flush=True)
    fan_out(
        train_job,
        todo,
        jobs=args.jobs,
        use_ray=False,
        on_result=lambda k, r: print(f"[benchmarl] done {r}", flush=True),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
