"""Register the environments with Gymnasium and, where it has a registry, PettingZoo.

Called on ``import mas_quant_env``; safe to call again (ids already present are left alone).
Entry points are strings, so nothing heavy is imported until an env is made.
"""

from __future__ import annotations

GYM_ID = "mas_quant_env/ConsensusTracking-v0"
PETTINGZOO_ID = "mas_quant_env/consensus_tracking-v0"
GYM_IDS = {"v0": GYM_ID, "v1": "mas_quant_env/ConsensusTracking-v1"}
PETTINGZOO_IDS = {"v0": PETTINGZOO_ID, "v1": "mas_quant_env/consensus_tracking-v1"}


def register_envs() -> None:
    """Register each version's Gymnasium id (``GYM_IDS``, with its vector entry point) and, where
    pettingzoo has a registry, its PettingZoo id (``PETTINGZOO_IDS``, parallel and aec)."""
    import gymnasium

    from .options import EnvOptions, TASK_DEFAULTS
    from .scenario import Scenario

    for version, gym_id in GYM_IDS.items():
        if gym_id in gymnasium.registry:
            continue
        defaults = TASK_DEFAULTS[version]
        # max_episode_steps: the default horizon in decisions, what tools read from the spec;
        # gymnasium.make applies it as a TimeLimit, so a longer max_cycles needs it raised too
        gymnasium.register(id=gym_id, entry_point="mas_quant_env.gym_env:ConsensusTrackingEnv",
                           vector_entry_point="mas_quant_env.gym_vector_env:ConsensusTrackingVectorEnv",
                           max_episode_steps=EnvOptions(**defaults).episode_steps(Scenario()),
                           kwargs=dict(defaults))
    try:  # pettingzoo >= 1.25 has make/register; older releases have no registry
        from pettingzoo import aec_registry, parallel_registry, register
    except ImportError:
        return
    for version, pz_id in PETTINGZOO_IDS.items():
        for kind, registry, entry in (("parallel", parallel_registry, "parallel_env"),
                                      ("aec", aec_registry, "env")):
            if pz_id not in registry:
                register(kind, pz_id, entry_point=f"mas_quant_env.consensus_tracking_{version}:{entry}")
