"""KFilterBackstepping as a policy on the environments (measurements() interface)."""

import numpy as np
import pytest

from mas_quant_env import KFilterBackstepping, Scenario
from mas_quant_env.closed_loop import rollout_policy
from mas_quant_env.controller import ControllerDivergedError
from mas_quant_env.controller.layout import msg_width

consensus_tracking_v0 = pytest.importorskip("mas_quant_env.consensus_tracking_v0")


def test_policy_on_parallel_env_tracks_and_matches_rollout():
    env = consensus_tracking_v0.parallel_env(u_max=None)
    ctrl = KFilterBackstepping.practical(env.scenario)
    env.reset(seed=0)
    ctrl.reset()
    ys = []
    n_steps = 1000
    for _ in range(n_steps):
        actions = ctrl.act(env)
        assert set(actions) == set(env.possible_agents)
        assert all(a.shape == (1,) and a.dtype == np.float32 for a in actions.values())
        env.step(actions)
        ys.append(env.measurements()["y"].copy())
    ys = np.array(ys)
    ref = rollout_policy(env.scenario, KFilterBackstepping.practical(env.scenario), horizon=n_steps * env.scenario.dt)
    assert ref.bounded
    np.testing.assert_allclose(ys, ref.y[1:], atol=1e-4)  # same plant, same measurements
    m = env.measurements()
    err = np.abs(m["y"] - env.scenario.reference.evaluate(m["t"])[0])
    assert np.all(err < 0.1)


def test_policy_resets_with_the_env():
    env = consensus_tracking_v0.parallel_env(u_max=None)
    ctrl = KFilterBackstepping.practical(env.scenario)
    runs = []
    for _ in range(2):
        env.reset(seed=1)
        u = []
        for _ in range(30):
            a = ctrl.act(env)
            u.append([a[k][0] for k in env.possible_agents])
            env.step(a)
        runs.append(np.array(u))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_policy_on_vec_env_batched():
    vec = pytest.importorskip("mas_quant_env.vec_env")
    venv = vec.ConsensusVecEnv(batch_size=2, u_max=None)
    venv.reset()
    ctrl = KFilterBackstepping.practical(venv.scenario)
    for _ in range(100):
        u = ctrl.act(venv)
        assert u.shape == (2 * venv.scenario.n_agents, 1)  # SB3's (num_envs, 1) slots
        venv.step(u)
    m = venv.measurements()
    np.testing.assert_allclose(m["y"][0], m["y"][1])
    assert np.all(np.isfinite(m["y"]))


def test_messages_are_what_crosses_the_edges():
    sc = Scenario.paper()
    ctrl = KFilterBackstepping(sc)
    msgs = ctrl.messages(np.array([0.1, 0.2, 0.3, 0.4]), np.zeros(4))
    assert [m.sender for m in msgs] == [0, 1, 2, 3]
    assert msgs[3].f1[0] == pytest.approx(-0.4) and msgs[3].df1[0] == -1.0
    assert list(ctrl.in_neighbors(3)) == [1, 2] and list(ctrl.in_neighbors(0)) == []
    assert msg_width(sc.n_params) == 9 + 5 * sc.n_params


def test_only_in_neighbour_messages_are_read():
    """Perturbing the message row of a non-neighbour (or of an out-neighbour) leaves agent i's
    alpha_i2 and adaptive-law rates unchanged."""
    from mas_quant_env.controller.backstepping import agent_terms, pack_all

    sc = Scenario.paper()
    ctrl = KFilterBackstepping(sc)
    n, s = ctrl.n_agents, ctrl.n_params
    rng = np.random.default_rng(0)
    C = rng.normal(size=ctrl.n_state)
    y = rng.normal(size=n)
    msg = np.zeros((n, msg_width(s)))
    pack_all(y, rng.normal(size=n), C, ctrl.prm, ctrl.family, ctrl.phi, s, n, msg)
    ref = np.zeros((n, 3))
    ref[0] = [0.3, 0.1, -0.2]

    def terms(m):
        d = np.zeros(ctrl.n_state)
        out = agent_terms(
            1,
            C,
            m,
            ref,
            ctrl.prm,
            ctrl.Gamma,
            ctrl.Gamma_ij,
            ctrl.indptr,
            ctrl.indices,
            ctrl.weights,
            s,
            n,
            d,
            np.empty(s),
            np.empty(s),
        )
        return np.array(out), d

    base, d0 = terms(msg)
    for j in (2, 3):  # agent 1 (0-based) receives only from agent 0
        m2 = msg.copy()
        m2[j] += 1.0
        out, d = terms(m2)
        np.testing.assert_array_equal(out, base)
        np.testing.assert_array_equal(d, d0)
    m2 = msg.copy()
    m2[0, 5] += 1.0  # agent 0's applied input enters beta_1 (errata E8, E25)
    assert terms(m2)[0][3] != base[3]


