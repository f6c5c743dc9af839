"""The closed loop: plant (eq. 1), quantizer (eq. 2) and the K-filter backstepping controller.

A layer above :mod:`mas_quant_env.core` and :mod:`mas_quant_env.controller`; neither imports it.

Modules: :mod:`.kernel` (the compiled loop, its argument groups and inlined steps),
:mod:`.result` (:class:`SimulationResult`, :class:`SimulationResults`), :mod:`.plotting`,
:mod:`.driver` (:func:`simulate`), :mod:`.rollout` (:func:`rollout_policy`, the controller as
a sampled policy on the environments' plant), :mod:`.sweep` (Theorem 1 on random scenarios).
"""

from .driver import simulate
from .result import DEFAULT_WINDOWS, SimulationResult, SimulationResults
from .rollout import rollout_policy
from .sweep import random_scenario, theorem1_sweep

__all__ = [
    "DEFAULT_WINDOWS",
    "SimulationResult",
    "SimulationResults",
    "random_scenario",
    "rollout_policy",
    "simulate",
    "theorem1_sweep",
]
