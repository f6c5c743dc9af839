"""Register the environments with Gymnasium and, where it has a registry, PettingZoo.

Called on ``import mas_quant_env``; safe to call again (ids already present are left alone).
Entry points are strings, so nothing heavy is imported until an env is made.
"""

from __future__ import annotations

GYM_ID = "mas_quant_env/ConsensusTracking-v0"
PETTINGZOO_ID = "mas_quant_env/consensus_tracking-v0"


def register_envs() -> None:
    """Register ``GYM_ID`` with gymnasium and ``PETTINGZOO_ID`` (parallel and aec) with pettingzoo."""
    import gymnasium

    if GYM_ID not in gymnasium.registry:
        gymnasium.register(id=GYM_ID, entry_point="mas_quant_env.gym_env:ConsensusTrackingEnv")
    try:  # pettingzoo >= 1.25 has make/register; older releases have no registry
        from pettingzoo import aec_registry, parallel_registry, register
    except ImportError:
        return
    for kind, registry, entry in (("parallel", parallel_registry, "parallel_env"),
                                  ("aec", aec_registry, "env")):
        if PETTINGZOO_ID not in registry:
            register(kind, PETTINGZOO_ID, entry_point=f"mas_quant_env.consensus_tracking_v0:{entry}")