def _meas(t, y, n=4):
    b = np.shape(y)[0] if np.ndim(y) == 2 else None
    shape = (n,) if b is None else (b, n)
    return {"t": t, "y": np.asarray(y, dtype=float), "q": np.zeros(shape), "reference": np.zeros(shape + (3,))}


def test_unbatched_divergence_raises_and_never_returns_nonfinite_u():
    """An overflowing controller reports itself instead of handing NaN on."""
    sc = Scenario.paper()
    ctrl = KFilterBackstepping.practical(sc)
    ctrl.reset()
    a = ctrl.act(_meas(0.0, [0.1, 0.2, 0.3, 0.4]))
    assert all(np.isfinite(v).all() for v in a.values()) and not ctrl.diverged[0]
    with pytest.raises(ControllerDivergedError, match="diverged at t = 0.01") as exc:
        ctrl.act(_meas(0.01, [1e300, 0.2, 0.3, 0.4]))  # overflows inside (32)
    assert isinstance(exc.value, RuntimeError) and exc.value.t == pytest.approx(0.01)
    assert ctrl.diverged[0]
    with pytest.raises(ControllerDivergedError):  # same episode: still refused
        ctrl.act(_meas(0.02, [0.1, 0.2, 0.3, 0.4]))
    a = ctrl.act(_meas(0.0, [0.1, 0.2, 0.3, 0.4]))  # a new episode clears it
    assert not ctrl.diverged[0] and all(np.isfinite(v).all() for v in a.values())


def test_batched_divergence_flags_the_copy_and_leaves_the_others_alone():
    sc = Scenario.paper()
    ctrl = KFilterBackstepping.practical(sc)
    solo = KFilterBackstepping.practical(sc)
    ctrl.reset(2)
    solo.reset(1)
    good = np.array([0.1, 0.2, 0.3, 0.4])
    for k in range(5):
        y = np.stack([good + 0.01 * k, np.full(4, 1e300) if k == 2 else good])
        u = ctrl.act(_meas(np.full(2, 0.01 * k), y))
        u_solo = solo.act(_meas(np.full(1, 0.01 * k), y[:1]))
        assert np.all(np.isfinite(u))
        np.testing.assert_array_equal(u[0], u_solo[0])
        assert ctrl.diverged.tolist() == [False, k >= 2]
        if k >= 2:
            assert np.all(u[1] == 0.0)
    ctrl.act(_meas(np.zeros(2), np.stack([good, good])))
    assert ctrl.diverged.tolist() == [False, False]


def test_practical_tuning_diverging_on_a_random_graph_in_a_user_loop():
    """The practical gains on a random 8-agent graph blow up
    within 0.3 s; a plain user loop on the ParallelEnv gets ControllerDivergedError (never a
    non-finite action, which the env would refuse with ValueError), and rollout_policy ends
    the run as diverged."""
    from mas_quant_env.closed_loop import random_scenario

    sc = random_scenario(0, n_agents=8)
    env = consensus_tracking_v0.parallel_env(scenario=sc, u_max=None)
    env.reset(seed=0)
    ctrl = KFilterBackstepping.practical(env.scenario)
    with pytest.raises(ControllerDivergedError):
        for _ in range(100):
            actions = ctrl.act(env)
            assert all(np.isfinite(a).all() for a in actions.values())
            _, _, term, _, _ = env.step(actions)
            assert not any(term.values())
    assert ctrl.diverged[0] and env.measurements()["t"] < 0.3
    ctrl2 = KFilterBackstepping.practical(sc)
    # seeded: the scenario draws its disturbance phases at every reset, and with some draws the
    # plant leaves its bound before the controller reports (rng=0); with rng=1 the controller does
    r = rollout_policy(sc, ctrl2, horizon=1.0, rng=1)
    assert r.diverged and r.t_end < 0.3 and ctrl2.diverged[0]
    last = int(round(r.t_end / sc.dt))
    assert np.all(np.isfinite(r.u[:last])) and np.all(np.isnan(r.u[last]))
