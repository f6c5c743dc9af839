"""ParallelEnv / AEC form: PettingZoo checkers, determinism, bounds, divergence, contract."""

import copy
import pickle
import warnings

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)

from mas_quant_env import BatchedSystem, Disturbance, Graph, Scenario, consensus_tracking_v0
from mas_quant_env.consensus_tracking_v0 import parallel_env

RANDOM = dict(theta_spread=0.3, y0_spread=0.5, disturbance=Disturbance("random", bound=0.5))


def rollout(env, actions):
    """Step with pre-drawn actions (T, N); return every returned item per step."""
    out = []
    for a in actions:
        res = env.step({ag: a[i : i + 1].astype(np.float32) for i, ag in enumerate(env.possible_agents)})
        out.append(res)
        if not env.agents:
            break
    return out


# ---------------------------------------------------------------- PettingZoo's own checkers
@pytest.mark.parametrize("kw", [{}, dict(observation="state", history=3, **RANDOM)])
def test_parallel_api(kw):
    parallel_api_test(parallel_env(**kw), num_cycles=600)


@pytest.mark.parametrize("kw", [{}, dict(observation="state", history=2, **RANDOM)])
def test_aec_api(kw):
    api_test(consensus_tracking_v0.env(**kw), num_cycles=300)


def test_seed_tests():
    parallel_seed_test(lambda: parallel_env(**RANDOM), num_cycles=100)
    seed_test(lambda: consensus_tracking_v0.env(**RANDOM), num_cycles=100)


def test_max_cycles():
    max_cycles_test(consensus_tracking_v0)


def test_render():
    render_test(consensus_tracking_v0.env)


def test_state():
    state_test(consensus_tracking_v0.env(), parallel_env(), num_cycles=20)


# ---------------------------------------------------------------- determinism and seeding
def test_multistep_determinism_500_steps():
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1, 1, (500, 4))
    e1, e2 = parallel_env(**RANDOM), parallel_env(**RANDOM)
    r1, r2 = e1.reset(seed=123), e2.reset(seed=123)
    for a, b in zip(r1[0].values(), r2[0].values()):
        np.testing.assert_array_equal(a, b)
    assert r1[1] == r2[1]
    s1, s2 = rollout(e1, actions), rollout(e2, actions)
    assert len(s1) == len(s2) == 500
    for (o1, rw1, t1, tr1, i1), (o2, rw2, t2, tr2, i2) in zip(s1, s2):
        assert o1.keys() == o2.keys()
        for k in o1:
            assert o1[k].tobytes() == o2[k].tobytes()
        assert rw1 == rw2 and t1 == t2 and tr1 == tr2 and i1 == i2
    assert e1.state().tobytes() == e2.state().tobytes()


def test_different_seeds_differ_and_reset_without_seed_continues():
    e = parallel_env(**RANDOM)
    o1, _ = e.reset(seed=1)
    o2, _ = e.reset(seed=2)
    assert not np.array_equal(o1["agent_0"], o2["agent_0"])
    e.reset(seed=1)
    o3, _ = e.reset()  # continues the Generator: a new draw, not a repeat
    assert not np.array_equal(o1["agent_3"], o3["agent_3"])
    e2 = parallel_env(**RANDOM)
    e2.reset(seed=1)
    o4, _ = e2.reset()
    np.testing.assert_array_equal(o3["agent_3"], o4["agent_3"])


# ---------------------------------------------------------------- spaces, bounds, episode end
def test_spaces_built_once_and_identical():
    e = parallel_env(history=2)
    for a in e.possible_agents:
        assert e.observation_space(a) is e.observation_space(a)
        assert e.action_space(a) is e.action_space(a)
        assert e.observation_space(a) == e.observation_space("agent_0")
    assert e.observation_space("agent_0").shape == (9,)
    assert e.action_space("agent_0").shape == (1,)
    assert parallel_env(observation="state").observation_space("agent_0").shape == (9,)
    assert e.metadata["render_modes"] == ["human", "rgb_array"]
    assert e.possible_agents == ["agent_0", "agent_1", "agent_2", "agent_3"]


