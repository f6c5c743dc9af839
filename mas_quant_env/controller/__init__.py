"""The paper's K-filter adaptive backstepping controller (Section 3) as a reference policy.

Modules: :mod:`.layout` (array layouts), :mod:`.k_filter` (eq. 3 and the messages),
:mod:`.backstepping` (eqs. 11-33, compiled per agent), :mod:`.kernels` (closed loop and policy
kernels), :mod:`.policy` (:class:`KFilterBackstepping`).
"""

from .policy import AgentMessage, KFilterBackstepping

__all__ = ["AgentMessage", "KFilterBackstepping"]
