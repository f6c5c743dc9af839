"""Compiled per-agent backstepping terms of Section 3.2 (eqs. 11-33), with the errata applied.

Everything here is a numba function of *one agent i* that reads

* agent i's own controller state (its block of the flat state vector ``C``, see
  :mod:`.layout`): K-filter states, theta_hat_i, theta_hat_ij for its in-edges, mu_hat_i;
* agent i's own message row ``msg[i]`` (its own y_i, phi_i, regressors, written by itself);
* the message rows ``msg[j]`` of its in-neighbours only, ``j = indices[e]`` for
  ``e in range(indptr[i], indptr[i+1])`` (errata E8): y_j, zeta_j, eta_j, Xi_j, Q_j, phi_j,
  tau_j, g_j2, f_j1(y_j), f_j2(y_j), f_j1'(y_j);
* the reference row ``ref[i] = (y_r, y_r', y_r'')``, which the caller fills only when
  h_i > 0 (it is zero for unpinned agents and multiplied by h_i anyway).

Notation (errata E5, E7, E10, E11): ``w1 = varpi_i1 = (Xi_i2 + f_i1)^T``,
``w1j = varpi_ij1 = (Xi_j2 + f_j1)^T``, ``c_i = sum_j a_ij + h_i``,
``K_i = tau_i k_i1 + (tau_i+1)/4 + (1/c_i) sum_j a_ij (tau_j+1)/4``. Partials of alpha_i1 with
respect to neighbour quantities are formed "per unit weight" (bar, errata E11):
``dbar alpha/dy_j = K_i + theta_hat_ij . f_j1' / c_i`` so that the actual partial is
``a_ij`` times it.

The closed loop is: d/dt theta_hat_i = T_i2, d/dt theta_hat_ij = T_ij2 (30),
d/dt mu_hat_i (33), and u_i (32) from alpha_i2 (28). The ideal input is phi_i Q_i = -alpha_i2
(errata E12).
"""

from __future__ import annotations

import numpy as np

from .._compile import njit
from .k_filter import k_filter_rhs, pack_message
from .layout import (
    ETA,
    M_ETA1,
    M_ETA2,
    M_G2,
    M_PHI,
    M_Q,
    M_TAU,
    M_XI1,
    M_Y,
    M_ZETA1,
    M_ZETA2,
    MU,
    P_G2,
    P_GAMMA,
    P_H,
    P_K1,
    P_K2,
    P_SIG1,
    P_SIG2,
    P_SIG3,
    P_TAU,
    P_VARRHO,
    TH,
    THE,
    XI,
    ZETA,
    m_df1,
    m_f1,
    m_f2,
    m_xi2,
)


@njit(cache=True, inline="always")
def alpha1_core(i, C, msg, yr, yrd, prm, indptr, indices, weights, S, N, w1):
    """alpha_i1 of eq. (18) (errata E7) and the pieces its partials need.

    Fills ``w1`` (S,) with varpi_i1 and returns ``(alpha1, z1, c, K, dalpha_dyi)``.
    """
    h = prm[i, P_H]
    tau = prm[i, P_TAU]
    y_i = msg[i, M_Y]
    c = h
    sy = 0.0
    kd = 0.0
    for e in range(indptr[i], indptr[i + 1]):
        j = indices[e]
        a = weights[e]
        c += a
        sy += a * msg[j, M_Y]
        kd += a * (msg[j, M_TAU] + 1.0) * 0.25
    z1 = c * y_i - sy - h * yr  # eq. (11)
    K = tau * prm[i, P_K1] + (tau + 1.0) * 0.25 + kd / c  # errata E7
    f1 = m_f1(S)
    df1 = m_df1(S)
    x2 = XI(N) + (2 * i + 1) * S
    t0 = TH(N, S) + i * S
    thw = 0.0
    thdf = 0.0
    for k in range(S):
        w1[k] = C[x2 + k] + msg[i, f1 + k]  # varpi_i1 = (Xi_i2 + f_i1)^T, errata E3/E5
        thw += C[t0 + k] * w1[k]
        thdf += C[t0 + k] * msg[i, df1 + k]
    xi2 = m_xi2(S)
    nb = 0.0
    the = THE(N, S)
    for e in range(indptr[i], indptr[i + 1]):
        j = indices[e]
        s = msg[j, M_ETA2] + msg[j, M_ZETA2]
        for k in range(S):
            s += C[the + e * S + k] * (msg[j, xi2 + k] + msg[j, f1 + k])  # theta_hat_ij . varpi_ij1
        nb += weights[e] * s
    zeta2 = C[ZETA(N) + 2 * i + 1]
    # eq. (18) written out as in errata E7
    alpha1 = -K * z1 - zeta2 - thw + (h / c) * yrd + nb / c
    # d alpha_i1 / d y_i through z_i1 and f_i1(y_i) (errata E10)
    dalpha_dyi = -K * c - thdf
    return alpha1, z1, c, K, dalpha_dyi


