"""Centralized single-agent Gymnasium view: one controller sets all N inputs at once.

``gymnasium.make("mas_quant_env/ConsensusTracking-v0", **kwargs)`` (registered on
``import mas_quant_env``) takes the keywords of
:func:`mas_quant_env.consensus_tracking_v0.parallel_env`.

* Observation: the N per-agent observations concatenated, shape (N * D,) float32 (agent i's
  entries at ``[i * D, (i + 1) * D)``, layout as in the ``consensus_tracking_v0`` index table).
* Action: Box(-1, 1, (N,), float32), entry i scaled to agent i's input u_i in
  [-u_max, u_max] (clipped); ``u_max=None``: the raw inputs, unbounded.
* Reward: the sum of the N agents' rewards.
* Episode end, seeding and infos as in the ParallelEnv; the info arrays are (N,).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .engine import TrackingBatch, parse_kwargs
from .render import EpisodeView


class ConsensusTrackingEnv(gym.Env):
    """Centralized Gymnasium env of the consensus-tracking task (see the module docstring)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(self, **kwargs):
        scenario, opts = parse_kwargs(kwargs)
        self.scenario = scenario
        self.graph = scenario.graph
        self.render_mode = opts["render_mode"]
        self._batch = TrackingBatch(scenario, 1, opts)
        n = self.n_agents = scenario.n_agents
        layout = self._batch.layout
        self.observation_names = tuple(f"agent_{i}/{name}" for i in range(n) for name in layout.names)
        self.observation_space = spaces.Box(np.tile(layout.low, n), np.tile(layout.high, n),
                                            dtype=np.float32)
        lim = 1.0 if opts["u_max"] is not None else np.inf
        self.action_space = spaces.Box(-lim, lim, (n,), dtype=np.float32)
        self._view = EpisodeView(self._batch, self.render_mode, self.metadata["render_fps"])

    @property
    def max_cycles(self) -> int:
        return self._batch.max_cycles

    def _info(self, diverged: bool) -> dict:
        b = self._batch
        return {"tracking_error": b.err[0].copy(), "consensus_error": b.z1[0].copy(),
                "quantized_input": b.system.q[0].copy(), "switches": b.system.switches[0].copy(),
                "diverged": bool(diverged)}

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
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.n_agents,):
            raise ValueError(f"action must have shape ({self.n_agents},), got {a.shape}")
        try:
            term, trunc = b.step(a.reshape(1, -1))
        except ValueError as e:
            if not hasattr(e, "bad_index"):
                raise
            i = e.bad_index[1]
            raise ValueError(f"action[{i}] (agent_{i}) is {a[i]}; actions must be finite") from None
        if self._view.record():
            self.render()
        reward = float(max(b.reward[0].sum(), -1e308))
        return (b.obs[0].reshape(-1).copy(), reward, bool(term[0]), bool(trunc[0]),
                self._info(term[0]))

    def measurements(self) -> dict:
        """Same as ``ConsensusTrackingParallelEnv.measurements()``: t, y (N,), q (N,), reference (N, 3)."""
        m = self._batch.measurements()
        return {"t": float(m["t"][0]), "y": m["y"][0], "q": m["q"][0], "reference": m["reference"][0]}

    def state(self) -> np.ndarray:
        return self._batch.state()[0]

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        return self._view.frame()

    def close(self):
        self._view.close()
