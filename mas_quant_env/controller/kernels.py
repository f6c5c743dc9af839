"""Compiled closed-loop and policy kernels built from the per-agent terms of :mod:`.backstepping`.

* :func:`closed_loop_kernel`: plant (eq. 1) + K-filters (3) + theta_hat, theta_hat_ij (30) +
  mu_hat (33) integrated together with RK4 over each sampling period, the quantized input Q held
  (zero-order hold). At each sampling instant the control law (32) is evaluated, quantized with
  memory (eq. 2, errata E1) once, and held. The period is fixed, or adapted to the loop gain
  ``|mu_hat_i| (1 + delta) |d alpha_i2 / d eta_i2|`` (errata E26): ``h = tol / gain``, limited
  by ``h_max`` and by a growth factor per step.
* :func:`policy_kernel`: the controller alone, for use on an environment: it integrates its
  own states over the last control period from the sampled outputs (linear interpolation
  between the two samples, the applied quantized input held) and then evaluates (32).

Messages (errata E8) are re-packed from every agent's own data at every evaluation (each RK4
stage and each sampling instant); agent i's terms read only its in-neighbours' rows.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..core import plant_rhs
from ..quantizer import HYSTERESIS, LOGARITHMIC, quantize
from ..reference import reference_eval
from .backstepping import controller_rhs, sample_inputs
from .layout import MU, P_H, TH, THE, msg_width

OK, DIVERGED, STEP_LIMIT = 0, 1, 2


@njit(cache=True)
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


@njit(cache=True)
def _cl_deriv(t, x, C, q, ref_kind, ref_params, prm, family, phi_ctrl, gam, gamE, indptr,
              indices, weights, theta, phi_plant, w_amp, w_freq, w_phase, S, N,
              y, ref, msg, w1, v, info, reg, dx, dC):
    for i in range(N):
        y[i] = x[i, 0]
    reference_rows(ref_kind, ref_params, t, prm, N, ref)
    controller_rhs(y, q, C, ref, prm, family, phi_ctrl, gam, gamE, indptr, indices, weights, S, N,
                   msg, dC, w1, v, info)
    plant_rhs(t, x, q, family, theta, phi_plant, w_amp, w_freq, w_phase, dx)


@njit(cache=True)
def closed_loop_kernel(x_all, C_all, family, theta_all, phi_plant_all, w_amp_all, w_freq_all,
                       w_phase_all, prm, phi_ctrl, gam, gamE, indptr, indices, weights,
                       ref_kind, ref_params, q_code, q_p0, q_p1,
                       horizon, fixed_dt, tol, h_init, h_min, h_max, growth, out_dt,
                       state_bound, ctrl_bound, max_steps,
                       Y, U, QO, UMAX, QMAX, MUH, THO, THEO, Z1, Z2, HMIN, NST,
                       switches, status, t_end, steps_total):
    """Run B closed loops (leading axis of x_all, C_all, theta_all, ...) to ``horizon``.

    ``fixed_dt > 0`` selects the fixed sampling period; otherwise the adaptive one. Outputs
    (B, n_out, ...) are filled at the output grid (every ``out_dt`` in adaptive mode, every
    ``stride = max(1, round(out_dt / fixed_dt))`` samples in fixed mode) and must be
    pre-filled with NaN.
    """
    B, N = x_all.shape[0], x_all.shape[1]
    S = theta_all.shape[2]
    E = weights.shape[0]
    nc = C_all.shape[1]
    n_out = Y.shape[1]
    msg = np.zeros((N, msg_width(S)))
    w1 = np.empty(S)
    v = np.empty(S)
    info = np.empty((N, 7))
    info_s = np.empty((N, 7))
    reg = np.empty((3, S))
    y = np.empty(N)
    ref = np.empty((N, 3))
    u = np.empty(N)
    qm = np.empty(N)
    kC = np.empty((4, nc))
    kx = np.empty((4, N, 2))
    Cs = np.empty(nc)
    xs = np.empty((N, 2))
    dC0 = np.empty(nc)
    umax = np.empty(N)
    qmax = np.empty(N)
    mu0 = MU(N, S, E)
    th0 = TH(N, S)
    the0 = THE(N, S)
    psi_max = 1.0
    if q_code == HYSTERESIS or q_code == LOGARITHMIC:
        psi_max = 1.0 + (1.0 - q_p1) / (1.0 + q_p1)  # Q/u <= 1 + delta (Remark 3)
    fixed = fixed_dt > 0.0
    stride = 1
    n_fixed = 0
    if fixed:
        stride = max(1, int(np.round(out_dt / fixed_dt)))
        n_fixed = int(np.round(horizon / fixed_dt))
    for b in range(B):
        x = x_all[b]
        C = C_all[b]
        theta = theta_all[b]
        phi_p = phi_plant_all[b]
        wa, wf, wp = w_amp_all[b], w_freq_all[b], w_phase_all[b]
        for i in range(N):
            qm[i] = 0.0  # Q^- = 0 before t = 0 (errata E1)
            umax[i] = 0.0
            qmax[i] = 0.0
        t = 0.0
        k = 0
        m = 0  # next output index
        h_prev = h_init
        h_free = h_init
        hmin_acc = np.inf
        nst_acc = 0
        st = OK
        while True:
            # ---- sampling instant t_k: control law (32) with neighbours' Q^{k-1} (E25)
            for i in range(N):
                y[i] = x[i, 0]
            reference_rows(ref_kind, ref_params, t, prm, N, ref)
            sample_inputs(y, qm, C, ref, prm, family, phi_ctrl, gam, gamE, indptr, indices,
                          weights, S, N, msg, dC0, w1, v, info, u)
            finite = True
            for i in range(N):
                if not np.isfinite(u[i]):
                    finite = False
                qn = quantize(q_code, u[i], qm[i], q_p0, q_p1)  # eq. (2), memory once per sample
                if qn != qm[i]:
                    switches[b, i] += 1
                qm[i] = qn
                au = np.abs(u[i])
                if au > umax[i]:
                    umax[i] = au
                aq = np.abs(qn)
                if aq > qmax[i]:
                    qmax[i] = aq
            if not finite:
                st = DIVERGED
                break
            record = (k % stride == 0) if fixed else (m < n_out and t >= m * out_dt - 1e-12)
            if record and m < n_out:
                for i in range(N):
                    Y[b, m, i] = x[i, 0]
                    U[b, m, i] = u[i]
                    QO[b, m, i] = qm[i]
                    UMAX[b, m, i] = umax[i]
                    QMAX[b, m, i] = qmax[i]
                    MUH[b, m, i] = C[mu0 + i]
                    Z1[b, m, i] = info[i, 0]
                    Z2[b, m, i] = info[i, 1]
                    umax[i] = 0.0
                    qmax[i] = 0.0
                    for s in range(S):
                        THO[b, m, i, s] = C[th0 + i * S + s]
                for e in range(E):
                    for s in range(S):
                        THEO[b, m, e, s] = C[the0 + e * S + s]
                HMIN[b, m] = hmin_acc
                NST[b, m] = nst_acc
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
                # ---- adaptive period from the loop gain (errata E26)
                L = 0.0
                for i in range(N):
                    # |mu_hat_i| one period ahead (it moves fast in the first instants) times
                    # |d alpha_i2 / d eta_i2| times the bound 1 + delta on Q/u (errata E26)
                    gi = (np.abs(C[mu0 + i]) + h_prev * np.abs(dC0[mu0 + i])) * np.abs(info[i, 5])
                    if gi > L:
                        L = gi
                L *= psi_max
                h = h_max
                if L > 0.0 and tol / L < h:
                    h = tol / L
                if h > growth * h_prev:
                    h = growth * h_prev
                if h < h_min:
                    h = h_min
                h_free = h  # the growth limit refers to this, not to a grid-clipped period
                rem = m * out_dt - t  # land on the output grid without tiny remainders
                if rem <= h * (1.0 + 1e-9):
                    h = rem
                elif rem < 2.0 * h:
                    h = 0.5 * rem
            # ---- RK4 over [t, t + h] with Q^k held (ZOH); messages carry Q^k (E25)
            for stage in range(4):
                if stage == 0:
                    ts = t
                    for i in range(N):
                        xs[i, 0] = x[i, 0]
                        xs[i, 1] = x[i, 1]
                    for n in range(nc):
                        Cs[n] = C[n]
                else:
                    c = 0.5 * h if stage < 3 else h
                    ts = t + c
                    for i in range(N):
                        xs[i, 0] = x[i, 0] + c * kx[stage - 1, i, 0]
                        xs[i, 1] = x[i, 1] + c * kx[stage - 1, i, 1]
                    for n in range(nc):
                        Cs[n] = C[n] + c * kC[stage - 1, n]
                _cl_deriv(ts, xs, Cs, qm, ref_kind, ref_params, prm, family, phi_ctrl, gam, gamE,
                          indptr, indices, weights, theta, phi_p, wa, wf, wp, S, N,
                          y, ref, msg, w1, v, info_s, reg, kx[stage], kC[stage])
            for i in range(N):
                for cc in range(2):
                    x[i, cc] += h / 6.0 * (kx[0, i, cc] + 2.0 * kx[1, i, cc] + 2.0 * kx[2, i, cc]
                                           + kx[3, i, cc])
            for n in range(nc):
                C[n] += h / 6.0 * (kC[0, n] + 2.0 * kC[1, n] + 2.0 * kC[2, n] + kC[3, n])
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
            bad = False
            for i in range(N):
                for cc in range(2):
                    if not np.abs(x[i, cc]) <= state_bound:
                        bad = True
            for n in range(nc):
                if not np.abs(C[n]) <= ctrl_bound:
                    bad = True
            if bad:
                st = DIVERGED
                break
            if k >= max_steps:
                st = STEP_LIMIT
                break
        status[b] = st
        t_end[b] = t
        steps_total[b] = k


@njit(cache=True)
def policy_kernel(C_all, y_prev, y_now, ref_prev, ref_now, q, span, n_sub, active, prm, family,
                  phi_ctrl, gam, gamE, indptr, indices, weights, u_out, info_out):
    """One control period of the controller alone, for B copies (env use).

    For copy b with ``span[b] > 0``: integrate the controller state over the last period of
    length ``span[b]`` with ``n_sub`` RK4 steps, outputs and reference rows linearly
    interpolated between the previous and the current sample, the applied quantized input
    ``q[b]`` (held over that period) in the filters and messages. Then evaluate the control
    law (32) at the current sample, messages carrying ``q[b]`` = Q^{k-1} (errata E25).
    """
    B, N = y_now.shape[0], y_now.shape[1]
    S = gam.shape[1]
    nc = C_all.shape[1]
    msg = np.zeros((N, msg_width(S)))
    w1 = np.empty(S)
    v = np.empty(S)
    info = np.empty((N, 7))
    ys = np.empty(N)
    ref = np.empty((N, 3))
    kC = np.empty((4, nc))
    Cs = np.empty(nc)
    dC = np.empty(nc)
    u = np.empty(N)
    for b in range(B):
        if not active[b]:
            continue
        C = C_all[b]
        if span[b] > 0.0:
            h = span[b] / n_sub
            for sub in range(n_sub):
                for stage in range(4):
                    if stage == 0:
                        c = 0.0
                    elif stage < 3:
                        c = 0.5 * h
                    else:
                        c = h
                    lam = (sub * h + c) / span[b]
                    for i in range(N):
                        ys[i] = (1.0 - lam) * y_prev[b, i] + lam * y_now[b, i]
                        for r in range(3):
                            ref[i, r] = (1.0 - lam) * ref_prev[b, i, r] + lam * ref_now[b, i, r]
                    for n in range(nc):
                        Cs[n] = C[n] + (c * kC[stage - 1, n] if stage > 0 else 0.0)
                    controller_rhs(ys, q[b], Cs, ref, prm, family, phi_ctrl, gam, gamE, indptr,
                                   indices, weights, S, N, msg, kC[stage], w1, v, info)
                for n in range(nc):
                    C[n] += h / 6.0 * (kC[0, n] + 2.0 * kC[1, n] + 2.0 * kC[2, n] + kC[3, n])
        sample_inputs(y_now[b], q[b], C, ref_now[b], prm, family, phi_ctrl, gam, gamE, indptr,
                      indices, weights, S, N, msg, dC, w1, v, info, u)
        for i in range(N):
            u_out[b, i] = u[i]
            for r in range(7):
                info_out[b, i, r] = info[i, r]
