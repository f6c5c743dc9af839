"""Closed-loop behaviour of the K-filter backstepping controller (simulate, errata E25-E28)."""

import numpy as np
import pytest

from mas_quant_env import Disturbance, Graph, KFilterBackstepping, Scenario, simulate
from mas_quant_env.closed_loop import (
    SimulationResult,
    SimulationResults,
    random_scenario,
    rollout_policy,
    theorem1_sweep,
)


@pytest.fixture(scope="module")
def paper_run():
    sc = Scenario.paper()
    return simulate(sc, KFilterBackstepping(sc, tau=6.0), horizon=1.0)


def test_faithful_run_is_bounded_and_has_the_e26_e27_transient(paper_run):
    r = paper_run
    assert r.bounded and r.t_end == pytest.approx(1.0)
    m = r.metrics(windows=((0.0, None),))
    # E27: |u_4| reaches about 1e5 in the first milliseconds at tau = 6
    assert 3e4 < m["max_u"][3] < 3e5
    assert np.all(m["max_u"][:3] < m["max_u"][3])
    # E26: mu_hat_4 jumps to about 13
    assert 8.0 < np.nanmax(r.mu_hat[:, 3]) < 20.0
    # the transient needs sampling periods far below 2e-5 s (E26) and is over within ~0.1 s
    assert np.nanmin(r.h_min[1:50]) < 2e-6
    late = r.t > 0.9
    assert np.all(np.abs(r.error[late]) < 0.06)
    assert np.nanmax(r.q_absmax[r.t > 0.5]) < 200


def test_fixed_period_of_one_millisecond_diverges_at_once():
    sc = Scenario.paper()
    r = simulate(sc, KFilterBackstepping(sc, tau=6.0), horizon=0.2, dt=1e-3)
    assert r.diverged and r.t_end < 0.01  # E26: within milliseconds


def test_cyclic_graph_is_refused_and_ill_posed():
    sc = Scenario.paper(graph=Graph.ring(4))
    with pytest.raises(ValueError, match="E28"):
        KFilterBackstepping(sc)
    with pytest.warns(UserWarning, match="E28"):
        ctrl = KFilterBackstepping(sc, allow_cyclic=True)
    r = simulate(sc, ctrl, horizon=0.05)
    assert r.diverged and r.t_end < 0.01


def test_adaptive_mode_converges_as_tol_shrinks():
    sc = Scenario.paper()
    ctrl = KFilterBackstepping(sc, tau=6.0)
    a = simulate(sc, ctrl, horizon=0.3, tol=0.8)
    b = simulate(sc, ctrl, horizon=0.3, tol=0.2)
    assert a.total_steps < b.total_steps
    np.testing.assert_allclose(a.y, b.y, atol=2e-3)
    np.testing.assert_allclose(a.mu_hat[-1], b.mu_hat[-1], rtol=0.05)


def test_batch_equals_single_runs():
    sc = Scenario.paper(theta_spread=0.3, disturbance=Disturbance("paper", randomize_phase=True))
    ctrl = KFilterBackstepping(sc, tau=2.0)
    batch = simulate(sc, ctrl, horizon=0.2, batch_size=3, rng=7)
    gens = np.random.default_rng(7).spawn(3)
    for b in (0, 2):
        single = simulate(sc, ctrl, horizon=0.2, rng=[gens[b]])
        np.testing.assert_array_equal(single.y, batch[b].y)
        np.testing.assert_array_equal(single.q, batch[b].q)
    assert not np.array_equal(batch[0].y, batch[1].y)


def test_fixed_mode_grid_and_zoh_semantics():
    sc = Scenario.paper()
    ctrl = KFilterBackstepping.practical(sc)
    r = simulate(sc, ctrl, horizon=1.0, dt=0.01, out_dt=0.01)
    assert r.t.shape == (101,) and r.bounded
    np.testing.assert_allclose(np.diff(r.t), 0.01)
    assert np.all(r.n_steps[1:] == 1)
    # Q is the hysteresis-quantized u (eq. 2, E1): every value is a quantizer level or 0
    q = np.abs(r.q[np.isfinite(r.q)])
    levels = np.concatenate([[0.0], sc.quantizer.build().levels(40)])  # q_l, (1 + delta) q_l
    assert np.all(np.min(np.abs(q[:, None] - levels[None, :]), axis=1) < 1e-9 * (1 + q))


def test_csv_and_metrics(tmp_path, paper_run):
    path = paper_run.to_csv(tmp_path / "out.csv")
    head = open(path).readline().strip().split(",")
    assert head == ["t", "y_r", "y_1", "y_2", "y_3", "y_4", "u_1", "u_2", "u_3", "u_4", "Q_1", "Q_2", "Q_3", "Q_4"]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (paper_run.t.size, 14)
    np.testing.assert_allclose(data[:, 2:6], paper_run.y, rtol=1e-9, atol=1e-12)
    m = paper_run.metrics()
    assert set(m) >= {"max_u", "max_q", "switches", "status"}
    assert "| agent |" in paper_run.metrics_table()


