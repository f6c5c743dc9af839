"""The paper's K-filter adaptive backstepping controller (Section 3) as a reference policy.

Modules: :mod:`.layout` (array layouts, the kernels' argument groups), :mod:`.k_filter` (eq. 3
and the messages), :mod:`.backstepping` (eqs. 11-33, compiled per agent), :mod:`.kernels` (the
policy kernel), :mod:`.policy` (:class:`KFilterBackstepping`). The closed loop with the plant
is :mod:`mas_quant_env.closed_loop`, a layer above; nothing here imports it.
"""

from .policy import AgentMessage, ControllerDivergedError, KFilterBackstepping

__all__ = ["AgentMessage", "ControllerDivergedError", "KFilterBackstepping"]
