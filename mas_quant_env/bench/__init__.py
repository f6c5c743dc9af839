"""Benchmarks: ``python -m mas_quant_env.bench [--only SECTION ...] [--json out.json]``
(also ``mas-quant-env bench``); the sections and options are described in
:mod:`mas_quant_env.bench.cli`.

The package sits above the environments and imports them; nothing in :mod:`mas_quant_env`
imports it (``mas-quant-env bench`` joins the command line through the entry-point group
``mas_quant_env.commands``). Its modules, each importing only those before it:

- :mod:`~mas_quant_env.bench.machine`: the machine and the package versions a run records;
- :mod:`~mas_quant_env.bench.timing`: timing windows and the environments the sections time;
- :mod:`~mas_quant_env.bench.compare`: MPE2 and VMAS measured in the same run, and the ratios;
- :mod:`~mas_quant_env.bench.sections`: one function per section, ``bench_<name>(repeats)``;
- :mod:`~mas_quant_env.bench.cli`: the command line (``main``).
"""

from .cli import main
from .compare import SIMPLE_SPREAD_MODULES, bench_compare, ratios, simple_spread_module
from .machine import RECORDED_PACKAGES, machine_info, package_version
from .sections import (
    LIMIT_MODEL,
    SECTION_NEEDS,
    SECTIONS,
    bench_breakdown,
    bench_controller,
    bench_core,
    bench_limit,
    bench_memory,
    bench_parallel,
    bench_parts,
    bench_sb3,
    bench_scaling,
    bench_vec,
)
from .timing import BATCHES

__all__ = [
    "BATCHES",
    "LIMIT_MODEL",
    "RECORDED_PACKAGES",
    "SECTIONS",
    "SECTION_NEEDS",
    "SIMPLE_SPREAD_MODULES",
    "bench_breakdown",
    "bench_compare",
    "bench_controller",
    "bench_core",
    "bench_limit",
    "bench_memory",
    "bench_parallel",
    "bench_parts",
    "bench_sb3",
    "bench_scaling",
    "bench_vec",
    "machine_info",
    "main",
    "package_version",
    "ratios",
    "simple_spread_module",
]
