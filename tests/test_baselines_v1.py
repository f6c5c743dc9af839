"""The v1 baselines stack: statistics over training seeds, version-independent evaluation,
decision periods of the analytic rows, residual learning."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("stable_baselines3")

from mas_quant_baselines.config import ConfigError, TrainConfig, slug
from mas_quant_baselines.evaluate import build_policy, evaluate
from mas_quant_baselines.policies import PDConsensus, analytic_policy
from mas_quant_baselines.residual import ResidualVecEnv
from mas_quant_baselines.rollout import policy_options, rollout
from mas_quant_baselines.stats import bootstrap_ci, iqm, seed_summary

from mas_quant_env import Scenario
from mas_quant_env.options import TASK_DEFAULTS

SCENARIO = Scenario.paper(theta_spread=0.2, y0_spread=0.1)


# ---------------------------------------------------------------------------- statistics
def test_iqm_by_hand_and_against_scipy():
    assert iqm([1, 2, 3, 4, 100, -50, 5, 6]) == pytest.approx((2 + 3 + 4 + 5) / 4)  # 2 cut each side
    assert iqm([3.0]) == 3.0 and np.isnan(iqm([np.nan]))
    assert iqm([1, 2, 3, np.nan]) == 2.0  # NaN dropped; 3 values: nothing cut
    scipy_stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(0)
    for n in range(1, 40):
        x = rng.standard_cauchy(n)
        assert iqm(x) == pytest.approx(scipy_stats.trim_mean(x, 0.25))  # rliable's aggregate_iqm


def test_bootstrap_interval_edge_cases():
    assert bootstrap_ci([2.0]) == (2.0, 2.0)
    assert all(np.isnan(bootstrap_ci([np.nan])))
    assert bootstrap_ci([1.0, 2.0, 3.0]) == bootstrap_ci([1.0, 2.0, 3.0])  # fixed resampling seed
    lo, hi = bootstrap_ci([1.0, 2.0, 3.0])
    assert lo == pytest.approx(1.0) and hi == pytest.approx(3.0)  # 3 seeds: all-1 and all-3 resamples
    with pytest.raises(ValueError, match="level"):
        bootstrap_ci([1.0, 2.0], level=1.0)
    s = seed_summary([0.1, 0.2, np.nan], [0.1, 0.1, 0.2, 0.2])
    assert s["n_runs"] == 2 and s["mean"] == pytest.approx(0.15) and s["iqm"] == pytest.approx(0.15)


def test_bootstrap_interval_is_scipys_percentile_bootstrap():
    """The per-task interval over training seeds is the percentile bootstrap of the mean that
    scipy (and rliable, on one task) compute: the same estimator, other resampling draws."""
    scipy_stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(1)
    for n in (5, 10, 20):
        x = rng.normal(0.05, 0.01, n)
        ref = scipy_stats.bootstrap((x,), np.mean, method="percentile", n_resamples=20_000, random_state=rng)
        lo, hi = bootstrap_ci(x)
        scale = ref.confidence_interval.high - ref.confidence_interval.low
        assert abs(lo - ref.confidence_interval.low) < 0.05 * scale
        assert abs(hi - ref.confidence_interval.high) < 0.05 * scale


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=2, max_size=12))
def test_bootstrap_interval_brackets_the_mean_within_the_range(values):
    lo, hi = bootstrap_ci(values, n_boot=2000)
    mean = float(np.mean(values))
    tol = 1e-9 * (1 + abs(mean))
    assert min(values) - tol <= lo <= mean + tol and mean - tol <= hi <= max(values) + tol
    assert min(values) - tol <= iqm(values) <= max(values) + tol


# ---------------------------------------------------------------------------- analytic rows
def test_analytic_policy_names_and_decision_periods():
    assert analytic_policy("pd").action_repeat == 1 and analytic_policy("pd", {"kp": 5.0}).kp == 5.0
    pd5 = build_policy("pd@5")
    assert pd5.name == "PD consensus @5" and pd5.action_repeat == 5
    kf = build_policy("kfilter:practical_v1@5")
    assert kf.name == "K-filter (practical_v1) @5" and kf.tuning == "practical_v1"
    with pytest.raises(ConfigError, match="decision period in plant periods"):
        build_policy("pd@x")
    with pytest.raises(ConfigError, match="action_repeat"):
        build_policy("pd@0")
    with pytest.raises(ValueError, match="analytic policy must be one of"):
        analytic_policy("lqr")


def test_pd_derivative_uses_the_decision_period_and_restarts_per_copy():
    pd = PDConsensus(kp=0.0, kd=1.0, action_repeat=5)
    pd.reset(SCENARIO, 2)
    meas = {"t": np.array([0.0, 0.0]), "y": np.zeros((2, 4)), "reference": np.zeros((2, 4, 3))}
    assert np.array_equal(pd.act(None, meas), np.zeros((2, 4)))
    y = np.zeros((2, 4))
    y[:, 0] = 0.05
    u = pd.act(None, {**meas, "t": np.array([0.05, 0.0]), "y": y})  # copy 1 restarted (t went back)
    # E20 graph: agent 0 pinned (h = 1), 0 -> 1, 0 -> 2, {1, 2} -> 3. z = (0.05, -0.05, -0.05, 0)
    # changed over one decision of 5 x 0.01 s: dz/dt = (1, -1, -1, 0); u = -kd dz / (d_i + h_i)
    np.testing.assert_allclose(u[0], [-1.0, 1.0, 1.0, 0.0])
    assert np.all(u[1] == 0.0)


def test_evaluation_measures_every_plant_period_for_any_decision_period():
    """The same PD controller deciding every period or holding for 5: both trajectories have
    one sample per plant period; rows carry their decision periods."""
    res = evaluate(
        [analytic_policy("pd"), analytic_policy("pd", action_repeat=5)],
        {"train": SCENARIO},
        [0, 1],
        horizon=1.0,
        settle=0.5,
    )
    for p in res.policies:
        tr = res.trajectories[p]["train"][0]
        assert len(tr.t) == 100 and np.allclose(np.diff(tr.t), 0.01)
    assert res.settings["decision_period"] == {"PD consensus": 0.01, "PD consensus @5": 0.05}
    assert len(res.trajectories["PD consensus @5"]["train"][0].reward) == 20  # one reward per decision
    # analytic rows act in a v0 env: their own reward is the v0-weight reward (up to the last period)
    s = res.summary["PD consensus"]["train"]
    assert s["train_reward"][0] == pytest.approx(s["mean_reward"][0], rel=0.02)


# ---------------------------------------------------------------------------- learned policies
def test_trained_v1_run_is_evaluated_in_its_own_task(tmp_path):
    """A v1 run's evaluation env has the run's options (action repeat, reward, history)."""
    from mas_quant_baselines.policies import env_kwargs
    from mas_quant_baselines.sb3 import SB3Policy, make_vec_env, train

    cfg = TrainConfig.from_dict(
        {
            "algo": "ppo",
            "version": "v1",
            "total_timesteps": 64,
            "n_copies": 2,
            "progress_bar": False,
            "env": {"max_cycles": 20},
            "algo_kwargs": {"n_steps": 8, "batch_size": 16, "n_epochs": 1},
        }
    )
    run = train(cfg, run_dir=tmp_path / "run")
    policy = SB3Policy(run)
    opts = policy_options(policy)
    assert {k: getattr(opts, k) for k in TASK_DEFAULTS["v1"]} == TASK_DEFAULTS["v1"]
    venv = policy.make_env(SCENARIO, 2, max_cycles=20, **env_kwargs(opts))
    assert venv.options == make_vec_env(cfg).options
    (tr,) = rollout(policy, SCENARIO, [5], horizon=0.5)
    assert len(tr.t) == 50 and len(tr.reward) == 10 and tr.decision_period == pytest.approx(0.05)
    assert policy.describe()["version"] == "v1"


def test_train_config_checks_version_and_residual():
    with pytest.raises(ConfigError, match="train.version must be one of"):
        TrainConfig.from_dict({"version": "v2"})
    with pytest.raises(ConfigError, match="train.residual.base must be"):
        TrainConfig.from_dict({"residual": {"base": "zero"}})
    with pytest.raises(ConfigError, match="unknown key"):
        TrainConfig.from_dict({"residual": {"base": "pd", "scale": 1}})
    with pytest.raises(ConfigError, match="PDConsensus kp"):
        TrainConfig.from_dict({"residual": {"base": "pd", "gains": {"kp": -1}}})
    with pytest.raises(ConfigError, match="curve_points"):
        TrainConfig.from_dict({"curve_points": -1})
    assert slug("residual PPO on K-filter") == "residual-ppo-on-k-filter"


# ---------------------------------------------------------------------------- residual
def test_residual_with_zero_correction_is_the_base_controller():
    """u = u_base + u_max a with a = 0 is the base at the plant period, bit for bit; the reward is
    the mean of the inner env's rewards over the decision's periods."""
    base = analytic_policy("pd")
    (ref,) = rollout(base, SCENARIO, [3], horizon=1.0)
    env = ResidualVecEnv(1, analytic_policy("pd"), scenario=SCENARIO, **TASK_DEFAULTS["v1"], max_cycles=20)
    env.seed(3)
    obs = env.reset()
    assert obs.shape == (4, 7 + 2 + 1) and env.observation_space.contains(obs[0])
    assert env.observation_names[-3:] == ("z1_prev_1", "z1_prev_2", "u_base")
    env.record_periods(True)
    ys = [env.measurements()["y"][0]]
    for _ in range(20):
        obs, r, done, infos = env.step(np.zeros((4, 1)))
        ys += list(env.period_metrics()["y"][0])
    m = env.venv._batch
    np.testing.assert_array_equal(np.array(ys[:100]), ref.y)
    assert env.repeat == 5 and done.all() and all("terminal_observation" in i for i in infos)  # 20 x 5 periods
    assert infos[0]["terminal_observation"].shape == (10,)
    assert m.options.action_repeat == 1 and m.options.u_max is None


def test_residual_reward_is_the_mean_over_the_periods():
    from mas_quant_env.vec_env import ConsensusVecEnv

    opts = dict(TASK_DEFAULTS["v1"])
    env = ResidualVecEnv(2, analytic_policy("pd"), scenario=SCENARIO, **opts, max_cycles=4)
    inner = ConsensusVecEnv(2, scenario=SCENARIO, **{**opts, "action_repeat": 1, "u_max": None, "history": 0})
    pd = analytic_policy("pd")
    for v in (env, inner):
        v.seed(11)
    env.reset()
    inner.reset()
    pd.reset(SCENARIO, 2)
    a = np.linspace(-1, 1, 8).reshape(8, 1)
    _, r, _, _ = env.step(a)
    rewards = []
    for _ in range(5):
        u = pd.act(None, inner.measurements()) + 10.0 * a.reshape(2, 4)
        _, ri, _, _ = inner.step(u.reshape(8, 1))
        rewards.append(ri)
    np.testing.assert_allclose(r, np.mean(rewards, axis=0), rtol=1e-6)


def test_residual_refuses_a_learned_or_slow_base():
    with pytest.raises(ValueError, match="train.residual.base must be an analytic policy.*every plant period"):
        ResidualVecEnv(1, analytic_policy("pd", action_repeat=5), scenario=SCENARIO)


def test_ablation_rows_each_put_back_one_v0_default():
    """ablation_v1.toml: every row but the references differs from its v1 reference row in
    exactly one option, set to its v0 value (max_cycles follows action_repeat)."""
    from mas_quant_baselines.config import ResultsConfig, load_config

    from mas_quant_env.options import EnvOptions

    rows = {k: v[0] for k, v in load_config(ResultsConfig, "ablation_v1").train_configs().items()}
    refs = {"state": rows["v1 defaults"].env_options, "output": rows["v1 defaults, output observation"].env_options}
    v0 = EnvOptions()
    for name, cfg in rows.items():
        if name.startswith("v1 defaults"):
            continue
        opts = cfg.env_options
        ref = refs[opts["observation"]]
        changed = {k for k in set(opts) | set(ref) if opts.get(k) != ref.get(k)} - {"max_cycles"}
        assert len(changed) == 1, (name, changed)
        (k,) = changed
        assert opts[k] == getattr(v0, k), (name, k)
        assert cfg.total_timesteps == rows["v1 defaults"].total_timesteps


def test_residual_copy_ending_leaves_the_other_copies_alone():
    """Copy 0 diverges (a large correction against a small state_bound); copy 1 (no correction)
    runs exactly as a single copy with its seed, the K-filter base included; the diverged copy
    restarts on a decision boundary."""
    kw = dict(TASK_DEFAULTS["v1"], scenario=SCENARIO.replace(state_bound=3.0), max_cycles=40, u_max=1000.0)
    base = {"max_substep": 0.01}
    pair = ResidualVecEnv(2, analytic_policy("kfilter", base), **kw)
    alone = ResidualVecEnv(1, analytic_policy("kfilter", base), **kw)
    pair.seed(20)
    alone.seed(21)
    pair.reset()
    alone.reset()
    pair.record_periods(True)
    alone.record_periods(True)
    a = np.zeros((8, 1))
    a[:4] = 1.0  # copy 0: +1000 on every agent
    ended = False
    for _ in range(30):
        obs, r, done, infos = pair.step(a)
        o1, r1, _, _ = alone.step(np.zeros((4, 1)))
        np.testing.assert_array_equal(pair.period_metrics()["y"][1], alone.period_metrics()["y"][0])
        np.testing.assert_array_equal(obs[4:], o1)
        assert np.isfinite(obs).all() and np.isfinite(r).all()
        if done[0]:
            ended = True
            assert infos[0]["diverged"] and not infos[0]["TimeLimit.truncated"]
            assert pair.measurements()["t"][0] == 0.0  # restarted at the decision's end
            term = infos[0]["terminal_observation"]
            assert term.shape == (10,) and np.isfinite(term).all()
    assert ended


class _FailingBase(PDConsensus):
    """PD whose input turns NaN for copy 0 from t = 0.1 s on (as a diverged K-filter reports)."""

    def act(self, obs, meas):
        u = super().act(obs, meas)
        u[0] = np.where(meas["t"][0] >= 0.1, np.nan, u[0])
        return u


def test_residual_base_failure_ends_the_episode_as_divergence():
    env = ResidualVecEnv(2, _FailingBase(), scenario=SCENARIO, **TASK_DEFAULTS["v1"], max_cycles=40)
    env.seed(0)
    env.reset()
    for step in range(4):  # noqa: B007  # read after the loop
        obs, r, done, infos = env.step(np.zeros((8, 1)))
        assert np.isfinite(obs).all() and np.isfinite(r).all()
        if done[0]:
            break
    assert step == 2 and done[:4].all() and not done[4:].any()  # t = 0.1 s is within decision 3
    assert all(infos[i]["diverged"] for i in range(4)) and np.isfinite(infos[0]["terminal_observation"]).all()
    assert env.measurements()["t"][0] == 0.0 and env.measurements()["t"][1] == pytest.approx(0.15)


def test_residual_options_are_checked_by_name():
    for kw, words in (
        ({"history_signal": "z"}, "history_signal"),
        ({"u_max": -5.0}, "u_max"),
        ({"u_max": None}, "u_max"),
        ({"history": -1}, "history"),
        ({"action_repeat": 0}, "action_repeat"),
    ):
        with pytest.raises(ValueError, match=words):
            ResidualVecEnv(1, analytic_policy("pd"), scenario=SCENARIO, **kw)


@pytest.mark.parametrize("k", [1, 5])
def test_rollout_stops_at_the_diverging_period_for_any_decision_period(k):
    """A PD with a gain far beyond stability diverges: the trajectory keeps the states before
    the diverging period (finite, within state_bound) and the same number of them whether the
    policy decides every period or every 5."""
    sc = SCENARIO.replace(state_bound=50.0)
    (tr,) = rollout(analytic_policy("pd", {"kp": 5e4, "kd": 0.0}, action_repeat=k), sc, [0], horizon=2.0)
    assert tr.diverged and 0 < len(tr.t) < 200
    assert np.isfinite(tr.y).all() and np.abs(tr.y).max() <= 50.0 and np.isfinite(tr.q).all()
    assert len(tr.reward) == -(-len(tr.t) // k)


# ---------------------------------------------------------------------------- residual start
def _residual_config(base, **residual):
    return TrainConfig.from_dict(
        {
            "algo": "ppo",
            "version": "v1",
            "total_timesteps": 64,
            "n_copies": 2,
            "progress_bar": False,
            "env": {"max_cycles": 20, "u_max": 10.0, "observation": "output"},
            "algo_kwargs": {"n_steps": 8, "batch_size": 16, "n_epochs": 3},
            "residual": {"base": base, **({"gains": {"max_substep": 0.01}} if base == "kfilter" else {}), **residual},
        }
    )


@pytest.mark.parametrize(
    "base,at_decisions", [("pd", False), ("kfilter", False), ("pd", True), ("kfilter:practical_v1", True)]
)
def test_zero_initialized_residual_reproduces_its_base_exactly(base, at_decisions):
    """Before any update, the deterministic zero-initialized residual is its base controller:
    every plant period's output and input, hence every metric, are the base row's (and without
    zero_init they are not), the base deciding every plant period or with the learner."""
    from mas_quant_baselines.sb3 import (
        SB3Policy,
        _normalizer_of,
        build_model,
        make_vec_env,
        start_residual,
        training_env,
    )

    rows = {}
    for zero in (True, False):
        cfg = _residual_config(base, zero_init=zero, base_at_decisions=at_decisions)
        env = training_env(cfg, make_vec_env(cfg))
        model = build_model(cfg, env)
        assert start_residual(cfg, model, env) is None  # no warm-up asked for
        rows[zero] = SB3Policy.from_model(cfg, model, _normalizer_of(env), name=f"residual {zero}")
    gains = {"max_substep": 0.01} if base == "kfilter" else None
    ref = analytic_policy(base, gains, action_repeat=cfg.options.action_repeat if at_decisions else None)
    assert ref.action_repeat == (5 if at_decisions else 1)
    res = evaluate([rows[True], rows[False], ref], {"train": SCENARIO}, [0, 1, 2], 2.0, 1.0)
    ref_name = res.policies[2]
    for mine, ref in zip(res.trajectories["residual True"]["train"], res.trajectories[ref_name]["train"]):
        np.testing.assert_array_equal(mine.y, ref.y)
        np.testing.assert_array_equal(mine.q, ref.q)
    for metric in ("rms_error", "max_error", "mean_reward"):
        assert res.summary["residual True"]["train"][metric] == res.summary[ref_name]["train"][metric]
    assert res.summary["residual False"]["train"]["rms_error"] != res.summary[ref_name]["train"]["rms_error"]


def test_critic_warmup_fits_the_critic_alone_and_is_recorded(tmp_path):
    import json

    import torch
    from mas_quant_baselines.sb3 import build_model, make_vec_env, start_residual, train, training_env

    cfg = _residual_config("pd", zero_init=True, critic_warmup=100)
    env = training_env(cfg, make_vec_env(cfg))
    model = build_model(cfg, env)
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    record = start_residual(cfg, model, env)
    after = model.policy.state_dict()
    value_keys = {k for k in before if k.startswith(("mlp_extractor.value_net", "value_net"))}
    assert value_keys and all(not torch.equal(before[k], after[k]) for k in value_keys)
    assert all(torch.equal(before[k], after[k]) for k in before if k not in value_keys and k != "action_net.weight")
    assert not after["action_net.weight"].any() and not after["action_net.bias"].any()
    assert record["agent_steps"] == 128  # 100 rounded up to two rollouts of 8 steps x 8 slots
    assert record["value_loss_last_epoch"] < record["value_loss_first_epoch"]
    run = train(cfg, run_dir=tmp_path / "run")
    info = json.loads((run / "train_info.json").read_text())
    assert info["critic_warmup"]["agent_steps"] == 128 and info["agent_steps"] == 64


def test_residual_start_options_are_checked():
    with pytest.raises(ConfigError, match="zero_init must be true or false"):
        _residual_config("pd", zero_init=1)
    with pytest.raises(ConfigError, match="critic_warmup must be an integer >= 0"):
        _residual_config("pd", zero_init=True, critic_warmup=-1)
    with pytest.raises(ConfigError, match="critic_warmup needs zero_init"):
        _residual_config("pd", critic_warmup=10)
    with pytest.raises(ConfigError, match="zero_init needs algo in"):
        TrainConfig.from_dict({"algo": "sac", "residual": {"base": "pd", "zero_init": True}})
