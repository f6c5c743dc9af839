"""What a benchmark run records about its machine: CPU, threads, load and package versions."""

from __future__ import annotations

import importlib.metadata
import os
import platform

import numpy as np

#: distributions whose versions the output records (None: not installed)
RECORDED_PACKAGES = ("numpy", "numba", "gymnasium", "pettingzoo", "torch", "stable-baselines3", "mpe2", "vmas")


def package_version(dist: str):
    """Installed version of distribution ``dist``, or None; imports nothing."""
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def machine_info() -> dict:
    from numba import get_num_threads

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {
        "python": platform.python_version(),
        "cpu": cpu,
        "cpus": os.cpu_count(),
        "numba_threads": get_num_threads(),
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", "unset"),
        "numpy": np.__version__,
        "load_avg_at_start": os.getloadavg()[0],
        "packages": {d: package_version(d) for d in RECORDED_PACKAGES},
    }
