"""Policies behind one small interface, all acting on the same batched environment.

A policy sees, at every control step, the VecEnv observations (B*N, D) and the
environment's ``measurements()`` (float64 ``t``, ``y``, ``q``, ``reference`` with a leading
batch axis B). It returns a (B, N) array:

- ``raw = True``: plant inputs u (analytic controllers), fed to an env built with
  ``u_max=None`` (or divided by ``u_max`` when the evaluation saturates them);
- ``raw = False``: normalized actions in [-1, 1] (learned policies), scaled by the env's
  ``u_max``.

Implementations
---------------
:class:`ZeroInput`, :class:`PDConsensus` (distributed PD on the consensus error, a sanity
baseline), :class:`SB3Policy` (a trained SB3 / sb3-contrib model with its VecNormalize
statistics) and :class:`KFilterPolicy` (the paper's K-filter adaptive backstepping
controller, practical-period tuning).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mas_quant_env.scenario import Scenario


class Policy:
    """Interface.

    Attributes
    ----------
    name : str
        Row label in the results table.
    raw : bool
        True if :meth:`act` returns plant inputs u, False for normalized actions in [-1, 1].
    env_options : dict
        Environment options the policy needs (observation mode, history, u_max): the
        evaluation builds the policy's env with them.
    """

    name = "policy"
    raw = True
    env_options: dict = {}

    def reset(self, scenario: Scenario, batch_size: int) -> None:
        """Called once after the env reset, before the first :meth:`act`."""

    def act(self, obs: np.ndarray, meas: dict) -> np.ndarray:
        """(B, N) inputs or actions for the current step."""
        raise NotImplementedError


class ZeroInput(Policy):
    """u = 0 for every agent (open loop)."""

    def __init__(self, name: str = "zero input"):
        self.name = name

    def act(self, obs, meas):
        return np.zeros_like(meas["y"])


class PDConsensus(Policy):
    """Distributed PD consensus controller on the neighbourhood error.

    With the local consensus error of eq. (11),
    ``z_i = sum_j a_ij (y_i - y_j) + h_i (y_i - y_r)`` (only pinned agents see y_r),
    the input is ``u_i = -(kp z_i + kd dz_i/dt) / (d_i + h_i)``, ``d_i`` the in-degree, with
    dz_i/dt the backward difference over one control period (0 at the first step). It uses
    only outputs that agent i measures or receives; no model knowledge.

    Parameters
    ----------
    kp, kd : float
        Proportional and derivative gains (>= 0).
    """

    def __init__(self, kp: float = 100.0, kd: float = 15.0, name: str = "PD consensus"):
        for k, v in (("kp", kp), ("kd", kd)):
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"PDConsensus {k} must be a finite number >= 0, got {v!r}")
        self.kp, self.kd, self.name = float(kp), float(kd), name
        self._prev = None

    def reset(self, scenario, batch_size):
        g = scenario.graph
        self._a = np.asarray(g.adjacency)
        self._h = np.asarray(g.pinning)
        self._norm = self._a.sum(axis=1) + self._h
        self._dt = scenario.dt
        self._prev = None

    def act(self, obs, meas):
        y = meas["y"]  # (B, N)
        yr = meas["reference"][..., 0]  # (B, N), y_r for pinned agents, 0 elsewhere
        z = self._a.sum(axis=1) * y - y @ self._a.T + self._h * (y - yr)
        dz = np.zeros_like(z) if self._prev is None else (z - self._prev) / self._dt
        self._prev = z
        return -(self.kp * z + self.kd * dz) / self._norm


class SB3Policy(Policy):
    """A trained model from a run folder (``model.zip`` + optional ``vecnormalize.pkl``).

    Parameters
    ----------
    run_dir : path
        A folder written by :func:`baselines.train.train`.
    deterministic : bool
        Deterministic actions (the policy mean).
    name : str, optional
        Row label (default: the run's ``name``).
    """

    raw = False

    def __init__(self, run_dir, deterministic: bool = True, name: str | None = None):
        from .train import load_model, read_run_config

        self.run_dir = Path(run_dir)
        self.config = read_run_config(self.run_dir)
        self.name = name or self.config.name
        self.deterministic = deterministic
        self.model, self.normalize = load_model(self.run_dir)
        self.recurrent = self.config.algo == "recurrent_ppo"
        env = dict(self.config.env)
        self.env_options = {k: env[k] for k in ("observation", "history", "u_max") if k in env}
        self._state = None
        self._start = None

    def reset(self, scenario, batch_size):
        n = batch_size * scenario.n_agents
        self._state = None
        self._start = np.ones(n, dtype=bool)

    def act(self, obs, meas):
        o = self.normalize(np.asarray(obs))
        if self.recurrent:
            a, self._state = self.model.predict(o, state=self._state, episode_start=self._start,
                                                deterministic=self.deterministic)
            self._start = np.zeros_like(self._start)
        else:
            a, _ = self.model.predict(o, deterministic=self.deterministic)
        return np.asarray(a, dtype=np.float64).reshape(meas["y"].shape)


class KFilterPolicy(Policy):
    """The K-filter adaptive backstepping controller of :mod:`mas_quant_env.controller`.

    Parameters
    ----------
    tuning : str
        Name of the classmethod that builds the controller (``"practical"``, the tuning meant
        for the env's control period), or ``"paper"`` for the constructor with the paper's
        design parameters.
    name : str
    **kwargs
        Passed to the controller constructor.
    """

    def __init__(self, tuning: str = "practical", name: str | None = None, **kwargs):
        self.tuning = tuning
        self.kwargs = kwargs
        self.name = name or f"K-filter ({tuning})"
        self._ctrl = None

    def reset(self, scenario, batch_size):
        from .kfilter import build_kfilter

        self._ctrl = build_kfilter(scenario, batch_size, self.tuning, **self.kwargs)

    def act(self, obs, meas):
        return self._ctrl.act(meas)


def build_policy(spec, eval_cfg=None) -> Policy:
    """A policy from a name or a run folder.

    ``"zero"``, ``"pd"``, ``"kfilter"`` (practical tuning), ``"kfilter:<tuning>"`` or the
    path of a training run folder. Gains come from ``eval_cfg.pd`` / ``eval_cfg.kfilter``.
    """
    pd = dict(getattr(eval_cfg, "pd", {}) or {})
    kf = dict(getattr(eval_cfg, "kfilter", {}) or {})
    if isinstance(spec, Policy):
        return spec
    s = str(spec)
    if s == "zero":
        return ZeroInput()
    if s == "pd":
        return PDConsensus(**pd)
    if s == "kfilter" or s.startswith("kfilter:"):
        tuning = s.split(":", 1)[1] if ":" in s else kf.pop("tuning", "practical")
        kf.pop("tuning", None)
        return KFilterPolicy(tuning, **kf)
    p = Path(s)
    det = getattr(eval_cfg, "deterministic", True)
    if (p / "model.zip").is_file():
        return SB3Policy(p, deterministic=det)
    if p.exists():  # an RLlib run folder or checkpoint (baselines/rllib_ppo.py; Ray loads lazily)
        from .rllib_ppo import RLlibPolicy, is_rllib_run

        if is_rllib_run(p):
            return RLlibPolicy(p, deterministic=det)
    raise ValueError(f"policy {s!r} must be 'zero', 'pd', 'kfilter[:tuning]', an SB3 run folder "
                     f"containing model.zip or an RLlib run folder")


def describe(policy: Policy) -> dict:
    """JSON-ready description of a policy for the results files."""
    d = {"name": policy.name, "class": type(policy).__name__, "raw": policy.raw}
    if isinstance(policy, PDConsensus):
        d.update(kp=policy.kp, kd=policy.kd)
    if isinstance(policy, SB3Policy):
        d.update(run_dir=str(policy.run_dir), algo=policy.config.algo, env_options=policy.env_options)
    if isinstance(policy, KFilterPolicy):
        d.update(tuning=policy.tuning, kwargs=json.loads(json.dumps(policy.kwargs, default=str)))
    return d
