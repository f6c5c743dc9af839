"""Gymnasium ``VectorEnv`` over the compiled batch: B copies of the centralized view, one call.

``gymnasium.make_vec("mas_quant_env/ConsensusTracking-v0", num_envs=B,
vectorization_mode="vector_entry_point", **kwargs)`` builds it (registered on
``import mas_quant_env``); it takes the keywords of
:func:`mas_quant_env.consensus_tracking_v0.parallel_env`.

Copy b is exactly ``gymnasium.make("mas_quant_env/ConsensusTracking-v0", **kwargs)`` seeded
``seed + b``, the way ``make_vec(..., vectorization_mode="sync")`` builds it, but all copies
step in one compiled call (:class:`~mas_quant_env.engine.TrackingBatch`):

* ``single_observation_space`` (N * D,) float32 and ``single_action_space`` Box(-1, 1, (N,))
  as in :class:`~mas_quant_env.gym_env.ConsensusTrackingEnv`; observations (B, N * D),
  actions (B, N), rewards (B,) (the sum over agents), terminations and truncations (B,).
* Autoreset: ``metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP``, Gymnasium's default: the
  step that ends copy b's episode returns its last observation; the next ``step`` resets copy
  b instead of stepping it (its action is ignored) and returns the first observation of the
  new episode, reward 0 and no termination or truncation.
* Infos: a dict of (B, N) float arrays ``tracking_error``, ``consensus_error``,
  ``quantized_input``, int ``switches`` and (B,) bool ``diverged``, each with its ``_name``
  mask (all True), as Gymnasium's vector envs write them.
* Seeding: ``reset(seed=s)`` seeds copy b with ``s + b`` (a list gives one seed per copy);
  later autoresets continue each copy's own Generator.

For the per-agent layout of stable-baselines3 (one slot per agent per copy) use
:class:`~mas_quant_env.vec_env.ConsensusVecEnv`; it steps the same engine.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from ._checks import integer
from .options import check_max_cycles
from .views import TrackingView, as_actions

try:  # gymnasium >= 1.1 names its autoreset modes; 1.0 has only this one
    from gymnasium.vector import AutoresetMode

    _NEXT_STEP = AutoresetMode.NEXT_STEP
except ImportError:  # pragma: no cover - gymnasium 1.0
    _NEXT_STEP = "NextStep"

INFO_ARRAYS = ("tracking_error", "consensus_error", "quantized_input", "switches", "diverged")


class ConsensusTrackingVectorEnv(TrackingView, VectorEnv):
    """B copies of the centralized consensus-tracking task (see the module docstring).

    Parameters
    ----------
    num_envs : int
        B >= 1.
    max_episode_steps : int or None
        A ``max_episode_steps`` given to ``make_vec`` (the ids register none): episodes are
        truncated after min(max_cycles, max_episode_steps) steps, as in the ``"sync"``
        vectorization of the same id, where ``make`` applies it as a ``TimeLimit``.
    **kwargs
        The keywords of :func:`mas_quant_env.consensus_tracking_v0.parallel_env`;
        ``render_mode`` must be None (render a single env instead).
    """

    #: how a model-based policy hands it actions (:mod:`mas_quant_env.policy_io`)
    ACTION_FORMAT = "batch"

    metadata = {"autoreset_mode": _NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None, **kwargs):
        if kwargs.get("render_mode") is not None:
            raise ValueError("ConsensusTrackingVectorEnv does not render: render_mode must be None")
        num_envs = integer(num_envs, "num_envs", 1)
        self._build(kwargs, num_envs)
        if max_episode_steps is not None:
            limit = check_max_cycles(max_episode_steps)  # the same rule, under make's name
            self.max_cycles = min(self.max_cycles, limit)
        self.num_envs = b = int(num_envs)
        n, layout = self.n_agents, self._batch.layout
        self.single_observation_space = spaces.Box(np.tile(layout.low, n), np.tile(layout.high, n), dtype=np.float32)
        self.single_action_space = self._agent_action_space(n)
        self.observation_space = batch_space(self.single_observation_space, b)
        self.action_space = batch_space(self.single_action_space, b)
        self.observation_names = tuple(f"agent_{i}/{name}" for i in range(n) for name in layout.names)
        self._autoreset = np.zeros(b, dtype=bool)
        self._needs_reset = True
        self._masks = {f"_{k}": np.ones(b, dtype=bool) for k in INFO_ARRAYS}

    def _action_name(self, copy: int, agent: int) -> str:
        return f"actions[{copy}, {agent}] (copy {copy}, agent_{agent})"

    def _infos(self) -> dict:
        b = self._batch
        info = {
            "tracking_error": b.err.copy(),
            "consensus_error": b.z1.copy(),
            "quantized_input": b.system.q.copy(),
            "switches": b.system.switches.copy(),
            "diverged": b.diverged.copy(),
        }
        info.update({k: v.copy() for k, v in self._masks.items()})
        return info

    def _observations(self) -> np.ndarray:
        return self._batch.obs.reshape(self.num_envs, -1).copy()

    def reset(self, *, seed=None, options=None):
        """Reset every copy; ``seed``: int s (copy b gets s + b), a list of B ints/None, or None."""
        if seed is None or isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=None if seed is None else int(seed))
            seeds = [None] * self.num_envs if seed is None else [int(seed) + k for k in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"seed must be None, an int or a list of num_envs = {self.num_envs} "
                    f"seeds, got a list of {len(seeds)}"
                )
        for k, s in enumerate(seeds):
            if s is not None:
                self._batch.rngs[k] = np.random.default_rng(s)
        self._batch.reset()
        self._autoreset[:] = False
        self._needs_reset = False
        return self._observations(), self._infos()

    def step(self, actions):
        """Step every copy (copies whose episode ended at the last step are reset instead)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        b, n = self.num_envs, self.n_agents
        a = as_actions(actions, (b, n), "actions")
        restart = np.flatnonzero(self._autoreset)
        if restart.size:  # their actions are ignored: step them with zeros, then reset them
            a = a.copy()
            a[restart] = 0.0
        term, trunc = self._advance(a)
        rewards = np.maximum(self._batch.reward.sum(axis=1), -1e308)
        if restart.size:
            self._batch.reset(restart)
            term[restart] = trunc[restart] = False
            rewards[restart] = 0.0
        self._autoreset = term | trunc
        return self._observations(), rewards, term, trunc, self._infos()

    def measurements(self) -> dict:
        """``ConsensusVecEnv.measurements()``: t (B,), y (B, N), q (B, N), reference (B, N, 3)."""
        return self._batch.measurements()

    def state(self) -> np.ndarray:
        """(B, 3N + 4) global states, as the ParallelEnv's ``state()`` per copy."""
        return self._batch.state()

    def close_extras(self, **kwargs):
        pass
