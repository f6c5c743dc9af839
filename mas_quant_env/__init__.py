"""mas_quant_env: cooperative tracking of heterogeneous second-order agents under quantized input.

Simulation core, PettingZoo / Gymnasium / SB3 environments and the K-filter adaptive
backstepping reference controller of Machines 2023, 11(5), 524.
"""

from __future__ import annotations

import importlib

from .registration import GYM_ID, GYM_IDS, PETTINGZOO_ID, PETTINGZOO_IDS, register_envs

register_envs()

__version__ = "0.5.0"

#: where each public name is defined, imported on first use (PEP 562): ``import mas_quant_env``
#: and the command line's ``--help`` compile and load no kernel
_EXPORTS = {
    "ConfigTypeError": "._checks",
    "SimulationResult": ".closed_loop",
    "SimulationResults": ".closed_loop",
    "rollout_policy": ".closed_loop",
    "simulate": ".closed_loop",
    "ControllerDivergedError": ".controller",
    "KFilterBackstepping": ".controller",
    "BatchedSystem": ".core",
    "open_loop": ".core",
    "Disturbance": ".disturbance",
    "NonFiniteActionError": ".engine",
    "AgentModel": ".models",
    "EnvOptions": ".options",
    "HysteresisQuantizer": ".quantizer",
    "IdentityQuantizer": ".quantizer",
    "LogarithmicQuantizer": ".quantizer",
    "QuantizerSpec": ".quantizer",
    "UniformQuantizer": ".quantizer",
    "Reference": ".reference",
    "Scenario": ".scenario",
    "Graph": ".topology",
}


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    elif name.startswith("_"):  # no private module or dunder (``__main__`` runs the command line)
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    else:
        try:  # a submodule not imported yet, such as mas_quant_env.consensus_tracking_v1
            value = importlib.import_module(f".{name}", __name__)
        except ImportError as e:  # no such module, or one whose extra is missing: hasattr() is False
            raise AttributeError(f"module {__name__!r} has no attribute {name!r} ({e})") from e
    globals()[name] = value
    return value


def __dir__():
    return sorted({*globals(), *_EXPORTS})


__all__ = [
    "AgentModel",
    "BatchedSystem",
    "ConfigTypeError",
    "ControllerDivergedError",
    "Disturbance",
    "EnvOptions",
    "GYM_ID",
    "GYM_IDS",
    "Graph",
    "HysteresisQuantizer",
    "IdentityQuantizer",
    "KFilterBackstepping",
    "LogarithmicQuantizer",
    "NonFiniteActionError",
    "PETTINGZOO_ID",
    "PETTINGZOO_IDS",
    "QuantizerSpec",
    "Reference",
    "Scenario",
    "SimulationResult",
    "SimulationResults",
    "UniformQuantizer",
    "__version__",
    "open_loop",
    "register_envs",
    "rollout_policy",
    "simulate",
]
