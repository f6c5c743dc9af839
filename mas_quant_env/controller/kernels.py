"""The compiled policy kernel: the controller alone, one control period, for B copies.

:func:`policy_kernel` (its loop :func:`policy_copies`, which borrows the work arrays the
kernel allocates) integrates the controller's own states over the last control period
from the sampled outputs (linear interpolation between the two samples, the applied quantized
input held) and then evaluates the control law (32), using the per-agent terms of
:mod:`.backstepping`. Messages (errata E8) are re-packed from every agent's own data at every
evaluation; agent i's terms read only its in-neighbours' rows.

The closed loop with the plant (eq. 1) inside is :mod:`mas_quant_env.closed_loop.kernel`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._compile import njit
from .backstepping import controller_rhs, sample_inputs
from .layout import controller_scratch


class PolicySamples(NamedTuple):
    """What the controller measured at the last two samples t_{k-1}, t_k (B copies)."""

    y_prev: np.ndarray  # (B, N) outputs at t_{k-1}
    y_now: np.ndarray  # (B, N) outputs at t_k
    ref_prev: np.ndarray  # (B, N, 3) reference rows at t_{k-1} (zero for unpinned agents)
    ref_now: np.ndarray  # (B, N, 3) reference rows at t_k
    q: np.ndarray  # (B, N) applied quantized input over [t_{k-1}, t_k] (= Q^{k-1})
    span: np.ndarray  # (B,) t_k - t_{k-1}; 0 at the first sample of an episode


@njit(cache=True, inline="always")
def copy_finite(u, C):
    """True if every input u (N,) and every controller state C (nc,) is finite."""
    for i in range(u.shape[0]):
        if not np.isfinite(u[i]):
            return False
    for n in range(C.shape[0]):
        if not np.isfinite(C[n]):
            return False
    return True


@njit(cache=True)
def policy_kernel(C_all, smp, n_sub, ca, diverged, u_out, info_out):
    """One control period of the controller alone, for B copies (env use).

    For copy b with ``smp.span[b] > 0``: integrate the controller state ``C_all[b]`` over the
    last period with ``n_sub`` RK4 steps, outputs and reference rows linearly interpolated
    between the previous and the current sample (:class:`PolicySamples`), the applied
    quantized input ``smp.q[b]`` (held over that period) in the filters and messages. Then
    evaluate the control law (32) at the current sample, messages carrying ``smp.q[b]`` =
    Q^{k-1} (errata E25). ``ca`` is the :class:`~.layout.ControllerArrays`.

    ``diverged`` (B,) bool, in and out: a copy already marked is skipped; a copy whose inputs
    or state become non-finite is marked. ``u_out[b]`` is zero for every marked copy, so the
    kernel never outputs a non-finite input.
    """
    N, nc = smp.y_now.shape[1], C_all.shape[1]
    scratch = controller_scratch(N, ca.gam.shape[1])
    work = (np.empty((N, 7)), np.empty(N), np.empty((N, 3)), np.empty((4, nc)), np.empty(nc), np.empty(nc), np.empty(N))
    policy_copies(C_all, smp, n_sub, ca, diverged, u_out, info_out, scratch, work)


@njit(cache=True, borrow=True)
def policy_copies(C_all, smp, n_sub, ca, diverged, u_out, info_out, scratch, work):
    """:func:`policy_kernel` with its work arrays: the controller's ``scratch`` and ``work`` =
    (info (N, 7), ys (N,), ref (N, 3), kC (4, nc), Cs (nc,), dC (nc,), u (N,)). Borrowing
    (see :func:`~mas_quant_env._compile.njit`): it counts no references."""
    y_prev, y_now, ref_prev, ref_now = smp.y_prev, smp.y_now, smp.ref_prev, smp.ref_now
    q, spans = smp.q, smp.span
    B, N = y_now.shape[0], y_now.shape[1]
    nc = C_all.shape[1]
    info, ys, ref, kC, Cs, dC, u = work
    for b in range(B):
        if diverged[b]:
            for i in range(N):
                u_out[b, i] = 0.0
            continue
        C = C_all[b]
        span = spans[b]
        if span > 0.0:
            h = span / n_sub
            for sub in range(n_sub):
                for stage in range(4):
                    if stage == 0:
                        c = 0.0
                    elif stage < 3:
                        c = 0.5 * h
                    else:
                        c = h
                    lam = (sub * h + c) / span
                    for i in range(N):
                        ys[i] = (1.0 - lam) * y_prev[b, i] + lam * y_now[b, i]
                        for r in range(3):
                            ref[i, r] = (1.0 - lam) * ref_prev[b, i, r] + lam * ref_now[b, i, r]
                    for n in range(nc):
                        Cs[n] = C[n] + (c * kC[stage - 1, n] if stage > 0 else 0.0)
                    controller_rhs(ys, q[b], Cs, ref, ca, scratch, kC[stage], info)
                for n in range(nc):
                    C[n] += h / 6.0 * (kC[0, n] + 2.0 * kC[1, n] + 2.0 * kC[2, n] + kC[3, n])
        sample_inputs(y_now[b], q[b], C, ref_now[b], ca, scratch, dC, info, u)
        ok = copy_finite(u, C)
        if not ok:
            diverged[b] = True
        for i in range(N):
            u_out[b, i] = u[i] if ok else 0.0
            for r in range(7):
                info_out[b, i, r] = info[i, r]
