"""The compiled closed loop: plant (eq. 1) + K-filters (3) + adaptive laws (30), (33), B copies.

Integrated together with RK4 over each sampling period, the quantized input Q held (zero-order
hold). At each sampling instant the control law (32) is evaluated, quantized with memory
(eq. 2, errata E1) once, and held. The period is fixed, or adapted to the loop gain
``|mu_hat_i| (1 + delta) |d alpha_i2 / d eta_i2|`` (errata E26): ``h = tol / gain``, limited
by ``h_max`` and by a growth factor per step.

:func:`run_copies` reads as one sampling period per pass, each step an inlined helper:
:func:`sample_instant`, :func:`record`, :func:`adaptive_period`, :func:`rk4_stage` with
:func:`loop_rhs`, :func:`rk4_combine`. Its
arguments are grouped in named tuples (:class:`LoopPlant`, :class:`LoopSettings`,
:class:`Trace`, :class:`Outcome`, :class:`LoopScratch` and the controller's
:class:`~mas_quant_env.controller.layout.ControllerArrays`), each built in one place.
The caller allocates the work arrays (:func:`loop_scratch`) and hands them to
:func:`run_copies`, which borrows them: its hot loop counts no references (see
:func:`mas_quant_env._compile.njit`). It is called from Python, not from a compiled entry point:
numba optimizes and generates a callee's machine code again inside every compiled caller, which
for this kernel would be seconds of the first run's compilation.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._compile import njit
from ..controller.backstepping import inputs_unpacked, rhs_unpacked
from ..controller.layout import MU, P_H, TH, THE, controller_scratch
from ..core import copy_diverged, disturbance_at, plant_rhs_w
from ..quantizer import quantize
from ..reference import reference_eval

#: run status codes (:attr:`Outcome.status`)
OK, DIVERGED, STEP_LIMIT = 0, 1, 2


class LoopPlant(NamedTuple):
    """The plant of every copy (leading axis B), as drawn by ``Scenario.sample``; or of one
    copy (:func:`copy_plant`, the same fields without the B axis)."""

    x: np.ndarray  # (B, N, 2) state, updated in place
    family: np.ndarray  # (N,) model family codes
    theta: np.ndarray  # (B, N, S) unknown parameters theta_i
    phi: np.ndarray  # (B, N) input gains phi_i
    w_amp: np.ndarray  # (B, N, 2, K) disturbance tables (Assumption 3)
    w_freq: np.ndarray
    w_phase: np.ndarray


class LoopSettings(NamedTuple):
    """Reference, quantizer and sampling settings of one kernel call (scalars, one array)."""

    ref_kind: int  # built-in reference code
    ref_params: np.ndarray  # its parameters
    q_code: int  # quantizer code (eq. 2 or an ablation)
    q_p0: float  # (rho, eps) or (step, -)
    q_p1: float
    psi_max: float  # bound on Q/u: 1 + delta for the sector quantizers (Remark 3), else 1
    horizon: float  # s
    fixed_dt: float  # > 0: fixed sampling period; 0: adaptive
    tol: float  # adaptive: target per-sample loop gain
    h_init: float
    h_min: float
    h_max: float
    growth: float
    out_dt: float  # output grid spacing (s)
    state_bound: float  # plant divergence bound
    ctrl_bound: float  # controller-state divergence bound
    max_steps: int


class Trace(NamedTuple):
    """Outputs on the grid, (B, n_out, ...), pre-filled with NaN (n_steps with 0).

    Field names are those of :class:`~mas_quant_env.closed_loop.SimulationResult`.
    """

    y: np.ndarray  # (B, T, N)
    u: np.ndarray
    q: np.ndarray
    u_absmax: np.ndarray
    q_absmax: np.ndarray
    mu_hat: np.ndarray
    theta_hat: np.ndarray  # (B, T, N, S)
    theta_hat_ij: np.ndarray  # (B, T, E, S)
    z1: np.ndarray
    z2: np.ndarray
    h_min: np.ndarray  # (B, T)
    n_steps: np.ndarray  # (B, T) int64


class Outcome(NamedTuple):
    """Per-copy totals written at the end of a run."""

    switches: np.ndarray  # (B, N) int64 quantizer output changes
    status: np.ndarray  # (B,) int64 OK, DIVERGED or STEP_LIMIT
    t_end: np.ndarray  # (B,) time reached
    total_steps: np.ndarray  # (B,) int64 samples


@njit(cache=True, inline="always")
def copy_plant(plant, b):
    """Copy b's :class:`LoopPlant` (views)."""
    return LoopPlant(
        plant.x[b], plant.family, plant.theta[b], plant.phi[b], plant.w_amp[b], plant.w_freq[b], plant.w_phase[b]
    )


