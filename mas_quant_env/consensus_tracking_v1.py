"""Consensus tracking under hysteresis-quantized input (PettingZoo, version 1: the learnable task).

## Description

The dynamics, graph, quantizer, disturbances, observation entries, starting state and infos of
``consensus_tracking_v0`` (read its docstring: index table, bounds, arguments), with the
defaults that make the task learnable by model-free agents:

| Option | v0 | v1 | Why (PPO, 5M decisions, 2 training seeds, RMS of y_i - y_r; ``mas-quant-env results --config ablation_v1``, docs: baselines, "Why these v1 defaults") |
|---|---|---|---|
| ``action_repeat`` | 1 | 5 | one decision per 0.01 s barely moves the output; 100 Hz exploration noise is filtered out by the plant and a small action bias becomes a large offset. RMS 0.128 with 1, 0.035 with 5 |
| ``input_weight`` | 0.01 | 0.001 | with 0.01 the reward's optimum tracks loosely: following y_r's 3 rad/s half costs as much input penalty as it saves in error. RMS 0.219 with 0.01, 0.035 with 0.001 |
| ``reward`` | "tracking" | "consensus" | a follower's y_i - y_r mostly depends on agents upstream that it neither sees nor controls; z_i1 / (d_i + h_i) depends on its own input and its in-neighbours' outputs. RMS 0.051 with "tracking", 0.035 with "consensus" |
| ``history``, ``history_signal`` | 0, "y" | 2, "z1" | the output observation cannot express a derivative; z_i1 at the two previous decisions gives its first and second differences over the decision period. Output observation: RMS 0.428 without, 0.064 with |

Time is in decisions: ``max_cycles`` defaults to horizon / (dt action_repeat) = 600 decisions =
30 s; ``state()`` bounds t by ``max_cycles * action_repeat * dt``. Evaluation tables compare
policies across versions by tracking error y_i - y_r and by the reward under the v0 weights
(``infos[agent]["tracking_error"]`` is y_i - y_r in both versions).

| Property | Value |
|---|---|
| Import | `from mas_quant_env import consensus_tracking_v1` |
| Actions | Continuous, Box(-1, 1, (1,), float32) scaled by u_max = 10, held for 5 plant periods |
| Observation shape | (9,): entries 0-6 of v0, then `z1_prev_1`, `z1_prev_2` |
| Reward | -(e_i^2 + 0.001 Q_i^2), e_i = z_i1 / (d_i + h_i), mean over the 5 periods |
| Decision period | 0.05 s (dt = 0.01 s, action_repeat = 5) |

**Task suite.** ``task="<name>"`` picks one of the six named, frozen Scenarios of
:mod:`mas_quant_env.tasks` (``paper``, the default Scenario, ``mixed``, ``large``, ``coarse``,
``uncertain``, ``cyclic``); each also has a Gymnasium id ``mas_quant_env/ConsensusTracking-<task>-v1``.
Per-task baselines: ``docs/leaderboard.md`` (``mas-quant-env leaderboard``).

Every keyword of v0 is accepted and overrides these defaults (``consensus_tracking_v1.parallel_env(
action_repeat=1)`` gives the v1 reward at the v0 rate). Gymnasium: ``gymnasium.make(
"mas_quant_env/ConsensusTracking-v1")`` (and ``make_vec`` with ``vectorization_mode=
"vector_entry_point"``); stable-baselines3: :func:`vec_env`.

## Version history

* v1 (0.3.0): action_repeat 5, input_weight 0.001, consensus reward, z_i1 history of 2; the
  task suite (0.4.0), frozen with v1: ``examples/scenarios/tasks/*.toml`` are its files and
  the tests check that the definitions still produce them. Changing, removing or adding a task
  makes a new version (v2).
* v0: see ``consensus_tracking_v0`` (kept unchanged).
"""

from __future__ import annotations

from .options import TASK_DEFAULTS
from .pettingzoo_env import TrackingParallelEnv, aec_env, version_metadata

#: the option defaults of v1 (every view: pass them to ConsensusVecEnv or gymnasium.make)
DEFAULTS = TASK_DEFAULTS["v1"]


class ConsensusTrackingParallelEnv(TrackingParallelEnv):
    """PettingZoo ParallelEnv of the v1 task (v0's env with the defaults :data:`DEFAULTS`)."""

    metadata = version_metadata("consensus_tracking_v1", 20)  # a decision per 0.05 s
    task_defaults = DEFAULTS


raw_env = ConsensusTrackingParallelEnv


def parallel_env(**kwargs) -> ConsensusTrackingParallelEnv:
    """The native ParallelEnv of v1 (keywords as in ``consensus_tracking_v0``)."""
    return ConsensusTrackingParallelEnv(**kwargs)


def env(**kwargs):
    """The AEC form of v1, each action checked at its own agent's ``step``."""
    return aec_env(ConsensusTrackingParallelEnv, kwargs)


def vec_env(batch_size: int = 1, **kwargs):
    """The stable-baselines3 VecEnv (:class:`~mas_quant_env.vec_env.ConsensusVecEnv`) of v1:
    ``batch_size`` copies, one slot per agent per copy, v1 defaults under ``kwargs``."""
    from .vec_env import ConsensusVecEnv  # needs stable-baselines3

    return ConsensusVecEnv(batch_size, **{**DEFAULTS, **kwargs})