def test_policy_matches_the_compiled_closed_loop_at_small_period():
    sc = Scenario.paper(dt=2e-5, substeps=1)
    ctrl = KFilterBackstepping(sc, tau=6.0, max_substep=2e-5)
    pol = rollout_policy(sc, ctrl, horizon=0.01)
    ref = simulate(sc, KFilterBackstepping(sc, tau=6.0), horizon=0.01, dt=2e-5, out_dt=2e-5)
    assert pol.bounded and ref.bounded
    # the policy integrates its filters from interpolated samples; the kernel from the plant
    np.testing.assert_allclose(pol.y, ref.y, atol=2e-4)
    assert np.nanmax(np.abs(pol.u)) == pytest.approx(np.nanmax(np.abs(ref.u)), rel=0.2)


def test_invalid_parameters_raise():
    sc = Scenario.paper()
    with pytest.raises(ValueError, match="tau"):
        KFilterBackstepping(sc, tau=0.5)
    with pytest.raises(ValueError, match="g1"):
        KFilterBackstepping(sc, g1=-1.0)
    with pytest.raises(ValueError, match="k2"):
        KFilterBackstepping(sc, k2=[1, 1, 0, 1])
    with pytest.raises(ValueError, match="Gamma"):
        KFilterBackstepping(sc, Gamma=-np.eye(3))
    with pytest.raises(ValueError, match="one entry per agent"):
        KFilterBackstepping(sc, varrho=[0.1, 0.1])
    with pytest.raises(ValueError, match="dt"):
        simulate(sc, horizon=1.0, dt=-1.0)


def test_small_theorem1_sweep():
    rows = theorem1_sweep(3, seed=0, tau=2.0, horizon=4.0)
    assert len(rows) == 3
    for r in rows:
        assert r["acyclic"] and r["bounded"], r
        assert np.isfinite(r["max_err_late"]) and r["max_err_late"] < 0.5
    fams = {a.family for k in range(6) for a in random_scenario(k).agents}
    assert fams == {"ship", "manipulator"}
    assert not random_scenario(3, acyclic=False).graph.is_acyclic()


def test_step_limit_is_its_own_status_not_divergence():
    sc = Scenario.paper()
    r = simulate(sc, KFilterBackstepping(sc, tau=6.0), horizon=0.3, max_steps=500)
    assert r.status == "step limit" and r.total_steps == 500 and r.t_end < 0.3
    assert r.step_limited and not r.diverged and not r.bounded
    d = simulate(sc, KFilterBackstepping(sc, tau=6.0), horizon=0.2, dt=1e-3)
    assert d.diverged and not d.step_limited and not d.bounded
    with pytest.raises(ValueError, match="status"):
        SimulationResult(**{**d.__dict__, "status": "exploded"})


def test_batch_size_none_gives_one_result_an_integer_a_list(tmp_path):
    sc = Scenario.paper(theta_spread=0.3)
    ctrl = KFilterBackstepping.practical(sc)
    one = simulate(sc, ctrl, horizon=0.05, dt=0.01, rng=3)
    assert isinstance(one, SimulationResult)
    listed = simulate(sc, ctrl, horizon=0.05, dt=0.01, batch_size=1, rng=3)
    assert isinstance(listed, SimulationResults) and len(listed) == 1
    np.testing.assert_array_equal(listed[0].y, one.y)
    two = simulate(sc, ctrl, horizon=0.05, dt=0.01, batch_size=2, rng=3)
    assert isinstance(two, SimulationResults) and len(two) == 2
    assert two.status == ["ok", "ok"] and two.bounded.tolist() == [True, True]
    assert two.diverged.tolist() == [False, False]
    for bad in (0, True, 1.5, "2"):
        with pytest.raises(ValueError, match="batch_size"):
            simulate(sc, ctrl, horizon=0.05, dt=0.01, batch_size=bad)
    assert isinstance(rollout_policy(sc, ctrl, horizon=0.05, rng=3), SimulationResult)
    pol = rollout_policy(sc, ctrl, horizon=0.05, batch_size=2, rng=3)
    assert isinstance(pol, SimulationResults) and len(pol) == 2
    pytest.importorskip("matplotlib")
    path = two.plot(tmp_path / "batch.png", what="both", title="two copies")
    assert path.stat().st_size > 0
    assert one.plot(tmp_path / "one.png", what="inputs").stat().st_size > 0
    with pytest.raises(ValueError, match="what"):
        two.plot(tmp_path / "x.png", what="everything")


def _depth_by_definition(g):
    depth = [None] * g.n_agents
    while any(d is None for d in depth):
        for i in range(g.n_agents):
            nb = g.in_neighbors[i]
            if depth[i] is None and all(depth[j] is not None for j in nb):
                depth[i] = 1 + max((depth[j] for j in nb), default=-1)
    return max(depth)


def test_graph_depth():
    assert Graph.paper().depth() == 2  # 4 <- 2, 3 <- 1 (errata E20)
    assert Graph.chain(5).depth() == 4
    assert Graph.star(5).depth() == 1
    assert Graph([[0.0]], [1.0]).depth() == 0
    assert Graph.ring(4).depth() == -1
    for seed in range(8):
        g = Graph.random(int(3 + seed), seed, mean_in_degree=1.8)
        assert g.depth() == _depth_by_definition(g)