@njit(cache=True, inline="always")
def dalpha_dyj_bar(e, j, K, c, C, msg, S, N):
    """Per-unit-weight partial d alpha_i1 / d y_j / a_ij = K_i + theta_hat_ij . f_j1' / c_i
    (errata E10, E11)."""
    df1 = m_df1(S)
    the = THE(N, S) + e * S
    s = 0.0
    for k in range(S):
        s += C[the + k] * msg[j, df1 + k]
    return K + s / c


@njit(cache=True, inline="always")
def control_law(z2, mu_hat, alpha2, phi, varrho):
    """u_i of eq. (32) (errata E14): -z2 mu^2 alpha2^2 / (phi (|z2 mu alpha2| + varrho))."""
    s = z2 * mu_hat * alpha2
    return -s * mu_hat * alpha2 / (phi * (np.abs(s) + varrho))


@njit(cache=True, inline="always")
def agent_terms(i, C, msg, ref, prm, gam, gamE, indptr, indices, weights, S, N, dC, w1, v):
    """Step 2 for agent i: beta_i (22), alpha_i2 (28), tuning functions (19), (20), (29),
    adaptive laws (30), (33).

    Writes d/dt theta_hat_i, d/dt theta_hat_ij (its in-edges) and d/dt mu_hat_i into ``dC``.
    ``w1``, ``v`` are (S,) scratch. Returns ``(z1, z2, alpha1, alpha2, beta, gain)`` where
    ``gain`` is d alpha_i2 / d eta_i2 (the loop gain seen by the input, errata E26).
    """
    yr = ref[i, 0]
    yrd = ref[i, 1]
    yrdd = ref[i, 2]
    alpha1, z1, c, K, da_yi = alpha1_core(i, C, msg, yr, yrd, prm, indptr, indices, weights, S, N, w1)
    tau = prm[i, P_TAU]
    t2g2 = tau * tau * prm[i, P_G2]
    h = prm[i, P_H]
    y_i = msg[i, M_Y]
    phi = msg[i, M_PHI]
    z0 = ZETA(N) + 2 * i
    e0 = ETA(N, S) + 2 * i
    zeta1 = C[z0]
    zeta2 = C[z0 + 1]
    eta1 = C[e0]
    eta2 = C[e0 + 1]
    z2 = eta2 - alpha1  # eq. (12)
    x1 = XI(N) + 2 * i * S
    t0 = TH(N, S) + i * S
    f2 = m_f2(S)
    f1 = m_f1(S)
    xi2 = m_xi2(S)
    # d alpha/d chi_i . chi_i' with chi_i' from (3) (errata E10); d alpha/d eta_i2 = 0 (E8)
    dchi = -t2g2 * (y_i - zeta1)
    thw = 0.0
    for k in range(S):
        dchi -= C[t0 + k] * (-t2g2 * C[x1 + k] + msg[i, f2 + k])
        thw += C[t0 + k] * w1[k]
    beta = -t2g2 * eta1 - da_yi * (zeta2 + eta2) - dchi  # beta_i of (22), own part
    damp = (tau + 1.0) * 0.25 * da_yi * da_yi  # (tau_i+1)/4 (d alpha/d y_i)^2, errata E13
    # T_i2 = T_i1 - tau Gamma_i varpi_i2 z2 with T_i1 from (19), varpi_i2 = da_yi varpi_i1
    #      = tau Gamma_i [ (c z1 - da_yi z2) varpi_i1 - sigma_i1 theta_hat_i ]   (19), (29)
    sig1 = prm[i, P_SIG1]
    for k in range(S):
        v[k] = (c * z1 - da_yi * z2) * w1[k] - sig1 * C[t0 + k]
    wTw = 0.0
    wT = 0.0
    for k in range(S):
        gk = 0.0
        gw = 0.0
        for m in range(S):
            gk += gam[i, k, m] * v[m]
            gw += gam[i, k, m] * w1[m]
        dC[t0 + k] = tau * gk  # eq. (30): theta_hat_i' = T_i2
        wT += w1[k] * tau * gk
        wTw += w1[k] * gw
    # eq. (28), own terms: tau k2 z2 + c z1 + phi^2 z2 + beta - theta_hat_i^T varpi_i2
    #                      - (d alpha/d theta_hat_i) T_i2   with d alpha/d theta_hat_i = -varpi_i1^T
    alpha2 = tau * prm[i, P_K2] * z2 + c * z1 + phi * phi * z2 - da_yi * thw + wT
    gain = tau * prm[i, P_K2] + phi * phi - tau * da_yi * wTw - da_yi
    sig2 = prm[i, P_SIG2]
    the = THE(N, S)
    for e in range(indptr[i], indptr[i + 1]):
        j = indices[e]
        a = weights[e]
        t2g2j = msg[j, M_TAU] * msg[j, M_TAU] * msg[j, M_G2]
        pbar = dalpha_dyj_bar(e, j, K, c, C, msg, S, N)
        # dbar alpha/d chi_j . chi_j' (errata E10, E11); eta_j2' uses Q_j of the message (E25)
        dchij = t2g2j * (msg[j, M_Y] - msg[j, M_ZETA1]) + (-t2g2j * msg[j, M_ETA1] + msg[j, M_PHI] * msg[j, M_Q])
        thw_e = 0.0
        for k in range(S):
            th = C[the + e * S + k]
            dchij += th * (-t2g2j * msg[j, M_XI1 + k] + msg[j, f2 + k])
            v[k] = msg[j, xi2 + k] + msg[j, f1 + k]  # varpi_ij1 = (Xi_j2 + f_j1)^T
            thw_e += th * v[k]
        dchij /= c
        beta -= a * (pbar * (msg[j, M_ZETA2] + msg[j, M_ETA2]) + dchij)  # beta_i of (22), neighbour part
        damp += a * (msg[j, M_TAU] + 1.0) * 0.25 * pbar * pbar  # errata E11, E13
        # T_ij2 = T_ij1 - tau Gamma_ij varpibar_ij2 z2, varpibar_ij2 = pbar varpi_ij1   (20), (29), E11
        #       = -tau Gamma_ij [ (z1 + pbar z2) varpi_ij1 + sigma_i2 theta_hat_ij ]
        wTe = 0.0
        wTwe = 0.0
        for k in range(S):
            gk = 0.0
            gw = 0.0
            for m in range(S):
                gk += gamE[e, k, m] * ((z1 + pbar * z2) * v[m] + sig2 * C[the + e * S + m])
                gw += gamE[e, k, m] * v[m]
            tk = -tau * gk
            dC[the + e * S + k] = tk  # eq. (30): theta_hat_ij' = T_ij2
            wTe += v[k] * tk
            wTwe += v[k] * gw
        # eq. (28), neighbour terms (E11): - a theta_hat_ij^T varpibar_ij2
        #                                  - a (dbar alpha/d theta_hat_ij) T_ij2, dbar = varpi_ij1^T / c
        alpha2 += -a * pbar * thw_e - a * wTe / c
        gain += a * tau * pbar * wTwe / c
    # reference terms: d alpha/d y_r * y_r' + d alpha/d y_r' * y_r''  (errata E10)
    alpha2 += beta + damp * z2 - (K * h * yrd + (h / c) * yrdd)
    gain += damp
    # eq. (33) (errata E6, E14)
    mu = C[MU(N, S, weights.shape[0]) + i]
    dC[MU(N, S, weights.shape[0]) + i] = tau * prm[i, P_GAMMA] * (z2 * alpha2 - prm[i, P_SIG3] * mu)
    return z1, z2, alpha1, alpha2, beta, gain, da_yi


