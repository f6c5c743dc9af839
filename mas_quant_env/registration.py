"""Register the environments with Gymnasium and, where it has a registry, PettingZoo.

Called on ``import mas_quant_env``; safe to call again (ids already present are left alone).
Entry points are strings, so nothing heavy is imported until an env is made.
"""

from __future__ import annotations

from .catalog import SUITE_VERSION, TASK_DEFAULTS, TASK_NAMES, task_gym_id

GYM_ID = "mas_quant_env/ConsensusTracking-v0"
PETTINGZOO_ID = "mas_quant_env/consensus_tracking-v0"
GYM_IDS = {"v0": GYM_ID, "v1": "mas_quant_env/ConsensusTracking-v1"}
PETTINGZOO_IDS = {"v0": PETTINGZOO_ID, "v1": "mas_quant_env/consensus_tracking-v1"}


def task_gym_ids() -> dict:
    """Gymnasium id of every task of the v1 suite (``mas_quant_env/ConsensusTracking-<task>-v1``,
    in the style of ALE's ``Pong-ram-v5``), by task name."""
    return {name: task_gym_id(name) for name in TASK_NAMES}


def register_envs() -> None:
    """Register each version's Gymnasium id (``GYM_IDS``, with its vector entry point), one id per
    task of the v1 suite (:func:`task_gym_ids`) and, where pettingzoo has a registry, each
    version's PettingZoo id (``PETTINGZOO_IDS``, parallel and aec)."""
    import gymnasium

    ids = [(gym_id, TASK_DEFAULTS[version], None) for version, gym_id in GYM_IDS.items()]
    ids += [(gym_id, TASK_DEFAULTS[SUITE_VERSION], name) for name, gym_id in task_gym_ids().items()]
    for gym_id, defaults, task in ids:
        if gym_id in gymnasium.registry:
            continue
        # no max_episode_steps: the env ends its episodes itself after max_cycles decisions, so
        # gymnasium.make(id, max_cycles=K) means K (a registered TimeLimit would cut it at the
        # default, and so would any spec that carried one into gymnasium.make(env.spec))
        gymnasium.register(
            id=gym_id,
            entry_point="mas_quant_env.gym_env:ConsensusTrackingEnv",
            vector_entry_point="mas_quant_env.gym_vector_env:ConsensusTrackingVectorEnv",
            max_episode_steps=None,
            kwargs=dict(defaults) if task is None else dict(defaults, task=task),
        )
    try:  # pettingzoo >= 1.25 has make/register; older releases have no registry
        from pettingzoo import aec_registry, parallel_registry, register
    except ImportError:
        return
    for version, pz_id in PETTINGZOO_IDS.items():
        for kind, registry, entry in (("parallel", parallel_registry, "parallel_env"), ("aec", aec_registry, "env")):
            if pz_id not in registry:
                register(kind, pz_id, entry_point=f"mas_quant_env.consensus_tracking_{version}:{entry}")
