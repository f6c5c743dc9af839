"""Keyword parsing and the batched step logic shared by the ParallelEnv, the Gymnasium view and
the SB3 VecEnv.

:class:`TrackingBatch` wraps B copies of :class:`~mas_quant_env.core.BatchedSystem` with the
action scaling, observation history, rewards and episode-end rules of the environments. All
per-step work is one compiled call over (B, N) (:mod:`mas_quant_env.step`); resets use the
compiled observation kernel of :mod:`mas_quant_env.observation`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._compile import KernelArgs, entry_point
from .core import BatchedSystem, check_memory
from .observation import ObservationArrays, ObservationLayout, evaluate, reference_limits
from .options import EnvOptions, check_max_cycles
from .scenario import Scenario
from .step import EpisodeArrays, env_step, env_step_parallel


class NonFiniteActionError(ValueError):
    """A NaN or infinite action; nothing was changed by the step that refused it.

    Attributes
    ----------
    copy, agent : int
        Index of the environment copy and of the agent whose action was refused.
    value : float
    """

    def __init__(self, message: str, copy: int, agent: int, value: float):
        super().__init__(message)
        self.copy, self.agent, self.value = copy, agent, value


@dataclass(frozen=True)
class FrameData:
    """One instant of an episode as a frame shows it (:meth:`TrackingBatch.frame_data`).

    Attributes
    ----------
    t : float
        Simulated time (s).
    y : numpy.ndarray
        (N,) float64 outputs y_i (a copy; not finite after a divergence).
    y_r : float
        Reference y_r(t).
    decision : int
        Decisions (env steps) since the reset.
    """

    t: float
    y: np.ndarray
    y_r: float
    decision: int


class TrackingBatch:
    """B episodes of the consensus-tracking task, stepped together.

    Parameters
    ----------
    scenario : Scenario
    batch_size : int
    options : EnvOptions

    Attributes
    ----------
    system : BatchedSystem
    layout : ObservationLayout
    rngs : list of numpy.random.Generator or None
        One Generator per copy; it drives every random draw of that copy's episodes.
    obs : (B, N, D) float32, err, z1, reward : (B, N) float64
        Results of the last reset/step (overwritten in place; copy before keeping).
    """

    def __init__(self, scenario: Scenario, batch_size: int, options: EnvOptions):
        self.scenario = scenario
        self.graph = g = scenario.graph
        self.options = options
        self.system = BatchedSystem(scenario, batch_size)
        self.batch_size = b = self.system.batch_size
        self.n_agents = n = scenario.n_agents
        self.layout = ObservationLayout.build(
            scenario,
            options.observation,
            options.history,
            options.u_max,
            options.history_signal,
            options.integral_bound if options.integral else None,
            options.preview,
        )
        if options.preview and scenario.reference.kind == "custom":
            raise ValueError(
                f"preview={options.preview} needs a built-in reference (paper, sinusoid, constant, "
                "smooth_step): a custom reference is sampled only at the current time"
            )
        check_memory(
            f"{b} copies of {n} observations of {self.layout.dim} entries",
            b * n * (4.0 * self.layout.dim + 8.0 * (options.history + 5)),
        )
        self.rngs = [None] * b
        self.diverged = np.zeros(b, dtype=bool)
        self._all_rows = np.arange(b, dtype=np.int64)
        self._pinned = (g.pinning > 0).astype(np.float64)
        ref = scenario.reference
        self._custom_reference = ref.kind == "custom"
        #: the kernels' arguments: arrays updated in place, so built once
        self._observed = ObservationArrays(
            ref=np.zeros((b, 3)),
            hist=np.zeros((b, options.history, n)),
            indptr=g.indptr,
            indices=g.indices,
            weights=g.weights,
            pinning=np.ascontiguousarray(g.pinning),
            state_mode=options.observation == "state",
            bound=scenario.state_bound,
            w_track=options.tracking_weight,
            w_input=options.input_weight,
            history_z1=options.history_signal == "z1",
            hist_bound=self.layout.history_bound,
            consensus_reward=options.reward == "consensus",
            z1_scale=1.0 / (g.in_degree + g.pinning),
            obs=np.zeros((b, n, self.layout.dim), dtype=np.float32),
            err=np.zeros((b, n)),
            z1=np.zeros((b, n)),
            reward=np.zeros((b, n)),
        )
        self.action_repeat = k = options.action_repeat
        self._episode = EpisodeArrays(
            u=np.zeros((b, n)),
            action_bound=options.action_bound,
            input_scale=options.input_scale,
            repeat=k,
            ref_code=ref.code,
            ref_params=np.asarray(ref.params, dtype=np.float64),
            ref_seq=np.zeros((b, k if self._custom_reference else 0, 3)),
            max_cycles=options.episode_steps(scenario),
            diverged=self.diverged,
            truncated=np.zeros(b, dtype=bool),
            period_y=np.zeros((0, 0, 0)),
            period_q=np.zeros((0, 0, 0)),
        )
        #: KernelArgs of (episode, plant, observed, lanes) and the step kernel's entry point for
        #: them, built on first use (and again when an argument group changes)
        self._kernel_args = self._kernel = None
        #: the integral entry's state I_i (B, N), or None without ``integral``
        self._integral = np.zeros((b, n)) if options.integral else None
        self._preview_steps = np.arange(1, options.preview + 1) * self.decision_period
        #: whether the observations have entries :meth:`_observe_appended` writes
        self._appended = options.integral or options.preview > 0
        o = self._observed
        self.obs, self.err, self.z1, self.reward, self.ref, self.hist = o.obs, o.err, o.z1, o.reward, o.ref, o.hist

    def __getstate__(self):
        # the KernelArgs and the entry point belong to this batch's arrays: a copy or an
        # unpickled batch builds its own at its first step
        return {**self.__dict__, "_kernel_args": None, "_kernel": None}

    @property
    def max_cycles(self) -> int:
        """Episode length in decisions (may be changed between episodes)."""
        return self._episode.max_cycles

    @max_cycles.setter
    def max_cycles(self, value):
        self._episode = self._episode._replace(max_cycles=check_max_cycles(value))
        self._kernel_args = self._kernel = None

    def record_periods(self, on: bool = True) -> None:
        """Record y_i and Q_i after every plant period of a decision (read by
        :meth:`period_metrics`); off by default, as it costs memory traffic on every step."""
        shape = (self.batch_size, self.action_repeat, self.n_agents) if on else (0, 0, 0)
        self._episode = self._episode._replace(period_y=np.full(shape, np.nan), period_q=np.full(shape, np.nan))
        self._kernel_args = self._kernel = None

    def period_metrics(self) -> dict:
        """``y`` and ``q`` (B, action_repeat, N): the outputs and quantized inputs after each plant
        period of the last decision (NaN after a diverging period); needs :meth:`record_periods`."""
        e = self._episode
        if e.period_y.shape[0] == 0:
            raise RuntimeError("period_metrics() needs record_periods(True) before the step")
        return {"y": e.period_y.copy(), "q": e.period_q.copy()}

    # ------------------------------------------------------------------ episode control
    def reset(self, indices=None) -> None:
        """Start new episodes in copies ``indices`` (default all) with their own Generators."""
        rows = self._all_rows if indices is None else np.atleast_1d(np.asarray(indices, dtype=np.int64))
        for b in rows:  # once per episode, not on the step path
            if self.rngs[b] is None:
                self.rngs[b] = np.random.default_rng()
        self.system.reset([self.rngs[b] for b in rows], rows)
        self.diverged[rows] = False
        if self.options.history_signal == "z1":  # pad the past with z1(0)
            self._evaluate(rows)
            self.hist[rows] = self.z1[rows, None, :]
        else:  # pad the past with y(0)
            self.hist[rows] = self.system.x[rows, None, :, 0]
        self._evaluate(rows)
        if self._appended:
            if self._integral is not None:
                self._integral[rows] = 0.0
            self._observe_appended(rows)

    def step(self, actions: np.ndarray, copy: bool = True):
        """Advance every copy one decision (``action_repeat`` control periods) with actions
        (B, N): clipped to [-1, 1] and scaled by ``u_max`` into the plant inputs u of eq. (2)
        (unscaled if ``u_max`` is None).

        One compiled call (:func:`~mas_quant_env.step.env_step`) does the whole step. Returns
        (terminated, truncated) as (B,) bool arrays (with ``copy=False`` the batch's own, valid
        until the next step or reset); results in obs/err/z1/reward. Raises
        :class:`NonFiniteActionError` for the first NaN/inf action, and ValueError for a custom
        reference value that is not finite or beyond ``state_bound``, before any state changes.
        """
        a = np.ascontiguousarray(actions, dtype=np.float64)
        if a.shape != (self.batch_size, self.n_agents):
            raise ValueError(f"actions must have shape {(self.batch_size, self.n_agents)}, got {a.shape}")
        if not a.flags.aligned:  # the compiled entry point takes aligned arrays only
            a = a.copy()
        sysm, sc = self.system, self.scenario
        if self._custom_reference:  # a Python callable: evaluated here, at the new times
            ref_now = self.ref.copy()
            seq = self._episode.ref_seq
            for j in range(self.action_repeat):
                self._set_custom_reference((sysm.steps + 1 + j) * sc.dt, ref_now)
                seq[:, j] = self.ref
        kernel, how = sysm.kernel_choice(env_step, env_step_parallel)
        if self._kernel is None:
            self._kernel_args = KernelArgs(tuple(self._episode), sysm.plant_args, tuple(self._observed), sysm.lanes)
            self._kernel = entry_point(kernel, a, self._kernel_args, how, 0, self.batch_size)
        bad = self._kernel(a, self._kernel_args, how, 0, self.batch_size)
        if bad >= 0:
            if self._custom_reference:
                self.ref[:] = ref_now  # a rejected step changes nothing
            b, i = divmod(bad, self.n_agents)
            raise NonFiniteActionError(f"non-finite action {a[b, i]} (copy {b}, agent_{i})", b, i, float(a[b, i]))
        if self._appended:  # off the default step path
            if self._integral is not None:
                bound = self.options.integral_bound
                np.clip(self._integral + self.decision_period * self.z1, -bound, bound, out=self._integral)
            self._observe_appended(slice(None))
        if copy:
            return self.diverged.copy(), self._episode.truncated.copy()
        return self.diverged, self._episode.truncated

    def _set_custom_reference(self, t, previous) -> None:
        """Evaluate a custom (Python) reference at times t (B,) into ``ref``; values that are not
        finite or beyond ``state_bound`` raise ValueError with ``ref`` restored to ``previous``."""
        r = np.array(self.scenario.reference.evaluate(t), dtype=np.float64).T  # (B, 3)
        bound = self.scenario.state_bound
        bad = ~(np.abs(r) <= bound).all(axis=1)
        if bad.any():
            b = int(np.flatnonzero(bad)[0])
            self.ref[:] = previous
            raise ValueError(
                f"the custom reference returned (y_r, y_r', y_r'') = {tuple(r[b].tolist())} "
                f"at t = {t[b]:g} s (copy {b}); its values must be finite and within "
                f"state_bound = {bound:g}"
            )
        self.ref[:] = r

    def _observe_appended(self, rows) -> None:
        """Write the entries the compiled kernels do not build, for copies ``rows``: the
        integral I_i of z_i1 (``integral``) and h_i y_r at the next ``preview`` decision
        instants (called only with one of these options)."""
        lay = self.layout
        if self._integral is not None:
            self.obs[rows, :, lay.integral_index] = self._integral[rows]
        if lay.preview:
            t = self.system.t[rows, None] + self._preview_steps  # (rows, k)
            y_r = self.scenario.reference.evaluate(t)[0]
            self.obs[rows, :, lay.preview_index :] = self.graph.pinning[None, :, None] * y_r[:, None, :]

    def _evaluate(self, rows) -> None:
        sysm = self.system
        if self._custom_reference:
            self._set_custom_reference(sysm.t, self.ref.copy())
        else:
            r, rd, rdd = self.scenario.reference.evaluate(sysm.t)
            self.ref[:, 0], self.ref[:, 1], self.ref[:, 2] = r, rd, rdd
        evaluate(rows, sysm.x, sysm.q, tuple(self._observed))

    # ------------------------------------------------------------------ accessors
    def measurements(self) -> dict:
        """What each agent measures and broadcasts (float64 copies, leading axis B).

        ``t`` (B,), ``y`` (B, N) outputs, ``q`` (B, N) quantized input applied over the last
        period, ``reference`` (B, N, 3) = [y_r, y_r', y_r''] for pinned agents, 0 otherwise.
        After a divergence, y is clipped to ``state_bound`` as in the observations (NaN reads
        as +bound) and q is made finite, so no NaN or inf leaves the environment.
        """
        sysm = self.system
        bound = self.scenario.state_bound
        ref = self.ref[:, None, :] * self._pinned[None, :, None]
        y = np.clip(np.nan_to_num(sysm.x[:, :, 0], nan=bound), -bound, bound)
        return {"t": sysm.t.astype(np.float64), "y": y, "q": np.nan_to_num(sysm.q, nan=0.0), "reference": ref}

    def state(self) -> np.ndarray:
        """Global state (B, 3N + 4): x_i1, x_i2 of every agent, Q_i^-, y_r, y_r', y_r'', t."""
        sysm = self.system
        b = self.batch_size
        bound = self.scenario.state_bound
        x = np.nan_to_num(np.clip(sysm.x.reshape(b, -1), -bound, bound), nan=bound)
        q = np.nan_to_num(np.clip(sysm.q, -3.4e38, 3.4e38), nan=0.0)
        return np.concatenate([x, q, self.ref, sysm.t[:, None]], axis=1).astype(np.float32)

    @property
    def decision_period(self) -> float:
        """Simulated time of one decision (env step): ``dt * action_repeat`` (s)."""
        return self.scenario.dt * self.action_repeat

    @property
    def episode_seconds(self) -> float:
        """Simulated time of a whole episode: ``max_cycles`` decisions (s)."""
        return self.max_cycles * self.action_repeat * self.scenario.dt

    def frame_data(self, copy: int = 0) -> FrameData:
        """What a frame of copy ``copy`` shows now: time, outputs, reference, decisions."""
        sysm = self.system
        return FrameData(
            t=float(sysm.t[copy]),
            y=sysm.x[copy, :, 0].copy(),
            y_r=float(self.ref[copy, 0]),
            decision=int(sysm.steps[copy]) // self.action_repeat,
        )

    def initial_frame_data(self) -> FrameData:
        """The scenario's starting outputs and y_r(0), as a frame shows them before any reset."""
        sc = self.scenario
        return FrameData(t=0.0, y=np.asarray(sc.y0, dtype=float), y_r=float(sc.reference.evaluate(0.0)[0]), decision=0)

    def state_bounds(self):
        """(low, high) float32 of :meth:`state`; t is bounded by the episode length."""
        n = self.n_agents
        bound = self.scenario.state_bound
        qb = self.layout.high[6]
        rb = reference_limits(self.scenario)
        t_max = self.episode_seconds
        high = np.concatenate([np.full(2 * n, bound), np.full(n, qb), rb, [t_max]])
        low = -high
        low[-1] = 0.0
        return low.astype(np.float32), high.astype(np.float32)
