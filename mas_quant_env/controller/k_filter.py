"""The K-filter of eq. (3) and the message an agent transmits to its out-neighbours.

For agent i, with ``A_i = [[-tau g1, 1], [-tau^2 g2, 0]]``, ``G_i = [tau g1, tau^2 g2]^T`` and
``E_2 = [0, 1]^T`` (eq. 3)::

    zeta_i' = A_i zeta_i + G_i y_i
    Xi_i'   = A_i Xi_i + f_i(y_i)            (Xi_i is 2 x S, f_i = [f_i1; f_i2], errata E3)
    eta_i'  = A_i eta_i + E_2 phi_i(y_i) Q_i

The filter uses only agent i's own output y_i and its own applied quantized input Q_i. The
state estimate (4) is ``x_hat_i = zeta_i + Xi_i theta_i + eta_i``; its error obeys (5)
``x_tilde' = A_i x_tilde + w_i`` (used in the tests, not by the controller).
"""

from __future__ import annotations

from .._compile import njit
from ..models import regressors_into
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
    P_G1,
    P_G2,
    P_TAU,
    XI,
    ZETA,
    m_df1,
    m_f1,
    m_f2,
    m_xi2,
)


@njit(cache=True, inline="always")
def pack_message(j, y_j, q_j, C, prm, family, phi_gain, S, N, msg):
    """Write agent j's message row ``msg[j]`` (errata E8) from its own data only.

    ``y_j`` is j's measured output, ``q_j`` its applied quantized input, ``C`` the controller
    state vector (only agent j's filter block is read), ``family[j]``/``phi_gain[j]`` its known
    model structure (f_j1, f_j2, f_j1', phi_j are evaluated here, by the sender).
    """
    phi = regressors_into(family[j], y_j, phi_gain[j], msg, j, m_f1(S), m_f2(S), m_df1(S), S)
    msg[j, M_Y] = y_j
    z0 = ZETA(N) + 2 * j
    e0 = ETA(N, S) + 2 * j
    msg[j, M_ZETA1] = C[z0]
    msg[j, M_ZETA2] = C[z0 + 1]
    msg[j, M_ETA1] = C[e0]
    msg[j, M_ETA2] = C[e0 + 1]
    msg[j, M_Q] = q_j
    msg[j, M_PHI] = phi
    msg[j, M_TAU] = prm[j, P_TAU]
    msg[j, M_G2] = prm[j, P_G2]
    x1 = XI(N) + 2 * j * S
    x2 = x1 + S
    xi2 = m_xi2(S)
    for k in range(S):
        msg[j, M_XI1 + k] = C[x1 + k]
        msg[j, xi2 + k] = C[x2 + k]


@njit(cache=True, inline="always")
def k_filter_rhs(i, C, msg, prm, S, N, dC):
    """Eq. (3) for agent i: write d/dt of zeta_i, Xi_i, eta_i into ``dC``.

    Reads agent i's own message row (its y_i, Q_i, phi_i(y_i), f_i1, f_i2), nothing else.
    """
    tau = prm[i, P_TAU]
    a1 = tau * prm[i, P_G1]  # tau g_i1
    a2 = tau * tau * prm[i, P_G2]  # tau^2 g_i2
    y = msg[i, M_Y]
    z0 = ZETA(N) + 2 * i
    e0 = ETA(N, S) + 2 * i
    # zeta' = A zeta + G y   (eq. 3)
    dC[z0] = -a1 * C[z0] + C[z0 + 1] + a1 * y
    dC[z0 + 1] = -a2 * C[z0] + a2 * y
    # Xi' = A Xi + f(y)      (eq. 3, errata E3)
    x1 = XI(N) + 2 * i * S
    x2 = x1 + S
    f1 = m_f1(S)
    f2 = m_f2(S)
    for k in range(S):
        dC[x1 + k] = -a1 * C[x1 + k] + C[x2 + k] + msg[i, f1 + k]
        dC[x2 + k] = -a2 * C[x1 + k] + msg[i, f2 + k]
    # eta' = A eta + E_2 phi Q  (eq. 3)
    dC[e0] = -a1 * C[e0] + C[e0 + 1]
    dC[e0 + 1] = -a2 * C[e0] + msg[i, M_PHI] * msg[i, M_Q]
