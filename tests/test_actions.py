"""What counts as an action, in every view: real numbers only, refused at the offending agent's own
step with a message that says what was expected, and a refused action changes nothing."""

import numpy as np
import pytest

from mas_quant_env import Graph, NonFiniteActionError, Reference, consensus_tracking_v0
from mas_quant_env.gym_env import ConsensusTrackingEnv
from mas_quant_env.gym_vector_env import ConsensusTrackingVectorEnv
from mas_quant_env.vec_env import ConsensusVecEnv

NOT_REAL = ["0.5", b"0.5", True, np.bool_(False), 1 + 2j, np.complex128(1.0), None, 10**400, object()]


def test_aec_nan_is_refused_at_its_own_agent_and_not_recorded():
    e = consensus_tracking_v0.env()
    e.reset(seed=0)
    with pytest.raises(NonFiniteActionError, match="agent_0"):
        e.step(np.array([np.nan]))
    assert e.agent_selection == "agent_0"
    for _ in range(4):  # the env stays usable: a full round of finite actions goes through
        e.step(np.array([0.1]))
    assert e.agent_selection == "agent_0"
    obs, reward, term, trunc, info = e.last()
    assert np.isfinite(obs).all() and not term and not trunc
    e.step(np.array([0.1]))
    with pytest.raises(NonFiniteActionError, match="agent_1"):
        e.step(np.array([np.inf]))
    with pytest.raises(TypeError, match="agent_1"):
        e.step("0.5")
    with pytest.raises(ValueError, match="agent_1.*shape"):
        e.step(np.zeros(2))


@pytest.mark.parametrize("value", NOT_REAL, ids=repr)
def test_parallel_env_refuses_non_real_actions(value):
    e = consensus_tracking_v0.parallel_env()
    e.reset(seed=0)
    before = e.state().copy()
    acts = {a: np.array([0.0]) for a in e.agents}
    acts["agent_2"] = value
    with pytest.raises(TypeError, match="agent_2.*real numbers"):
        e.step(acts)
    np.testing.assert_array_equal(e.state(), before)


def test_parallel_env_messages():
    e = consensus_tracking_v0.parallel_env()
    e.reset(seed=0)
    with pytest.raises(TypeError, match="dict"):
        e.step(None)
    acts = {a: np.array([0.0]) for a in e.agents}
    with pytest.raises(ValueError, match="agent_3.*shape"):
        e.step({**acts, "agent_3": [[0.0], [1.0]]})
    with pytest.raises(ValueError, match="unknown agents.*bogus"):
        e.step({**acts, "bogus": 0.0})
    with pytest.raises(TypeError, match="too large for float64"):
        e.step({**acts, "agent_0": 10**400})
    e.step({a: 0 for a in e.agents})  # plain ints and floats are numbers
    e.step({a: np.float16(0.1) for a in e.agents})


def test_actions_valid_one_by_one_are_valid_together():
    """Each agent's action in any shape that holds one number, mixed in one step (NumPy cannot
    stack 1.0 with [1.0]), steps as the same numbers in one shape, in the parallel and AEC forms."""
    mixed = [0.25, np.array([-0.5]), np.array([[0.125]], dtype=np.float32), np.float64(1.0)]
    plain = consensus_tracking_v0.parallel_env()
    plain.reset(seed=0)
    want = plain.step({a: np.array([float(np.ravel(v)[0])]) for a, v in zip(plain.agents, mixed)})
    e = consensus_tracking_v0.parallel_env()
    e.reset(seed=0)
    got = e.step(dict(zip(e.agents, mixed)))
    for w, g in zip(want, got):
        assert w.keys() == g.keys()
        for a in w:
            np.testing.assert_array_equal(g[a], w[a])
    aec = consensus_tracking_v0.env()
    aec.reset(seed=0)
    for v in mixed:  # the conversion passes the actions on at the last agent's turn
        aec.step(v)
    np.testing.assert_array_equal(aec.state(), e.state())


@pytest.mark.parametrize("value", ["0.5", True, 1j, None], ids=repr)
def test_gym_and_vector_views_refuse_non_real_actions(value):
    env = ConsensusTrackingEnv()
    env.reset(seed=0)
    with pytest.raises(TypeError, match="real numbers"):
        env.step(np.array([0.0, 0.0, value, 0.0], dtype=object))
    venv = ConsensusTrackingVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(TypeError, match="real numbers"):
        venv.step(np.full((2, 4), value, dtype=object))
    sb3 = ConsensusVecEnv(2)
    sb3.reset()
    with pytest.raises(TypeError, match="real numbers"):
        sb3.step(np.full((8, 1), value, dtype=object))


