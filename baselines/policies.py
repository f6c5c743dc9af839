"""Policies behind one small interface, all acting on the same batched environment.

A policy sees, at every decision, the VecEnv observations (B*N, D) and the
environment's ``measurements()`` (float64 ``t``, ``y``, ``q``, ``reference`` with a leading
batch axis B). Its decision period is ``action_repeat`` plant periods (its env option, 1
unless it says otherwise). It returns a (B, N) array:

- ``raw = True``: plant inputs u (analytic controllers), fed to an env built with
  ``u_max=None`` (or divided by ``u_max`` when the evaluation saturates them);
- ``raw = False``: normalized actions in [-1, 1] (learned policies), scaled by the env's
  ``u_max``.

Every policy describes itself (:meth:`Policy.describe`, the entry of the results files).

Implementations
---------------
Here: :class:`ZeroInput`, :class:`PDConsensus` (distributed PD on the consensus error, a
sanity baseline), :class:`OpenLoop` (nominal inverse dynamics along the reference, no
measurement), :class:`KFilterPolicy` (the paper's K-filter adaptive backstepping
controller, practical-period tuning) and :class:`LearnedPolicy`, the base of the trained
models: :class:`mas_quant_baselines.sb3.SB3Policy` (SB3 / sb3-contrib with its VecNormalize statistics)
and :class:`mas_quant_baselines.rllib.policy.RLlibPolicy` (an RLlib checkpoint).
"""

from __future__ import annotations

import json

import numpy as np

from mas_quant_env.models import FAMILIES
from mas_quant_env.options import OPTION_FIELDS, EnvOptions
from mas_quant_env.policy_io import EnvActor
from mas_quant_env.scenario import Scenario

from .errors import require
from .kfilter import build_kfilter

#: env options a learned policy's evaluation reproduces: all but the episode length and rendering
POLICY_OPTIONS = tuple(k for k in OPTION_FIELDS if k not in ("max_cycles", "render_mode", "render_every"))


def env_kwargs(options: EnvOptions) -> dict:
    """The :data:`POLICY_OPTIONS` of ``options`` as env keywords (the episode length and
    rendering are the caller's)."""
    return {k: getattr(options, k) for k in POLICY_OPTIONS}


def _repeat_options(action_repeat) -> dict:
    """``{"action_repeat": k}``, checked by :class:`~mas_quant_env.options.EnvOptions`."""
    return {"action_repeat": EnvOptions(action_repeat=action_repeat).action_repeat}


class Policy:
    """Interface.

    Attributes
    ----------
    name : str
        Row label in the results table.
    raw : bool
        True if :meth:`act` returns plant inputs u, False for normalized actions in [-1, 1].
    env_options : dict
        Environment options the policy needs (observation mode, history, u_max,
        action_repeat...): the evaluation builds the policy's env with them.
    """

    name = "policy"
    raw = True
    env_options: dict = {}

    @property
    def options(self) -> EnvOptions:
        """:attr:`env_options` as validated :class:`~mas_quant_env.options.EnvOptions` (its
        defaults for what they leave out)."""
        return EnvOptions(**self.env_options)

    @property
    def action_repeat(self) -> int:
        """Plant periods per decision (the policy's decision period is ``action_repeat * dt``)."""
        return self.options.action_repeat

    def make_env(self, scenario: Scenario, batch_size: int, **options):
        """The batched env the policy acts in (default: a ConsensusVecEnv with ``options``)."""
        vec_env = require("mas_quant_env.vec_env", "train", "the evaluation's batched VecEnv")
        return vec_env.ConsensusVecEnv(batch_size, scenario=scenario, **options)

    def reset(self, scenario: Scenario, batch_size: int) -> None:
        """Called once after the env reset, before the first :meth:`act`."""

    def act(self, obs: np.ndarray, meas: dict) -> np.ndarray:
        """(B, N) inputs or actions for the current step."""
        raise NotImplementedError(f"{type(self).__name__} must implement act(obs, meas)")

    def describe(self) -> dict:
        """JSON-ready description for the results files (subclasses add their settings)."""
        return {"name": self.name, "class": type(self).__name__, "raw": self.raw, "action_repeat": self.action_repeat}