@pytest.mark.parametrize("pattern", ["uniform", "bang", "huge"])
def test_long_rollouts_stay_in_space_and_finite(pattern):
    e = parallel_env(observation="state", history=2, **RANDOM)
    obs, _ = e.reset(seed=5)
    rng = np.random.default_rng(0)
    space = e.observation_space("agent_0")
    steps = 0
    while e.agents:
        if pattern == "uniform":
            a = rng.uniform(-1, 1, 4)
        elif pattern == "bang":
            a = np.where((steps // 7) % 2 == 0, 1.0, -1.0) * np.array([1, -1, 1, -1])
        else:  # far outside [-1, 1]: clipped to +-u_max
            a = rng.choice([-1e9, 1e9], 4)
        obs, rew, term, trunc, info = e.step({ag: np.array([a[i]]) for i, ag in enumerate(e.agents)})
        steps += 1
        for ag, o in obs.items():
            assert o.dtype == np.float32 and space.contains(o), (ag, o)
            assert np.isfinite(rew[ag]) and rew[ag] <= 0.0
            assert type(term[ag]) is bool and type(trunc[ag]) is bool
            assert abs(info[ag]["quantized_input"]) <= space.high[6]
    assert steps == e.max_cycles == 3000
    assert all(trunc.values()) and not any(term.values())


def test_divergence_ends_episode_cleanly():
    e = parallel_env(state_bound=3.0)  # bang-bang at u_max = 10 leaves |x| <= 3 quickly
    e.reset(seed=0)
    steps = 0
    while e.agents:
        obs, rew, term, trunc, info = e.step({a: np.array([1.0], np.float32) for a in e.agents})
        steps += 1
    assert steps < e.max_cycles
    assert all(term.values()) and not any(trunc.values())
    assert all(i["diverged"] for i in info.values())
    assert all(tuple(i) == consensus_tracking_v0.INFO_KEYS for i in info.values())
    for a, o in obs.items():
        assert np.all(np.isfinite(o)) and e.observation_space(a).contains(o)
        assert np.isfinite(rew[a])
    assert e.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        e.step({})


@pytest.mark.parametrize("u", [1e300, -1.7e308, 1e30])
def test_unscaled_huge_inputs_terminate_cleanly(u):
    e = parallel_env(u_max=None)
    assert np.isinf(e.action_space("agent_0").high).all()
    e.reset(seed=0)
    obs, rew, term, trunc, info = e.step({a: np.array([u]) for a in e.agents})
    assert all(term.values()) and all(i["diverged"] for i in info.values())
    for a in obs:
        assert np.all(np.isfinite(obs[a])) and np.isfinite(rew[a])
        assert e.observation_space(a).contains(obs[a])
    assert np.all(np.isfinite(e.state()))
    assert all(np.all(np.isfinite(v)) for v in e.measurements().values())


def test_unscaled_action_is_raw_input_and_scaled_action_is_u_max_times_a():
    sc = Scenario()
    u = np.array([[0.7, -3.0, 12.0, 0.05]])
    ref = BatchedSystem(sc, 1)
    ref.reset()
    ref.step(u)
    raw = parallel_env(u_max=None)
    raw.reset(seed=0)
    raw.step({a: np.array([u[0, i]]) for i, a in enumerate(raw.agents)})
    np.testing.assert_array_equal(raw.measurements()["y"], ref.x[0, :, 0])
    np.testing.assert_array_equal(raw.measurements()["q"], ref.q[0])
    scaled = parallel_env(u_max=20.0)
    scaled.reset(seed=0)
    scaled.step({a: np.array([u[0, i] / 20.0]) for i, a in enumerate(scaled.agents)})
    np.testing.assert_allclose(scaled.measurements()["y"], ref.x[0, :, 0], rtol=0, atol=1e-12)


def test_custom_reference_matches_the_builtin_it_reproduces():
    """A Python-callable reference (evaluated outside the compiled step) gives the same task
    as the built-in sinusoid it writes out."""
    from mas_quant_env import Reference

    custom = Reference.custom(
        lambda t: (0.5 + 2.0 * np.sin(1.5 * t + 0.3), 3.0 * np.cos(1.5 * t + 0.3), -4.5 * np.sin(1.5 * t + 0.3))
    )
    envs = [
        parallel_env(reference=r, observation="state", history=1)
        for r in (custom, Reference.sinusoid(2.0, 1.5, 0.3, 0.5))
    ]
    actions = np.random.default_rng(3).uniform(-1, 1, (60, 4))
    out = []
    for e in envs:
        e.reset(seed=0)
        out.append([e.step({a: actions[k, i : i + 1] for i, a in enumerate(e.agents)})[:2] for k in range(60)])
    for (o1, r1), (o2, r2) in zip(*out):
        for a in o1:
            np.testing.assert_allclose(o1[a], o2[a], rtol=1e-6, atol=1e-6)
            assert r1[a] == pytest.approx(r2[a], rel=1e-9, abs=1e-12)
    before = (envs[0].state().copy(), envs[0].measurements())
    with pytest.raises(ValueError, match="finite"):  # a rejected step changes nothing
        envs[0].step({a: np.array([np.nan if i == 2 else 0.0]) for i, a in enumerate(envs[0].agents)})
    np.testing.assert_array_equal(envs[0].state(), before[0])
    np.testing.assert_array_equal(envs[0].measurements()["reference"], before[1]["reference"])


def test_bad_actions_raise_naming_the_agent():
    e = parallel_env()
    e.reset(seed=0)
    acts = {a: np.array([0.0]) for a in e.agents}
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="agent_2"):
            e.step({**acts, "agent_2": np.array([bad])})
    with pytest.raises(ValueError, match="agent_1"):
        e.step({k: v for k, v in acts.items() if k != "agent_1"})
    with pytest.raises(ValueError, match="shape"):
        e.step({**acts, "agent_0": np.zeros(2)})


def test_constructor_validation():
    with pytest.raises(TypeError, match="bogus"):
        parallel_env(bogus=1)
    for kw, word in [
        ({"u_max": -1}, "u_max"),
        ({"u_max": np.inf}, "u_max"),
        ({"max_cycles": 0}, "max_cycles"),
        ({"observation": "full"}, "observation"),
        ({"history": -1}, "history"),
        ({"input_weight": -1.0}, "input_weight"),
        ({"render_mode": "ansi"}, "render_mode"),
        ({"dt": 0.0}, "dt"),
        ({"substeps": 0}, "substeps"),
    ]:
        with pytest.raises(ValueError, match=word):
            parallel_env(**kw)
    with pytest.raises(TypeError, match="Scenario"):
        parallel_env(scenario="paper")


def test_scenario_keywords_and_max_cycles_default():
    sc = Scenario(graph=Graph.chain(6), horizon=2.0)
    e = parallel_env(scenario=sc, dt=0.02)
    assert e.scenario.dt == 0.02 and e.scenario.graph == Graph.chain(6)
    assert e.max_cycles == 100 and len(e.possible_agents) == 6
    assert e.graph is e.scenario.graph
    assert parallel_env(max_cycles=7).max_cycles == 7


# ---------------------------------------------------------------- observation content
def test_observation_entries_match_their_definitions():
    g = Graph.random(12, 3, mean_in_degree=2.5, acyclic=False, n_pinned=2)
    e = parallel_env(graph=g, observation="state", history=2, **RANDOM)
    obs, _ = e.reset(seed=3)
    rng = np.random.default_rng(1)
    ys = [e.measurements()["y"]]
    for _ in range(4):
        obs, _, _, _, info = e.step({a: rng.uniform(-1, 1, 1) for a in e.agents})
        ys.append(e.measurements()["y"])
    m = e.measurements()
    st = e.state()
    n = g.n_agents
    x = st[: 2 * n].reshape(n, 2).astype(float)
    yr, yrd, yrdd = e.scenario.reference.evaluate(m["t"])
    O = np.stack([obs[a] for a in e.possible_agents])
    z = (g.laplacian + np.diag(g.pinning)) @ m["y"] - g.pinning * yr  # eq. (11)
    np.testing.assert_allclose(O[:, 0], m["y"], rtol=1e-6)
    np.testing.assert_allclose(O[:, 1], z, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose([info[a]["consensus_error"] for a in e.possible_agents], z, atol=1e-12)
    np.testing.assert_allclose(O[:, 2:5], g.pinning[:, None] * [yr, yrd, yrdd], rtol=1e-6)
    np.testing.assert_array_equal(O[:, 5], g.pinned.astype(np.float32))
    np.testing.assert_allclose(O[:, 6], m["q"], rtol=1e-6)
    np.testing.assert_allclose(O[:, 7], x[:, 1], rtol=1e-6)
    np.testing.assert_allclose(O[:, 8], g.laplacian @ x[:, 1], rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(O[:, 9], ys[-2], rtol=1e-6)
    np.testing.assert_allclose(O[:, 10], ys[-3], rtol=1e-6)
    np.testing.assert_allclose([info[a]["tracking_error"] for a in e.possible_agents], m["y"] - yr, atol=1e-12)


def test_reward_definition():
    e = parallel_env(tracking_weight=2.0, input_weight=0.5)
    e.reset(seed=0)
    _, rew, _, _, info = e.step({a: np.array([0.3]) for a in e.agents})
    for a in e.agents:
        ex = -(2.0 * info[a]["tracking_error"] ** 2 + 0.5 * info[a]["quantized_input"] ** 2)
        assert rew[a] == pytest.approx(ex, rel=1e-12)
    assert info["agent_0"]["switches"] >= 1


def test_measurements_contract():
    e = parallel_env()
    e.reset(seed=0)
    e.step({a: np.array([0.5]) for a in e.agents})
    m = e.measurements()
    assert set(m) == {"t", "y", "q", "reference"}
    assert isinstance(m["t"], float) and m["t"] == pytest.approx(0.01)
    assert m["y"].shape == (4,) and m["q"].shape == (4,) and m["reference"].shape == (4, 3)
    assert all(v.dtype == np.float64 for k, v in m.items() if k != "t")
    r = np.array(e.scenario.reference.evaluate(0.01))
    np.testing.assert_allclose(m["reference"][0], r)
    np.testing.assert_array_equal(m["reference"][1:], 0.0)
    m["y"][:] = 99.0  # copies: the env is unaffected
    assert not np.any(e.measurements()["y"] == 99.0)


def test_state_space_and_content():
    e = parallel_env()
    e.reset(seed=0)
    s = e.state()
    assert s.shape == (16,) and s.dtype == np.float32 and e.state_space.contains(s)
    np.testing.assert_allclose(s[0:8:2], e.scenario.y0, rtol=1e-6)
    e.step({a: np.array([1.0]) for a in e.agents})
    assert e.state()[-1] == pytest.approx(0.01)


def test_render_frames():
    e = parallel_env(render_mode="rgb_array", graph=Graph.chain(5))
    e.reset(seed=0)
    for _ in range(10):
        e.step({a: np.array([0.2]) for a in e.agents})
    f = e.render()
    assert f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3 and f.std() > 0
    e.close()
    h = parallel_env(render_mode="human")
    h.reset(seed=0)
    assert h.render() is None
    h.close()


def test_pickle_and_deepcopy():
    for make in (lambda: parallel_env(**RANDOM), lambda: consensus_tracking_v0.env(**RANDOM)):
        e = make()
        e.reset(seed=4)
        if hasattr(e, "agent_iter"):
            e.step(np.array([0.1], np.float32))
        else:
            e.step({a: np.array([0.1]) for a in e.agents})
        for make_clone in (copy.deepcopy, lambda x: pickle.loads(pickle.dumps(x))):
            clone = make_clone(e)
            if hasattr(e, "agent_iter"):
                for env_ in (e, clone):
                    env_.step(np.array([0.5], np.float32))
                assert clone.unwrapped.state().tobytes() == e.unwrapped.state().tobytes()
                assert clone.agent_selection == e.agent_selection
            else:
                r1 = e.step({a: np.array([0.5]) for a in e.agents})
                r2 = clone.step({a: np.array([0.5]) for a in clone.agents})
                assert r1[1] == r2[1] and r1[4] == r2[4]
                assert clone.state().tobytes() == e.state().tobytes()


def test_pettingzoo_registry():
    import pettingzoo

    import mas_quant_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mas_quant_env.register_envs()  # twice: no override warning
    p = pettingzoo.make("parallel", "mas_quant_env/consensus_tracking-v0", max_cycles=5)
    assert isinstance(p, consensus_tracking_v0.ConsensusTrackingParallelEnv) and p.max_cycles == 5
    a = pettingzoo.make("aec", "mas_quant_env/consensus_tracking-v0")
    assert isinstance(a.unwrapped, consensus_tracking_v0.ConsensusTrackingParallelEnv)
