import json

import numpy as np
import pytest

from mas_quant_env import AgentModel, Disturbance, Graph, QuantizerSpec, Reference, Scenario


def test_paper_scenario_section4():
    sc = Scenario.paper()
    assert sc.n_agents == 4 and sc.n_params == 3
    np.testing.assert_allclose(
        sc.nominal_theta(), [[0.21, 0.08, 0.28], [0.2, 0.1, 0.3], [0.23, 0.12, 0.35], [0.21, 0.15, 0.25]]
    )
    assert sc.y0 == (0.1, 0.2, 0.3, 0.4) and sc.x2_0 == (0, 0, 0, 0)  # errata E21
    assert sc.quantizer.rho == 0.2 and sc.quantizer.epsilon == 0.6
    assert sc.horizon == 30.0 and sc.max_steps == 3000  # errata E22
    d = sc.sample()
    np.testing.assert_allclose(d.w_amp[:, 1, 0], [0.1, 0.2, 0.3, 0.4])  # errata E19
    np.testing.assert_allclose(d.w_freq[:, 1, 0], [1, 2, 3, 4])
    assert np.all(d.w_amp[:, 0] == 0)


def test_ydot_zero_option():
    sc = Scenario.paper(ydot_zero=True)
    np.testing.assert_allclose(sc.x2_0, [0.21 * 0.1, 0.2 * 0.2, 0.23 * 0.3, 0.21 * 0.4])


def test_mixed_families_pad_theta():
    agents = (AgentModel.ship(0.2, 0.1, 0.3), AgentModel.manipulator(0.5, 2.0, 4.0), AgentModel.ship(0.2, 0.1, 0.3))
    sc = Scenario(graph=Graph.chain(3), agents=agents)
    th = sc.nominal_theta()
    assert th.shape == (3, 3)
    np.testing.assert_allclose(th[1], [0.25, 2.0, 0.0])
    assert sc.sample().phi[1] == 0.5


def test_defaults_follow_graph_size():
    sc = Scenario(graph=Graph.chain(6))
    assert len(sc.agents) == 6 and sc.y0[-1] == pytest.approx(0.6)


@pytest.mark.parametrize(
    "kw, msg",
    [
        (dict(dt=0.0), "dt"),
        (dict(dt=-1.0), "dt"),
        (dict(dt=np.nan), "dt"),
        (dict(substeps=0), "substeps"),
        (dict(substeps=1.5), "substeps"),
        (dict(horizon=0.0), "horizon"),
        (dict(y0=(0.1, 0.2)), "y0"),
        (dict(y0=(0.1, np.nan, 0.2, 0.3)), "y0"),
        (dict(x2_0=(0, 0, np.inf, 0)), "x2_0"),
        (dict(theta_spread=1.0), "theta_spread"),
        (dict(y0_spread=-0.1), "y0_spread"),
        (dict(state_bound=0.0), "state_bound"),
        (dict(agents=(AgentModel.ship(1, 1, 1),)), "agents"),
        (dict(graph=np.eye(4)), "graph"),
    ],
)
def test_field_validation(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Scenario(**kw)


def test_nested_validation_messages():
    with pytest.raises(ValueError, match="rho"):
        Scenario(quantizer=QuantizerSpec(rho=0.0))
    with pytest.raises(ValueError, match="epsilon"):
        Scenario(quantizer=QuantizerSpec(epsilon=1.5))
    with pytest.raises(ValueError, match="phi"):
        Scenario(agents=tuple(AgentModel("ship", (1, 1, 1), 0.0) for _ in range(4)))
    with pytest.raises(TypeError, match="unknown Scenario field"):
        Scenario.paper().replace(tau=3)


def test_json_round_trip():
    sc = Scenario(
        graph=Graph.random(5, 1),
        agents=(AgentModel.manipulator(0.5, 2.0, 4.0),) * 5,
        reference=Reference.sinusoid(2.0, 0.5),
        disturbance=Disturbance("random", 0.3),
        quantizer=QuantizerSpec("uniform", step=0.05),
        dt=0.02,
        substeps=3,
        theta_spread=0.2,
        y0_spread=0.1,
    )
    text = sc.to_json()
    json.loads(text)
    assert Scenario.from_json(text) == sc
    assert Scenario.from_dict(Scenario.paper().to_dict()) == Scenario.paper()


def test_unknown_keys_rejected():
    d = Scenario.paper().to_dict()
    d["tau"] = 6
    with pytest.raises(ValueError, match="unknown Scenario key"):
        Scenario.from_dict(d)
    d = Scenario.paper().to_dict()
    d["quantizer"]["levels"] = 3
    with pytest.raises(ValueError, match="unknown quantizer key"):
        Scenario.from_dict(d)


def test_randomization_uses_only_the_given_generator():
    sc = Scenario.paper(theta_spread=0.5, y0_spread=0.2, disturbance=Disturbance("paper", randomize_phase=True))
    with pytest.raises(ValueError, match="Generator"):
        sc.sample()
    a = sc.sample(np.random.default_rng(7))
    b = sc.sample(np.random.default_rng(7))
    c = sc.sample(np.random.default_rng(8))
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.w_phase, b.w_phase)
    assert not np.array_equal(a.theta, c.theta)
    ratio = a.theta / sc.nominal_theta()
    assert np.all((ratio >= 0.5) & (ratio <= 1.5))


def test_random_disturbance_respects_bound():
    dist = Disturbance("random", bound=0.7, n_modes=4)
    amp, freq, phase = dist.tables(6, np.random.default_rng(3))
    w = dist.evaluate(np.linspace(0, 50, 5001), amp, freq, phase)  # (T, N, 2)
    assert np.linalg.norm(w, axis=-1).max() <= 0.7
    assert np.linalg.norm(w, axis=-1).max() > 0.3
    with pytest.raises(ValueError, match="bound"):
        Disturbance("random", bound=-1.0)
