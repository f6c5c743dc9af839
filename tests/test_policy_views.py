"""The model-based policies on every view: the same inputs reach the plant whichever view and
wrappers the caller steps, the tuning follows the decision period, and a finite u_max
saturates visibly (mas_quant_env.policy_io)."""

import warnings

import gymnasium
import numpy as np
import pytest

import mas_quant_env
from mas_quant_env import KFilterBackstepping, consensus_tracking_v0, consensus_tracking_v1
from mas_quant_env.policy_io import find_view

STEPS = 12


def _outputs_parallel(policy, **kw):
    env = consensus_tracking_v1.parallel_env(**kw)
    env.reset(seed=3)
    ys = []
    for _ in range(STEPS):
        env.step(policy(env))
        ys.append(env.measurements()["y"].copy())
    return np.array(ys)


def _outputs_aec(policy, **kw):
    env = consensus_tracking_v1.env(**kw)
    env.reset(seed=3)
    ys, n = [], len(env.possible_agents)
    for k, _agent in enumerate(env.agent_iter(max_iter=STEPS * n)):
        env.last()
        env.step(policy(env))
        if (k + 1) % n == 0:
            ys.append(find_view(env).measurements()["y"].copy())
    return np.array(ys)


def _outputs_gym(policy, **kw):
    env = gymnasium.make(mas_quant_env.GYM_IDS["v1"], **kw)  # OrderEnforcing(PassiveEnvChecker(env))
    env.reset(seed=3)
    ys = []
    for _ in range(STEPS):
        a = policy(env)
        assert a.shape == env.action_space.shape and a.dtype == np.float32
        env.step(a)
        ys.append(env.unwrapped.measurements()["y"].copy())
    return np.array(ys)


def _outputs_gym_vector(policy, **kw):
    env = gymnasium.make_vec(mas_quant_env.GYM_IDS["v1"], num_envs=2, vectorization_mode="vector_entry_point", **kw)
    env.reset(seed=3)  # copy 0 seeded 3
    ys = []
    for _ in range(STEPS):
        a = policy(env)
        assert a.shape == env.action_space.shape
        env.step(a)
        ys.append(env.measurements()["y"][0].copy())
    return np.array(ys)


def _outputs_sb3(policy, wrap=False, **kw):
    vec_normalize = pytest.importorskip("stable_baselines3.common.vec_env").VecNormalize
    venv = consensus_tracking_v1.vec_env(batch_size=2, **kw)
    venv.seed(3)
    env = vec_normalize(venv) if wrap else venv
    env.reset()
    ys = []
    for _ in range(STEPS):
        a = policy(env)
        assert a.shape == (venv.num_envs, 1)
        env.step(a)
        ys.append(venv.measurements()["y"][0].copy())
    return np.array(ys)


VIEWS = {
    "aec": _outputs_aec,
    "gymnasium.make": _outputs_gym,
    "gymnasium vector": _outputs_gym_vector,
    "sb3": _outputs_sb3,
    "sb3 VecNormalize": lambda p, **kw: _outputs_sb3(p, wrap=True, **kw),
}


def _kfilter():
    holder = {}

    def policy(env):
        if "ctrl" not in holder:
            holder["ctrl"] = KFilterBackstepping.for_env(env)
        return holder["ctrl"].act(env)

    return policy


def _pd():
    from mas_quant_baselines.policies import PDConsensus

    pd = PDConsensus(kp=50.0, kd=80.0)
    return pd.act


@pytest.mark.parametrize("view", list(VIEWS))
@pytest.mark.parametrize("make_policy", [_kfilter, _pd], ids=["kfilter", "pd"])
def test_every_view_receives_the_same_inputs(view, make_policy):
    if make_policy is _pd:
        pytest.importorskip("mas_quant_baselines.policies")
    ref = _outputs_parallel(make_policy(), u_max=None)
    np.testing.assert_array_equal(VIEWS[view](make_policy(), u_max=None), ref)


def test_for_env_picks_the_tuning_of_the_decision_period():
    v1 = KFilterBackstepping.for_env(gymnasium.make(mas_quant_env.GYM_IDS["v1"]))
    assert v1.describe() == KFilterBackstepping.practical_v1(v1.scenario).describe()
    v0 = KFilterBackstepping.for_env(consensus_tracking_v0.parallel_env())
    assert v0.describe() == KFilterBackstepping.practical(v0.scenario).describe()
    mixed = KFilterBackstepping.for_env(consensus_tracking_v1.vec_env(2, task="mixed"))
    assert mixed.n_agents == 6
    assert KFilterBackstepping.for_env(consensus_tracking_v1.parallel_env(), tau=2.0).params["tau"][0] == 2.0
    with pytest.raises(ValueError, match="errata E28"):
        KFilterBackstepping.for_env(consensus_tracking_v1.parallel_env(task="cyclic"))
    with pytest.raises(ValueError, match=r"0\.1 s.*practical_tuning\.py --dt 0\.1"):
        KFilterBackstepping.for_env(consensus_tracking_v1.parallel_env(action_repeat=10))
    with pytest.raises(TypeError, match="environment of mas_quant_env"):
        KFilterBackstepping.for_env(gymnasium.make("CartPole-v1"))


