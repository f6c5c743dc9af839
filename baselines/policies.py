"""Policies behind one small interface, all acting on the same batched environment.

A policy sees, at every control step, the VecEnv observations (B*N, D) and the
environment's ``measurements()`` (float64 ``t``, ``y``, ``q``, ``reference`` with a leading
batch axis B). It returns a (B, N) array:

- ``raw = True``: plant inputs u (analytic controllers), fed to an env built with
  ``u_max=None`` (or divided by ``u_max`` when the evaluation saturates them);
- ``raw = False``: normalized actions in [-1, 1] (learned policies), scaled by the env's
  ``u_max``.

Every policy describes itself (:meth:`Policy.describe`, the entry of the results files).

Implementations
---------------
Here: :class:`ZeroInput`, :class:`PDConsensus` (distributed PD on the consensus error, a
sanity baseline), :class:`KFilterPolicy` (the paper's K-filter adaptive backstepping
controller, practical-period tuning) and :class:`LearnedPolicy`, the base of the trained
models: :class:`baselines.sb3.SB3Policy` (SB3 / sb3-contrib with its VecNormalize statistics)
and :class:`baselines.rllib.policy.RLlibPolicy` (an RLlib checkpoint).
"""

from __future__ import annotations

import json

import numpy as np

from mas_quant_env.scenario import Scenario

from .kfilter import build_kfilter

#: the environment's default input scale (``u_max``) for learned policies that do not set it
DEFAULT_U_MAX = 10.0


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
        raise NotImplementedError(f"{type(self).__name__} must implement act(obs, meas)")

    def describe(self) -> dict:
        """JSON-ready description for the results files (subclasses add their settings)."""
        return {"name": self.name, "class": type(self).__name__, "raw": self.raw}


class LearnedPolicy(Policy):
    """Base of trained models: normalized actions in [-1, 1], scaled by the env's ``u_max``.

    Subclasses set ``name``, ``run_dir`` (or None), ``algo`` and ``env_options`` (the
    ``observation`` / ``history`` / ``u_max`` entries of the run's env table).
    """

    raw = False
    run_dir = None
    algo: str  # set by every subclass ("ppo", "rllib_ppo"...)

    @staticmethod
    def pick_env_options(env: dict) -> dict:
        """The entries of a run's env table that the evaluation must reproduce."""
        return {k: env[k] for k in ("observation", "history", "u_max") if k in env}

    @property
    def u_max(self) -> float:
        """The input scale the policy acts through (the env default when its run left it out)."""
        return self.env_options.get("u_max", DEFAULT_U_MAX)

    def describe(self) -> dict:
        return {**super().describe(), "run_dir": None if self.run_dir is None else str(self.run_dir),
                "algo": self.algo, "env_options": self.env_options, "u_max": self.u_max}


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

    def describe(self) -> dict:
        return {**super().describe(), "kp": self.kp, "kd": self.kd}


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
        self._ctrl = build_kfilter(scenario, batch_size, self.tuning, **self.kwargs)

    def act(self, obs, meas):
        return self._ctrl.act(meas)

    def describe(self) -> dict:
        return {**super().describe(), "tuning": self.tuning,
                "kwargs": json.loads(json.dumps(self.kwargs, default=str))}
