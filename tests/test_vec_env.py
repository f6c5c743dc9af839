"""ConsensusVecEnv: SB3 contract, equality with the ParallelEnv, wrappers, PPO reproducibility."""

import copy
import pickle

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from mas_quant_env import Disturbance
from mas_quant_env.consensus_tracking_v0 import parallel_env
from mas_quant_env.vec_env import ConsensusVecEnv

RANDOM = dict(theta_spread=0.3, y0_spread=0.5, disturbance=Disturbance("random", bound=0.5))


def par_rollout(seed, actions, **kw):
    """ParallelEnv run for one copy: (obs, rewards, dones) per step, auto-resetting like SB3."""
    e = parallel_env(**kw)
    obs, _ = e.reset(seed=seed)
    out = []
    for a in actions:
        o, r, te, tr, _ = e.step({ag: a[i : i + 1] for i, ag in enumerate(e.possible_agents)})
        done = not e.agents
        term_obs = np.stack(list(o.values()))
        if done:
            o, _ = e.reset()
        out.append((np.stack(list(o.values())), np.array(list(r.values())), done, term_obs, any(tr.values())))
    return out


def test_shapes_spaces_and_reset_semantics():
    v = ConsensusVecEnv(batch_size=3)
    assert v.num_envs == 12
    assert v.observation_space.shape == (7,) and v.action_space.shape == (1,)
    with pytest.raises(RuntimeError, match="reset"):
        v.step(np.zeros((12, 1)))
    obs = v.reset()
    assert obs.shape == (12, 7) and obs.dtype == np.float32
    assert all(v.observation_space.contains(o) for o in obs)
    o, r, d, infos = v.step(np.zeros((12, 1), np.float32))
    assert r.shape == (12,) and d.shape == (12,) and d.dtype == bool and len(infos) == 12
    assert not d.any() and all(i == {} for i in infos)


@pytest.mark.parametrize("appended", [{}, {"integral": True, "integral_bound": 0.05, "preview": 3}])
def test_matches_parallel_env_across_auto_resets(appended):
    b, n, steps, seed = 3, 4, 45, 11
    kw = dict(max_cycles=20, observation="state", history=2, **RANDOM, **appended)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.2, 1.2, (steps, b, n))
    v = ConsensusVecEnv(batch_size=b, **kw)
    assert v.seed(seed)[:5] == [seed] * 4 + [seed + 1]
    obs0 = v.reset()
    first = parallel_env(**kw)
    o_ref, _ = first.reset(seed=seed + 1)
    np.testing.assert_array_equal(obs0[4:8], np.stack(list(o_ref.values())))
    vec = [v.step(actions[k].reshape(-1, 1)) for k in range(steps)]
    for c in range(b):
        ref = par_rollout(seed + c, actions[:, c], **kw)
        for k, (o, r, done, term_obs, _trunc) in enumerate(ref):
            vo, vr, vd, vi = vec[k]
            sl = slice(c * n, (c + 1) * n)
            np.testing.assert_array_equal(vo[sl], o)
            np.testing.assert_array_equal(vr[sl], r.astype(np.float32))
            assert (vd[sl] == done).all()
            if done:
                for i in range(n):
                    info = vi[c * n + i]
                    np.testing.assert_array_equal(info["terminal_observation"], term_obs[i])
                    assert info["TimeLimit.truncated"] is True and info["diverged"] is False
    assert sum(d.all() for _, _, d, _ in vec) == 2  # two time-limit ends at steps 20 and 40


