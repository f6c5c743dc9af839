"""Command-line options of RLlib training, and the run they describe.

:func:`add_rllib_train_args` gives a parser every option of ``python -m mas_quant_baselines.rllib``;
:func:`add_ray_options` the Ray options that ``mas-quant-env train --backend rllib`` shares
(the command itself, and "train, then evaluate", are in :mod:`mas_quant_baselines.cli`).
:func:`config_from_args` turns parsed options into an :class:`RLlibTrainConfig` (flags
override ``key=value`` overrides) and :func:`train_from_args` runs :func:`train` with them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .config import RLlibTrainConfig, load_rllib_config
from .train import resume, train

#: dest -> default of the options only the RLlib backend has (refused with ``--backend sb3``)
RLLIB_ONLY_OPTIONS = {"num_env_runners": None, "address": None, "ray_tmp_dir": None, "num_cpus": None, "verbose": False}


def add_ray_options(p: argparse.ArgumentParser) -> None:
    """``--num-env-runners``, ``--address``, ``--ray-tmp-dir``, ``--num-cpus``, ``--verbose``."""
    p.add_argument(
        "--num-env-runners",
        type=int,
        default=None,
        help="remote EnvRunner actors (0: sample in the driver); overrides the config",
    )
    p.add_argument(
        "--address",
        default=None,
        help="existing Ray cluster to join, e.g. <head-ip>:6379 or auto (default: "
        "$RAY_ADDRESS; neither set: start a local Ray instance)",
    )
    p.add_argument(
        "--ray-tmp-dir", default=None, help="temp/session/log folder of a local Ray instance (Ray's default /tmp/ray)"
    )
    p.add_argument(
        "--num-cpus", type=int, default=None, help="logical CPUs of a local Ray instance (default: detected)"
    )
    p.add_argument("--verbose", action="store_true", help="show Ray's INFO logs and EnvRunner output")


def add_rllib_train_args(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add every option of ``python -m mas_quant_baselines.rllib`` to ``p`` (a standalone command)."""
    p.add_argument(
        "--config", default=None, help="TOML file with RLlibTrainConfig fields (default: the built-in defaults)"
    )
    p.add_argument(
        "overrides",
        nargs="*",
        metavar="key=value",
        help="config overrides, e.g. iterations=20 env.max_cycles=500 scenario.theta_spread=0.2",
    )
    p.add_argument("--iterations", type=int, default=None, help="training iterations; overrides the config")
    p.add_argument("--seed", type=int, default=None, help="overrides the config")
    p.add_argument("--name", default=None, help="run name; overrides the config")
    p.add_argument("--out-dir", default=None, help="parent folder of the run folder; overrides the config")
    p.add_argument("--run-dir", default=None, help="write into this folder instead of <out_dir>/<name>")
    p.add_argument(
        "--evaluate",
        action="store_true",
        help="evaluate the final checkpoint with the analytic baselines into <run>/eval",
    )
    add_ray_options(p)
    return p


def config_from_args(args) -> RLlibTrainConfig:
    """The :class:`RLlibTrainConfig` of parsed options (flags override ``key=value`` overrides)."""
    overrides = list(getattr(args, "overrides", None) or [])
    for key in ("num_env_runners", "iterations", "seed"):
        v = getattr(args, key, None)
        if v is not None:
            overrides.append(f"{key}={v}")
    for key in ("name", "out_dir"):
        v = getattr(args, key, None)
        if v is not None:
            overrides.append(f"{key}={json.dumps(v)}")
    return load_rllib_config(getattr(args, "config", None), overrides)


def train_from_args(args, cfg: RLlibTrainConfig) -> Path:
    """:func:`train` with the Ray options of parsed ``args``; returns the run folder."""
    return train(
        cfg,
        address=getattr(args, "address", None),
        ray_tmp_dir=getattr(args, "ray_tmp_dir", None),
        num_cpus=getattr(args, "num_cpus", None),
        run_dir=getattr(args, "run_dir", None),
        quiet=not getattr(args, "verbose", False),
        progress=True,
    )


def resume_from_args(args, run_dir) -> Path:
    """:func:`resume` of ``run_dir`` with the Ray options of parsed ``args``; returns the run folder."""
    return resume(
        run_dir,
        address=getattr(args, "address", None),
        ray_tmp_dir=getattr(args, "ray_tmp_dir", None),
        num_cpus=getattr(args, "num_cpus", None),
        quiet=not getattr(args, "verbose", False),
        progress=True,
    )
