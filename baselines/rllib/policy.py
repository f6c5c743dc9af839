"""An RLlib checkpoint as an evaluation policy (and an SB3-style predictor).

:class:`RLlibPolicy` loads the shared RLModule of a run folder written by
:func:`mas_quant_baselines.rllib.train.train` (or of a bare checkpoint) without starting Ray; it acts
through the same interface as the other policies of :mod:`mas_quant_baselines.policies`. torch and
Ray (the ``rllib`` extra) are imported when a checkpoint is loaded. A checkpoint holds
pickles: load only checkpoints you trust.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import require
from ..policies import LearnedPolicy
from .config import RLlibTrainConfig, load_rllib_config
from .env import POLICY_ID


def find_checkpoint(path) -> Path:
    """The RLlib checkpoint folder of ``path``: a checkpoint itself or a run folder holding one."""
    p = Path(path)
    for cand in (p, p / "checkpoint"):
        if (cand / "rllib_checkpoint.json").is_file():
            return cand
    raise FileNotFoundError(
        f"{str(path)!r} is neither an RLlib checkpoint folder (with "
        f"rllib_checkpoint.json) nor a run folder with checkpoint/"
    )


class RLlibPolicy(LearnedPolicy):
    """The shared RLModule of an RLlib checkpoint, as an evaluation policy and an SB3-style predictor.

    Loads only the module (``RLModule.from_checkpoint`` on
    ``<checkpoint>/learner_group/learner/rl_module/<module_id>``): no Ray instance is started.
    It implements the :class:`mas_quant_baselines.policies.Policy` interface that
    :func:`mas_quant_baselines.evaluate.evaluate` drives (``act`` on the VecEnv observations, normalized
    actions in [-1, 1]), SB3's ``predict(obs, state, episode_start, deterministic)`` and a
    PettingZoo helper :meth:`act_dict`.

    Parameters
    ----------
    path : path
        A run folder of :func:`train` or an RLlib checkpoint folder (``<run>/checkpoint``,
        ``<run>/checkpoints/iter_<k>`` or a bare checkpoint).
    deterministic : bool
        Deterministic actions (the Gaussian mean) in :meth:`act`.
    name : str, optional
        Row label (default: the run's ``name``).
    module_id : str
        The module to load (default :data:`POLICY_ID`).

    Attributes
    ----------
    config : RLlibTrainConfig
        The run's config (the defaults for a bare checkpoint outside a run folder).
    env_options : dict
        ``observation`` / ``history`` / ``u_max`` of the run's ``env`` table: the evaluation
        builds this policy's env with them.
    observation_space, action_space : gymnasium.spaces.Box
        The spaces of one agent.
    checkpoint : pathlib.Path
    run_dir : pathlib.Path or None
    """

    algo = "rllib_ppo"

    def __init__(self, path, deterministic: bool = True, name: str | None = None, module_id: str = POLICY_ID):
        self.checkpoint = find_checkpoint(path)
        what = f"loading the RLlib checkpoint {str(self.checkpoint)!r}"
        torch = require("torch", "rllib", what)
        require("ray.rllib", "rllib", what)
        from ray.rllib.core import COMPONENT_LEARNER, COMPONENT_LEARNER_GROUP, COMPONENT_RL_MODULE
        from ray.rllib.core.rl_module.rl_module import RLModule

        mdir = self.checkpoint / COMPONENT_LEARNER_GROUP / COMPONENT_LEARNER / COMPONENT_RL_MODULE / module_id
        if not mdir.is_dir():
            found = sorted(d.name for d in mdir.parent.iterdir() if d.is_dir()) if mdir.parent.is_dir() else []
            raise FileNotFoundError(
                f"checkpoint {str(self.checkpoint)!r} has no module {module_id!r}; modules: {found}"
            )
        self.module = RLModule.from_checkpoint(mdir.resolve())  # Ray reads a relative path as a bad URI
        self.module.eval()
        self.module_id = module_id
        self.observation_space = self.module.observation_space
        self.action_space = self.module.action_space
        self._dist_cls = self.module.get_inference_action_dist_cls()
        self._torch = torch
        # <run>/checkpoint or <run>/checkpoints/iter_<k>
        runs = [d for d in (self.checkpoint.parent, self.checkpoint.parent.parent) if (d / "config.toml").is_file()]
        self.run_dir = runs[0] if runs else None
        self.config = (
            load_rllib_config(self.run_dir / "config.toml")
            if self.run_dir is not None
            else RLlibTrainConfig(name="rllib")
        )
        self.name = name or self.config.name
        self.deterministic = deterministic
        self.env_options = self.pick_env_options(dict(self.config.env))

    @classmethod
    def load(cls, path, **kwargs) -> RLlibPolicy:
        """Same as the constructor (SB3-style ``load``)."""
        return cls(path, **kwargs)

    def describe(self) -> dict:
        """JSON-ready description (for the evaluation's results files)."""
        return {**super().describe(), "checkpoint": str(self.checkpoint), "module_id": self.module_id}

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions for a batch of observations, like SB3's ``BasePolicy.predict``.

        Parameters
        ----------
        observation : array_like, shape (obs_dim,) or (B, obs_dim)
            One agent's observation, or one row per agent (any batch).
        state, episode_start
            Ignored (the module is not recurrent); accepted for SB3 compatibility.
        deterministic : bool
            True: the Gaussian mean; False: a sample.

        Returns
        -------
        actions : numpy.ndarray, float32, shape (1,) or (B, 1)
            Clipped to the action space (as SB3 clips).
        state : None
        """
        from ray.rllib.core.columns import Columns

        torch = self._torch
        obs = np.asarray(observation, dtype=np.float32)
        shape = self.observation_space.shape
        single = obs.shape == shape
        if single:
            obs = obs[None]
        if obs.ndim != len(shape) + 1 or obs.shape[1:] != shape:
            raise ValueError(
                f"observation must have shape {shape} or (B, {', '.join(map(str, shape))}) "
                f"for this policy, got {np.shape(observation)}; were the env options "
                f"(observation, history) the same as in training ({self.env_options})?"
            )
        with torch.no_grad():
            out = self.module.forward_inference({Columns.OBS: torch.from_numpy(obs)})
            dist = self._dist_cls.from_logits(out[Columns.ACTION_DIST_INPUTS])
            act = (dist.to_deterministic() if deterministic else dist).sample()
        act = act.cpu().numpy().astype(np.float32).reshape((len(obs),) + self.action_space.shape)
        act = np.clip(act, self.action_space.low, self.action_space.high)
        return (act[0] if single else act), None

    def act(self, obs, meas):
        """(B, N) normalized actions from the VecEnv observations (B*N, D) (evaluation interface)."""
        a, _ = self.predict(np.asarray(obs), deterministic=self.deterministic)
        return np.asarray(a, dtype=np.float64).reshape(np.shape(meas["y"]))

    def act_dict(self, observations: dict, deterministic: bool | None = None) -> dict:
        """PettingZoo helper: ``{agent: obs}`` -> ``{agent: action}``, all agents in one batch."""
        det = self.deterministic if deterministic is None else deterministic
        agents = list(observations)
        acts, _ = self.predict(np.stack([observations[a] for a in agents]), deterministic=det)
        return dict(zip(agents, acts))


def is_rllib_run(path) -> bool:
    """True if ``path`` is an RLlib checkpoint or a run folder holding one (for ``build_policy``)."""
    try:
        find_checkpoint(path)
        return True
    except FileNotFoundError:
        return False