@njit(cache=True, borrow=True)
def reference_rows(ref_kind, ref_params, t, prm, N, ref):
    """Reference rows: (y_r, y_r', y_r'') for pinned agents (h_i > 0), zeros otherwise."""
    r, rd, rdd = reference_eval(ref_kind, ref_params, t)
    for i in range(N):
        if prm[i, P_H] > 0.0:
            ref[i, 0] = r
            ref[i, 1] = rd
            ref[i, 2] = rdd
        else:
            ref[i, 0] = 0.0
            ref[i, 1] = 0.0
            ref[i, 2] = 0.0


@njit(cache=True, inline="always")
def time_rows(t, seen, ref_kind, ref_params, prm, ref, w_amp, w_freq, w_phase, w):
    """The reference rows ``ref`` and the disturbance ``w`` (N, 2) at time t, evaluated only if
    t is not the time ``seen[0]`` they hold: RK4's two middle stages share a time, and so do its
    last stage and the next sampling instant."""
    if t != seen[0]:
        reference_rows(ref_kind, ref_params, t, prm, ref.shape[0], ref)
        disturbance_at(w_amp, w_freq, w_phase, t, w)
        seen[0] = t


@njit(cache=True, inline="always")
def loop_rhs(
    t,
    x,
    C,
    q,
    ref_kind,
    ref_params,
    y,
    ref,
    info_s,
    dx,
    dC,
    family,
    theta,
    phi,
    w_amp,
    w_freq,
    w_phase,
    w,
    seen,
    prm,
    gains,
    gam,
    gamE,
    indptr,
    indices,
    weights,
    msg,
    w1,
    v,
):
    """d/dt of one copy's plant (eq. 1) and controller state at (t, x, C), Q = q held.

    After ``dC`` come the fields of the copy's :func:`copy_plant` (family ... w_phase), the
    disturbance and its time (:func:`time_rows`), the fields of the
    :class:`~mas_quant_env.controller.layout.ControllerArrays` (``gains`` is its ``phi``) and of
    the controller's scratch (msg, w1, v): locals read once per run, not fields of a tuple read
    per stage. y, ref, info_s are scratch."""
    N = x.shape[0]
    for i in range(N):
        y[i] = x[i, 0]
    time_rows(t, seen, ref_kind, ref_params, prm, ref, w_amp, w_freq, w_phase, w)
    rhs_unpacked(y, q, C, ref, prm, family, gains, gam, gamE, indptr, indices, weights, msg, w1, v, dC, info_s)
    plant_rhs_w(x, q, family, theta, phi, w, dx)


@njit(cache=True, inline="always")
def sample_instant(
    t,
    x,
    C,
    cfg,
    ref_params,
    y,
    ref,
    u,
    info,
    dC0,
    qm,
    umax,
    qmax,
    switches,
    prm,
    family,
    gains,
    gam,
    gamE,
    indptr,
    indices,
    weights,
    msg,
    w1,
    v,
    w_amp,
    w_freq,
    w_phase,
    w,
    seen,
):
    """Sampling instant t_k of one copy: control law (32) into u with the neighbours'
    Q^{k-1} = qm (E25), then quantized once with memory (eq. 2, E1) into qm; ``switches`` (N,)
    and the |u|, |Q| maxima updated. Returns False if an input is non-finite. The arguments
    after ``switches`` are the controller's arrays and scratch and the plant's disturbance, as in
    :func:`loop_rhs`."""
    N = x.shape[0]
    for i in range(N):
        y[i] = x[i, 0]
    time_rows(t, seen, cfg.ref_kind, ref_params, prm, ref, w_amp, w_freq, w_phase, w)
    inputs_unpacked(y, qm, C, ref, prm, family, gains, gam, gamE, indptr, indices, weights, msg, w1, v, dC0, info, u)
    finite = True
    for i in range(N):
        if not np.isfinite(u[i]):
            finite = False
        qn = quantize(cfg.q_code, u[i], qm[i], cfg.q_p0, cfg.q_p1)  # eq. (2), memory once per sample
        if qn != qm[i]:
            switches[i] += 1
        qm[i] = qn
        au = np.abs(u[i])
        if au > umax[i]:
            umax[i] = au
        aq = np.abs(qn)
        if aq > qmax[i]:
            qmax[i] = aq
    return finite


