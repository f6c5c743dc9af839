"""Keyword parsing and the batched step logic shared by the ParallelEnv, the Gymnasium view and
the SB3 VecEnv.

:class:`TrackingBatch` wraps B copies of :class:`~mas_quant_env.core.BatchedSystem` with the
action scaling, observation history, rewards and episode-end rules of the environments. All
per-step work is one compiled call over (B, N) (:mod:`mas_quant_env.step`); resets use the
compiled observation kernel of :mod:`mas_quant_env.observation`.
"""

from __future__ import annotations

import dataclasses
import numbers

import numpy as np

from .core import BatchedSystem
from .observation import OBSERVATION_MODES, ObservationLayout, evaluate, reference_bounds
from .scenario import Scenario
from .step import env_step, env_step_parallel

#: Environment options (not Scenario fields) and their defaults.
ENV_DEFAULTS = {
    "max_cycles": None,  # None: the scenario horizon, 30 s / dt = 3000 steps by default
    "render_mode": None,
    "u_max": 10.0,
    "observation": "output",
    "history": 0,
    "tracking_weight": 1.0,
    "input_weight": 0.01,
}
SCENARIO_FIELDS = tuple(f.name for f in dataclasses.fields(Scenario))
RENDER_MODES = ("human", "rgb_array")


