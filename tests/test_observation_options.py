"""The appended observation entries: the saturated integral of z_i1 and the reference preview."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, state_test

from mas_quant_env import Graph, Reference, consensus_tracking_v0, consensus_tracking_v1
from mas_quant_env.catalog import TASK_NAMES
from mas_quant_env.gym_vector_env import ConsensusTrackingVectorEnv

APPENDED = dict(integral=True, integral_bound=0.2, preview=4)


def rollout(env, actions, seed=0):
    """Observations and infos of a ParallelEnv run with the (steps, N) actions."""
    obs, infos = env.reset(seed=seed)
    out = [(obs, infos)]
    for a in actions:
        obs, _, _, _, infos = env.step({ag: a[i : i + 1] for i, ag in enumerate(env.possible_agents)})
        out.append((obs, infos))
    return out


# ---------------------------------------------------------------- the checkers with the options on
def test_pettingzoo_checkers():
    parallel_api_test(consensus_tracking_v1.parallel_env(theta_spread=0.3, **APPENDED), num_cycles=200)
    api_test(consensus_tracking_v1.env(observation="state", **APPENDED), num_cycles=100)
    parallel_seed_test(lambda: consensus_tracking_v1.parallel_env(y0_spread=0.5, **APPENDED), num_cycles=50)
    state_test(consensus_tracking_v1.env(**APPENDED), consensus_tracking_v1.parallel_env(**APPENDED), num_cycles=20)


def test_gymnasium_checkers():
    env = gymnasium.make("mas_quant_env/ConsensusTracking-mixed-v1", max_cycles=50, **APPENDED)
    check_env(env.unwrapped, skip_render_check=True)
    venv = ConsensusTrackingVectorEnv(3, max_cycles=20, **APPENDED)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 4 * (7 + 1 + 4)) and venv.observation_space.contains(obs)  # v0 entries 0-6
    for _ in range(25):
        obs, *_ = venv.step(venv.action_space.sample())
        assert venv.observation_space.contains(obs)


def test_layout_names_and_bounds():
    env = consensus_tracking_v1.parallel_env(**APPENDED)
    names = env.observation_names
    assert names[9:] == ("z1_integral", "h_yr_next_1", "h_yr_next_2", "h_yr_next_3", "h_yr_next_4")
    box = env.observation_space("agent_0")
    assert box.shape == (14,) and box.high[9] == np.float32(0.2) and box.low[9] == np.float32(-0.2)
    np.testing.assert_array_equal(box.high[10:], box.high[2])  # as h_i y_r
    # off by default, and v1's layout is unchanged
    assert consensus_tracking_v1.parallel_env().observation_names[-1] == "z1_prev_2"
    assert consensus_tracking_v0.parallel_env(preview=1).observation_names[7:] == ("h_yr_next_1",)
    assert consensus_tracking_v0.parallel_env(integral=True).observation_names[7:] == ("z1_integral",)


# ---------------------------------------------------------------- values against a hand computation
def test_integral_is_the_saturated_sum_of_z1_over_the_decisions():
    bound = 0.02
    env = consensus_tracking_v1.parallel_env(task="mixed", integral=True, integral_bound=bound, max_cycles=60)
    n, period = env.n_agents, env.decision_period
    actions = np.random.default_rng(3).uniform(-1, 1, (40, n))
    run = rollout(env, actions)
    k = env.observation_names.index("z1_integral")
    total = np.zeros(n)
    saturated = inside = False
    for obs, infos in run:
        z1 = np.array([infos[a]["consensus_error"] for a in env.possible_agents])
        if obs is not run[0][0]:  # I(0) = 0, then I += T z1 after each decision, clipped
            total = np.clip(total + period * z1, -bound, bound)
            saturated |= bool((np.abs(total) == bound).any())
            inside |= bool(((0 < np.abs(total)) & (np.abs(total) < bound)).any())
        got = np.array([obs[a][k] for a in env.possible_agents])
        np.testing.assert_array_equal(got, total.astype(np.float32))
    assert saturated and inside  # both branches of the clip are exercised


def test_integral_restarts_at_reset():
    env = consensus_tracking_v1.parallel_env(integral=True)
    rollout(env, np.full((10, 4), 0.7))
    obs, _ = env.reset(seed=1)
    assert all(o[env.observation_names.index("z1_integral")] == 0.0 for o in obs.values())


@pytest.mark.parametrize("repeat", [1, 5])
def test_preview_is_the_reference_at_the_next_decisions(repeat):
    graph = Graph([[0, 0, 0], [1.0, 0, 0], [0.5, 0.5, 0]], [0.7, 0, 0])
    env = consensus_tracking_v0.parallel_env(graph=graph, preview=3, action_repeat=repeat, reference=Reference.paper())
    period = env.decision_period
    run = rollout(env, np.zeros((6, 3)))
    first = env.observation_names.index("h_yr_next_1")
    for step, (obs, _) in enumerate(run):
        t = step * period
        for i, agent in enumerate(env.possible_agents):
            h = graph.pinning[i]
            future = [h * np.sin(s) * np.cos(2 * s) for s in t + period * np.arange(1, 4)]  # y_r = sin t cos 2t
            np.testing.assert_allclose(obs[agent][first:], future, rtol=1e-6, atol=1e-7)
            if step >= 1:  # what the preview said one decision ago is h_yr now
                assert obs[agent][2] == pytest.approx(run[step - 1][0][agent][first], rel=1e-6, abs=1e-7)


@settings(max_examples=25, deadline=None)
@given(
    task=st.sampled_from(TASK_NAMES),
    bound=st.floats(1e-4, 1e3),
    preview=st.integers(0, 6),
    repeat=st.integers(1, 7),
    seed=st.integers(0, 2**16),
)
def test_observations_stay_in_their_bounds(task, bound, preview, repeat, seed):
    env = consensus_tracking_v1.parallel_env(
        task=task, integral=True, integral_bound=bound, preview=preview, action_repeat=repeat, max_cycles=30
    )
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    box = env.observation_space("agent_0")
    k = env.observation_names.index("z1_integral")
    while env.agents:
        assert all(box.contains(o) for o in obs.values())
        assert all(abs(o[k]) <= np.float32(bound) for o in obs.values())
        obs, *_ = env.step({a: rng.uniform(-1.5, 1.5, 1) for a in env.agents})


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kw, match",
    [
        ({"integral": "yes"}, "integral .*True or False"),
        ({"integral": 1}, "integral .*True or False"),
        ({"integral_bound": 0.0}, r"integral_bound .*in \(0, 1e15\], got 0.0"),
        ({"integral_bound": float("inf")}, "integral_bound"),
        ({"integral_bound": 1e16}, r"integral_bound .*got 1e\+16"),
        ({"preview": -1}, r"preview .*\[0, 10000\], got -1"),
        ({"preview": 2.0}, "preview .*integer"),
        ({"preview": 10**6}, "preview .*got 1000000"),
    ],
)
def test_bad_options_are_refused_by_name(kw, match):
    with pytest.raises((TypeError, ValueError), match=match):
        consensus_tracking_v1.parallel_env(**kw)


def test_preview_refuses_a_custom_reference():
    ref = Reference.custom(lambda t: (np.sin(t), np.cos(t), -np.sin(t)))
    with pytest.raises(ValueError, match="preview=2 needs a built-in reference"):
        consensus_tracking_v1.parallel_env(reference=ref, preview=2)
    consensus_tracking_v1.parallel_env(reference=ref, integral=True)  # the integral needs no reference