@njit(cache=True, inline="always")
def record(b, m, x, C, u, qm, umax, qmax, info, trace, hmin_acc, nst_acc):
    """Write grid row m of copy b (:class:`Trace`) and restart the per-interval maxima."""
    N = x.shape[0]
    S = trace.theta_hat.shape[3]
    E = trace.theta_hat_ij.shape[2]
    mu0, th0, the0 = MU(N, S, E), TH(N, S), THE(N, S)
    for i in range(N):
        trace.y[b, m, i] = x[i, 0]
        trace.u[b, m, i] = u[i]
        trace.q[b, m, i] = qm[i]
        trace.u_absmax[b, m, i] = umax[i]
        trace.q_absmax[b, m, i] = qmax[i]
        trace.mu_hat[b, m, i] = C[mu0 + i]
        trace.z1[b, m, i] = info[i, 0]
        trace.z2[b, m, i] = info[i, 1]
        umax[i] = 0.0
        qmax[i] = 0.0
        for s in range(S):
            trace.theta_hat[b, m, i, s] = C[th0 + i * S + s]
    for e in range(E):
        for s in range(S):
            trace.theta_hat_ij[b, m, e, s] = C[the0 + e * S + s]
    trace.h_min[b, m] = hmin_acc
    trace.n_steps[b, m] = nst_acc


@njit(cache=True, inline="always")
def adaptive_period(t, m, h_prev, C, dC0, info, cfg, mu0):
    """Next sampling period from the loop gain (errata E26) and the next grid point m.

    Returns ``(h, h_free)``: the period to take and the one before landing on the grid (the
    growth limit of the next period refers to ``h_free``).
    """
    L = 0.0
    for i in range(info.shape[0]):
        # |mu_hat_i| one period ahead (it moves fast in the first instants) times
        # |d alpha_i2 / d eta_i2| times the bound 1 + delta on Q/u (errata E26)
        gi = (np.abs(C[mu0 + i]) + h_prev * np.abs(dC0[mu0 + i])) * np.abs(info[i, 5])
        if gi > L:
            L = gi
    L *= cfg.psi_max
    h = cfg.h_max
    if L > 0.0 and cfg.tol / L < h:
        h = cfg.tol / L
    if h > cfg.growth * h_prev:
        h = cfg.growth * h_prev
    if h < cfg.h_min:
        h = cfg.h_min
    h_free = h
    rem = m * cfg.out_dt - t  # land on the output grid without tiny remainders
    if rem <= h * (1.0 + 1e-9):
        h = rem
    elif rem < 2.0 * h:
        h = 0.5 * rem
    return h, h_free


@njit(cache=True, inline="always")
def rk4_stage(stage, t, h, x, C, kx, kC, xs, Cs):
    """The state (xs, Cs) and time of RK4 stage ``stage`` (0-3) over [t, t + h], from x, C and
    the slopes kx, kC of the earlier stages; returns the stage time."""
    N, nc = x.shape[0], C.shape[0]
    if stage == 0:
        for i in range(N):
            xs[i, 0] = x[i, 0]
            xs[i, 1] = x[i, 1]
        for n in range(nc):
            Cs[n] = C[n]
        return t
    c = 0.5 * h if stage < 3 else h
    for i in range(N):
        xs[i, 0] = x[i, 0] + c * kx[stage - 1, i, 0]
        xs[i, 1] = x[i, 1] + c * kx[stage - 1, i, 1]
    for n in range(nc):
        Cs[n] = C[n] + c * kC[stage - 1, n]
    return t + c


@njit(cache=True, inline="always")
def rk4_combine(h, x, C, kx, kC):
    """x, C advanced by the RK4 step of size h with stage slopes kx (4, N, 2), kC (4, nc)."""
    for i in range(x.shape[0]):
        for cc in range(2):
            x[i, cc] += h / 6.0 * (kx[0, i, cc] + 2.0 * kx[1, i, cc] + 2.0 * kx[2, i, cc] + kx[3, i, cc])
    for n in range(C.shape[0]):
        C[n] += h / 6.0 * (kC[0, n] + 2.0 * kC[1, n] + 2.0 * kC[2, n] + kC[3, n])


