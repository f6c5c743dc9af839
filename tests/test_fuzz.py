"""Fuzzing the four environment views with random valid scenarios and hostile actions.

For every accepted configuration and every action stream (uniform, bang-bang, +-1e308,
denormals, NaN/inf injected): observations are finite and inside their space, rewards are
finite, a termination always carries ``diverged=True``, and a refused action changes nothing.

The default run is sized to stay under a minute; ``pytest -m slow tests/test_fuzz.py`` runs at
least 10^6 agent-steps (counted and asserted).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mas_quant_env import (
    AgentModel,
    Disturbance,
    Graph,
    NonFiniteActionError,
    QuantizerSpec,
    Reference,
    Scenario,
    consensus_tracking_v0,
)
from mas_quant_env.gym_env import ConsensusTrackingEnv
from mas_quant_env.gym_vector_env import ConsensusTrackingVectorEnv

EXTREME = np.array([1e308, -1e308, 5e-324, -5e-324, 1.0, -1.0, 0.0, 3.4e38, 1e-30])
FAST, SLOW = dict(max_examples=25, steps=25), dict(max_examples=250, steps=400)
COUNT = {"agent_steps": 0}


@st.composite
def configurations(draw, max_agents=12):
    n = draw(st.integers(1, max_agents))
    agents = tuple(
        AgentModel.ship(draw(st.floats(0.05, 1.0)), draw(st.floats(0.0, 0.5)), draw(st.floats(0.0, 1.0)))
        if draw(st.booleans())
        else AgentModel.manipulator(draw(st.floats(0.0, 2.0)), draw(st.floats(0.2, 5.0)), draw(st.floats(0.0, 5.0)))
        for _ in range(n)
    )
    graph = Graph.random(
        n,
        draw(st.integers(0, 2**31)),
        mean_in_degree=draw(st.floats(1.0, max(n - 1, 1))),
        n_pinned=draw(st.integers(1, n)),
    )
    kind = draw(st.sampled_from(["hysteresis", "logarithmic", "uniform", "none"]))
    quantizer = QuantizerSpec(
        kind,
        rho=draw(st.sampled_from([1e-3, 0.2, 5.0])),
        epsilon=draw(st.sampled_from([0.01, 0.6, 0.99])),
        step=draw(st.sampled_from([1e-3, 0.1, 2.0])),
    )
    disturbance = draw(
        st.sampled_from(
            [
                Disturbance("none"),
                Disturbance("random", bound=2.0, n_modes=2),
                Disturbance("random", bound=0.01, n_modes=1, randomize_phase=True),
            ]
        )
    )
    reference = draw(
        st.sampled_from(
            [
                Reference.paper(),
                Reference.sinusoid(2.0, 3.0),
                Reference.constant(-1.0),
                Reference.smooth_step(0.0, 2.0, 0.1, 0.2),
            ]
        )
    )
    scenario = Scenario(
        graph=graph,
        agents=agents,
        quantizer=quantizer,
        disturbance=disturbance,
        reference=reference,
        y0=tuple(draw(st.floats(-1, 1)) for _ in range(n)),
        theta_spread=draw(st.sampled_from([0.0, 0.5])),
        y0_spread=draw(st.sampled_from([0.0, 0.3])),
        state_bound=draw(st.sampled_from([10.0, 1e6, 1e12])),
    )
    options = dict(
        u_max=draw(st.sampled_from([None, 0.5, 10.0, 1e3])),
        observation=draw(st.sampled_from(["output", "state"])),
        history=draw(st.integers(0, 3)),
        max_cycles=draw(st.integers(1, 60)),
    )
    return scenario, options


def _actions(rng, shape, u_max):
    """Uniform, bang-bang or extreme actions, about a quarter of the steps each."""
    mode = rng.integers(4)
    if mode == 0:
        a = rng.uniform(-1.5, 1.5, shape)
    elif mode == 1:
        a = rng.choice([-1.0, 1.0], shape)
    else:
        a = rng.choice(EXTREME, shape)
    if u_max is None and mode == 0:
        a = a * 10.0 ** rng.integers(0, 300)
    return a.astype(np.float64)


def _check_step(space, obs, reward, terminated, diverged):
    obs = np.asarray(obs, dtype=np.float32).reshape((-1,) + space.shape[-1:])
    assert np.isfinite(obs).all(), obs
    rows = obs if len(space.shape) == 1 else obs.reshape(space.shape)[None]
    assert all(space.contains(o) for o in rows), (obs, space)
    assert np.isfinite(reward).all(), reward
    if np.any(terminated):
        assert np.all(np.asarray(diverged)[np.asarray(terminated)])


def _nan_injection(rng, a):
    bad = a.copy()
    bad.flat[rng.integers(bad.size)] = rng.choice([np.nan, np.inf, -np.inf])
    return bad


def run_parallel(scenario, options, steps, rng):
    env = consensus_tracking_v0.parallel_env(scenario=scenario, **options)
    env.reset(seed=int(rng.integers(2**31)))
    space = env.observation_space(env.possible_agents[0])
    for _ in range(steps):
        if not env.agents:
            env.reset()
        a = _actions(rng, (env.n_agents,), options["u_max"])
        if rng.random() < 0.1:
            before = (env.state().copy(), env.measurements())
            with pytest.raises(NonFiniteActionError):
                env.step({ag: np.array([v]) for ag, v in zip(env.agents, _nan_injection(rng, a))})
            np.testing.assert_array_equal(env.state(), before[0])
            np.testing.assert_array_equal(env.measurements()["y"], before[1]["y"])
        obs, rew, term, trunc, info = env.step({ag: np.array([v]) for ag, v in zip(env.agents, a)})
        _check_step(
            space,
            np.stack(list(obs.values())),
            np.array(list(rew.values())),
            np.array(list(term.values())),
            np.array([i["diverged"] for i in info.values()]),
        )
        assert np.isfinite(env.state()).all() and env.state_space.contains(env.state())
        COUNT["agent_steps"] += env.n_agents


def run_aec(scenario, options, steps, rng):
    env = consensus_tracking_v0.env(scenario=scenario, **options)
    env.reset(seed=int(rng.integers(2**31)))
    space = env.observation_space(env.possible_agents[0])
    for _ in range(steps):
        if not env.agents:
            env.reset()
        agent = env.agent_selection
        obs, rew, term, trunc, info = env.last()
        _check_step(space, obs, np.array([rew]), np.array([term]), np.array([info.get("diverged", False)]))
        if term or trunc:
            env.step(None)
            continue
        a = _actions(rng, (1,), options["u_max"])
        if rng.random() < 0.1:
            with pytest.raises(ValueError, match=agent):
                env.step(_nan_injection(rng, a))
            assert env.agent_selection == agent  # refused at its own turn, not recorded
        env.step(a)
        COUNT["agent_steps"] += 1


def run_gym(scenario, options, steps, rng, vector=False):
    env = (
        ConsensusTrackingVectorEnv(3, scenario=scenario, **options)
        if vector
        else ConsensusTrackingEnv(scenario=scenario, **options)
    )
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    space = env.observation_space
    done = False
    for _ in range(steps):
        if done and not vector:
            env.reset()
        a = _actions(rng, env.action_space.shape, options["u_max"])
        # (the vector env ignores the actions of copies it resets at this step, NaN included)
        if rng.random() < 0.1 and not (vector and env._autoreset.all()):
            before = env.state().copy()
            bad = _nan_injection(rng, a)
            if vector:
                bad[env._autoreset] = 0.0
                bad[np.flatnonzero(~env._autoreset)[0], 0] = np.nan
            with pytest.raises(NonFiniteActionError):
                env.step(bad)
            np.testing.assert_array_equal(env.state(), before)
        obs, rew, term, trunc, info = env.step(a)
        _check_step(space, obs, np.atleast_1d(rew), np.atleast_1d(term), np.atleast_1d(info["diverged"]))
        done = term or trunc if not vector else False
        COUNT["agent_steps"] += a.size


def run_vec(scenario, options, steps, rng):
    from mas_quant_env.vec_env import ConsensusVecEnv

    env = ConsensusVecEnv(2, scenario=scenario, **options)
    env.seed(int(rng.integers(2**31)))
    env.reset()
    for _ in range(steps):
        a = _actions(rng, (env.num_envs, 1), options["u_max"])
        if rng.random() < 0.1:
            before = env.state().copy()
            with pytest.raises(NonFiniteActionError):
                env.step(_nan_injection(rng, a))
            np.testing.assert_array_equal(env.state(), before)
            env.reset_infos = [{} for _ in range(env.num_envs)]
        obs, rew, done, infos = env.step(a)
        diverged = np.array([i.get("diverged", False) for i in infos])
        terminated = np.array([d and not i.get("TimeLimit.truncated", False) for d, i in zip(done, infos)])
        _check_step(env.observation_space, obs, rew, terminated, diverged)
        for i in infos:
            if "terminal_observation" in i:
                _check_step(env.observation_space, i["terminal_observation"][None], np.zeros(1), [False], [False])
        COUNT["agent_steps"] += env.num_envs


VIEWS = {
    "parallel": run_parallel,
    "aec": run_aec,
    "gym": run_gym,
    "gym_vector": lambda *a: run_gym(*a, vector=True),
    "sb3_vec": run_vec,
}


def _fuzz(view, size):
    @settings(
        max_examples=size["max_examples"],
        deadline=None,
        derandomize=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(configurations(max_agents=64 if size is SLOW else 12), st.integers(0, 2**31))
    def check(config, seed):
        scenario, options = config
        VIEWS[view](scenario, options, size["steps"], np.random.default_rng(seed))

    check()


@pytest.mark.parametrize("view", sorted(VIEWS))
def test_fuzz_views(view):
    _fuzz(view, FAST)


@pytest.mark.slow
def test_fuzz_views_a_million_agent_steps():
    COUNT["agent_steps"] = 0
    for view in sorted(VIEWS):
        _fuzz(view, SLOW)
    assert COUNT["agent_steps"] >= 10**6, COUNT