class LearnedPolicy(Policy):
    """Base of trained models: normalized actions in [-1, 1], scaled by the env's ``u_max``.

    Subclasses set ``name``, ``run_dir`` (or None), ``algo`` and ``env_options`` (the
    :data:`POLICY_OPTIONS` entries of the run's task options).
    """

    raw = False
    run_dir = None
    algo: str  # set by every subclass ("ppo", "rllib_ppo"...)

    @staticmethod
    def pick_env_options(env: dict) -> dict:
        """The entries of a run's env options that the evaluation must reproduce."""
        return {k: env[k] for k in POLICY_OPTIONS if k in env}

    @property
    def u_max(self) -> float:
        """The input scale the policy acts through (the env default when its run left it out)."""
        return self.options.u_max

    @property
    def train_scenario(self) -> dict:
        """The scenario spec of the run's training (:func:`~.scenarios.build_scenario`): the
        evaluation's ``train`` column when none is configured."""
        return dict(self.config.scenario)

    def describe(self) -> dict:
        return {
            **super().describe(),
            "run_dir": None if self.run_dir is None else str(self.run_dir),
            "algo": self.algo,
            "env_options": self.env_options,
            "u_max": self.u_max,
        }


class ZeroInput(Policy):
    """u = 0 for every agent (open loop)."""

    def __init__(self, name: str = "zero input", action_repeat: int = 1):
        self.name = name
        self.env_options = _repeat_options(action_repeat)

    def act(self, obs, meas):
        return np.zeros_like(meas["y"])


class PDConsensus(Policy):
    """Distributed PD consensus controller on the neighbourhood error.

    With the local consensus error of eq. (11),
    ``z_i = sum_j a_ij (y_i - y_j) + h_i (y_i - y_r)`` (only pinned agents see y_r),
    the input is ``u_i = -(kp z_i + kd dz_i/dt) / (d_i + h_i)``, ``d_i`` the in-degree, with
    dz_i/dt the backward difference over one decision period (0 at an episode's first step,
    detected per copy by its time going back). It uses
    only outputs that agent i measures or receives; no model knowledge.

    Parameters
    ----------
    kp, kd : float
        Proportional and derivative gains (>= 0).
    action_repeat : int
        Plant periods per decision (1: the plant period).
    u_max : float, optional
        Saturate the input at +-u_max (the bound the learned policies act within).

    Besides the evaluation's ``act(obs, meas)``, ``act(env)`` acts on any view of
    ``mas_quant_env`` (wrapped or not) in that view's own action format, at the env's decision
    period, as :meth:`mas_quant_env.KFilterBackstepping.act` does.
    """

    def __init__(
        self,
        kp: float = 100.0,
        kd: float = 15.0,
        name: str = "PD consensus",
        action_repeat: int = 1,
        u_max: float | None = None,
    ):
        for k, v in (("kp", kp), ("kd", kd)):
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"PDConsensus {k} must be a finite number >= 0, got {v!r}")
        if u_max is not None and not (isinstance(u_max, (int, float)) and np.isfinite(u_max) and u_max > 0):
            raise ValueError(f"PDConsensus u_max must be a finite number > 0 or None, got {u_max!r}")
        self.kp, self.kd, self.name = float(kp), float(kd), name
        self.u_max = None if u_max is None else float(u_max)
        self.env_options = _repeat_options(action_repeat)
        self._prev = None
        self._view = None
        self._actor = EnvActor("PDConsensus")

    def _on_view(self, meas):
        """Inputs for the measurements of the view that ``act(env)`` found (batched or not)."""
        view = self._actor.view
        if view is not self._view:  # a new environment: its graph and decision period
            self.reset(view.scenario, 1)
            self._dt = view.decision_period
            self._view = view
        n = view.n_agents
        m = {
            "t": np.asarray(meas["t"], dtype=np.float64).reshape(-1),
            "y": np.asarray(meas["y"], dtype=np.float64).reshape(-1, n),
            "reference": np.asarray(meas["reference"], dtype=np.float64).reshape(-1, n, 3),
        }
        return self.act(None, m)

    def reset(self, scenario, batch_size):
        self._actor.forget()
        g = scenario.graph
        self._a = np.asarray(g.adjacency)
        self._h = np.asarray(g.pinning)
        self._norm = self._a.sum(axis=1) + self._h
        self._dt = scenario.dt * self.action_repeat
        self._prev = None

    def act(self, obs, meas=None):
        if meas is None:  # act(env): any view, its own action format
            return self._actor(obs, self._on_view)
        y = meas["y"]  # (B, N)
        yr = meas["reference"][..., 0]  # (B, N), y_r for pinned agents, 0 elsewhere
        t = np.asarray(meas["t"], dtype=np.float64).reshape(-1)
        z = self._a.sum(axis=1) * y - y @ self._a.T + self._h * (y - yr)  # eq. (11)
        if self._prev is None:
            dz = np.zeros_like(z)
        else:  # a copy whose time went back has started a new episode: no derivative yet
            dz = np.where((t > self._t_prev)[:, None], (z - self._prev) / self._dt, 0.0)
        self._prev, self._t_prev = z, t
        u = -(self.kp * z + self.kd * dz) / self._norm
        return u if self.u_max is None else np.clip(u, -self.u_max, self.u_max)

    def describe(self) -> dict:
        return {**super().describe(), "kp": self.kp, "kd": self.kd, "u_max": self.u_max}


