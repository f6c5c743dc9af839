"""Array layouts shared by the compiled controller kernels.

Controller state (one flat float64 vector per copy, length ``n_ctrl_state(N, S, E)``)::

    zeta[i, c]      at ZETA(N) + 2 i + c                 K-filter (3), c = 0, 1 (rows 1, 2)
    Xi[i, c, k]     at XI(N) + (2 i + c) S + k            K-filter (3), 2 x S (errata E3)
    eta[i, c]       at ETA(N, S) + 2 i + c                K-filter (3)
    theta_hat[i, k] at TH(N, S) + i S + k                 adaptive law (30)
    theta_hat_ij[e, k] at THE(N, S) + e S + k             adaptive law (30), one per edge e = (i <- j)
    mu_hat[i]       at MU(N, S, E) + i                    adaptive law (33)

Edges use the graph's CSR order: agent i's in-edges are ``e in range(indptr[i], indptr[i+1])``
with neighbour ``j = indices[e]`` and weight ``a_ij = weights[e]``.

Per-agent design parameters: a (N, NP) float64 array with the columns P_* below.

Messages (errata E8): a (N, M) float64 array, one row per agent, ``M = msg_width(S)``. Row j is
what agent j transmits to every agent that has j as an in-neighbour::

    M_Y      y_j                      output
    M_ZETA1, M_ZETA2                  K-filter state zeta_j (3)
    M_ETA1, M_ETA2                    K-filter state eta_j (3)
    M_Q      Q_j                      applied quantized input (errata E25 for which one)
    M_PHI    phi_j(y_j)               input gain
    M_TAU    tau_j, M_G2 g_j2         filter constants (K_i of E7 and chi_j' of E10 need them)
    M_XI1 .. +S, M_XI2 .. +S          K-filter state Xi_j rows 1 and 2 (3), errata E3
    M_F1, M_F2, M_DF1 (.. +S each)    f_j1(y_j), f_j2(y_j), f_j1'(y_j)   model regressors
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._compile import njit


class ControllerArrays(NamedTuple):
    """The controller's compiled design data, one argument of every kernel.

    Built once by :class:`~mas_quant_env.controller.KFilterBackstepping` (its ``arrays``), so
    adding a design array cannot misalign a kernel's positional arguments.
    """

    prm: np.ndarray  # (N, NP) per-agent design parameters, columns P_*
    family: np.ndarray  # (N,) model family codes (known structure f_i1, f_i2)
    phi: np.ndarray  # (N,) known input gains phi_i
    gam: np.ndarray  # (N, S, S) Gamma_i of (19), (29)
    gamE: np.ndarray  # (E, S, S) Gamma_ij of (20), (29), graph CSR edge order
    indptr: np.ndarray  # (N + 1,) CSR row pointers of the in-edges
    indices: np.ndarray  # (E,) in-neighbour j of each edge
    weights: np.ndarray  # (E,) a_ij of each edge


class ControllerScratch(NamedTuple):
    """Work arrays of :func:`~.backstepping.controller_rhs` (:func:`controller_scratch`)."""

    msg: np.ndarray  # (N, msg_width(S)) messages, errata E8
    w1: np.ndarray  # (S,)
    v: np.ndarray  # (S,)


# design-parameter columns
P_TAU, P_G1, P_G2, P_K1, P_K2, P_GAMMA, P_SIG1, P_SIG2, P_SIG3, P_VARRHO, P_H = range(11)
NP = 11

# message columns
M_Y, M_ZETA1, M_ZETA2, M_ETA1, M_ETA2, M_Q, M_PHI, M_TAU, M_G2 = range(9)
M_XI1 = 9


@njit(cache=True, inline="always")
def msg_width(S):
    return 9 + 5 * S


@njit(cache=True, inline="always")
def m_xi2(S):
    return M_XI1 + S


@njit(cache=True, inline="always")
def m_f1(S):
    return M_XI1 + 2 * S


@njit(cache=True, inline="always")
def m_f2(S):
    return M_XI1 + 3 * S


@njit(cache=True, inline="always")
def m_df1(S):
    return M_XI1 + 4 * S


@njit(cache=True, inline="always")
def ZETA(N):
    return 0


@njit(cache=True, inline="always")
def XI(N):
    return 2 * N


@njit(cache=True, inline="always")
def ETA(N, S):
    return 2 * N + 2 * N * S


@njit(cache=True, inline="always")
def TH(N, S):
    return 4 * N + 2 * N * S


@njit(cache=True, inline="always")
def THE(N, S):
    return 4 * N + 3 * N * S


@njit(cache=True, inline="always")
def MU(N, S, E):
    return 4 * N + 3 * N * S + E * S


@njit(cache=True, inline="always")
def n_ctrl_state(N, S, E):
    return 5 * N + 3 * N * S + E * S


@njit(cache=True, inline="always")
def controller_scratch(N, S):
    """Fresh :class:`ControllerScratch` for N agents with S parameters each."""
    return ControllerScratch(np.zeros((N, msg_width(S))), np.empty(S), np.empty(S))
