"""Closed-loop simulation of the K-filter backstepping controller: ``simulate``.

Faithful mode (default): the sampling period adapts to the loop gain
``|mu_hat_i| (1 + delta) |d alpha_i2 / d eta_i2|`` (errata E26), ``h = tol / gain``, growing
by at most ``growth`` per step and never above ``h_max``; the input is still quantized once per
sample (eq. 2 memory, errata E1) and held (zero-order hold) while plant, K-filters and adaptive
laws are integrated together by RK4. As ``tol -> 0`` this converges to the continuous-time
design. Fixed mode (``dt=...``): the same with a constant sampling period.

Everything runs in one compiled kernel (:func:`mas_quant_env.controller.kernels.closed_loop_kernel`).
Outputs are recorded on a grid (every ``out_dt`` seconds; in fixed mode every
``round(out_dt/dt)`` samples), with the per-interval maximum of |u| and |Q| so that no spike
between grid points is lost.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .controller.kernels import DIVERGED, OK, STEP_LIMIT, closed_loop_kernel
from .controller.policy import KFilterBackstepping
from .scenario import Scenario

_STATUS = {OK: "ok", DIVERGED: "diverged", STEP_LIMIT: "step limit"}
DEFAULT_WINDOWS = ((0.0, None), (5.0, None), (10.0, None))


@dataclass
class SimulationResult:
    """One closed-loop run. Arrays are on the output grid ``t`` (T,); agents on the last axis.

    Attributes
    ----------
    t, y_r : (T,) time and reference y_r(t)
    y, u, q : (T, N) outputs, control law (32) and quantized input at the grid instants
    u_absmax, q_absmax : (T, N) max |u|, |Q| over all samples since the previous grid point
    mu_hat, z1, z2 : (T, N); theta_hat (T, N, S); theta_hat_ij (T, E, S)
    h_min, n_steps : (T,) smallest sampling period and number of samples in each interval
    switches : (N,) quantizer output changes
    status : "ok", "diverged" (state non-finite or beyond its bound) or "step limit"
    t_end : time reached; total_steps : number of samples; wall_time : seconds (whole batch)
    mode : "adaptive" or "fixed"; dt (fixed) or tol (adaptive)
    """

    t: np.ndarray
    y_r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    q: np.ndarray
    u_absmax: np.ndarray
    q_absmax: np.ndarray
    mu_hat: np.ndarray
    theta_hat: np.ndarray
    theta_hat_ij: np.ndarray
    z1: np.ndarray
    z2: np.ndarray
    h_min: np.ndarray
    n_steps: np.ndarray
    switches: np.ndarray
    status: str
    t_end: float
    total_steps: int
    wall_time: float
    mode: str
    dt: float | None = None
    tol: float | None = None
    tau: tuple = field(default_factory=tuple)

    @property
    def diverged(self) -> bool:
        return self.status != "ok"

    @property
    def bounded(self) -> bool:
        """True if the run reached the horizon with every state inside its bound."""
        return self.status == "ok"

    @property
    def n_agents(self) -> int:
        return self.y.shape[1]

    @property
    def error(self) -> np.ndarray:
        """(T, N) tracking errors y_i - y_r."""
        return self.y - self.y_r[:, None]

    def _mask(self, t0, t1):
        t1 = self.t[-1] if t1 is None else t1
        return (self.t >= t0 - 1e-12) & (self.t <= t1 + 1e-12) & np.isfinite(self.y).all(axis=1)

    def metrics(self, windows=DEFAULT_WINDOWS, rms_window=(10.0, None)) -> dict:
        """Per-agent metrics (arrays of shape (N,)).

        ``max_err_<t0>_<t1>``: max |y_i - y_r| over each window; ``rms_err_<t0>_<t1>``: RMS
        error over ``rms_window``; ``max_u``, ``max_q``: max |u_i|, |Q_i| over all samples;
        ``switches``: quantizer switches; plus ``status`` and ``total_steps``.
        """
        err = np.abs(self.error)
        out = {}
        for t0, t1 in windows:
            if t0 >= self.t[-1] and t0 > 0:
                continue  # window starts after the horizon
            m = self._mask(t0, t1)
            key = f"max_err_{t0:g}_{(self.t[-1] if t1 is None else t1):g}"
            out[key] = err[m].max(axis=0) if m.any() else np.full(self.n_agents, np.nan)
        r0, r1 = rms_window
        if r0 >= self.t[-1]:
            r0 = self.t[-1] / 2.0  # short run: RMS over its second half
        m = self._mask(r0, r1)
        key = f"rms_err_{r0:g}_{(self.t[-1] if r1 is None else r1):g}"
        out[key] = np.sqrt(np.mean(err[m] ** 2, axis=0)) if m.any() else np.full(self.n_agents, np.nan)
        out["max_u"] = np.nanmax(self.u_absmax, axis=0)
        out["max_q"] = np.nanmax(self.q_absmax, axis=0)
        out["switches"] = self.switches.copy()
        out["status"] = self.status
        out["total_steps"] = self.total_steps
        return out

    def metrics_table(self, title: str | None = None, **kw) -> str:
        """Markdown table of :meth:`metrics`, one row per agent."""
        m = self.metrics(**kw)
        keys = [k for k in m if k not in ("status", "total_steps")]
        head = "| agent | " + " | ".join(keys) + " |"
        sep = "|---|" + "---|" * len(keys)
        rows = []
        for i in range(self.n_agents):
            cells = []
            for k in keys:
                v = m[k][i]
                cells.append(f"{int(v)}" if k == "switches" else f"{v:.4g}")
            rows.append(f"| {i + 1} | " + " | ".join(cells) + " |")
        lines = ([f"**{title}**", ""] if title else []) + [head, sep] + rows
        return "\n".join(lines)

    def to_csv(self, path):
        """Write columns ``t, y_r, y_1..y_N, u_1..u_N, Q_1..Q_N`` (one row per grid point)."""
        n = self.n_agents
        cols = (["t", "y_r"] + [f"y_{i + 1}" for i in range(n)] + [f"u_{i + 1}" for i in range(n)]
                + [f"Q_{i + 1}" for i in range(n)])
        data = np.column_stack([self.t, self.y_r, self.y, self.u, self.q])
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
        return path

    def plot(self, path, what: str = "both", title: str | None = None):
        """Save a figure: ``what`` = "outputs" (y_i with y_r, and tracking errors, Figs. 3/5),
        "inputs" (quantized inputs Q_i, Figs. 4/6) or "both". Matplotlib is imported here."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if what not in ("outputs", "inputs", "both"):
            raise ValueError(f"what must be 'outputs', 'inputs' or 'both', got {what!r}")
        panels = {"outputs": 2, "inputs": 1, "both": 3}[what]
        fig, axes = plt.subplots(panels, 1, figsize=(8, 2.6 * panels + 0.6), sharex=True)
        axes = np.atleast_1d(axes)
        k = 0
        if what in ("outputs", "both"):
            ax = axes[k]
            ax.plot(self.t, self.y_r, "k--", lw=1.5, label="$y_r$")
            for i in range(self.n_agents):
                ax.plot(self.t, self.y[:, i], lw=1, label=f"$y_{i + 1}$")
            ax.set_ylabel("output")
            ax.legend(loc="upper right", ncol=self.n_agents + 1, fontsize=8)
            ax = axes[k + 1]
            for i in range(self.n_agents):
                ax.plot(self.t, self.error[:, i], lw=1, label=f"$y_{i + 1}-y_r$")
            ax.set_ylabel("tracking error")
            ax.legend(loc="upper right", ncol=self.n_agents, fontsize=8)
            k += 2
        if what in ("inputs", "both"):
            ax = axes[k]
            for i in range(self.n_agents):
                ax.step(self.t, self.q[:, i], where="post", lw=0.8, label=f"$Q_{i + 1}(u_{i + 1})$")
            qs = self.q[self.t >= min(1.0, self.t[-1] / 2)]
            lim = np.nanmax(np.abs(qs)) if qs.size and np.isfinite(qs).any() else 1.0
            ax.set_ylim(-1.15 * lim, 1.15 * lim)
            ax.set_ylabel("quantized input")
            ax.legend(loc="upper right", ncol=self.n_agents, fontsize=8)
        axes[-1].set_xlabel("t (s)")
        if title:
            axes[0].set_title(title)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return path


