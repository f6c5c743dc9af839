"""Residual learning: a learned correction on top of an analytic controller.

:class:`ResidualVecEnv` is the SB3 VecEnv of a residual learner. Every plant period the base
controller (PD consensus or the K-filter, :func:`~.policies.analytic_policy`) computes u_base from the
measurements; the learner decides every ``action_repeat`` periods and its action a in [-1, 1]
is held, so the plant input is

    u_i = u_base,i + u_max * a_i.

The base runs at the plant period whatever the decision period (so a residual on the
K-filter's practical tuning keeps the rate at which that tuning is stable), or, built with the
learner's ``action_repeat`` (``train.residual.base_at_decisions``), decides with the learner and
holds its input over the decision, as the analytic rows of the same-rate track do. Observations are
those of the inner env (entries 0-6, or 0-8 for ``"state"``), then the last ``history``
values of z_i1 (or y_i) at previous decisions, then u_base,i / u_max (clipped to
[-BASE_CLIP, BASE_CLIP]). The reward is the inner env's, averaged over the decision's periods.
Needs stable-baselines3 (the ``train`` extra) to be built.
"""

from __future__ import annotations

import inspect

import numpy as np
from gymnasium import spaces

from mas_quant_env.options import EnvOptions

from .errors import require, sb3_vec_env_getattr
from .policies import Policy

#: bound of the observed base input u_base / u_max
BASE_CLIP = 100.0


