"""Lyapunov bookkeeping of Section 3.2 (errata E12): with zero disturbance, zero estimation error
(x = zeta + Xi theta + eta) and the ideal input phi_i Q_i = -alpha_i2, the closed-loop derivative
of V = V1 + sum z_i2^2 / 2 equals

    sum_i [ -c_i K_i z_i1^2 - (tau_i k_i2 + phi_i^2 + D_i) z_i2^2
            - sigma_i1 th~_i . th^_i - sigma_i2 sum_j a_ij th~_ij . th^_ij ],

D_i = (tau_i+1)/4 (d alpha/d y_i)^2 + sum_j a_ij (tau_j+1)/4 (dbar alpha/d y_j)^2 (E11, E13):
every cross term of (15), (21), (22) cancels exactly (E7, E9, E11)."""

import numpy as np
import pytest

from mas_quant_env import AgentModel, Disturbance, Graph, KFilterBackstepping, Scenario
from mas_quant_env.closed_loop.kernel import reference_rows
from mas_quant_env.controller.backstepping import (
    agent_terms,
    alpha1_core,
    alpha1_partials,
    controller_rhs,
    pack_all,
    pack_message,
)
from mas_quant_env.controller.layout import ETA, P_H, TH, THE, XI, ZETA, controller_scratch, msg_width
from mas_quant_env.core import plant_rhs


def _topo(graph):
    order, done = [], set()
    while len(order) < graph.n_agents:
        for i in range(graph.n_agents):
            if i not in done and all(j in done for j in graph.in_neighbors[i]):
                order.append(i)
                done.add(i)
    return order


def _case(graph, seed):
    agents = (
        AgentModel.ship(0.21, 0.08, 0.28),
        AgentModel.manipulator(0.5, 2.0, 3.0),
        AgentModel.ship(0.23, 0.12, 0.35),
        AgentModel.ship(0.21, 0.15, 0.25),
    )
    sc = Scenario(graph=graph, agents=agents, disturbance=Disturbance("none"))
    rng = np.random.default_rng(seed)
    s, e = sc.n_params, graph.n_edges
    A = rng.normal(size=(4, s, s))
    gam = np.einsum("nij,nkj->nik", A, A) + 0.5 * np.eye(s)
    Ae = rng.normal(size=(e, s, s))
    game = np.einsum("nij,nkj->nik", Ae, Ae) + 0.5 * np.eye(s)
    ctrl = KFilterBackstepping(
        sc,
        tau=rng.uniform(1, 8, 4),
        k1=rng.uniform(0.5, 3, 4),
        k2=rng.uniform(0.5, 3, 4),
        sigma1=rng.uniform(0.05, 1, 4),
        sigma2=rng.uniform(0.05, 1, 4),
        Gamma=gam,
        Gamma_ij=game,
    )
    return sc, ctrl, rng


def _V(ctrl, x, C, t, theta, sc):
    n, s = ctrl.n_agents, ctrl.n_params
    ref = np.zeros((n, 3))
    reference_rows(sc.reference.code, np.asarray(sc.reference.params, float), t, ctrl.prm, n, ref)
    msg = np.zeros((n, msg_width(s)))
    pack_all(x[:, 0].copy(), np.zeros(n), C, ctrl.prm, ctrl.family, ctrl.phi, s, n, msg)
    v = 0.0
    for i in range(n):
        a1, z1, c, K, _ = alpha1_core(
            i, C, msg, ref[i, 0], ref[i, 1], ctrl.prm, ctrl.indptr, ctrl.indices, ctrl.weights, s, n, np.empty(s)
        )
        z2 = C[ETA(n, s) + 2 * i + 1] - a1
        tau = ctrl.params["tau"][i]
        tt = C[TH(n, s) + i * s : TH(n, s) + (i + 1) * s] - theta[i]
        v += 0.5 * z1**2 + 0.5 * z2**2 + tt @ np.linalg.solve(ctrl.Gamma[i], tt) / (2 * tau)
        for ed in range(ctrl.indptr[i], ctrl.indptr[i + 1]):
            j = ctrl.indices[ed]
            te = C[THE(n, s) + ed * s : THE(n, s) + (ed + 1) * s] - theta[j]
            v += ctrl.weights[ed] * te @ np.linalg.solve(ctrl.Gamma_ij[ed], te) / (2 * tau)
    return v


