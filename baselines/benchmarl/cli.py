"""``python -m mas_quant_baselines.benchmarl``: train BenchMARL runs on tasks x seeds.

``--config`` names a built-in config (``benchmarl_mappo_v1``, ``benchmarl_ippo_v1``) or a TOML
file of :class:`~.config.BenchmarlConfig` fields; ``--set key=value`` overrides one field.
Each run trains into ``<out-dir>/<task>/seed<k>`` (:func:`~.train.train`); a complete run of
the same config is kept, an interrupted one resumes from its last checkpoint. ``--jobs`` runs
that many at once in worker processes (one torch thread each). ``--ship DIR`` then copies every
run, without BenchMARL's experiment folder, to ``DIR/<task>/seed<k>``, where the leaderboard's
``[[imported]]`` rows read them.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from mas_quant_env.catalog import TASK_NAMES
from mas_quant_env.fanout import fan_out

from ..errors import ConfigError
from ..runs import RunFolder
from ..tomlio import apply_overrides, read_toml
from .config import BenchmarlConfig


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
    p.add_argument(
        "--ship", metavar="DIR", help="then copy each run without BenchMARL's folder to DIR/<task>/seed<k> (the zoo)"
    )
    return p


def ship(run_dir: Path, target: Path) -> None:
    """Copy a complete run folder, without BenchMARL's experiment folder (logs, checkpoints), to
    ``target`` (replaced): what the leaderboard evaluates and the package ships."""
    from mas_quant_env.files import atomic_dir

    from .train import EXPERIMENT_DIR

    RunFolder(run_dir).require_complete()
    target.parent.mkdir(parents=True, exist_ok=True)
    new = target.with_name(target.name + ".new")
    shutil.rmtree(new, ignore_errors=True)
    with atomic_dir(new) as tmp:  # the whole copy first, then the swap
        skip = lambda d, names: [EXPERIMENT_DIR] if Path(d) == run_dir else []  # noqa: E731
        shutil.copytree(run_dir, tmp, ignore=skip, dirs_exist_ok=True)
    if target.exists():
        shutil.rmtree(target)
    new.rename(target)


def configs(args) -> list:
    """The :class:`BenchmarlConfig` of every (task, seed), checked before any run starts."""
    base = apply_overrides(read_toml(args.config), args.set)
    return [BenchmarlConfig.from_dict({**base, "task": t, "seed": s}) for t in args.tasks for s in args.seeds]


def train_job(item: tuple) -> str:
    cfg_dict, run_dir = item
    from .train import train  # torch and BenchMARL: in the worker that trains

    cfg = BenchmarlConfig.from_dict(cfg_dict)
    info = train(cfg, run_dir).path / "train_info.json"
    return str(info)


def _trained_with(run_dir: Path, cfg: BenchmarlConfig) -> bool:
    """Whether the complete run in ``run_dir`` was trained with ``cfg`` (its env table is the
    task's YAML under ``cfg.env``)."""
    was = read_toml(run_dir / "config.toml")
    want = cfg.to_dict()
    env = was.pop("env", {})
    return was == {k: v for k, v in want.items() if k != "env"} and all(env.get(k) == v for k, v in cfg.env.items())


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

    def where(root, cfg) -> Path:
        return Path(root) / cfg.task / f"seed{cfg.seed}"

    todo = []
    for cfg in cfgs:
        d = where(args.out_dir, cfg)
        if RunFolder(d).complete and _trained_with(d, cfg):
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
    if args.ship:
        for cfg in cfgs:
            ship(where(args.out_dir, cfg), where(args.ship, cfg))
        print(f"[benchmarl] shipped {len(cfgs)} runs to {args.ship}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