def test_finite_u_max_saturates_visibly_and_acts_within_the_action_space():
    """With u_max = 10 the plant receives u clipped at +-10 (what an env with raw inputs gets
    from np.clip(u)), every action lies in the action space, and the saturation is reported."""
    env = consensus_tracking_v1.parallel_env()  # u_max = 10
    raw = consensus_tracking_v1.parallel_env(u_max=None)
    ctrl, twin = KFilterBackstepping.for_env(env), KFilterBackstepping.for_env(raw)
    env.reset(seed=0), raw.reset(seed=0)
    saturated = 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(40):
            a = ctrl.act(env)
            assert all(env.action_space(k).contains(v) for k, v in a.items())
            u = twin.act(raw)
            clipped = {k: np.clip(v, -10.0, 10.0) for k, v in u.items()}
            saturated += int(ctrl.saturation.saturated.sum())
            np.testing.assert_array_equal(
                ctrl.saturation.saturated[0], [abs(u[k][0]) > 10.0 for k in raw.possible_agents]
            )
            env.step(a), raw.step(clipped)
            np.testing.assert_allclose(env.measurements()["y"], raw.measurements()["y"], rtol=1e-6, atol=1e-9)
    assert saturated > 0 and ctrl.saturation.u_max == 10.0
    messages = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
    assert messages and "u_max = 10" in messages[0] and "u_max=None" in messages[0]


def test_saturation_warns_once_and_is_recorded_from_the_first_batched_call():
    venv = consensus_tracking_v1.vec_env(batch_size=3)  # u_max = 10
    venv.seed(0)
    venv.reset()
    ctrl = KFilterBackstepping.for_env(venv)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        for _ in range(20):
            venv.step(ctrl.act(venv))
            assert ctrl.saturation is not None and ctrl.saturation.saturated.shape == (3, 4)
    saturations = [w for w in caught if "exceeds the environment's u_max" in str(w.message)]
    assert len(saturations) == 1 and saturations[0].filename == __file__  # the caller's line


def test_wrappers_that_change_actions_and_separate_copies_are_refused():
    ctrl = KFilterBackstepping.practical_v1(consensus_tracking_v1.parallel_env().scenario)
    rescaled = gymnasium.wrappers.RescaleAction(gymnasium.make(mas_quant_env.GYM_IDS["v1"]), 0.0, 1.0)
    rescaled.reset(seed=0)
    with pytest.raises(TypeError, match="changes the action space"):
        ctrl.act(rescaled)
    sync = gymnasium.make_vec(mas_quant_env.GYM_IDS["v1"], num_envs=2, vectorization_mode="sync")
    sync.reset(seed=0)
    with pytest.raises(TypeError, match="vectorization_mode='vector_entry_point'"):
        ctrl.act(sync)


def test_a_diverging_raw_input_reaches_the_env_as_a_finite_action():
    """A finite input beyond float32 (a diverging controller's) is clipped to float32's range,
    so the view ends the episode as a divergence instead of refusing an inf action."""
    from mas_quant_env.policy_io import EnvActor

    env = consensus_tracking_v1.parallel_env(u_max=None)
    env.reset(seed=0)
    actions = EnvActor("test")(env, lambda meas: np.full((1, 4), 1e300))
    assert all(np.isfinite(a).all() for a in actions.values())
    _, _, terminations, _, infos = env.step(actions)
    assert all(terminations.values()) and infos["agent_0"]["diverged"]


@pytest.mark.parametrize("task", ["paper", "mixed", "coarse", "uncertain", "large"])
def test_for_env_tuning_on_the_suite(task):
    """What for_env's docstring says: bounded on the suite's acyclic tasks but ``large``, where
    the initial transient diverges (and is reported, never handed on as a non-finite input)."""
    from mas_quant_env.controller import ControllerDivergedError

    env = consensus_tracking_v1.parallel_env(task=task, u_max=None)
    ctrl = KFilterBackstepping.for_env(env)
    env.reset(seed=0)
    if task == "large":
        with pytest.raises(ControllerDivergedError):
            while env.agents:
                env.step(ctrl.act(env))
        return
    while env.agents:
        _, _, terminations, _, infos = env.step(ctrl.act(env))
    assert not any(terminations.values()) and max(abs(i["tracking_error"]) for i in infos.values()) < 1.0  # bounded