class _Residual:
    """VecEnv of a learned residual on top of ``base`` (see the module docstring).

    ``ResidualVecEnv`` is this class on top of SB3's ``VecEnvWrapper``, built when the module's
    ``ResidualVecEnv`` is first read, so that importing the baselines (``mas-quant-env --help``)
    does not import SB3 and torch.

    Parameters
    ----------
    batch_size : int
        Copies B (B * N slots).
    base : Policy
        A raw analytic policy acting at the plant period (:func:`~.policies.analytic_policy`).
    **kwargs
        Env keywords: ``action_repeat`` (decision period in plant periods), ``u_max`` (scale
        of the residual), ``history`` / ``history_signal`` (past values at decisions),
        ``max_cycles`` (decisions per episode), and the inner ConsensusVecEnv's scenario,
        observation and reward options.

    Notes
    -----
    Episodes start and end on decision boundaries. A copy whose episode ends within a decision
    (the plant diverged, or the base returned a non-finite input, which counts as divergence)
    gets zero input for the rest of that decision, its reward is the mean over the periods
    before the end, and it restarts at the decision's end.
    """

    def __init__(self, batch_size: int, base: Policy, **kwargs):
        kw = dict(kwargs)
        own = {key: kw.pop(key) for key in ("action_repeat", "u_max", "history", "history_signal") if key in kw}
        opts = EnvOptions(**own)  # checks each value, naming the option and its range
        if not base.raw or base.action_repeat not in (1, opts.action_repeat):
            raise ValueError(
                f"train.residual.base must be an analytic policy (pd, kfilter, kfilter:<tuning>) "
                f"acting every plant period (action_repeat 1) or at the learner's decisions "
                f"(action_repeat {opts.action_repeat}), got {base.name!r} "
                f"(raw input: {base.raw}, action_repeat: {base.action_repeat})"
            )
        if opts.u_max is None:
            raise ValueError("u_max (the scale of the residual correction) must be a number > 0, got None")
        self.repeat, self.u_max, self.history, self.history_signal = (
            opts.action_repeat,
            opts.u_max,
            opts.history,
            opts.history_signal,
        )
        k = self.repeat
        max_cycles = kw.pop("max_cycles", None)
        vec_env = require("mas_quant_env.vec_env", "train", "the residual VecEnv")
        inner = vec_env.ConsensusVecEnv(
            batch_size,
            action_repeat=1,
            u_max=None,
            history=0,
            max_cycles=None if max_cycles is None else max_cycles * k,
            **kw,
        )
        if max_cycles is None:
            inner.max_cycles = max(inner.max_cycles // k, 1) * k
        self.base = base
        self._base_holds = base.action_repeat > 1  # u_base computed at the decision, held over it
        self.scenario, self.batch_size, self.n_agents = inner.scenario, inner.batch_size, inner.n_agents
        lay = inner._batch.layout
        self._past = past = float(lay.high[1]) if self.history_signal == "z1" else float(lay.high[0])
        low = np.concatenate([lay.low, np.full(self.history, -past), [-BASE_CLIP]]).astype(np.float32)
        high = np.concatenate([lay.high, np.full(self.history, past), [BASE_CLIP]]).astype(np.float32)
        self.observation_names = (
            lay.names + tuple(f"{self.history_signal}_prev_{j}" for j in range(1, self.history + 1)) + ("u_base",)
        )
        super().__init__(inner, spaces.Box(low, high, dtype=np.float32), spaces.Box(-1.0, 1.0, (1,), dtype=np.float32))
        b, n = self.batch_size, self.n_agents
        self._hist = np.zeros((b, self.history, n))
        self._u_base = np.zeros((b, n))
        self._inner_obs = None
        self._obs = None  # the observation returned last (the start of the coming decision)
        self._record = False
        self._period = {"y": np.full((b, k, n), np.nan), "q": np.full((b, k, n), np.nan)}

    def __getstate__(self):
        # SB3's VecEnvWrapper keeps inspect.getmembers(its class), which does not pickle (as
        # VecNormalize, rebuilt on unpickling): a checkpoint pickles the whole env
        return {k: v for k, v in self.__dict__.items() if k != "class_attributes"}

    def __setstate__(self, state):
        self.__dict__.update(state)
        if hasattr(type(self), "getattr_recursive"):  # on SB3's VecEnvWrapper
            self.class_attributes = dict(inspect.getmembers(type(self)))

    # ------------------------------------------------------------------ VecEnv API
    @property
    def decision_period(self) -> float:
        """Simulated time of one step (a decision), as the views': the inner env's plant period
        (it steps every period) times ``action_repeat`` (s)."""
        return self.scenario.dt * self.repeat

    def seed(self, seed=None):
        return self.venv.seed(seed)

    def _signal(self):
        """The history signal now, clipped to its bound as in the env's own history."""
        m = self.venv.step_metrics()
        v = m["consensus_error"] if self.history_signal == "z1" else self.venv.measurements()["y"]
        return np.clip(v, -self._past, self._past)

    def _base_input(self):
        """u_base of every copy for the coming period: one call of the base per period (the
        K-filter restarts a copy whose time went back, i.e. whose episode restarted)."""
        self._u_base = np.asarray(self.base.act(None, self.venv.measurements()), dtype=np.float64)

    def _observe(self, inner_obs):
        b, n = self.batch_size, self.n_agents
        base = np.clip(np.nan_to_num(self._u_base / self.u_max), -BASE_CLIP, BASE_CLIP)
        parts = [inner_obs.reshape(b, n, -1), np.moveaxis(self._hist, 1, 2), base[..., None]]
        return np.concatenate(parts, axis=2).reshape(b * n, -1).astype(np.float32)

    def reset(self):
        self._inner_obs = self.venv.reset()
        self.base.reset(self.scenario, self.batch_size)
        self._hist[:] = self._signal()[:, None, :]
        self._base_input()
        self._obs = self._observe(self._inner_obs)
        return self._obs

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        b, n, k = self.batch_size, self.n_agents, self.repeat
        a = np.clip(np.asarray(self._actions, dtype=np.float64).reshape(b, n), -1.0, 1.0) * self.u_max
        if self.history:
            self._hist[:, 1:] = self._hist[:, :-1]
            self._hist[:, 0] = self._signal()
        total = np.zeros((b, n))
        counted = np.zeros(b)
        ended = np.zeros(b, dtype=bool)
        infos = [{} for _ in range(b * n)]
        if self._record:
            for v in self._period.values():
                v[:] = np.nan
        obs = self._inner_obs
        for j in range(k):
            if j and not self._base_holds:  # the first period's u_base was computed at the end of the previous decision
                self._base_input()
            failed = ~ended & ~np.isfinite(self._u_base).all(axis=1)
            for c in np.flatnonzero(failed):  # the base diverged: the episode ends before this period
                for i in range(n):
                    infos[c * n + i] = {
                        "terminal_observation": self._obs[c * n + i]
                        if j == 0
                        else self._terminal(obs.reshape(b, n, -1)[c, i], c, i),
                        "TimeLimit.truncated": False,
                        "diverged": True,
                    }
            ended |= failed
            u = np.where(ended[:, None], 0.0, np.nan_to_num(self._u_base) + a)
            obs, r, dones, step_infos = self.venv.step(u.reshape(b * n, 1))
            live = ~ended
            total[live] += r.reshape(b, n)[live]
            counted[live] += 1
            if self._record:  # the inner env's own record: taken before it resets an ended copy
                m = self.venv.period_metrics()
                self._period["y"][live, j] = m["y"][live, 0]
                self._period["q"][live, j] = m["q"][live, 0]
            done_now = dones.reshape(b, n).any(axis=1) & live
            for c in np.flatnonzero(done_now):
                for i in range(n):
                    info = infos[c * n + i] = dict(step_infos[c * n + i])
                    info["terminal_observation"] = self._terminal(info["terminal_observation"], c, i)
            ended |= done_now
        fresh = np.flatnonzero(ended)
        if fresh.size:  # restart on the decision boundary
            obs = obs.reshape(b, n, -1).copy()
            obs[fresh] = self.venv.restart(fresh).reshape(fresh.size, n, -1)
            self._hist[fresh] = self._signal()[fresh, None, :]
        self._inner_obs = obs.reshape(b * n, -1)
        self._base_input()
        rewards = np.divide(total, counted[:, None], out=np.zeros_like(total), where=counted[:, None] > 0)
        self._obs = self._observe(self._inner_obs)
        return self._obs, rewards.reshape(b * n).astype(np.float32), np.repeat(ended, n), infos

    def _terminal(self, inner_obs, c: int, i: int) -> np.ndarray:
        """The last observation of slot (c, i): the inner env's, the history, and u_base / u_max
        of the last period (0 where the base failed; the base's input for the final state is
        not computed)."""
        base = np.clip(np.nan_to_num(self._u_base[c, i] / self.u_max), -BASE_CLIP, BASE_CLIP)
        return np.concatenate([np.asarray(inner_obs, dtype=np.float32), self._hist[c, :, i], [base]]).astype(np.float32)

    # ------------------------------------------------------------------ evaluation hooks
    def measurements(self):
        return self.venv.measurements()

    def step_metrics(self):
        return self.venv.step_metrics()

    def record_periods(self, on: bool = True):
        self._record = bool(on)
        self.venv.record_periods(on)

    def period_metrics(self):
        if not self._record:
            raise RuntimeError("period_metrics() needs record_periods(True) before the step")
        return {key: v.copy() for key, v in self._period.items()}


#: ``ResidualVecEnv``: :class:`_Residual` on SB3's ``VecEnvWrapper`` (the ``train`` extra), made on first use
__getattr__ = sb3_vec_env_getattr("ResidualVecEnv", _Residual, "VecEnvWrapper", globals())
