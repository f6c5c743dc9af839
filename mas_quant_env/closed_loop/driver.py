"""``simulate``: the closed loop of a scenario under the K-filter backstepping controller.

Faithful mode (default): the sampling period adapts to the loop gain
``|mu_hat_i| (1 + delta) |d alpha_i2 / d eta_i2|`` (errata E26), ``h = tol / gain``, growing
by at most ``growth`` per step and never above ``h_max``; the input is still quantized once per
sample (eq. 2 memory, errata E1) and held (zero-order hold) while plant, K-filters and adaptive
laws are integrated together by RK4. As ``tol -> 0`` this converges to the continuous-time
design. Fixed mode (``dt=...``): the same with a constant sampling period.

Everything runs in one compiled kernel (:func:`.kernel.run_copies`). Outputs are
recorded on a grid (every ``out_dt`` seconds; in fixed mode every ``round(out_dt/dt)``
samples), with the per-interval maximum of abs(u) and abs(Q) so that no spike between grid points is
lost.
"""

from __future__ import annotations

import time

import numpy as np

from ..controller import KFilterBackstepping
from ..quantizer import HYSTERESIS, LOGARITHMIC, HysteresisQuantizer
from ..scenario import Scenario
from .kernel import DIVERGED, OK, STEP_LIMIT, LoopPlant, LoopSettings, Outcome, Trace, loop_scratch, run_copies
from .result import SimulationResult, SimulationResults

_STATUS = {OK: "ok", DIVERGED: "diverged", STEP_LIMIT: "step limit"}


