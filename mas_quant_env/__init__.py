"""mas_quant_env: cooperative tracking of heterogeneous second-order agents under quantized input.

Simulation core, PettingZoo / Gymnasium / SB3 environments and the K-filter adaptive
backstepping reference controller of Machines 2023, 11(5), 524.
"""

from .closed_loop import SimulationResult, simulate
from .controller import KFilterBackstepping
from .core import BatchedSystem, open_loop
from .disturbance import Disturbance
from .models import AgentModel
from .quantizer import (HysteresisQuantizer, IdentityQuantizer, LogarithmicQuantizer, QuantizerSpec,
                        UniformQuantizer)
from .reference import Reference
from .scenario import Scenario
from .topology import Graph
from .registration import GYM_ID, PETTINGZOO_ID, register_envs

register_envs()

__version__ = "0.1.0"

__all__ = ["AgentModel", "BatchedSystem", "KFilterBackstepping", "SimulationResult", "simulate",
           "Disturbance", "Graph", "HysteresisQuantizer", "IdentityQuantizer", "LogarithmicQuantizer",
           "QuantizerSpec", "UniformQuantizer", "Reference", "Scenario", "open_loop", "register_envs",
           "GYM_ID", "PETTINGZOO_ID", "__version__"]
