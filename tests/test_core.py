"""Batched plant + quantizer + RK4/ZOH core."""

import numpy as np
import pytest

from mas_quant_env import AgentModel, BatchedSystem, Disturbance, Graph, QuantizerSpec, Scenario


def run(sc, u_seq, rngs=None, batch=1):
    sys = BatchedSystem(sc, batch)
    sys.reset(rngs)
    for u in u_seq:
        sys.step(u)
    return sys


def test_rk4_fourth_order_against_fine_solution():
    # smooth held input (no quantizer) so the ODE is smooth within each period
    base = Scenario.paper(quantizer=QuantizerSpec("none"), dt=0.1)
    u = [np.full((1, 4), 0.5 * np.sin(0.3 * k)) for k in range(20)]
    fine = run(base.replace(substeps=256), u).x
    errs = [np.abs(run(base.replace(substeps=s), u).x - fine).max() for s in (1, 2, 4, 8)]
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all(ratios > 12) and np.all(ratios < 20), (errs, ratios)  # 2^4 = 16


def test_batch_equals_single_bit_for_bit():
    agents = (AgentModel.ship(0.2, 0.1, 0.3), AgentModel.manipulator(0.5, 2.0, 4.0)) * 3
    sc = Scenario(
        graph=Graph.random(6, 0),
        agents=agents,
        theta_spread=0.3,
        y0_spread=0.2,
        disturbance=Disturbance("random", 0.4),
        substeps=2,
    )
    rng = np.random.default_rng(1)
    b = 5
    u_seq = [rng.uniform(-2, 2, (b, 6)) for _ in range(200)]
    batch = run(sc, u_seq, [np.random.default_rng(100 + k) for k in range(b)], batch=b)
    for k in range(b):
        single = run(sc, [u[k : k + 1] for u in u_seq], [np.random.default_rng(100 + k)])
        np.testing.assert_array_equal(batch.x[k], single.x[0])
        np.testing.assert_array_equal(batch.q[k], single.q[0])
        np.testing.assert_array_equal(batch.switches[k], single.switches[0])


def test_quantized_input_held_and_switch_count():
    sc = Scenario.paper()
    sys = BatchedSystem(sc, 1)
    sys.reset()
    sys.step(np.array([[0.25, 0.18, -0.35, 0.0]]))
    np.testing.assert_allclose(sys.q[0], [0.2, 0.0, -1 / 3, 0.0])
    np.testing.assert_array_equal(sys.switches[0], [1, 0, 1, 0])
    sys.step(np.array([[0.3, 0.18, -0.3, 0.0]]))  # hysteresis: agent 2 keeps -1/3
    np.testing.assert_allclose(sys.q[0], [0.25, 0.0, -1 / 3, 0.0])
    np.testing.assert_array_equal(sys.switches[0], [2, 0, 1, 0])
    assert sys.t[0] == pytest.approx(0.02)


def test_active_mask_and_partial_reset():
    sc = Scenario.paper()
    sys = BatchedSystem(sc, 3)
    sys.reset()
    sys.step(np.ones((3, 4)), active=np.array([True, False, True]))
    np.testing.assert_array_equal(sys.steps, [1, 0, 1])
    np.testing.assert_array_equal(sys.x[1], sc.sample().x0)
    sys.reset(indices=[0])
    np.testing.assert_array_equal(sys.steps, [0, 0, 1])
    with pytest.raises(ValueError, match=r"active must have shape \(3,\), got \(2,\)"):
        sys.step(np.ones((3, 4)), active=np.array([True, False]))  # the kernel would read past it
    np.testing.assert_array_equal(sys.steps, [0, 0, 1])


def test_divergence_detected():
    sc = Scenario.paper(state_bound=50.0)
    sys = BatchedSystem(sc, 2)
    sys.reset()
    for _ in range(300):
        sys.step(np.array([[1e4] * 4, [0.0] * 4]))
    np.testing.assert_array_equal(sys.diverged(), [True, False])


def test_input_shape_checked():
    sys = BatchedSystem(Scenario.paper(), 2)
    sys.reset()
    with pytest.raises(ValueError, match=r"shape \(2, 4\)"):
        sys.step(np.zeros(4))
    with pytest.raises(ValueError, match="batch_size"):
        BatchedSystem(Scenario.paper(), 0)