def test_multithreaded_step_matches_single_threaded():
    """B >= PARALLEL_MIN_BATCH runs the copies on numba threads; copy b must not notice."""
    from mas_quant_env.core import PARALLEL_MIN_BATCH

    kw = dict(max_cycles=15, observation="state", history=2, **RANDOM)
    big, small = ConsensusVecEnv(PARALLEL_MIN_BATCH, **kw), ConsensusVecEnv(3, **kw)
    big.seed(4)
    small.seed(4)
    out_big, out_small = [big.reset()], [small.reset()]
    actions = np.random.default_rng(1).uniform(-1.5, 1.5, (40, big.num_envs, 1))
    for a in actions:
        o, r, d, _ = big.step(a)
        out_big.append((o, r, d))
        out_small.append(small.step(a[:12])[:3])
    np.testing.assert_array_equal(out_big[0][:12], out_small[0])
    for (o, r, d), (os_, rs, ds) in zip(out_big[1:], out_small[1:]):
        np.testing.assert_array_equal(o[:12], os_)
        np.testing.assert_array_equal(r[:12], rs)
        np.testing.assert_array_equal(d[:12], ds)


def test_multithreaded_step_refuses_a_non_finite_action_before_any_change():
    """The threaded kernel checks every copy's action before its chunks run: a NaN for the last
    agent of the last copy (the last chunk; one SB3 env per agent) is refused with its index,
    and no copy has moved."""
    from mas_quant_env import NonFiniteActionError
    from mas_quant_env.core import PARALLEL_MIN_BATCH

    env = ConsensusVecEnv(PARALLEL_MIN_BATCH, **RANDOM)
    env.seed(2)
    env.reset()
    env.step(np.full((env.num_envs, 1), 0.5))
    before = env.state().copy()
    bad = np.full((env.num_envs, 1), 0.5)
    bad[-1, 0] = np.nan
    with pytest.raises(NonFiniteActionError) as refused:
        env.step(bad)
    assert (refused.value.copy, refused.value.agent) == (PARALLEL_MIN_BATCH - 1, env.scenario.n_agents - 1)
    np.testing.assert_array_equal(env.state(), before)


@pytest.mark.parametrize(
    "fill",
    [
        lambda d: d.__setitem__("note", "mine"),
        lambda d: d.update(note="mine"),
        lambda d: d.setdefault("note", "mine"),
        lambda d: d.__ior__({"note": "mine"}),
    ],
    ids=["setitem", "update", "setdefault", "ior"],
)
def test_filled_info_dicts_are_not_handed_out_again(fill):
    v = ConsensusVecEnv(batch_size=2)
    v.reset()
    infos = v.step(np.zeros((8, 1)))[3]
    assert all(isinstance(i, dict) for i in infos)
    fill(infos[3])
    nxt = v.step(np.zeros((8, 1)))[3]
    assert all(i == {} for i in nxt) and nxt is not infos
    assert infos[3] == {"note": "mine"} and all(i is not infos[3] for i in nxt)
    assert all(nxt[k] is infos[k] for k in range(8) if k != 3)  # the empty ones are handed out again
    assert v.step(np.zeros((8, 1)))[3][3] is nxt[3]


def test_seed_reproducible_and_distinct():
    def run(seed):
        v = ConsensusVecEnv(batch_size=2, **RANDOM)
        v.seed(seed)
        o = [v.reset()]
        for _ in range(5):
            o.append(v.step(np.full((8, 1), 0.3))[0])
        return np.stack(o)

    a, b, c = run(5), run(5), run(6)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)
    assert not np.array_equal(a[0, :4], a[0, 4:])  # copies get different seeds


def test_divergence_terminal_flags():
    v = ConsensusVecEnv(batch_size=2, state_bound=3.0)
    v.seed(0)
    v.reset()
    for _ in range(2000):
        o, r, d, infos = v.step(np.ones((8, 1)))
        if d.any():
            break
    assert d.all()
    assert all(i["diverged"] is True and i["TimeLimit.truncated"] is False for i in infos)
    assert all(np.isfinite(i["terminal_observation"]).all() for i in infos)
    assert np.isfinite(r).all() and np.isfinite(o).all()
    np.testing.assert_array_equal(v.measurements()["t"], 0.0)  # auto-reset