@pytest.mark.parametrize("kind", ["binary", "weighted"])
@pytest.mark.parametrize("seed", [0, 1])
def test_lyapunov_derivative_matches_derivation(kind, seed):
    graph = (
        Graph.paper()
        if kind == "binary"
        else Graph.from_edges(
            4,
            [(0, 1), (0, 2), (1, 3), (2, 3), (1, 2)],
            pinned=[0, 1],
            weights=[0.6, 1.7, 2.2, 0.45, 1.3],
            pinning_gain=0.8,
        )
    )
    sc, ctrl, rng = _case(graph, seed)
    n, s = ctrl.n_agents, ctrl.n_params
    theta = sc.nominal_theta()
    C = rng.normal(size=ctrl.n_state) * 0.5
    t = float(rng.uniform(0, 10))
    # zero estimation error (eqs. 4-6): x_i = zeta_i + Xi_i theta_i + eta_i
    x = np.zeros((n, 2))
    for i in range(n):
        xi = C[XI(n) + 2 * i * s : XI(n) + 2 * (i + 1) * s].reshape(2, s)
        x[i] = C[ZETA(n) + 2 * i : ZETA(n) + 2 * i + 2] + xi @ theta[i] + C[ETA(n, s) + 2 * i : ETA(n, s) + 2 * i + 2]
    y = x[:, 0].copy()
    ref = np.zeros((n, 3))
    reference_rows(sc.reference.code, np.asarray(sc.reference.params, float), t, ctrl.prm, n, ref)
    # ideal input phi_i Q_i = -alpha_i2 (E12), in topological order (alpha_i2 needs Q_j, E25)
    q = np.zeros(n)
    msg = np.zeros((n, msg_width(s)))
    pack_all(y, q, C, ctrl.prm, ctrl.family, ctrl.phi, s, n, msg)
    scratch = np.zeros(ctrl.n_state)
    for i in _topo(graph):
        out = agent_terms(
            i,
            C,
            msg,
            ref,
            ctrl.prm,
            ctrl.Gamma,
            ctrl.Gamma_ij,
            ctrl.indptr,
            ctrl.indices,
            ctrl.weights,
            s,
            n,
            scratch,
            np.empty(s),
            np.empty(s),
        )
        q[i] = -out[3] / ctrl.phi[i]
        pack_message(i, y[i], q[i], C, ctrl.prm, ctrl.family, ctrl.phi, s, n, msg)
    dC = np.zeros(ctrl.n_state)
    info = np.zeros((n, 7))
    controller_rhs(y, q, C, ref, ctrl.arrays, controller_scratch(n, s), dC, info)
    np.testing.assert_allclose(ctrl.phi * q, -info[:, 3], rtol=1e-12)  # consistent alpha_i2
    dx = np.zeros((n, 2))
    z = np.zeros((n, 2, 1))
    plant_rhs(t, x, q, sc.family_codes, theta, ctrl.phi, z, z, z, dx)
    # numerical d/dt V along the closed-loop vector field
    h = 1e-6
    vdot = (_V(ctrl, x + h * dx, C + h * dC, t + h, theta, sc) - _V(ctrl, x - h * dx, C - h * dC, t - h, theta, sc)) / (
        2 * h
    )
    # the derivation's value
    pa_msg = np.zeros((n, msg_width(s)))
    pack_all(y, q, C, ctrl.prm, ctrl.family, ctrl.phi, s, n, pa_msg)
    expected = 0.0
    for i in range(n):
        tau, k2 = ctrl.params["tau"][i], ctrl.params["k2"][i]
        a1, z1, c, K, _ = alpha1_core(
            i, C, pa_msg, ref[i, 0], ref[i, 1], ctrl.prm, ctrl.indptr, ctrl.indices, ctrl.weights, s, n, np.empty(s)
        )
        z2 = C[ETA(n, s) + 2 * i + 1] - a1
        parts = alpha1_partials(i, C, pa_msg, ref, ctrl.prm, ctrl.indptr, ctrl.indices, ctrl.weights, s, n)
        D = (tau + 1) / 4 * parts[1] ** 2
        th = C[TH(n, s) + i * s : TH(n, s) + (i + 1) * s]
        leak = ctrl.params["sigma1"][i] * (th - theta[i]) @ th
        for m, ed in enumerate(range(ctrl.indptr[i], ctrl.indptr[i + 1])):
            j, a = ctrl.indices[ed], ctrl.weights[ed]
            D += a * (ctrl.params["tau"][j] + 1) / 4 * (parts[2][m] / a) ** 2
            te = C[THE(n, s) + ed * s : THE(n, s) + (ed + 1) * s]
            leak += ctrl.params["sigma2"][i] * a * (te - theta[j]) @ te
        expected += -c * K * z1**2 - (tau * k2 + ctrl.phi[i] ** 2 + D) * z2**2 - leak
    assert vdot == pytest.approx(expected, rel=1e-6, abs=1e-6 * (1 + abs(expected)))
    assert ctrl.prm[:, P_H].sum() > 0
