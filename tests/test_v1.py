"""consensus_tracking_v1 and the options it is made of (action_repeat, reward modes, z1 history)."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)

import mas_quant_env
from mas_quant_env import EnvOptions, Graph, consensus_tracking_v0, consensus_tracking_v1
from mas_quant_env.options import TASK_DEFAULTS

RANDOM = dict(theta_spread=0.3, y0_spread=0.5)


# ---------------------------------------------------------------- the checkers, as on v0
def test_parallel_and_aec_api():
    parallel_api_test(consensus_tracking_v1.parallel_env(**RANDOM), num_cycles=200)
    api_test(consensus_tracking_v1.env(observation="state"), num_cycles=100)


def test_seed_max_cycles_render_state():
    parallel_seed_test(lambda: consensus_tracking_v1.parallel_env(**RANDOM), num_cycles=50)
    seed_test(lambda: consensus_tracking_v1.env(**RANDOM), num_cycles=50)
    max_cycles_test(consensus_tracking_v1)
    render_test(consensus_tracking_v1.env)
    state_test(consensus_tracking_v1.env(), consensus_tracking_v1.parallel_env(), num_cycles=20)


def test_gymnasium_ids():
    for version, gym_id in mas_quant_env.GYM_IDS.items():
        env = gymnasium.make(gym_id, max_cycles=50)
        check_env(env.unwrapped, skip_render_check=True)
        assert env.unwrapped.options == EnvOptions(max_cycles=50, **TASK_DEFAULTS[version])
    assert gymnasium.spec(mas_quant_env.GYM_IDS["v1"]).max_episode_steps is None  # the env ends episodes
    assert gymnasium.make(mas_quant_env.GYM_IDS["v1"]).unwrapped.max_cycles == 600
    venv = gymnasium.make_vec(mas_quant_env.GYM_IDS["v1"], num_envs=2, vectorization_mode="vector_entry_point")
    assert venv.options.action_repeat == 5


def test_v1_defaults_and_overrides():
    env = consensus_tracking_v1.parallel_env()
    assert env.options == EnvOptions(**consensus_tracking_v1.DEFAULTS)
    assert env.max_cycles == 600 and env.metadata["name"] == "consensus_tracking_v1"
    assert env.observation_names[-2:] == ("z1_prev_1", "z1_prev_2")
    assert consensus_tracking_v1.parallel_env(action_repeat=1).options.action_repeat == 1
    assert consensus_tracking_v0.parallel_env().options == EnvOptions()


def test_sb3_vec_env_of_v1():
    venv = consensus_tracking_v1.vec_env(3)
    obs = venv.reset()
    assert obs.shape == (12, 9) and venv.options.reward == "consensus"


# ---------------------------------------------------------------- action_repeat
@pytest.mark.parametrize("k", [2, 5])
def test_action_repeat_is_k_steps_with_the_action_held(k):
    """Bit for bit: one decision == k plant periods with the same action; reward = their mean."""
    kw = dict(RANDOM, observation="state", reward="consensus", input_weight=0.05)
    held = consensus_tracking_v0.parallel_env(action_repeat=k, max_cycles=8, **kw)
    plain = consensus_tracking_v0.parallel_env(max_cycles=8 * k, **kw)
    held.reset(seed=3)
    plain.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(8):
        acts = {a: rng.uniform(-1, 1, 1).astype(np.float32) for a in held.agents}
        o1, r1, t1, tr1, i1 = held.step(acts)
        rewards = []
        for _ in range(k):
            o2, r2, t2, tr2, i2 = plain.step(acts)
            rewards.append(r2)
        for a in held.possible_agents:
            np.testing.assert_array_equal(o1[a], o2[a])
            assert r1[a] == sum(r[a] for r in rewards) / k
            assert i1[a] == i2[a]
        np.testing.assert_array_equal(held.state()[:-1], plain.state()[:-1])
        assert held.measurements()["t"] == plain.measurements()["t"]
    assert all(tr1.values()) and all(tr2.values())  # max_cycles counts decisions


def test_action_repeat_stops_at_the_diverging_period():
    env = consensus_tracking_v0.parallel_env(u_max=None, action_repeat=50, state_bound=10.0)
    env.reset(seed=0)
    _, rewards, term, _, infos = env.step({a: np.array([1e6]) for a in env.agents})
    assert all(term.values()) and all(i["diverged"] for i in infos.values())
    assert env.measurements()["t"] < 50 * 0.01
    assert all(np.isfinite(r) for r in rewards.values())


@pytest.mark.parametrize("k", [1, 5])
def test_period_record_is_every_plant_period_and_changes_nothing(k):
    """record_periods: y and Q after each of a decision's k periods, bit for bit those of k
    plain steps; observations and rewards are the same with and without recording."""
    from mas_quant_env.vec_env import ConsensusVecEnv

    kw = dict(RANDOM, **TASK_DEFAULTS["v1"])
    kw["action_repeat"] = k
    rec, quiet = ConsensusVecEnv(3, **kw), ConsensusVecEnv(3, **kw)
    plain = ConsensusVecEnv(3, **{**kw, "action_repeat": 1})
    for v in (rec, quiet, plain):
        v.seed(7)
        v.reset()
    rec.record_periods(True)
    with pytest.raises(RuntimeError, match="record_periods"):
        quiet.period_metrics()
    rng = np.random.default_rng(1)
    for _ in range(6):
        a = rng.uniform(-1, 1, (12, 1))
        o1, r1, d1, _ = rec.step(a)
        o2, r2, d2, _ = quiet.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        pm = rec.period_metrics()
        assert pm["y"].shape == pm["q"].shape == (3, k, 4)
        for j in range(k):
            plain.step(a)
            m = plain.measurements()
            np.testing.assert_array_equal(pm["y"][:, j], m["y"])
            np.testing.assert_array_equal(pm["q"][:, j], m["q"])


def test_period_record_is_nan_after_a_diverging_period():
    from mas_quant_env.vec_env import ConsensusVecEnv

    v = ConsensusVecEnv(1, u_max=None, action_repeat=50, state_bound=10.0)
    v.reset()
    v.record_periods(True)
    v.step(np.full((4, 1), 1e6))
    y = v.period_metrics()["y"][0]
    ended = np.flatnonzero(np.isnan(y[:, 0]))
    assert 0 < ended[0] < 50 and np.isnan(y[ended[0] :]).all() and np.isfinite(y[: ended[0]]).all()


# ---------------------------------------------------------------- reward modes by hand
@pytest.mark.parametrize("mode", ["tracking", "consensus"])
def test_reward_modes_against_a_hand_computation(mode):
    graph = Graph([[0, 0, 0], [2.0, 0, 0], [0.5, 1.5, 0]], [0.7, 0, 0])
    env = consensus_tracking_v0.parallel_env(
        graph=graph, y0=(0.1, -0.3, 0.5), reward=mode, tracking_weight=2.0, input_weight=0.3
    )
    env.reset(seed=0)
    _, rewards, *_ = env.step({a: np.array([0.4]) for a in env.agents})
    m = env.measurements()
    y, q = m["y"], m["q"]
    yr = env.scenario.reference.evaluate(m["t"])[0]
    a, h = graph.adjacency, graph.pinning
    z = (a * (y[:, None] - y[None, :])).sum(axis=1) + h * (y - yr)  # eq. (11)
    err = z / (a.sum(axis=1) + h) if mode == "consensus" else y - yr
    expected = -(2.0 * err**2 + 0.3 * q**2)
    np.testing.assert_allclose([rewards[f"agent_{i}"] for i in range(3)], expected, rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------- z1 history
def test_z1_history_holds_the_previous_decisions_z1():
    env = consensus_tracking_v1.parallel_env()
    obs, _ = env.reset(seed=1)
    z0 = {a: o[1] for a, o in obs.items()}
    for a, o in obs.items():  # padded with z1(0)
        assert o[7] == o[8] == z0[a]
    prev = [z0, z0]
    for _ in range(4):
        obs, *_ = env.step({a: np.array([0.3]) for a in env.agents})
        for a, o in obs.items():
            assert o[7] == prev[-1][a] and o[8] == prev[-2][a]
        prev.append({a: o[1] for a, o in obs.items()})


def test_new_options_validated():
    for kw, word in [
        ({"action_repeat": 0}, "action_repeat"),
        ({"action_repeat": 2.0}, "action_repeat"),
        ({"action_repeat": 10**6}, "action_repeat"),
        ({"reward": "sparse"}, "reward"),
        ({"history_signal": "x2"}, "history_signal"),
    ]:
        with pytest.raises(ValueError, match=word):
            consensus_tracking_v1.parallel_env(**kw)


def test_max_cycles_given_to_gymnasium_make_is_the_episode_length():
    """No registered TimeLimit cuts a longer episode short, in every make route."""

    def episode_length(env):
        env.reset(seed=0)
        steps, done = 0, False
        while not done:
            _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
            steps, done = steps + 1, terminated or truncated
        assert truncated and not terminated
        return steps

    for gym_id in (mas_quant_env.GYM_IDS["v1"], mas_quant_env.GYM_IDS["v0"]):
        env = gymnasium.make(gym_id, max_cycles=700)
        assert episode_length(env) == 700 and env.spec.max_episode_steps is None
        # the spec round trip keeps the length, and a new max_cycles replaces it
        assert episode_length(gymnasium.make(env.spec)) == 700
        assert episode_length(gymnasium.make(env.spec, max_cycles=710)) == 710
        assert episode_length(gymnasium.make(gym_id, max_cycles=5, max_episode_steps=3)) == 3  # outer limit
    native = gymnasium.make_vec(
        mas_quant_env.GYM_IDS["v1"], num_envs=2, vectorization_mode="vector_entry_point", max_cycles=700
    )
    assert native.max_cycles == 700
    sync = gymnasium.make_vec(mas_quant_env.GYM_IDS["v1"], num_envs=2, vectorization_mode="sync", max_cycles=700)
    assert all(e.unwrapped.max_cycles == 700 for e in sync.envs)