def simulate(scenario: Scenario, controller: KFilterBackstepping | None = None,
             horizon: float = 30.0, *, dt: float | None = None, tol: float = 0.4,
             h_max: float = 1e-3, h_init: float = 1e-8, h_min: float = 1e-12,
             growth: float = 1.2, out_dt: float = 1e-3, batch_size: int = 1, rng=None,
             ctrl_bound: float = 1e12, max_steps: int = 500_000_000):
    """Simulate the closed loop of ``scenario`` under ``controller`` (K-filter backstepping).

    Parameters
    ----------
    scenario : Scenario
        Plant, graph, quantizer, reference (a built-in kind; custom Python references cannot
        run in the compiled loop) and disturbance. ``scenario.dt`` is not used here.
    controller : KFilterBackstepping, optional
        Default ``KFilterBackstepping(scenario)`` (Section 4, tau = 6).
    horizon : float
        Simulated time (s), > 0.
    dt : float, optional
        Fixed sampling period (s). If omitted, the faithful adaptive period is used.
    tol : float
        Adaptive mode: target per-sample loop gain h * |mu_hat| (1 + delta) |d alpha_2/d eta_2|
        (0 < tol); smaller is closer to continuous time.
    h_max, h_init, h_min, growth : float
        Adaptive mode: period bounds, first period and growth limit per sample (> 1).
    out_dt : float
        Output grid spacing (s).
    batch_size : int
        Number of independent copies (scenario draws) run by one kernel call.
    rng : int, Generator or sequence of Generators, optional
        Seed for randomized scenarios: one child generator per copy
        (``default_rng(rng).spawn(batch_size)``), or the generators themselves.
    ctrl_bound : float
        A controller state beyond this counts as divergence (the plant uses
        ``scenario.state_bound``).

    Returns
    -------
    SimulationResult, or a list of them if ``batch_size > 1``.
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    if scenario.reference.kind == "custom":
        raise ValueError("simulate() needs a built-in reference kind (paper, sinusoid, constant, "
                         "smooth_step); a custom Python reference cannot run in the compiled loop")
    ctrl = controller if controller is not None else KFilterBackstepping(scenario)
    if not isinstance(ctrl, KFilterBackstepping):
        raise ValueError("controller must be a KFilterBackstepping")
    if ctrl.scenario.graph != scenario.graph or ctrl.n_params != scenario.n_params:
        raise ValueError("controller was built for a different graph / parameter size")
    if not (np.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon must be > 0 (seconds), got {horizon}")
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0 (seconds) or None for the adaptive period, got {dt}")
    for name, val in (("tol", tol), ("h_max", h_max), ("h_init", h_init), ("h_min", h_min),
                      ("out_dt", out_dt)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be > 0, got {val}")
    if not growth > 1.0:
        raise ValueError(f"growth must be > 1, got {growth}")
    if not (isinstance(batch_size, (int, np.integer)) and batch_size >= 1):
        raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
    if dt is None:
        n_out = int(round(horizon / out_dt)) + 1
        horizon = (n_out - 1) * out_dt
        t_grid = np.arange(n_out) * out_dt
    else:
        n_fixed = int(round(horizon / dt))
        stride = max(1, int(round(out_dt / dt)))
        n_out = n_fixed // stride + 1
        t_grid = np.arange(n_out) * stride * dt
    B, N, S, E = int(batch_size), scenario.n_agents, scenario.n_params, scenario.graph.n_edges
    gens = _generators(scenario, rng, B)
    draws = [scenario.sample(g) for g in gens]
    x = np.ascontiguousarray(np.stack([d.x0 for d in draws]))
    theta = np.ascontiguousarray(np.stack([d.theta for d in draws]))
    phi_p = np.ascontiguousarray(np.stack([d.phi for d in draws]))
    w_amp = np.ascontiguousarray(np.stack([d.w_amp for d in draws]))
    w_freq = np.ascontiguousarray(np.stack([d.w_freq for d in draws]))
    w_phase = np.ascontiguousarray(np.stack([d.w_phase for d in draws]))
    C = np.tile(ctrl.initial_state(), (B, 1))
    nan = np.nan
    Y = np.full((B, n_out, N), nan)
    U, QO, UMAX, QMAX, MUH, Z1, Z2 = (np.full((B, n_out, N), nan) for _ in range(7))
    THO = np.full((B, n_out, N, S), nan)
    THEO = np.full((B, n_out, E, S), nan)
    HMIN = np.full((B, n_out), nan)
    NST = np.zeros((B, n_out), dtype=np.int64)
    switches = np.zeros((B, N), dtype=np.int64)
    status = np.zeros(B, dtype=np.int64)
    t_end = np.zeros(B)
    steps = np.zeros(B, dtype=np.int64)
    q = scenario.quantizer
    p0, p1 = q.params
    t0 = time.perf_counter()
    closed_loop_kernel(x, C, scenario.family_codes, theta, phi_p, w_amp, w_freq, w_phase,
                       ctrl.prm, ctrl.phi, ctrl.Gamma, ctrl.Gamma_ij, ctrl.indptr, ctrl.indices,
                       ctrl.weights, scenario.reference.code,
                       np.asarray(scenario.reference.params, dtype=np.float64), q.code, p0, p1,
                       float(horizon), float(dt) if dt is not None else 0.0, float(tol),
                       float(h_init), float(h_min), float(h_max), float(growth), float(out_dt),
                       scenario.state_bound, float(ctrl_bound), int(max_steps),
                       Y, U, QO, UMAX, QMAX, MUH, THO, THEO, Z1, Z2, HMIN, NST,
                       switches, status, t_end, steps)
    wall = time.perf_counter() - t0
    y_r = scenario.reference.evaluate(t_grid)[0]
    res = [SimulationResult(
        t=t_grid, y_r=y_r, y=Y[b], u=U[b], q=QO[b], u_absmax=UMAX[b], q_absmax=QMAX[b],
        mu_hat=MUH[b], theta_hat=THO[b], theta_hat_ij=THEO[b], z1=Z1[b], z2=Z2[b],
        h_min=HMIN[b], n_steps=NST[b], switches=switches[b], status=_STATUS[int(status[b])],
        t_end=float(t_end[b]), total_steps=int(steps[b]), wall_time=wall,
        mode="adaptive" if dt is None else "fixed", dt=dt, tol=None if dt is not None else tol,
        tau=tuple(ctrl.params["tau"].tolist())) for b in range(B)]
    return res[0] if B == 1 else res


def _generators(scenario, rng, B):
    if isinstance(rng, (list, tuple)):
        if len(rng) != B:
            raise ValueError(f"rng: need one Generator per copy ({B}), got {len(rng)}")
        return list(rng)
    if scenario.is_random:
        return np.random.default_rng(rng).spawn(B)
    return [None] * B


def rollout_policy(scenario: Scenario, controller: KFilterBackstepping, horizon: float | None = None,
                   batch_size: int = 1, rng=None):
    """Run ``controller`` as a sampled policy on :class:`~mas_quant_env.core.BatchedSystem`
    (the environments' plant, control period ``scenario.dt``), as on an environment with
    ``u_max=None``: each period the controller gets ``t``, ``y``, ``q`` and the reference rows
    of the pinned agents, exactly the measurements the environments publish.

    Returns a :class:`SimulationResult` (list if ``batch_size > 1``) on the control grid,
    mode ``"policy"``; ``u_absmax``/``q_absmax`` are the per-period values.
    """
    from .core import BatchedSystem

    horizon = scenario.horizon if horizon is None else float(horizon)
    B, N, S, E = int(batch_size), scenario.n_agents, scenario.n_params, scenario.graph.n_edges
    sysm = BatchedSystem(scenario, B)
    gens = _generators(scenario, rng, B)
    sysm.reset(gens if scenario.is_random else None)
    controller.reset(B)
    n_steps = int(round(horizon / scenario.dt))
    pinned = (scenario.graph.pinning > 0).astype(float)
    T = n_steps + 1
    Y, U, Q = (np.full((B, T, N), np.nan) for _ in range(3))
    MU_, Z1, Z2 = (np.full((B, T, N), np.nan) for _ in range(3))
    active = np.ones(B, dtype=bool)
    t0 = time.perf_counter()
    t_end = np.full(B, horizon)
    for k in range(T):
        t = sysm.t.astype(float)
        r, rd, rdd = scenario.reference.evaluate(t)
        ref = np.stack([r, rd, rdd], axis=-1)[:, None, :] * pinned[None, :, None]
        meas = {"t": t, "y": sysm.y.copy(), "q": sysm.q.copy(), "reference": ref}
        u = controller.act(meas)
        Y[active, k] = sysm.y[active]
        U[active, k] = u[active]
        MU_[active, k] = np.stack([controller.state(b)["mu_hat"] for b in range(B)])[active]
        Z1[active, k] = controller.last_info[active, :, 0]
        Z2[active, k] = controller.last_info[active, :, 1]
        if k == n_steps:
            break
        u_safe = np.where(np.isfinite(u), u, 0.0)
        sysm.step(u_safe, active)
        Q[active, k] = sysm.q[active]
        bad = active & (sysm.diverged() | ~np.isfinite(u).all(axis=1))
        t_end[bad] = sysm.t[bad]
        active &= ~bad
        if not active.any():
            break
    wall = time.perf_counter() - t0
    t_grid = np.arange(T) * scenario.dt
    y_r = scenario.reference.evaluate(t_grid)[0]
    out = []
    for b in range(B):
        out.append(SimulationResult(
            t=t_grid, y_r=y_r, y=Y[b], u=U[b], q=Q[b], u_absmax=np.abs(U[b]), q_absmax=np.abs(Q[b]),
            mu_hat=MU_[b], theta_hat=np.full((T, N, S), np.nan), theta_hat_ij=np.full((T, E, S), np.nan),
            z1=Z1[b], z2=Z2[b], h_min=np.full(T, scenario.dt), n_steps=np.ones(T, dtype=np.int64),
            switches=sysm.switches[b].copy(), status="ok" if active[b] else "diverged",
            t_end=float(t_end[b]), total_steps=n_steps, wall_time=wall, mode="policy",
            dt=scenario.dt, tau=tuple(controller.params["tau"].tolist())))
    return out[0] if B == 1 else out