def test_complex_actions_keep_no_silent_imaginary_part():
    env = ConsensusTrackingEnv()
    env.reset(seed=0)
    with pytest.raises(TypeError, match="complex"):
        env.step(np.array([0.5 + 1j, 0, 0, 0]))


def test_custom_reference_that_turns_nan_is_refused_at_that_step():
    """A custom reference finite at t = 0 and NaN later raises at the step
    that meets it, naming the time, and the step changes nothing; its observation bounds are
    finite (the env enforces |y_r|, |y_r'|, |y_r''| <= state_bound)."""

    def fn(t):
        bad = np.where(t > 0.025, np.nan, 1.0)
        return np.sin(t) * bad, np.cos(t) * bad, -np.sin(t) * bad

    for k in (1, 3):
        e = consensus_tracking_v0.parallel_env(reference=Reference.custom(fn), action_repeat=k)
        assert np.isfinite(e.observation_space("agent_0").high).all()
        assert np.isfinite(e.state_space.high).all()
        e.reset(seed=0)
        acts = {a: np.array([0.1]) for a in e.agents}
        for _ in range(2 // k):
            e.step(acts)
        before = (e.state().copy(), e.measurements())
        with pytest.raises(ValueError, match="custom reference.*t = 0.03"):
            e.step(acts)
        np.testing.assert_array_equal(e.state(), before[0])
        np.testing.assert_array_equal(e.measurements()["reference"], before[1]["reference"])


@pytest.mark.parametrize(
    "build, word",
    [
        (lambda: consensus_tracking_v0.parallel_env(graph=Graph([[0, 0], [1, 0]], [1e300, 0])), "pinning"),
        (lambda: consensus_tracking_v0.parallel_env(graph=Graph([[0, 0], [1e40, 0]], [1, 0])), "adjacency"),
        (lambda: consensus_tracking_v0.parallel_env(reference=Reference.sinusoid(1e308, 1e308)), "amplitude|Reference"),
        (lambda: consensus_tracking_v0.parallel_env(state_bound=1e300), "state_bound"),
    ],
    ids=["pinning-1e300", "weight-1e40", "sinusoid-1e308", "state_bound-1e300"],
)
def test_issue13_defect1_configurations_are_refused(build, word):
    """The configurations that used to return inf observations are refused at construction."""
    with pytest.raises(ValueError, match=word):
        build()


def test_action_arrays_of_any_layout_step_as_plain_ones():
    """The step kernel is called through its compiled entry point, which checks nothing: read-only,
    Fortran-order, unaligned, big-endian and float32 actions, first or later, step exactly as
    the same values in a plain float64 array."""
    import copy

    from mas_quant_env.engine import TrackingBatch
    from mas_quant_env.options import split_kwargs

    scenario, options = split_kwargs({"action_repeat": 2})
    template = TrackingBatch(scenario, 3, options)
    template.reset()
    plain = np.random.default_rng(1).uniform(-1.0, 1.0, (3, 4))
    readonly = plain.copy()
    readonly.flags.writeable = False
    raw = np.zeros(plain.nbytes + 1, dtype=np.uint8)
    unaligned = np.frombuffer(raw[1:].data, dtype=np.float64).reshape(3, 4)
    unaligned[...] = plain
    assert not unaligned.flags.aligned
    variants = {
        "read-only": readonly,
        "Fortran order": np.asfortranarray(plain),
        "unaligned": unaligned,
        "big-endian": plain.astype(">f8"),
        "float32": plain.astype(np.float32),
    }

    def run(batch, actions):
        out = []
        for _ in range(2):
            batch.step(actions)
            out.append((batch.obs.tobytes(), batch.reward.tobytes(), batch.system.x.tobytes()))
        return out

    for name, odd in variants.items():
        expected = run(copy.deepcopy(template), np.array(odd, dtype=np.float64))
        assert run(copy.deepcopy(template), odd) == expected, name  # odd first: the entry point is built from it
        mixed = copy.deepcopy(template)
        mixed.step(np.array(odd, dtype=np.float64))
        mixed.step(odd)
        assert (mixed.obs.tobytes(), mixed.reward.tobytes()) == expected[1][:2], name
