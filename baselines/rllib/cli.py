"""The RLlib run that parsed command-line options describe.

:func:`config_from_args` turns the options of ``python -m mas_quant_baselines.rllib`` and
``mas-quant-env train --backend rllib`` (the parsers are built in :mod:`mas_quant_baselines.cli`,
without importing this package) into an :class:`RLlibTrainConfig` (flags override ``key=value``
overrides); :func:`train_from_args` and :func:`resume_from_args` run :func:`train` and
:func:`resume` with them.
"""

from __future__ import annotations

import json
from pathlib import Path

from .config import RLlibTrainConfig, load_rllib_config
from .train import resume, train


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
