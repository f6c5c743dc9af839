"""What registration and the command line name: versions, their option defaults, the tasks,
Gymnasium ids, controller kinds.

Plain constants that import nothing, so that ``import mas_quant_env`` (which registers the ids)
and ``mas-quant-env --help`` load neither numba nor a kernel; :mod:`mas_quant_env.tasks` builds
the tasks themselves.
"""

from __future__ import annotations

#: the env version whose suite :mod:`mas_quant_env.tasks` defines
SUITE_VERSION = "v1"

#: task names, in the suite's order
TASK_NAMES = ("paper", "mixed", "large", "coarse", "uncertain", "cyclic")

#: the option defaults of each task version (frozen: a change is a new version)
TASK_DEFAULTS = {
    "v0": {},
    "v1": {"action_repeat": 5, "input_weight": 1e-3, "reward": "consensus", "history": 2, "history_signal": "z1"},
}


def task_gym_id(name: str) -> str:
    """The Gymnasium id of task ``name`` (``paper`` is also ``ConsensusTracking-v1``)."""
    return f"mas_quant_env/ConsensusTracking-{name}-{SUITE_VERSION}"


#: the K-filter constructors a scenario file's ``controller.kind`` and ``simulate`` offer
CONTROLLER_KINDS = ("paper", "practical", "practical_v1")