def parse_kwargs(kwargs: dict, extra: dict | None = None):
    """Split constructor keywords into a validated Scenario and a dict of env options.

    Accepts ``scenario`` (a whole :class:`Scenario`), any Scenario field (applied on top of
    it), the keys of :data:`ENV_DEFAULTS` and those of ``extra``. Unknown keys raise TypeError.
    """
    defaults = dict(ENV_DEFAULTS, **(extra or {}))
    allowed = set(defaults) | set(SCENARIO_FIELDS) | {"scenario"}
    unknown = sorted(set(kwargs) - allowed)
    if unknown:
        raise TypeError(f"unknown keyword argument(s) {unknown}; allowed: scenario, any Scenario "
                        f"field {list(SCENARIO_FIELDS)}, and {sorted(defaults)}")
    base = kwargs.get("scenario")
    if base is not None and not isinstance(base, Scenario):
        raise TypeError(f"scenario must be a mas_quant_env.Scenario, got {type(base).__name__}")
    fields = {k: v for k, v in kwargs.items() if k in SCENARIO_FIELDS}
    if base is None:
        scenario = Scenario(**fields)
    else:
        scenario = base.replace(**fields) if fields else base
    opts = {k: kwargs.get(k, v) for k, v in defaults.items()}
    _validate(opts, scenario)
    return scenario, opts


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _validate(o: dict, scenario: Scenario) -> None:
    if o["max_cycles"] is None:
        o["max_cycles"] = scenario.max_steps
    if not (_is_int(o["max_cycles"]) and o["max_cycles"] >= 1):
        raise ValueError(f"max_cycles must be an integer >= 1 (control steps), got {o['max_cycles']!r}")
    o["max_cycles"] = int(o["max_cycles"])
    if o["render_mode"] is not None and o["render_mode"] not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {list(RENDER_MODES)}, got {o['render_mode']!r}")
    u = o["u_max"]
    if u is not None:
        if not (isinstance(u, numbers.Real) and not isinstance(u, bool) and np.isfinite(u) and u > 0):
            raise ValueError(f"u_max must be a finite number > 0 or None (unscaled actions), got {u!r}")
        o["u_max"] = float(u)
    if o["observation"] not in OBSERVATION_MODES:
        raise ValueError(f"observation must be one of {list(OBSERVATION_MODES)}, got {o['observation']!r}")
    if not (_is_int(o["history"]) and o["history"] >= 0):
        raise ValueError(f"history must be an integer >= 0 (past outputs appended), got {o['history']!r}")
    o["history"] = int(o["history"])
    for name in ("tracking_weight", "input_weight"):
        w = o[name]
        if not (isinstance(w, numbers.Real) and not isinstance(w, bool) and np.isfinite(w) and w >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {w!r}")
        o[name] = float(w)


class TrackingBatch:
    """B episodes of the consensus-tracking task, stepped together.

    Parameters
    ----------
    scenario : Scenario
    batch_size : int
    options : dict
        Validated env options from :func:`parse_kwargs`.

    Attributes
    ----------
    system : BatchedSystem
    layout : ObservationLayout
    rngs : list of numpy.random.Generator or None
        One Generator per copy; it drives every random draw of that copy's episodes.
    obs : (B, N, D) float32, err, z1, reward : (B, N) float64
        Results of the last reset/step (overwritten in place; copy before keeping).
    """

    def __init__(self, scenario: Scenario, batch_size: int, options: dict):
        self.scenario = scenario
        self.graph = scenario.graph
        self.options = options
        self.system = BatchedSystem(scenario, batch_size)
        self.batch_size = b = self.system.batch_size
        self.n_agents = n = scenario.n_agents
        self.u_max = options["u_max"]
        self._max_cycles = options["max_cycles"]
        self.layout = ObservationLayout.build(scenario, options["observation"], options["history"],
                                              self.u_max)
        self.rngs = [None] * b
        self.obs = np.zeros((b, n, self.layout.dim), dtype=np.float32)
        self.err = np.zeros((b, n))
        self.z1 = np.zeros((b, n))
        self.reward = np.zeros((b, n))
        self.ref = np.zeros((b, 3))
        self.hist = np.zeros((b, options["history"], n))
        self.diverged = np.zeros(b, dtype=bool)
        self._all_rows = np.arange(b, dtype=np.int64)
        self._pinned = (self.graph.pinning > 0).astype(np.float64)
        g = self.graph
        self._csr = (g.indptr, g.indices, g.weights, np.ascontiguousarray(g.pinning))
        self._u = np.zeros((b, n))
        self._u_scale = -1.0 if self.u_max is None else self.u_max  # <= 0: unscaled
        self._truncated = np.zeros(b, dtype=bool)
        ref = scenario.reference
        self._custom_reference = ref.kind == "custom"
        self._ref_code = ref.code
        self._ref_params = np.asarray(ref.params, dtype=np.float64)
        self._step_args = None

    @property
    def max_cycles(self) -> int:
        """Episode length in control steps (may be changed between episodes)."""
        return self._max_cycles

    @max_cycles.setter
    def max_cycles(self, value):
        if not (_is_int(value) and value >= 1):
            raise ValueError(f"max_cycles must be an integer >= 1 (control steps), got {value!r}")
        self._max_cycles = int(value)
        self._step_args = None

    # ------------------------------------------------------------------ episode control
    def reset(self, indices=None) -> None:
        """Start new episodes in copies ``indices`` (default all) with their own Generators."""
        rows = self._all_rows if indices is None else np.atleast_1d(np.asarray(indices, dtype=np.int64))
        for b in rows:  # once per episode, not on the step path
            if self.rngs[b] is None:
                self.rngs[b] = np.random.default_rng()
        self.system.reset([self.rngs[b] for b in rows], rows)
        self.hist[rows] = self.system.x[rows, None, :, 0]  # pad the past with y(0)
        self.diverged[rows] = False
        self._evaluate(rows)

    def step(self, actions: np.ndarray):
        """Advance every copy one control period with actions (B, N): clipped to [-1, 1] and
        scaled by ``u_max`` into the plant inputs u of eq. (2) (unscaled if ``u_max`` is None).

        One compiled call (:func:`~mas_quant_env.step.env_step`) does the whole step. Returns
        (terminated, truncated) as (B,) bool arrays; results in obs/err/z1/reward. Raises
        ValueError with ``bad_index`` (b, i) set on the error for the first NaN/inf action,
        before any state changes (the views turn it into a message naming the agent).
        """
        a = np.ascontiguousarray(actions, dtype=np.float64)
        if a.shape != (self.batch_size, self.n_agents):
            raise ValueError(f"actions must have shape {(self.batch_size, self.n_agents)}, got {a.shape}")
        sysm, sc = self.system, self.scenario
        if self._custom_reference:  # a Python callable: evaluated here, at the new times
            ref_now = self.ref.copy()
            r, rd, rdd = sc.reference.evaluate((sysm.steps + 1) * sc.dt)
            self.ref[:, 0], self.ref[:, 1], self.ref[:, 2] = r, rd, rdd
        kernel, chunks = sysm.kernel_choice(env_step, env_step_parallel)
        if self._step_args is None:  # every array is updated in place, so built once
            o = self.options
            self._step_args = (self._u_scale, self._u, self.hist, *sysm.kernel_state,
                               sc.state_bound, self._ref_code, self._ref_params, self.ref,
                               *self._csr, o["observation"] == "state", o["tracking_weight"],
                               o["input_weight"], self._max_cycles, self.obs, self.err, self.z1,
                               self.reward, self.diverged, self._truncated)
        bad = kernel(a, *self._step_args, chunks)
        if bad >= 0:
            if self._custom_reference:
                self.ref[:] = ref_now  # a rejected step changes nothing
            b, i = divmod(bad, self.n_agents)
            err = ValueError(f"non-finite action {a[b, i]} (copy {b}, agent_{i})")
            err.bad_index = (b, i)
            raise err
        return self.diverged.copy(), self._truncated.copy()

    def _evaluate(self, rows) -> None:
        sysm = self.system
        r, rd, rdd = self.scenario.reference.evaluate(sysm.t)
        self.ref[:, 0], self.ref[:, 1], self.ref[:, 2] = r, rd, rdd
        o = self.options
        indptr, indices, weights, pinning = self._csr
        evaluate(rows, sysm.x, sysm.q, self.ref, self.hist, indptr, indices, weights, pinning,
                 o["observation"] == "state", self.scenario.state_bound, o["tracking_weight"],
                 o["input_weight"], self.obs, self.err, self.z1, self.reward)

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
        return {"t": sysm.t.astype(np.float64), "y": y, "q": np.nan_to_num(sysm.q, nan=0.0),
                "reference": ref}

    def state(self) -> np.ndarray:
        """Global state (B, 3N + 4): x_i1, x_i2 of every agent, Q_i^-, y_r, y_r', y_r'', t."""
        sysm = self.system
        b = self.batch_size
        bound = self.scenario.state_bound
        x = np.nan_to_num(np.clip(sysm.x.reshape(b, -1), -bound, bound), nan=bound)
        q = np.nan_to_num(np.clip(sysm.q, -3.4e38, 3.4e38), nan=0.0)
        return np.concatenate([x, q, self.ref, sysm.t[:, None]], axis=1).astype(np.float32)

    def state_bounds(self):
        n = self.n_agents
        bound = self.scenario.state_bound
        qb = self.layout.high[6]
        rb = reference_bounds(self.scenario.reference)
        high = np.concatenate([np.full(2 * n, bound), np.full(n, qb), rb, [np.inf]])
        low = -high
        low[-1] = 0.0
        return low.astype(np.float32), high.astype(np.float32)
