"""Centralized Gymnasium view: Gymnasium's and SB3's checkers, registry, equality, pickling."""

import copy
import pickle
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mas_quant_env
from mas_quant_env import Disturbance
from mas_quant_env.consensus_tracking_v0 import parallel_env
from mas_quant_env.gym_env import ConsensusTrackingEnv

RANDOM = dict(theta_spread=0.3, y0_spread=0.5, disturbance=Disturbance("random", bound=0.5))


@pytest.mark.parametrize("kw", [{}, dict(observation="state", history=2, **RANDOM)])
def test_gymnasium_check_env_without_warnings(kw):
    with pytest.warns(DeprecationWarning, match="upgrading to version `v1`"):  # Gymnasium's own note
        env = gymnasium.make(mas_quant_env.GYM_ID, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
        env.close()
        env = gymnasium.make(mas_quant_env.GYM_IDS["v1"], **kw)  # the latest version: no warning
        check_env(env.unwrapped)
        env.close()


def test_sb3_check_env():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(ConsensusTrackingEnv(), warn=True)


def test_registration_is_idempotent():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mas_quant_env.register_envs()
        mas_quant_env.register_envs()
    env = gymnasium.make("mas_quant_env/ConsensusTracking-v0", max_cycles=3)
    assert isinstance(env.unwrapped, ConsensusTrackingEnv)
    env.reset(seed=0)
    for _k in range(3):
        *_, term, trunc, _ = env.step(env.action_space.sample())
    assert trunc and not term


def test_spaces_and_equality_with_parallel_env():
    g = ConsensusTrackingEnv(**RANDOM)
    p = parallel_env(**RANDOM)
    assert g.observation_space.shape == (28,) and g.action_space.shape == (4,)
    assert g.action_space.low.min() == -1 and g.action_space.high.max() == 1
    o, info = g.reset(seed=9)
    po, _ = p.reset(seed=9)
    np.testing.assert_array_equal(o, np.concatenate(list(po.values())))
    rng = np.random.default_rng(2)
    for _ in range(50):
        a = rng.uniform(-1.5, 1.5, 4).astype(np.float32)
        o, r, term, trunc, info = g.step(a)
        po, pr, *_ = p.step({ag: a[i : i + 1] for i, ag in enumerate(p.possible_agents)})
        np.testing.assert_array_equal(o, np.concatenate(list(po.values())))
        assert r == pytest.approx(sum(pr.values()), rel=1e-12)
        assert info["tracking_error"].shape == (4,) and info["diverged"] is False
    assert g.measurements()["y"].tobytes() == p.measurements()["y"].tobytes()


def test_bad_action_names_agent_and_divergence_is_clean():
    g = ConsensusTrackingEnv()
    g.reset(seed=0)
    with pytest.raises(ValueError, match="agent_3"):
        g.step(np.array([0, 0, 0, np.nan], np.float32))
    d = ConsensusTrackingEnv(u_max=None)
    d.reset(seed=0)
    o, r, term, trunc, info = d.step(np.full(4, 1e300))
    assert term and not trunc and info["diverged"]
    assert np.isfinite(o).all() and np.isfinite(r)


def test_render_rgb_array():
    g = ConsensusTrackingEnv(render_mode="rgb_array")
    g.reset(seed=0)
    g.step(np.zeros(4, np.float32))
    f = g.render()
    assert f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3
    g.close()


def test_pickle_and_deepcopy():
    g = ConsensusTrackingEnv(**RANDOM)
    g.reset(seed=3)
    g.step(np.full(4, 0.2, np.float32))
    for make_clone in (copy.deepcopy, lambda x: pickle.loads(pickle.dumps(x))):
        clone = make_clone(g)
        a = g.step(np.full(4, -0.3, np.float32))
        b = clone.step(np.full(4, -0.3, np.float32))
        assert a[0].tobytes() == b[0].tobytes() and a[1] == b[1]


def test_package_import_stays_light(run_python):
    code = (
        "import sys, mas_quant_env, mas_quant_env.consensus_tracking_v0, mas_quant_env.gym_env; "
        "heavy = [m for m in ('stable_baselines3', 'torch', 'matplotlib') if m in sys.modules]; "
        "assert not heavy, heavy"
    )
    r = run_python(code)
    assert r.returncode == 0, r.stderr


def test_lazy_package_attributes(run_python):
    """The package's exports and submodules load on first use; private names and unknown ones
    are plain AttributeErrors (``hasattr(mas_quant_env, "__main__")`` must not run the CLI).
    In a new interpreter: a test before this one may have imported a ``__main__`` module."""
    code = (
        "import mas_quant_env, mas_quant_baselines\n"
        "for pkg in (mas_quant_env, mas_quant_baselines):\n"
        "    assert not hasattr(pkg, '__main__') and not hasattr(pkg, 'no_such_module'), pkg\n"
        "assert mas_quant_env.consensus_tracking_v1.parallel_env and mas_quant_env.Scenario.paper\n"
        "assert set(mas_quant_env.__all__) <= set(dir(mas_quant_env))\n"
        "assert mas_quant_baselines.policies.analytic_policy and mas_quant_baselines.TrainConfig\n"
        "print('ok')\n"
    )
    r = run_python(code)
    assert r.returncode == 0 and r.stdout.strip().endswith("ok"), r.stderr[-2000:]
