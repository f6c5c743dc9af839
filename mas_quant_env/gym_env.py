"""Centralized single-agent Gymnasium view: one controller sets all N inputs at once.

## Description

The task of :mod:`mas_quant_env.consensus_tracking_v0` (N heterogeneous second-order agents of
eq. 1 tracking y_r through the hysteresis quantizer of eq. 2 on a directed graph), seen by one
controller that observes every agent and sets every input: the view for single-agent
algorithms and for centralized baselines. Same engine, so copy for copy the same numbers as
the ParallelEnv.

| Property | Value |
|---|---|
| Ids | `mas_quant_env/ConsensusTracking-v0`, `mas_quant_env/ConsensusTracking-v1` (v1 defaults of `consensus_tracking_v1`) |
| Make | `gymnasium.make(id, **kwargs)`; batched: `gymnasium.make_vec(id, num_envs=B, vectorization_mode="vector_entry_point")` (:mod:`mas_quant_env.gym_vector_env`) |
| Action space | Box(-1, 1, (N,), float32), entry i scaled to agent i's input u_i in [-u_max, u_max] (clipped); `u_max=None`: Box(-inf, inf), the raw inputs |
| Observation space | Box((N * D,), float32): the N per-agent observations concatenated, agent i's entries at `[i * D, (i + 1) * D)` (layout and bounds: the index table of `consensus_tracking_v0`; `observation_names` lists `agent_i/<entry>`) |
| Episode length | `max_cycles` decisions (default: the 30 s horizon, 3000 for v0, 600 for v1; read it as `env.unwrapped.max_cycles`); the env truncates itself, so the ids register no `max_episode_steps` (None in every spec, also after `gymnasium.make(env.spec)`) and `gymnasium.make(id, max_cycles=K)` ends episodes after K decisions; a `max_episode_steps=` given to `make` adds an outer TimeLimit, which can only end episodes earlier |

## Rewards

The sum over agents of the per-agent rewards of `consensus_tracking_v0` (e_i = y_i - y_r, or
z_i1 / (d_i + h_i) with ``reward="consensus"``, as in v1), at least -1e308.

## Starting state

As in `consensus_tracking_v0`; ``reset(seed=s)`` re-seeds ``np_random``, which drives every
random draw (parameter spreads, initial outputs, disturbance phases).

## Episode end

``truncated`` after ``max_cycles`` decisions; ``terminated`` when a state leaves
``state_bound`` or becomes non-finite, with ``info["diverged"] = True``; observations and
rewards stay finite.

## Infos

``tracking_error`` (y_i - y_r), ``consensus_error`` (z_i1), ``quantized_input`` (Q_i),
``switches`` as (N,) arrays, ``diverged`` (bool).

## Arguments

The keywords of ``consensus_tracking_v0.parallel_env``: ``scenario`` and any Scenario field,
and the :class:`~mas_quant_env.options.EnvOptions` fields (``max_cycles``, ``render_mode``,
``render_every``, ``u_max``, ``observation``, ``history``, ``history_signal``, ``tracking_weight``,
``input_weight``, ``reward``, ``action_repeat``). Actions must be real numbers of shape (N,):
NaN or inf raise ``NonFiniteActionError`` naming the agent, other types TypeError; a refused
action changes nothing.

## Version history

* v1: the v1 defaults (action_repeat 5, input weight 0.001, consensus reward, z_i1 history).
* v0: initial release (kept unchanged).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .render import EpisodeView
from .views import TrackingView, as_actions


class ConsensusTrackingEnv(TrackingView, gym.Env):
    """Centralized Gymnasium env of the consensus-tracking task (see the module docstring)."""

    #: how a model-based policy hands it actions (:mod:`mas_quant_env.policy_io`)
    ACTION_FORMAT = "joint"

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    def __init__(self, **kwargs):
        self._build(kwargs)
        n = self.n_agents
        layout = self._batch.layout
        self.observation_names = tuple(f"agent_{i}/{name}" for i in range(n) for name in layout.names)
        self.observation_space = spaces.Box(np.tile(layout.low, n), np.tile(layout.high, n), dtype=np.float32)
        self.action_space = self._agent_action_space(n)
        self._view = EpisodeView(self._batch, self.render_mode, every=self.options.render_every)
        self.metadata = {**type(self).metadata, "render_fps": self._view.fps}  # frames in simulated time

    def _action_name(self, copy: int, agent: int) -> str:
        return f"action[{agent}] (agent_{agent})"

    def _info(self, diverged: bool) -> dict:
        b = self._batch
        return {
            "tracking_error": b.err[0].copy(),
            "consensus_error": b.z1[0].copy(),
            "quantized_input": b.system.q[0].copy(),
            "switches": b.system.switches[0].copy(),
            "diverged": bool(diverged),
        }

    def reset(self, *, seed=None, options=None):
        """Start an episode; ``seed`` re-seeds ``np_random``, which drives all random draws."""
        super().reset(seed=seed)
        b = self._batch
        b.rngs[0] = self.np_random
        b.reset()
        self._view.start()
        return b.obs[0].reshape(-1).copy(), self._info(False)

    def step(self, action):
        b = self._batch
        n = self.n_agents
        if np.shape(action) != (n,):
            raise ValueError(f"action must have shape ({n},), got {np.shape(action)}")
        term, trunc = self._advance(as_actions(action, (1, n), "action"))
        if self._view.record():
            self.render()
        reward = float(max(b.reward[0].sum(), -1e308))
        return (b.obs[0].reshape(-1).copy(), reward, bool(term[0]), bool(trunc[0]), self._info(term[0]))

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        return self._view.frame()

    def close(self):
        self._view.close()
