"""A batched TorchRL environment over the compiled core: B copies of a v1 task, one group.

:class:`ConsensusTorchRLEnv` is an ``EnvBase`` with ``batch_size = [B]`` (as TorchRL's
``VmasEnv``), so BenchMARL collects from it without ``SerialEnv``: each ``step`` is one call
of the compiled kernel for every copy and agent.

Keys (N agents, D observation entries, S = 3N + 4 state entries):

=============================  ===============  ==========================================
key                            shape            what
=============================  ===============  ==========================================
``("agents", "observation")``  (B, N, D) f32    each agent's observation (``observation_names``)
``"state"``                    (B, S) f32       ``state()`` of the ParallelEnv, per copy
``("agents", "action")``       (B, N, 1) f32    normalized action in [-1, 1] (x ``u_max``)
``("agents", "reward")``       (B, N, 1) f32    each agent's reward
``"done"``, ``"terminated"``,  (B, 1) bool      all agents of a copy end together:
``"truncated"``                                 terminated on divergence, truncated at ``max_cycles``
=============================  ===============  ==========================================

Copy b is ``consensus_tracking_v1.parallel_env(**kwargs)`` reset with seed ``s + b`` after
``set_seed(s)``, step for step; a partial reset (``"_reset"``) restarts only the copies it
marks, each continuing its own random Generator. A reward below float32's range (an episode
that left the state bound) is clipped to it, so no infinity reaches a learner.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from mas_quant_env.consensus_tracking_v1 import DEFAULTS
from mas_quant_env.observation import FLOAT32_MAX
from mas_quant_env.views import TrackingView

#: the one group of agents (BenchMARL's ``ALL_IN_ONE_GROUP``)
GROUP = "agents"


class _Batch(TrackingView):
    task_defaults = DEFAULTS

    def __init__(self, kwargs: dict, batch_size: int):
        self._build(kwargs, batch_size)


class ConsensusTorchRLEnv(EnvBase):
    """B copies of ``consensus_tracking_v1.parallel_env(**kwargs)`` as one TorchRL env.

    Parameters
    ----------
    num_envs : int
        B >= 1 copies.
    seed : int, optional
        Copy b is seeded ``seed + b`` (as :meth:`set_seed`).
    device : str or torch.device
    **kwargs
        The keywords of :func:`mas_quant_env.consensus_tracking_v1.parallel_env` (``task``,
        ``max_cycles``, ``u_max``, ``observation``, ...); ``render_mode`` must be None and
        ``u_max`` a number (actions are bounded).

    Attributes
    ----------
    group_map : dict
        ``{"agents": ["agent_0", ..., "agent_{N-1}"]}``.
    n_agents : int
    max_cycles : int
        Decisions per episode.
    """

    batch_locked = True

    def __init__(self, num_envs: int = 1, seed: int | None = None, device="cpu", **kwargs):
        if kwargs.get("render_mode") is not None:
            raise ValueError("ConsensusTorchRLEnv does not render: render_mode must be None")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self._view = view = _Batch(kwargs, int(num_envs))
        if view.options.u_max is None:  # TanhNormal policies need finite bounds, [-1, 1] x u_max
            raise ValueError("ConsensusTorchRLEnv needs u_max > 0 (actions in [-1, 1] scaled by it), got None")
        super().__init__(device=device, batch_size=torch.Size([int(num_envs)]))
        self.n_agents = n = view.n_agents
        self.max_cycles = view.max_cycles
        self.group_map = {GROUP: [f"agent_{i}" for i in range(n)]}
        layout, lim = view._batch.layout, view.options.action_bound
        s_low, s_high = view._batch.state_bounds()
        f32 = torch.float32
        self.full_observation_spec_unbatched = Composite(
            {
                GROUP: Composite(
                    observation=Bounded(
                        torch.as_tensor(np.tile(layout.low, (n, 1))),
                        torch.as_tensor(np.tile(layout.high, (n, 1))),
                        (n, len(layout.names)),
                        dtype=f32,
                    ),
                    shape=(n,),
                ),
                "state": Bounded(torch.as_tensor(s_low), torch.as_tensor(s_high), (len(s_low),), dtype=f32),
            }
        )
        self.full_action_spec_unbatched = Composite(
            {GROUP: Composite(action=Bounded(-lim, lim, (n, 1), dtype=f32), shape=(n,))}
        )
        self.full_reward_spec_unbatched = Composite({GROUP: Composite(reward=Unbounded((n, 1), dtype=f32), shape=(n,))})
        self.full_done_spec_unbatched = Composite(
            {k: Categorical(2, (1,), dtype=torch.bool) for k in ("done", "terminated", "truncated")}
        )
        if seed is not None:
            self.set_seed(seed)

    @property
    def scenario(self):
        """The :class:`~mas_quant_env.scenario.Scenario` every copy simulates."""
        return self._view.scenario

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            for b in range(self.batch_size[0]):
                self._view._batch.rngs[b] = np.random.default_rng(int(seed) + b)

    def _observed(self, done: np.ndarray, term: np.ndarray, trunc: np.ndarray, reward=None) -> TensorDict:
        batch = self._view._batch
        group = {"observation": torch.from_numpy(batch.obs.copy())}
        if reward is not None:
            group["reward"] = torch.from_numpy(reward)
        return TensorDict(
            {
                GROUP: TensorDict(group, batch_size=(*self.batch_size, self.n_agents)),
                "state": torch.from_numpy(batch.state()),
                "done": torch.from_numpy(done[:, None]),
                "terminated": torch.from_numpy(term[:, None]),
                "truncated": torch.from_numpy(trunc[:, None]),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def _reset(self, tensordict=None, **kwargs) -> TensorDict:
        batch = self._view._batch
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is None or bool(mask.all()):
            batch.reset()
        else:
            batch.reset(np.flatnonzero(mask.reshape(-1).cpu().numpy()))
        no = np.zeros(self.batch_size[0], dtype=bool)
        return self._observed(no, no, no)

    def _step(self, tensordict) -> TensorDict:
        a = tensordict.get((GROUP, "action")).detach().cpu().numpy().reshape(self.batch_size[0], self.n_agents)
        term, trunc = self._view._advance(a)
        r = np.nan_to_num(self._view._batch.reward, nan=-FLOAT32_MAX, posinf=FLOAT32_MAX, neginf=-FLOAT32_MAX)
        reward = np.clip(r, -FLOAT32_MAX, FLOAT32_MAX).astype(np.float32)[..., None]
        return self._observed(term | trunc, term, trunc, reward)