@njit(cache=True, inline="always")
def pack_all(y, q, C, prm, family, phi_gain, S, N, msg):
    """Every agent j writes its message row from its own data (errata E8)."""
    for j in range(N):
        pack_message(j, y[j], q[j], C, prm, family, phi_gain, S, N, msg)


@njit(cache=True, inline="always")
def controller_rhs(y, q, C, ref, ca, scratch, dC, info):
    """d/dt of the whole controller state for given outputs y (N,), held inputs q (N,) and
    reference rows ref (N, 3). ``ca`` is the :class:`~.layout.ControllerArrays`, ``scratch``
    a :class:`~.layout.ControllerScratch`. ``info`` (N, 7) receives
    (z1, z2, alpha1, alpha2, beta, gain, d alpha1/d y_i)."""
    rhs_unpacked(
        y,
        q,
        C,
        ref,
        ca.prm,
        ca.family,
        ca.phi,
        ca.gam,
        ca.gamE,
        ca.indptr,
        ca.indices,
        ca.weights,
        scratch.msg,
        scratch.w1,
        scratch.v,
        dC,
        info,
    )


@njit(cache=True, inline="always")
def rhs_unpacked(y, q, C, ref, prm, family, phi, gam, gamE, indptr, indices, weights, msg, w1, v, dC, info):
    """:func:`controller_rhs` with the fields of :class:`~.layout.ControllerArrays` and
    :class:`~.layout.ControllerScratch` as arguments, for loops that read them once (where
    references are counted, each field read costs a count)."""
    N, S = prm.shape[0], gam.shape[1]
    pack_all(y, q, C, prm, family, phi, S, N, msg)  # one message per agent
    for i in range(N):
        k_filter_rhs(i, C, msg, prm, S, N, dC)  # eq. (3)
        z1, z2, a1, a2, beta, gain, dyi = agent_terms(
            i, C, msg, ref, prm, gam, gamE, indptr, indices, weights, S, N, dC, w1, v
        )
        info[i, 0] = z1
        info[i, 1] = z2
        info[i, 2] = a1
        info[i, 3] = a2
        info[i, 4] = beta
        info[i, 5] = gain
        info[i, 6] = dyi


