"""mas_quant_env: cooperative tracking of heterogeneous second-order agents under quantized input.

Simulation core, PettingZoo / Gymnasium / SB3 environments and the K-filter adaptive
backstepping reference controller of Machines 2023, 11(5), 524.
"""

from . import _numba_cache

_numba_cache.install()  # before any kernel is defined: cached kernels are keyed on every source file

from ._checks import ConfigTypeError
from .closed_loop import SimulationResult, SimulationResults, rollout_policy, simulate
from .controller import ControllerDivergedError, KFilterBackstepping
from .core import BatchedSystem, open_loop
from .disturbance import Disturbance
from .engine import NonFiniteActionError
from .models import AgentModel
from .options import EnvOptions
from .quantizer import HysteresisQuantizer, IdentityQuantizer, LogarithmicQuantizer, QuantizerSpec, UniformQuantizer
from .reference import Reference
from .registration import GYM_ID, GYM_IDS, PETTINGZOO_ID, PETTINGZOO_IDS, register_envs
from .scenario import Scenario
from .topology import Graph

register_envs()

__version__ = "0.5.0"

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