class OpenLoop(Policy):
    r"""Open-loop inverse dynamics of the nominal model along the reference: the best input
    that uses no measurement (a leaderboard floor: a task that open loop solves needs no
    feedback).

    With the agent's nominal theta (``scenario.agents[i].theta``, before any per-reset
    randomization), no disturbance (w = 0) and Q(u) = u, eq. (1) keeps ``x1 = y = y_r`` for all
    t if and only if ``x1' = x2 + f1(y_r) theta = y_r'`` and ``x2' = phi(y_r) u + f2(y_r) theta``
    along it, that is::

        x2_ref  = y_r' - f1(y_r) theta
        x2_ref' = y_r'' - (df1/dy)(y_r) y_r' theta
        u(t)    = (x2_ref' - f2(y_r) theta) / phi(y_r)

    from the consistent initial state ``(x1, x2)(0) = (y_r(0), y_r'(0) - f1(y_r(0)) theta)``.
    Any other initial state, the disturbance, the quantizer of eq. (2), a drawn theta and the
    clip at ``u_max`` make the output drift from y_r with nothing to correct it.

    The policy reads only the time ``meas["t"]`` (a clock, not a measurement): never the
    outputs ``y``, the quantized inputs ``q`` nor the ``reference`` entries of ``meas``; the
    reference comes from the scenario given to :meth:`reset`.

    Decision period. The input is held over the decision period ``P = action_repeat * dt``
    (zero-order hold), so :meth:`act` returns ``u(t + P / 2)``, the input at the middle of the
    hold interval: it equals the interval's mean of u(t) up to O(P^2), the best constant
    over the interval to first order (``u(t)`` is off by ``u' P / 2``). The same rule is used
    at ``action_repeat = 1`` (``P = dt``). Measured RMS tracking error over 5 s <= t <= 10 s
    (``paper`` is deterministic: every seed gives the same episode), midpoint against start of
    the interval: on the ``paper`` task 0.182 against 0.194 at ``action_repeat = 5`` (0.1936
    against 0.1930 at 1, a difference that the quantizer's switching decides); on its nominal
    plant (no quantizer, w = 0, consistent initial state) 8.3e-4 against 2.6e-2 at 5 and
    3.3e-5 against 5.2e-3 at 1.

    Parameters
    ----------
    name : str
        Row label in the results table.
    action_repeat : int
        Plant periods per decision (1: the plant period).
    u_max : float or None
        Clip the input to +-u_max, as :class:`PDConsensus` does (None: no clip).

    Notes
    -----
    :meth:`act` is vectorized over copies and agents: the regressors of eq. (1) are evaluated
    at y_r(t) once per model family present (:meth:`~mas_quant_env.models.ModelFamily.regressors`),
    not per agent. :meth:`x2_reference` and :meth:`inputs` give the continuous-time
    ``x2_ref`` and ``u`` (unclipped) at any times.
    """

    def __init__(self, name: str = "open loop (inverse dynamics)", action_repeat: int = 1, u_max: float | None = 10.0):
        if u_max is not None and not (
            isinstance(u_max, (int, float)) and not isinstance(u_max, bool) and np.isfinite(u_max) and u_max > 0
        ):
            raise ValueError(f"OpenLoop u_max must be a finite number > 0 or None, got {u_max!r}")
        self.name = name
        self.u_max = None if u_max is None else float(u_max)
        self.env_options = _repeat_options(action_repeat)
        self._reference = None

    def reset(self, scenario, batch_size):
        self._reference = scenario.reference
        self._theta = scenario.nominal_theta()  # (N, S): the nominal theta, never a draw
        self._codes = scenario.family_codes  # (N,)
        self._phi_gain = np.array([a.phi for a in scenario.agents], dtype=np.float64)  # (N,)
        self._groups = [
            (fam, np.flatnonzero(self._codes == fam.code))
            for fam in FAMILIES.values()
            if np.any(self._codes == fam.code)
        ]
        self._offset = 0.5 * scenario.dt * self.action_repeat  # the middle of the hold interval

    def _terms(self, t):
        """(x2_ref, x2_ref', f2(y_r) theta, phi(y_r)), each (T, N), at times t (T,)."""
        if self._reference is None:
            raise RuntimeError("OpenLoop.reset(scenario, batch_size) must be called before use")
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        yr, yrd, yrdd = self._reference.evaluate(t)
        n = self._codes.size
        f1t, f2t, df1t, phi = (np.empty((t.size, n)) for _ in range(4))
        for fam, idx in self._groups:  # one call per family, every agent and time at once
            f1, f2, df1, ph = fam.regressors(yr, 1.0)  # (T, s), phi(y_r) of a unit gain
            th = self._theta[idx, : fam.n_params].T  # (s, n_fam)
            f1t[:, idx], f2t[:, idx], df1t[:, idx] = f1 @ th, f2 @ th, df1 @ th
            phi[:, idx] = ph[:, None] * self._phi_gain[idx]
        x2 = yrd[:, None] - f1t
        x2d = yrdd[:, None] - df1t * yrd[:, None]
        return x2, x2d, f2t, phi

    def x2_reference(self, t):
        """``(x2_ref, x2_ref')`` of every agent at times ``t``: two (T, N) arrays."""
        x2, x2d, _, _ = self._terms(t)
        return x2, x2d

    def inputs(self, t):
        """The continuous-time input ``u(t)`` of every agent, unclipped: (T, N) for t of shape (T,)."""
        _, x2d, f2t, phi = self._terms(t)
        return (x2d - f2t) / phi

    def act(self, obs, meas):
        t = np.asarray(meas["t"], dtype=np.float64).reshape(-1)  # (B,): the only entry read
        u = self.inputs(t + self._offset)
        return u if self.u_max is None else np.clip(u, -self.u_max, self.u_max)

    def describe(self) -> dict:
        return {**super().describe(), "u_max": self.u_max}


