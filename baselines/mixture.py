"""Training on a mixture of tasks: one SB3 VecEnv whose slots come from several tasks.

:class:`MixtureVecEnv` puts the batched VecEnvs of several tasks side by side, so that one
shared agent-local policy trains on all of them in every rollout: the slots of the first task
come first, then those of the second, and so on. The tasks are sampled per copy by a fixed
stratification (:func:`mixture_copies`: about the same number of slots per task), not drawn at
random at each reset, so that every rollout sees every task in the same proportion. The
observation layout is per agent and the same on every task; the observation space is the
union of the tasks' bounds. Needs stable-baselines3 (the ``train`` extra) to be built.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from .errors import sb3_vec_env_getattr


def mixture_copies(n_agents: list, slots: int) -> list:
    """Copies per task for about ``slots`` slots in all, split equally between the tasks
    (task t gets ``max(1, round(slots / (len(n_agents) * N_t)))`` copies of its N_t agents)."""
    share = slots / len(n_agents)
    return [max(1, int(round(share / n))) for n in n_agents]


class _Mixture:
    """VecEnv of several task VecEnvs side by side (see the module docstring).

    ``MixtureVecEnv`` is this class on top of SB3's ``VecEnv``, built when the module's
    ``MixtureVecEnv`` is first read, so that importing the baselines does not import SB3.

    Parameters
    ----------
    envs : list of VecEnv
        One batched VecEnv per task (``ConsensusVecEnv`` or ``ResidualVecEnv``), with the same
        per-agent observation entries, action space and decision period.
    names : list of str
        The tasks' names, in the same order.
    """

    def __init__(self, envs: list, names: list):
        if not envs or len(envs) != len(names):
            raise ValueError(f"a mixture needs one env per task name, got {len(envs)} envs for {list(names)}")
        first = envs[0]
        for env, name in zip(envs, names):
            if tuple(env.observation_names) != tuple(first.observation_names):
                raise ValueError(
                    f"task {name!r} observes {list(env.observation_names)}, task {names[0]!r} "
                    f"{list(first.observation_names)}: a mixture needs the same observation entries"
                )
            if env.action_space != first.action_space or env.decision_period != first.decision_period:
                raise ValueError(f"task {name!r} has another action space or decision period than {names[0]!r}")
        self.envs, self.names = list(envs), list(names)
        self.observation_names = first.observation_names
        self.decision_period = first.decision_period
        self.starts = np.cumsum([0] + [env.num_envs for env in envs])
        low = np.min([env.observation_space.low for env in envs], axis=0)
        high = np.max([env.observation_space.high for env in envs], axis=0)
        super().__init__(int(self.starts[-1]), spaces.Box(low, high, dtype=np.float32), first.action_space)
        self._actions = None

    def _slices(self):
        return [slice(int(a), int(b)) for a, b in zip(self.starts[:-1], self.starts[1:])]

    # ------------------------------------------------------------------ VecEnv API
    def seed(self, seed: int | None = None) -> list:
        """Seed each task's env with ``seed`` plus the copies of the tasks before it, so that no
        two copies of the mixture share a seed; returns the seed of every slot."""
        out, offset = [], 0
        base = 0 if seed is None else int(seed)
        for env in self.envs:
            out += list(env.seed(None if seed is None else base + offset))
            offset += env.batch_size
        return out

    def reset(self) -> np.ndarray:
        obs = np.concatenate([env.reset() for env in self.envs])
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("call step_async(actions) before step_wait()")
        parts = [env.step(self._actions[sl]) for env, sl in zip(self.envs, self._slices())]
        obs = np.concatenate([p[0] for p in parts])
        rewards = np.concatenate([p[1] for p in parts])
        dones = np.concatenate([p[2] for p in parts])
        infos = [info for p in parts for info in p[3]]
        return obs, rewards, dones, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _env_of(self, indices) -> list:
        """(env, local indices) pairs for SB3's ``indices`` (None: every slot)."""
        idx = range(self.num_envs) if indices is None else [indices] if isinstance(indices, int) else list(indices)
        groups: dict = {}
        for k in idx:
            if not 0 <= k < self.num_envs:
                raise IndexError(f"env index {k} outside [0, {self.num_envs - 1}]")
            t = int(np.searchsorted(self.starts, k, side="right") - 1)
            groups.setdefault(t, []).append(k - int(self.starts[t]))
        return [(self.envs[t], local) for t, local in sorted(groups.items())]

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [v for env, local in self._env_of(indices) for v in env.get_attr(attr_name, local)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        for env, local in self._env_of(indices):
            env.set_attr(attr_name, value, local)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return [
            v
            for env, local in self._env_of(indices)
            for v in env.env_method(method_name, *method_args, indices=local, **method_kwargs)
        ]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list:
        return [v for env, local in self._env_of(indices) for v in env.env_is_wrapped(wrapper_class, local)]

    def get_images(self):
        raise NotImplementedError("a task mixture does not render; render one task's ParallelEnv")


#: ``MixtureVecEnv``: :class:`_Mixture` on SB3's ``VecEnv`` (the ``train`` extra), made on first use
__getattr__ = sb3_vec_env_getattr("MixtureVecEnv", _Mixture, "VecEnv", globals())
