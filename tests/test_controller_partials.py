"""Analytic partials of alpha_i1 (eq. 18, errata E7, E10, E11) against central differences."""

import numpy as np
import pytest

from mas_quant_env import AgentModel, Disturbance, Graph, KFilterBackstepping, Scenario
from mas_quant_env.controller.backstepping import alpha1_core, alpha1_partials, pack_all
from mas_quant_env.controller.layout import ETA, TH, THE, XI, ZETA, msg_width


def _graphs():
    binary = Graph.paper()
    weighted = Graph.from_edges(
        4, [(0, 1), (0, 2), (1, 3), (2, 3), (0, 3)], pinned=[0, 2], weights=[0.7, 1.8, 0.4, 2.5, 0.3], pinning_gain=1.6
    )
    return {"binary": binary, "weighted": weighted}


def _setup(graph, seed):
    agents = (
        AgentModel.ship(0.21, 0.08, 0.28),
        AgentModel.manipulator(0.5, 2.0, 3.0),
        AgentModel.ship(0.23, 0.12, 0.35),
        AgentModel.manipulator(0.3, 1.5, 2.0),
    )
    sc = Scenario(graph=graph, agents=agents, disturbance=Disturbance("none"))
    rng = np.random.default_rng(seed)
    ctrl = KFilterBackstepping(
        sc,
        tau=rng.uniform(1, 8, 4),
        k1=rng.uniform(0.5, 3, 4),
        k2=rng.uniform(0.5, 3, 4),
        g1=rng.uniform(1, 5, 4),
        g2=rng.uniform(1, 5, 4),
    )
    C = rng.normal(size=ctrl.n_state)
    y = rng.normal(size=4)
    q = rng.normal(size=4)
    ref = rng.normal(size=(4, 3)) * (graph.pinning > 0)[:, None]
    return sc, ctrl, C, y, q, ref


def _alpha1(ctrl, i, C, y, q, ref):
    n, s = ctrl.n_agents, ctrl.n_params
    msg = np.zeros((n, msg_width(s)))
    pack_all(y, q, C, ctrl.prm, ctrl.family, ctrl.phi, s, n, msg)
    return alpha1_core(
        i, C, msg, ref[i, 0], ref[i, 1], ctrl.prm, ctrl.indptr, ctrl.indices, ctrl.weights, s, n, np.empty(s)
    )[0]


def _fd(f, x, idx, h=1e-6):
    xp, xm = x.copy(), x.copy()
    xp[idx] += h
    xm[idx] -= h
    return (f(xp) - f(xm)) / (2 * h)


@pytest.mark.parametrize("kind", ["binary", "weighted"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_alpha1_partials_match_finite_differences(kind, seed):
    sc, ctrl, C, y, q, ref = _setup(_graphs()[kind], seed)
    n, s = ctrl.n_agents, ctrl.n_params
    msg = np.zeros((n, msg_width(s)))
    pack_all(y, q, C, ctrl.prm, ctrl.family, ctrl.phi, s, n, msg)
    checked = 0
    for i in range(n):
        (a1, d_yi, d_yj, d_thi, d_thij, d_zi2, d_Xi2, d_ei2, d_zj2, d_Xj2, d_ej2, d_yr, d_yrd) = alpha1_partials(
            i, C, msg, ref, ctrl.prm, ctrl.indptr, ctrl.indices, ctrl.weights, s, n
        )
        assert a1 == pytest.approx(_alpha1(ctrl, i, C, y, q, ref))
        fC = lambda c: _alpha1(ctrl, i, c, y, q, ref)  # noqa: E731
        fy = lambda yy: _alpha1(ctrl, i, C, yy, q, ref)  # noqa: E731
        fr = lambda rr: _alpha1(ctrl, i, C, y, q, rr)  # noqa: E731
        tol = dict(rel=1e-6, abs=1e-7)
        assert d_yi == pytest.approx(_fd(fy, y, i), **tol)
        assert d_zi2 == pytest.approx(_fd(fC, C, ZETA(n) + 2 * i + 1), **tol)
        assert d_ei2 == pytest.approx(_fd(fC, C, ETA(n, s) + 2 * i + 1), **tol)  # = 0 (E8)
        assert d_yr == pytest.approx(_fd(fr, ref, (i, 0)), **tol)
        assert d_yrd == pytest.approx(_fd(fr, ref, (i, 1)), **tol)
        for k in range(s):
            assert d_thi[k] == pytest.approx(_fd(fC, C, TH(n, s) + i * s + k), **tol)
            assert d_Xi2[k] == pytest.approx(_fd(fC, C, XI(n) + (2 * i + 1) * s + k), **tol)
        for m, e in enumerate(range(ctrl.indptr[i], ctrl.indptr[i + 1])):
            j = ctrl.indices[e]
            assert d_yj[m] == pytest.approx(_fd(fy, y, j), **tol)
            assert d_zj2[m] == pytest.approx(_fd(fC, C, ZETA(n) + 2 * j + 1), **tol)
            assert d_ej2[m] == pytest.approx(_fd(fC, C, ETA(n, s) + 2 * j + 1), **tol)
            for k in range(s):
                assert d_thij[m, k] == pytest.approx(_fd(fC, C, THE(n, s) + e * s + k), **tol)
                assert d_Xj2[m, k] == pytest.approx(_fd(fC, C, XI(n) + (2 * j + 1) * s + k), **tol)
            checked += 1
        # nothing else moves alpha_i1: a non-neighbour's output, its own eta_i1, Xi_i1, Q
        others = [j for j in range(n) if j != i and j not in ctrl.in_neighbors(i)]
        for j in others:
            assert _fd(fy, y, j) == pytest.approx(0.0, abs=1e-8)
        assert _fd(fC, C, ETA(n, s) + 2 * i) == pytest.approx(0.0, abs=1e-8)
    assert checked == ctrl.n_edges