class KFilterPolicy(Policy):
    """The K-filter adaptive backstepping controller of :mod:`mas_quant_env.controller`.

    Parameters
    ----------
    tuning : str
        Name of the classmethod that builds the controller (``"practical"``, the tuning meant
        for the env's control period), or ``"paper"`` for the constructor with the paper's
        design parameters.
    name : str
    action_repeat : int
        Plant periods per decision (1: the plant period; the controller integrates its filters
        over the measured time step, so a tuning for a longer period can run there).
    **kwargs
        Passed to the controller constructor.
    """

    def __init__(self, tuning: str = "practical", name: str | None = None, action_repeat: int = 1, **kwargs):
        self.tuning = tuning
        self.kwargs = kwargs
        self.name = name or f"K-filter ({tuning})"
        self.env_options = _repeat_options(action_repeat)
        self._ctrl = None

    def reset(self, scenario, batch_size):
        self._ctrl = build_kfilter(scenario, batch_size, self.tuning, **self.kwargs)

    def act(self, obs, meas):
        return self._ctrl.act(meas)

    def describe(self) -> dict:
        return {**super().describe(), "tuning": self.tuning, "kwargs": json.loads(json.dumps(self.kwargs, default=str))}


#: the analytic policies by name (``kfilter:<tuning>`` picks a K-filter tuning)
ANALYTIC = ("zero", "pd", "kfilter")


def analytic_policy(name: str, gains: dict | None = None, action_repeat: int | None = None) -> Policy:
    """An analytic policy by name: ``"zero"``, ``"pd"``, ``"kfilter"`` (practical tuning) or
    ``"kfilter:<tuning>"``, with ``gains`` passed to its constructor and, if given, a decision
    every ``action_repeat`` plant periods (the row name then ends in ``@<k>``).

    Raises ValueError for an unknown name and TypeError / ValueError for bad gains.
    """
    kw = dict(gains or {})
    suffix = ""
    if action_repeat is not None:
        kw["action_repeat"] = action_repeat
        suffix = f" @{action_repeat}"
    if name == "zero":
        return ZeroInput(**{"name": "zero input" + suffix, **kw})
    if name == "pd":
        return PDConsensus(**{"name": "PD consensus" + suffix, **kw})
    if name == "kfilter" or name.startswith("kfilter:"):
        tuning = name.partition(":")[2] or kw.pop("tuning", "practical")
        kw.pop("tuning", None)
        return KFilterPolicy(tuning, **{"name": f"K-filter ({tuning}){suffix}", **kw})
    raise ValueError(f"analytic policy must be one of {list(ANALYTIC)} or 'kfilter:<tuning>', got {name!r}")
