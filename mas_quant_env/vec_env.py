"""Stable-Baselines3 VecEnv over B copies x N agents with one shared policy (parameter sharing).

Slot ``k = b * N + i`` is agent i of copy b. All copies step in one batched call of the core
(:class:`~mas_quant_env.core.BatchedSystem`), not through a list of env objects. Requires
stable-baselines3 (``pip install mas_quant_env[train]``); ``import mas_quant_env`` does not
import this module.

SB3 semantics: when a copy's episode ends (truncation after ``max_cycles`` steps or
termination on divergence) all N of its slots report ``done``, carry
``infos[k]["terminal_observation"]`` and ``infos[k]["TimeLimit.truncated"]`` (True on a time
limit, False on divergence, where ``infos[k]["diverged"] = True``), and the copy is reset at
once; the returned observation is the first of the new episode. The info dicts of slots with
nothing to report are empty dicts that are handed out again at the next step while they stay
empty (16k fresh dicts per step would cost more than the physics at B = 4096): a dict that a
wrapper fills (``d[k] = v``, ``update``, ``setdefault``, ``|=``) records that it was filled
and is replaced by a fresh one at the next step, so only a dict mutated after the next
``step`` is seen by both steps. ``seed(s)`` seeds copy b with
``s + b`` at the next reset, so copy b reproduces ``parallel_env().reset(seed=s + b)`` step for
step; later auto-resets continue each copy's own Generator (like a Gymnasium env reset without
a seed).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from ._checks import integer
from .observation import FLOAT32_MAX
from .views import TrackingView, as_actions


class SlotInfo(dict):
    """The empty info dict of a slot with nothing to report, handed out again while it stays
    empty; putting something in it appends its slot to ``filled`` (the VecEnv's list of dicts
    to replace at the next step), so that no step has to look at 16k dicts to find them."""

    __slots__ = ("_filled", "_slot")

    def __init__(self, filled: list, slot: int):
        super().__init__()
        self._filled, self._slot = filled, slot

    def __setitem__(self, key, value):
        self._filled.append(self._slot)
        super().__setitem__(key, value)

    def update(self, *args, **kwargs):
        self._filled.append(self._slot)
        super().update(*args, **kwargs)

    def setdefault(self, key, default=None):
        self._filled.append(self._slot)
        return super().setdefault(key, default)

    def __ior__(self, other):
        self._filled.append(self._slot)
        return super().__ior__(other)


class ConsensusVecEnv(TrackingView, VecEnv):
    """B copies of the consensus-tracking task, one SB3 slot per agent per copy.

    Parameters
    ----------
    batch_size : int
        B, the number of environment copies (>= 1); ``num_envs = B * N``.
    **kwargs
        The keywords of :func:`mas_quant_env.consensus_tracking_v0.parallel_env` (scenario
        fields, ``max_cycles``, ``u_max``, ``observation``, ``history``, reward weights).
        ``render_mode`` must be None (render a ParallelEnv instead).

    Attributes
    ----------
    scenario, graph, batch_size, n_agents, max_cycles
    """

    #: how a model-based policy hands it actions (:mod:`mas_quant_env.policy_io`)
    ACTION_FORMAT = "slots"

    def __init__(self, batch_size: int = 1, **kwargs):
        if kwargs.get("render_mode") is not None:
            raise ValueError(
                "ConsensusVecEnv does not render: render_mode must be None "
                "(use consensus_tracking_v0.parallel_env(render_mode=...))"
            )
        self._build(kwargs, batch_size)  # batch_size is checked by the core
        self.batch_size = self._batch.batch_size
        layout = self._batch.layout
        self.observation_names = layout.names
        super().__init__(
            self.batch_size * self.n_agents,
            spaces.Box(layout.low, layout.high, dtype=np.float32),
            self._agent_action_space(),
        )
        self._actions = None
        self._needs_reset = True
        self._filled = []  # slots whose SlotInfo was filled since the last step
        self._empty_infos = [SlotInfo(self._filled, k) for k in range(self.num_envs)]

    def _action_name(self, copy: int, agent: int) -> str:
        return f"slot {copy * self.n_agents + agent} (copy {copy}, agent_{agent})"

    # ------------------------------------------------------------------ VecEnv API
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed copy b with ``seed + b`` at the next reset; returns the seed of every slot."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))  # noqa: NPY002  # as SB3's VecEnv.seed(None)
        seed = integer(seed, "seed", 0)  # copy b gets seed + b (numpy seeds are integers >= 0)
        self._copy_seeds = [seed + b for b in range(self.batch_size)]
        self._seeds = list(np.repeat(self._copy_seeds, self.n_agents).tolist())
        return self._seeds

    def reset(self) -> np.ndarray:
        """Reset every copy (seeded copies get fresh Generators); returns obs (B * N, D)."""
        seeds = getattr(self, "_copy_seeds", None)
        if seeds is not None:
            self._batch.rngs = [np.random.default_rng(s) for s in seeds]
            self._copy_seeds = None
        self._batch.reset()
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._needs_reset = False
        return self._batch.obs.reshape(self.num_envs, -1).copy()

    def restart(self, copies) -> np.ndarray:
        """Start new episodes in ``copies`` now, each with its own Generator (as an auto-reset
        does); returns their first observations (len(copies) * N, D). For wrappers that end
        episodes themselves (``mas_quant_baselines.residual``)."""
        rows = np.atleast_1d(np.asarray(copies, dtype=np.int64))
        if rows.size and not (0 <= rows.min() and rows.max() < self.batch_size):
            raise IndexError(f"copies must be in [0, {self.batch_size - 1}], got {rows.tolist()}")
        self._batch.reset(rows)
        return self._batch.obs[rows].reshape(rows.size * self.n_agents, -1).copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        actions = self._actions
        if actions is None:
            raise RuntimeError("call step_async(actions) before step_wait()")
        if np.size(actions) != self.num_envs:
            raise ValueError(
                f"actions must have shape ({self.num_envs}, 1) or ({self.num_envs},), got {np.shape(actions)}"
            )
        b = self._batch
        term, trunc = self._advance(as_actions(actions, (self.batch_size, self.n_agents)))
        n, nd = self.n_agents, self.num_envs
        # float32 like SB3's DummyVecEnv; costs beyond the float32 range are clamped to it
        rewards = np.maximum(b.reward.reshape(nd), -FLOAT32_MAX).astype(np.float32)
        done_copies = np.flatnonzero(term | trunc)
        dones = np.repeat(term | trunc, n)
        if self._filled:  # someone filled a returned dict: hand out fresh ones there
            for k in set(self._filled):
                self._empty_infos[k] = SlotInfo(self._filled, k)
            self._filled.clear()
        infos: list[dict] = list(self._empty_infos)  # SlotInfo, or a plain dict at a copy's episode end
        if done_copies.size:  # once per episode per copy
            terminal = b.obs[done_copies].copy()
            for c, bc in enumerate(done_copies):
                for i in range(n):
                    infos[bc * n + i] = {
                        "terminal_observation": terminal[c, i],
                        "TimeLimit.truncated": bool(trunc[bc]),
                        "diverged": bool(term[bc]),
                    }
            b.reset(done_copies)
        return b.obs.reshape(nd, -1).copy(), rewards, dones, infos

    def close(self) -> None:
        pass

    # ------------------------------------------------------------------ attributes / methods
    def _indices(self, indices: VecEnvIndices) -> list:
        idx = list(self._get_indices(indices))
        for k in idx:
            if not 0 <= k < self.num_envs:
                raise IndexError(f"env index {k} outside [0, {self.num_envs - 1}]")
        return idx

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list:
        """Attribute of the (single, shared) batched env, once per requested slot."""
        value = getattr(self, attr_name)
        return [value] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value, indices: VecEnvIndices = None) -> None:
        """Set an attribute shared by all slots; partial ``indices`` are refused."""
        idx = self._indices(indices)
        if sorted(idx) != list(range(self.num_envs)):
            raise ValueError(
                "ConsensusVecEnv attributes are shared by all slots; set_attr needs indices=None (all slots)"
            )
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list:
        """Call a method of the batched env once; its result is returned for each requested slot."""
        idx = self._indices(indices)
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result] * len(idx)

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list:
        return [False] * len(self._indices(indices))

    def get_images(self):
        raise NotImplementedError("ConsensusVecEnv does not render; use a ParallelEnv with render_mode")

    # ------------------------------------------------------------------ task data
    def measurements(self) -> dict:
        """What each agent measures and broadcasts, float64 copies with a leading copy axis.

        Returns
        -------
        dict
            ``t``: (B,) times; ``y``: (B, N) outputs; ``q``: (B, N) quantized inputs applied
            over the last period; ``reference``: (B, N, 3) = [y_r, y_r', y_r''] for pinned
            agents (h_i > 0), zeros for unpinned ones.
        """
        return self._batch.measurements()

    def step_metrics(self) -> dict:
        """(B, N) float64 arrays of the last step: tracking_error, consensus_error (z_i1),
        quantized_input, and the switch counts since reset (per-slot infos stay light)."""
        b = self._batch
        return {
            "tracking_error": b.err.copy(),
            "consensus_error": b.z1.copy(),
            "quantized_input": b.system.q.copy(),
            "switches": b.system.switches.copy(),
        }

    def record_periods(self, on: bool = True) -> None:
        """Record every plant period of a decision for :meth:`period_metrics` (evaluations of
        policies with ``action_repeat`` > 1 measure at the plant period; off by default)."""
        self._batch.record_periods(on)

    def period_metrics(self) -> dict:
        """(B, action_repeat, N) float64 ``y`` (outputs) and ``q`` (quantized inputs) after each
        plant period of the last step (NaN after a diverging period); see :meth:`record_periods`."""
        return self._batch.period_metrics()

    def state(self) -> np.ndarray:
        """(B, 3N + 4) global states, as ``ParallelEnv.state()`` per copy."""
        return self._batch.state()