@njit(cache=True, inline="always")
def controller_out_of_bounds(C, bound):
    """True if a controller state is beyond ``bound`` or non-finite."""
    for n in range(C.shape[0]):
        if not np.abs(C[n]) <= bound:  # catches NaN too
            return True
    return False


class LoopScratch(NamedTuple):
    """The work arrays of :func:`run_copies` for N agents and nc controller states, allocated
    in Python by :func:`loop_scratch` (a borrowing function allocates nothing)."""

    msg: np.ndarray  # the controller's scratch (ControllerScratch)
    w1: np.ndarray
    v: np.ndarray
    y: np.ndarray  # (N,) outputs
    u: np.ndarray  # (N,) control law (32)
    qm: np.ndarray  # (N,) Q held, Q^- at the next instant
    umax: np.ndarray  # (N,) |u|, |Q| maxima since the last grid row
    qmax: np.ndarray
    q_before: np.ndarray  # (N,) Q before the instant
    ref: np.ndarray  # (N, 3) reference rows
    info: np.ndarray  # (N, 7) at the sampling instant; info_s at an RK4 stage
    info_s: np.ndarray
    dC0: np.ndarray  # (nc,) controller slope at the instant
    Cs: np.ndarray  # (nc,) controller state at an RK4 stage
    kx: np.ndarray  # (4, N, 2) RK4 slopes of the plant, kC (4, nc) of the controller
    kC: np.ndarray
    xs: np.ndarray  # (N, 2) plant state at an RK4 stage
    w: np.ndarray  # (N, 2) the disturbance at the time seen[0] (time_rows)
    seen: np.ndarray


def loop_scratch(N: int, S: int, nc: int) -> LoopScratch:
    """A fresh :class:`LoopScratch` for N agents with S parameters each and nc controller states."""
    cs = controller_scratch.py_func(N, S)
    return LoopScratch(
        cs.msg,
        cs.w1,
        cs.v,
        np.empty(N),  # y
        np.empty(N),  # u
        np.empty(N),  # qm
        np.empty(N),  # umax
        np.empty(N),  # qmax
        np.empty(N),  # q_before
        np.empty((N, 3)),  # ref
        np.empty((N, 7)),  # info
        np.empty((N, 7)),  # info_s
        np.empty(nc),  # dC0
        np.empty(nc),  # Cs
        np.empty((4, N, 2)),  # kx
        np.empty((4, nc)),  # kC
        np.empty((N, 2)),  # xs
        np.empty((N, 2)),  # w
        np.empty(1),  # seen
    )