def test_bad_actions_and_unscaled_mode():
    v = ConsensusVecEnv(batch_size=2)
    v.reset()
    a = np.zeros((8, 1))
    a[6] = np.nan
    with pytest.raises(ValueError, match="slot 6 .copy 1, agent_2"):
        v.step(a)
    with pytest.raises(ValueError, match="shape"):
        v.step(np.zeros((7, 1)))
    raw = ConsensusVecEnv(batch_size=2, u_max=None)
    assert np.isinf(raw.action_space.high).all()
    raw.reset()
    o, r, d, infos = raw.step(np.full((8, 1), 1e300))
    assert d.all() and np.isfinite(o).all() and np.isfinite(r).all()


def test_measurements_and_attr_methods():
    v = ConsensusVecEnv(batch_size=2)
    v.reset()
    v.step(np.full((8, 1), 0.5))
    m = v.measurements()
    assert m["t"].shape == (2,) and m["y"].shape == (2, 4) and m["q"].shape == (2, 4)
    assert m["reference"].shape == (2, 4, 3)
    assert all(x.dtype == np.float64 for x in m.values())
    np.testing.assert_array_equal(m["reference"][:, 1:], 0.0)
    assert v.env_method("measurements", indices=[0, 3])[1]["y"].shape == (2, 4)
    assert v.get_attr("max_cycles") == [3000] * 8
    v.set_attr("max_cycles", 2)
    assert v.get_attr("max_cycles", indices=2) == [2]
    with pytest.raises(ValueError, match="indices=None"):
        v.set_attr("max_cycles", 3, indices=[0])
    assert v.env_is_wrapped(object) == [False] * 8
    assert v.scenario.n_agents == 4 and v.graph is v.scenario.graph
    assert v.step(np.zeros((8, 1)))[2].all()  # max_cycles = 2 reached


def test_vec_monitor_and_vec_normalize():
    v = VecNormalize(VecMonitor(ConsensusVecEnv(batch_size=2, max_cycles=10)))
    v.seed(0)
    obs = v.reset()
    assert obs.shape == (8, 7)
    for _k in range(10):
        obs, r, d, infos = v.step(np.full((8, 1), 0.2, np.float32))
    assert d.all()
    assert all(i["episode"]["l"] == 10 for i in infos)
    assert all("terminal_observation" in i for i in infos)
    assert np.isfinite(obs).all() and np.isfinite(r).all()


def test_pickle_and_deepcopy():
    v = ConsensusVecEnv(batch_size=2, **RANDOM)
    v.seed(1)
    v.reset()
    v.step(np.full((8, 1), 0.1))
    for make_clone in (copy.deepcopy, lambda x: pickle.loads(pickle.dumps(x))):
        clone = make_clone(v)
        a = v.step(np.full((8, 1), -0.4))
        b = clone.step(np.full((8, 1), -0.4))
        assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()


def _train(seed):
    torch.set_num_threads(1)
    env = ConsensusVecEnv(batch_size=2, max_cycles=200)
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=256,
        batch_size=256,
        n_epochs=2,
        seed=seed,
        policy_kwargs=dict(net_arch=[16, 16]),
        device="cpu",
    )
    # a logger that writes nothing: without one, learn() makes an empty SB3-<date> folder in
    # the system temp folder
    model.set_logger(Logger(folder=None, output_formats=[]))
    before = {k: t.clone() for k, t in model.policy.state_dict().items()}
    model.learn(total_timesteps=2048)
    return model, before


def test_ppo_learns_reproducibly_and_round_trips(tmp_path):
    m1, before = _train(3)
    m2, _ = _train(3)
    s1, s2 = m1.policy.state_dict(), m2.policy.state_dict()
    assert m1.num_timesteps == m2.num_timesteps == 2048
    assert any(not torch.equal(s1[k], before[k]) for k in s1)  # it did update
    assert all(torch.equal(s1[k], s2[k]) for k in s1)
    obs = m1.get_env().reset()
    act, _ = m1.predict(obs, deterministic=True)
    m1.save(tmp_path / "ppo")
    loaded = PPO.load(tmp_path / "ppo", device="cpu")
    act2, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(act, act2)
    assert act.shape == (8, 1)