@njit(cache=True, inline="always")
def sample_inputs(y, q_prev, C, ref, ca, scratch, dC, info, u):
    """Control law (32) at a sampling instant for every agent.

    Messages carry the neighbours' input over the previous step, ``q_prev`` (errata E25).
    Fills ``u`` (N,) and ``info``; ``dC`` gets the adaptive-law rates at this instant.
    """
    inputs_unpacked(
        y,
        q_prev,
        C,
        ref,
        ca.prm,
        ca.family,
        ca.phi,
        ca.gam,
        ca.gamE,
        ca.indptr,
        ca.indices,
        ca.weights,
        scratch.msg,
        scratch.w1,
        scratch.v,
        dC,
        info,
        u,
    )


@njit(cache=True, inline="always")
def inputs_unpacked(y, q_prev, C, ref, prm, family, phi, gam, gamE, indptr, indices, weights, msg, w1, v, dC, info, u):
    """:func:`sample_inputs` with the fields as arguments (see :func:`rhs_unpacked`)."""
    N, S, E = prm.shape[0], gam.shape[1], weights.shape[0]
    rhs_unpacked(y, q_prev, C, ref, prm, family, phi, gam, gamE, indptr, indices, weights, msg, w1, v, dC, info)
    mu0 = MU(N, S, E)
    for i in range(N):
        u[i] = control_law(info[i, 1], C[mu0 + i], info[i, 3], msg[i, M_PHI], prm[i, P_VARRHO])  # eq. (32)


@njit(cache=True, inline="always")
def alpha1_partials(i, C, msg, ref, prm, indptr, indices, weights, S, N):
    """alpha_i1 and all its analytic partials (actual, weights included), for tests.

    Returns ``(alpha1, d_yi, d_yj (deg,), d_thi (S,), d_thij (deg, S), d_zeta_i2, d_Xi_i2 (S,),
    d_eta_i2, d_zeta_j2 (deg,), d_Xi_j2 (deg, S), d_eta_j2 (deg,), d_yr, d_yrd)``,
    neighbour entries in CSR edge order.
    """
    w1 = np.empty(S)
    alpha1, z1, c, K, da_yi = alpha1_core(i, C, msg, ref[i, 0], ref[i, 1], prm, indptr, indices, weights, S, N, w1)
    deg = indptr[i + 1] - indptr[i]
    d_yj = np.empty(deg)
    d_thij = np.empty((deg, S))
    d_zj = np.empty(deg)
    d_Xj = np.empty((deg, S))
    d_ej = np.empty(deg)
    xi2 = m_xi2(S)
    f1 = m_f1(S)
    the = THE(N, S)
    for n in range(deg):
        e = indptr[i] + n
        j = indices[e]
        a = weights[e]
        d_yj[n] = a * dalpha_dyj_bar(e, j, K, c, C, msg, S, N)
        for k in range(S):
            d_thij[n, k] = a * (msg[j, xi2 + k] + msg[j, f1 + k]) / c
            d_Xj[n, k] = a * C[the + e * S + k] / c
        d_zj[n] = a / c
        d_ej[n] = a / c
    d_thi = -w1.copy()
    t0 = TH(N, S) + i * S
    d_Xi = np.empty(S)
    for k in range(S):
        d_Xi[k] = -C[t0 + k]
    h = prm[i, P_H]
    return (alpha1, da_yi, d_yj, d_thi, d_thij, -1.0, d_Xi, 0.0, d_zj, d_Xj, d_ej, K * h, h / c)
