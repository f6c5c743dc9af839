"""The Ray cluster of an RLlib run: the CPU check that keeps Ray from hanging, and start-up.

Asking for more EnvRunner CPUs than the cluster has free makes Ray wait forever for actors
it cannot place, with no error: :func:`check_env_runner_cpus` refuses such a config before
anything starts. :func:`init_ray` joins ``address`` (or ``$RAY_ADDRESS``) or starts a local
instance.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path

from ..errors import ConfigError, require


def check_env_runner_cpus(
    num_env_runners: int,
    num_cpus_per_env_runner: float,
    available_cpus: float,
    num_cpus_for_main_process: float = 1.0,
    cluster: bool = False,
) -> float:
    """Refuse a config whose EnvRunners cannot all be placed (Ray would hang without an error).

    The EnvRunner actors ask Ray for ``num_env_runners * num_cpus_per_env_runner`` CPUs; the
    driver (the algorithm and its local learner) needs ``num_cpus_for_main_process`` more.
    With the default one CPU per runner and per driver this is the rule
    ``num_env_runners < available CPUs``.

    Parameters
    ----------
    num_env_runners : int
        Requested remote EnvRunners (>= 0).
    num_cpus_per_env_runner : float
        CPUs per EnvRunner (> 0).
    available_cpus : float
        Free CPUs of the Ray cluster (``ray.available_resources()["CPU"]``).
    num_cpus_for_main_process : float
        CPUs counted for the driver.
    cluster : bool
        True when connected to an existing cluster (changes only the advice in the error).

    Returns
    -------
    float
        The CPUs the run needs.

    Raises
    ------
    ConfigError
        If the run needs more CPUs than are available, naming the largest
        ``num_env_runners`` that fits.
    """
    if num_env_runners == 0:
        return num_cpus_for_main_process
    need = num_env_runners * num_cpus_per_env_runner + num_cpus_for_main_process
    if need > available_cpus + 1e-9:
        fit = max(0, math.floor((available_cpus - num_cpus_for_main_process) / num_cpus_per_env_runner + 1e-9))
        raise ConfigError(
            f"num_env_runners={num_env_runners} needs {num_env_runners} x {num_cpus_per_env_runner:g} "
            f"CPU (num_cpus_per_env_runner) + {num_cpus_for_main_process:g} CPU for the driver = "
            f"{need:g} CPUs, but the Ray cluster has {available_cpus:g} CPUs available; Ray would "
            f"wait for the missing CPUs forever without an error. Use num_env_runners in "
            f"[0, {fit}] (with one CPU per runner: num_env_runners < available CPUs), lower "
            f"num_cpus_per_env_runner (e.g. 0.5), or "
            + (
                "add nodes to the cluster (ray start --address=<head>:6379 on each)."
                if cluster
                else "start the local Ray with more logical CPUs (--num-cpus), which oversubscribes the cores."
            )
        )
    return need


def init_ray(address, ray_tmp_dir, num_cpus, quiet):
    """Connect to ``address`` (or ``RAY_ADDRESS``) or start a local instance; True if we started it."""
    ray = require("ray", "rllib", "RLlib training")
    if ray.is_initialized():
        return False
    address = address or os.environ.get("RAY_ADDRESS") or None
    kw = {
        "include_dashboard": False,
        "logging_level": logging.WARNING if quiet else logging.INFO,
        "log_to_driver": not quiet,
    }
    if address:
        if num_cpus is not None:
            raise ConfigError(
                "--num-cpus only applies to a local Ray instance; the CPUs of an "
                "existing cluster are set by `ray start --num-cpus` on its nodes"
            )
        if ray_tmp_dir is not None:
            raise ConfigError(
                "--ray-tmp-dir only applies to a local Ray instance; a cluster's "
                "temp folder is set by `ray start --temp-dir` on its nodes"
            )
        kw.pop("include_dashboard")
        ray.init(address=address, **kw)
    else:
        if ray_tmp_dir is not None:
            Path(ray_tmp_dir).mkdir(parents=True, exist_ok=True)
            kw["_temp_dir"] = str(Path(ray_tmp_dir).resolve())
        ray.init(num_cpus=num_cpus, **kw)
    return True
