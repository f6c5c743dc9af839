"""The Gymnasium VectorEnv: registered vector entry point, copy b == make_vec(..., "sync") copy b."""

import gymnasium
import numpy as np
import pytest
from gymnasium.wrappers.vector import RecordEpisodeStatistics

import mas_quant_env
from mas_quant_env.gym_vector_env import ConsensusTrackingVectorEnv

RANDOM = dict(theta_spread=0.2, y0_spread=0.1, max_cycles=7)


def _pair(num_envs, **kw):
    native = gymnasium.make_vec(mas_quant_env.GYM_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **kw)
    sync = gymnasium.make_vec(mas_quant_env.GYM_ID, num_envs=num_envs, vectorization_mode="sync", **kw)
    return native, sync


def test_vector_entry_point_and_spec():
    env, _ = _pair(3)
    assert isinstance(env, ConsensusTrackingVectorEnv)
    assert gymnasium.spec(mas_quant_env.GYM_ID).max_episode_steps is None  # the env ends its episodes
    assert gymnasium.make(mas_quant_env.GYM_ID).unwrapped.max_cycles == mas_quant_env.Scenario().max_steps == 3000
    assert env.metadata["autoreset_mode"].value == "NextStep"
    assert env.single_observation_space.shape == (4 * 7,)
    assert env.single_action_space.shape == (4,)
    assert env.observation_space.shape == (3, 28) and env.action_space.shape == (3, 4)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert info["tracking_error"].shape == (3, 4) and info["_tracking_error"].all()


@pytest.mark.parametrize("kw", [RANDOM, dict(RANDOM, observation="state", history=2)])
def test_matches_sync_vectorization_copy_by_copy(kw):
    """Copy b of the native vector env is the Gymnasium env seeded seed + b, autoresets included."""
    native, sync = _pair(3, **kw)
    o1, i1 = native.reset(seed=5)
    o2, i2 = sync.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(i1["tracking_error"], i2["tracking_error"])
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(20):  # two autoresets per copy (episodes of 7 steps)
        a = rng.uniform(-1.2, 1.2, (3, 4)).astype(np.float32)
        r1, r2 = native.step(a), sync.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            np.testing.assert_array_equal(x, y)
        for key in ("tracking_error", "consensus_error", "quantized_input", "switches"):
            np.testing.assert_array_equal(r1[4][key], r2[4][key])
        ends += int(r1[3].sum())
    assert ends == 6
    native.close(), sync.close()


def test_registered_time_limit_matches_sync():
    """A max_episode_steps given to make_vec truncates both modes at the same step."""
    native, sync = _pair(2, max_episode_steps=4)
    native.reset(seed=0), sync.reset(seed=0)
    for _k in range(4):
        t1 = native.step(np.zeros((2, 4)))[3]
        t2 = sync.step(np.zeros((2, 4)))[3]
        np.testing.assert_array_equal(t1, t2)
    assert t1.all()


def test_wrappers_and_seeding_lists():
    env = RecordEpisodeStatistics(ConsensusTrackingVectorEnv(2, max_cycles=3))
    env.reset(seed=[1, 2])
    for _ in range(3):
        *_, info = env.step(np.zeros((2, 4)))
    assert "episode" in info and info["_episode"].all()
    ref = ConsensusTrackingVectorEnv(2, max_cycles=3)
    a, _ = ref.reset(seed=1)
    b, _ = ConsensusTrackingVectorEnv(1, max_cycles=3).reset(seed=[1])
    np.testing.assert_array_equal(a[:1], b)


def test_bad_inputs():
    env = ConsensusTrackingVectorEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, 4)))
    env.reset(seed=0)
    before = env.state()
    a = np.zeros((2, 4))
    a[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"copy 1, agent_2"):
        env.step(a)
    np.testing.assert_array_equal(env.state(), before)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((2, 3)))
    with pytest.raises(TypeError, match="real numbers"):
        env.step(np.full((2, 4), "0.5"))
    for bad in (0, -1, True, 1.5):
        with pytest.raises(ValueError, match="num_envs"):
            ConsensusTrackingVectorEnv(bad)
    with pytest.raises(ValueError, match="render_mode"):
        ConsensusTrackingVectorEnv(2, render_mode="rgb_array")
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=[1, 2, 3])