def simulate(
    scenario: Scenario,
    controller: KFilterBackstepping | None = None,
    horizon: float = 30.0,
    *,
    dt: float | None = None,
    tol: float = 0.4,
    h_max: float = 1e-3,
    h_init: float = 1e-8,
    h_min: float = 1e-12,
    growth: float = 1.2,
    out_dt: float = 1e-3,
    batch_size: int | None = None,
    rng=None,
    ctrl_bound: float = 1e12,
    max_steps: int = 500_000_000,
):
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
        Adaptive mode: target per-sample loop gain h * abs(mu_hat) (1 + delta) abs(d alpha_2/d eta_2)
        (0 < tol); smaller is closer to continuous time.
    h_max, h_init, h_min, growth : float
        Adaptive mode: period bounds, first period and growth limit per sample (> 1).
    out_dt : float
        Output grid spacing (s).
    batch_size : int, optional
        None (default): one run, one :class:`SimulationResult`. An integer B >= 1: B
        independent copies (scenario draws) run by one kernel call, returned as
        :class:`SimulationResults` (a list of B results, also for B = 1).
    rng : int, Generator or sequence of Generators, optional
        Seed for randomized scenarios: one child generator per copy
        (``default_rng(rng).spawn(B)``), or the generators themselves (one per copy).
    ctrl_bound : float
        A controller state beyond this counts as divergence (the plant uses
        ``scenario.state_bound``).
    max_steps : int
        Most samples per copy; a run that needs more ends with status "step limit".

    Returns
    -------
    SimulationResult if ``batch_size`` is None, else SimulationResults.
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    if scenario.reference.kind == "custom":
        raise ValueError(
            "simulate() needs a built-in reference kind (paper, sinusoid, constant, "
            "smooth_step); a custom Python reference cannot run in the compiled loop"
        )
    ctrl = controller if controller is not None else KFilterBackstepping(scenario)
    if not isinstance(ctrl, KFilterBackstepping):
        raise ValueError("controller must be a KFilterBackstepping")
    if ctrl.scenario.graph != scenario.graph or ctrl.n_params != scenario.n_params:
        raise ValueError("controller was built for a different graph / parameter size")
    if not (np.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon must be > 0 (seconds), got {horizon}")
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0 (seconds) or None for the adaptive period, got {dt}")
    for name, val in (("tol", tol), ("h_max", h_max), ("h_init", h_init), ("h_min", h_min), ("out_dt", out_dt)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be > 0, got {val}")
    if not growth > 1.0:
        raise ValueError(f"growth must be > 1, got {growth}")
    B = check_batch_size(batch_size)
    if dt is None:
        n_out = int(round(horizon / out_dt)) + 1
        horizon = (n_out - 1) * out_dt
        t_grid = np.arange(n_out) * out_dt
    else:
        n_fixed = int(round(horizon / dt))
        stride = max(1, int(round(out_dt / dt)))
        n_out = n_fixed // stride + 1
        t_grid = np.arange(n_out) * stride * dt
    N, S, E = scenario.n_agents, scenario.n_params, scenario.graph.n_edges
    plant = _draw_plant(scenario, generators(scenario, rng, B))
    C = np.tile(ctrl.initial_state(), (B, 1))

    def nan(*shape):
        return np.full(shape, np.nan)

    trace = Trace(
        y=nan(B, n_out, N),
        u=nan(B, n_out, N),
        q=nan(B, n_out, N),
        u_absmax=nan(B, n_out, N),
        q_absmax=nan(B, n_out, N),
        mu_hat=nan(B, n_out, N),
        theta_hat=nan(B, n_out, N, S),
        theta_hat_ij=nan(B, n_out, E, S),
        z1=nan(B, n_out, N),
        z2=nan(B, n_out, N),
        h_min=nan(B, n_out),
        n_steps=np.zeros((B, n_out), dtype=np.int64),
    )
    out = Outcome(
        switches=np.zeros((B, N), dtype=np.int64),
        status=np.zeros(B, dtype=np.int64),
        t_end=np.zeros(B),
        total_steps=np.zeros(B, dtype=np.int64),
    )
    q = scenario.quantizer
    p0, p1 = q.params
    cfg = LoopSettings(
        ref_kind=int(scenario.reference.code),
        ref_params=np.asarray(scenario.reference.params, dtype=np.float64),
        q_code=int(q.code),
        q_p0=float(p0),
        q_p1=float(p1),
        psi_max=_input_gain_bound(q.code, p0, p1),
        horizon=float(horizon),
        fixed_dt=float(dt) if dt is not None else 0.0,
        tol=float(tol),
        h_init=float(h_init),
        h_min=float(h_min),
        h_max=float(h_max),
        growth=float(growth),
        out_dt=float(out_dt),
        state_bound=float(scenario.state_bound),
        ctrl_bound=float(ctrl_bound),
        max_steps=int(max_steps),
    )
    t0 = time.perf_counter()
    run_copies(plant, C, ctrl.arrays, cfg, trace, out, loop_scratch(plant.x.shape[1], plant.theta.shape[2], C.shape[1]))
    wall = time.perf_counter() - t0
    y_r = scenario.reference.evaluate(t_grid)[0]
    res = SimulationResults(
        SimulationResult(
            t=t_grid,
            y_r=y_r,
            **{f: a[b] for f, a in zip(Trace._fields, trace)},
            switches=out.switches[b],
            status=_STATUS[int(out.status[b])],
            t_end=float(out.t_end[b]),
            total_steps=int(out.total_steps[b]),
            wall_time=wall,
            mode="adaptive" if dt is None else "fixed",
            dt=dt,
            tol=None if dt is not None else tol,
            tau=tuple(ctrl.params["tau"].tolist()),
        )
        for b in range(B)
    )
    return res[0] if batch_size is None else res


def _input_gain_bound(code, p0, p1) -> float:
    """psi_max >= Q/u: 1 + delta for the sector quantizers (Remark 3), 1 otherwise."""
    if code in (HYSTERESIS, LOGARITHMIC):
        return 1.0 + HysteresisQuantizer(p0, p1).delta
    return 1.0


def _draw_plant(scenario, gens) -> LoopPlant:
    """One ``scenario.sample`` per copy, stacked (once per run, not on the hot path)."""
    draws = [scenario.sample(g) for g in gens]

    def stack(name):
        return np.ascontiguousarray(np.stack([getattr(d, name) for d in draws]))

    return LoopPlant(
        x=stack("x0"),
        family=scenario.family_codes,
        theta=stack("theta"),
        phi=stack("phi"),
        w_amp=stack("w_amp"),
        w_freq=stack("w_freq"),
        w_phase=stack("w_phase"),
    )


def check_batch_size(batch_size) -> int:
    """B from ``batch_size``: None means one run; else an integer >= 1."""
    if batch_size is None:
        return 1
    if isinstance(batch_size, bool) or not (isinstance(batch_size, (int, np.integer)) and batch_size >= 1):
        raise ValueError(f"batch_size must be None or an integer >= 1, got {batch_size!r}")
    return int(batch_size)


def generators(scenario, rng, B):
    """One numpy Generator per copy (None for deterministic scenarios)."""
    if isinstance(rng, (list, tuple)):
        if len(rng) != B:
            raise ValueError(f"rng: need one Generator per copy ({B}), got {len(rng)}")
        return list(rng)
    if scenario.is_random:
        return np.random.default_rng(rng).spawn(B)
    return [None] * B