@njit(cache=True, borrow=True)
def run_copies(plant, C_all, ca, cfg, trace, out, scratch):
    """Run B closed loops (:class:`LoopPlant` ``plant``, controller states ``C_all`` (B, nc),
    :class:`~mas_quant_env.controller.layout.ControllerArrays` ``ca``) to ``cfg.horizon``, in the
    work arrays ``scratch`` (:func:`loop_scratch`).

    ``cfg.fixed_dt > 0`` selects the fixed sampling period; otherwise the adaptive one. The
    :class:`Trace` is filled at the output grid (every ``out_dt`` in adaptive mode, every
    ``stride = max(1, round(out_dt / fixed_dt))`` samples in fixed mode); :class:`Outcome`
    gets the totals. Borrowing (see :func:`~mas_quant_env._compile.njit`): its hot loop
    counts no references.
    """
    plant_x = plant.x
    B, N = plant_x.shape[0], plant_x.shape[1]
    fixed_dt, out_dt, horizon, max_steps = cfg.fixed_dt, cfg.out_dt, cfg.horizon, cfg.max_steps
    state_bound, ctrl_bound = cfg.state_bound, cfg.ctrl_bound
    S = plant.theta.shape[2]
    nc = C_all.shape[1]
    n_out = trace.y.shape[1]
    ref_kind, ref_params = cfg.ref_kind, cfg.ref_params
    prm, gains, gam, gamE, indptr, indices, weights = ca.prm, ca.phi, ca.gam, ca.gamE, ca.indptr, ca.indices, ca.weights
    c_family, msg, w1, v = ca.family, scratch.msg, scratch.w1, scratch.v
    y, u, qm, umax, qmax, q_before = scratch.y, scratch.u, scratch.qm, scratch.umax, scratch.qmax, scratch.q_before
    ref, info, info_s = scratch.ref, scratch.info, scratch.info_s
    dC0, Cs = scratch.dC0, scratch.Cs
    kx, kC, xs = scratch.kx, scratch.kC, scratch.xs
    w, seen = scratch.w, scratch.seen
    mu0 = MU(N, S, ca.weights.shape[0])
    fixed = fixed_dt > 0.0
    stride = 1
    n_fixed = 0
    if fixed:
        stride = max(1, int(np.round(out_dt / fixed_dt)))
        n_fixed = int(np.round(horizon / fixed_dt))
    for b in range(B):
        seen[0] = np.nan  # ref and w hold no time yet (w depends on the copy)
        pb = copy_plant(plant, b)  # once per copy: views, built outside the hot loop
        x, family, theta, phi, w_amp, w_freq, w_phase = (
            pb.x,
            pb.family,
            pb.theta,
            pb.phi,
            pb.w_amp,
            pb.w_freq,
            pb.w_phase,
        )
        C = C_all[b]
        switches = out.switches[b]
        for i in range(N):
            qm[i] = 0.0  # Q^- = 0 before t = 0 (errata E1)
            umax[i] = 0.0
            qmax[i] = 0.0
        t = 0.0
        k = 0
        m = 0  # next output index
        h_prev = cfg.h_init
        h_free = cfg.h_init
        hmin_acc = np.inf
        nst_acc = 0
        st = OK
        while True:
            for i in range(N):
                q_before[i] = qm[i]
            if not sample_instant(
                t,
                x,
                C,
                cfg,
                ref_params,
                y,
                ref,
                u,
                info,
                dC0,
                qm,
                umax,
                qmax,
                switches,
                prm,
                c_family,
                gains,
                gam,
                gamE,
                indptr,
                indices,
                weights,
                msg,
                w1,
                v,
                w_amp,
                w_freq,
                w_phase,
                w,
                seen,
            ):
                st = DIVERGED
                break
            held = True  # no Q changed: the control law's evaluation at t is RK4's first stage
            for i in range(N):
                if qm[i] != q_before[i]:
                    held = False
            rec = (k % stride == 0) if fixed else (m < n_out and t >= m * out_dt - 1e-12)
            if rec and m < n_out:
                record(b, m, x, C, u, qm, umax, qmax, info, trace, hmin_acc, nst_acc)
                hmin_acc = np.inf
                nst_acc = 0
                m += 1
            if fixed:
                if k >= n_fixed:
                    break
                h = fixed_dt
            else:
                if t >= horizon - 1e-12 or m >= n_out:
                    break
                h, h_free = adaptive_period(t, m, h_prev, C, dC0, info, cfg, mu0)
            # RK4 over [t, t + h] of the plant and the controller, Q^k = qm held (ZOH); the
            # messages carry Q^k (E25)
            for stage in range(4):
                ts = rk4_stage(stage, t, h, x, C, kx, kC, xs, Cs)
                if stage == 0 and held:  # the same inputs, so the same slope, bit for bit
                    for n in range(nc):
                        kC[0, n] = dC0[n]
                    plant_rhs_w(xs, qm, family, theta, phi, w, kx[0])  # w: at t, from the sampling instant
                else:
                    loop_rhs(
                        ts,
                        xs,
                        Cs,
                        qm,
                        ref_kind,
                        ref_params,
                        y,
                        ref,
                        info_s,
                        kx[stage],
                        kC[stage],
                        family,
                        theta,
                        phi,
                        w_amp,
                        w_freq,
                        w_phase,
                        w,
                        seen,
                        prm,
                        gains,
                        gam,
                        gamE,
                        indptr,
                        indices,
                        weights,
                        msg,
                        w1,
                        v,
                    )
            rk4_combine(h, x, C, kx, kC)
            k += 1
            if fixed:
                t = k * fixed_dt
            else:
                t = t + h
                if np.abs(t - m * out_dt) < 1e-9 * out_dt:
                    t = m * out_dt
            h_prev = h_free if not fixed else h
            if h < hmin_acc:
                hmin_acc = h
            nst_acc += 1
            if copy_diverged(plant_x, b, state_bound) or controller_out_of_bounds(C, ctrl_bound):
                st = DIVERGED
                break
            if k >= max_steps:
                st = STEP_LIMIT
                break
        out.status[b] = st
        out.t_end[b] = t
        out.total_steps[b] = k
