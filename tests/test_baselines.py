"""Tests of baselines/: configs, scenario specs, metrics, controllers, training and evaluation.

The smoke tests train every algorithm for a tiny budget through the CLI entry point users
call; the ``slow`` test (excluded by default, run with ``-m slow``) trains PPO long enough to
beat the zero-input and PD baselines.
"""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from mas_quant_baselines.__main__ import main as cli_main
from mas_quant_baselines.config import (
    ConfigError,
    EvalConfig,
    ResultsConfig,
    TrainConfig,
    apply_overrides,
    dump_toml,
    load_config,
    read_toml,
)
from mas_quant_baselines.evaluate import (
    build_policy,
    evaluate,
    evaluate_config,
    rollout,
)
from mas_quant_baselines.metrics import METRICS, Trajectory, aggregate, episode_metrics
from mas_quant_baselines.policies import PDConsensus, ZeroInput
from mas_quant_baselines.report import metrics_table
from mas_quant_baselines.sb3 import SB3Policy
from mas_quant_baselines.scenarios import build_scenario, default_eval_scenarios

TINY_ENV = ["env.max_cycles=50", "n_copies=2", "progress_bar=false"]
TINY = {
    "ppo": [
        "total_timesteps=256",
        "algo_kwargs.n_steps=32",
        "algo_kwargs.batch_size=64",
        "algo_kwargs.n_epochs=1",
        "algo_kwargs.policy_kwargs={net_arch=[8]}",
    ],
    "sac": [
        "total_timesteps=160",
        "algo_kwargs.learning_starts=64",
        "algo_kwargs.batch_size=32",
        "algo_kwargs.policy_kwargs={net_arch=[8]}",
    ],
    "td3": [
        "total_timesteps=160",
        "algo_kwargs.learning_starts=64",
        "algo_kwargs.batch_size=32",
        "algo_kwargs.policy_kwargs={net_arch=[8]}",
    ],
    "recurrent_ppo": [
        "total_timesteps=256",
        "algo_kwargs.n_steps=32",
        "algo_kwargs.batch_size=64",
        "algo_kwargs.n_epochs=1",
        "algo_kwargs.policy_kwargs={net_arch=[8], lstm_hidden_size=8}",
    ],
}


# ---------------------------------------------------------------------------- config
def test_overrides_parse_toml_values_and_nest():
    d = apply_overrides({"a": 1, "t": {"x": 1}}, ["a=3", "t.y=[1, 2]", "b=true", "s=hello", "f=1e-3", "t.z={k = 2}"])
    assert d == {"a": 3, "t": {"x": 1, "y": [1, 2], "z": {"k": 2}}, "b": True, "s": "hello", "f": 1e-3}
    with pytest.raises(ConfigError, match="key=value"):
        apply_overrides({}, ["novalue"])
    with pytest.raises(ConfigError, match="not a table"):
        apply_overrides({"a": 1}, ["a.b=2"])


def test_config_validation_names_parameter():
    with pytest.raises(ConfigError, match=r"train.algo must be one of"):
        TrainConfig(algo="dqn")
    with pytest.raises(ConfigError, match=r"train.total_timesteps must be an integer >= 1"):
        TrainConfig(total_timesteps=0)
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['lr'\]"):
        TrainConfig.from_dict({"lr": 1})
    with pytest.raises(ConfigError, match=r"eval.settle must be < eval.horizon"):
        EvalConfig(horizon=5.0, settle=5.0)
    with pytest.raises(ConfigError, match=r"eval.n_seeds must be an integer >= 1"):
        EvalConfig(n_seeds=0)
    with pytest.raises(ConfigError, match="neither a file nor a built-in"):
        read_toml("no_such_config")


@pytest.mark.parametrize("name", ["ppo", "sac", "td3", "recurrent_ppo"])
def test_builtin_configs_load_and_round_trip(name, tmp_path):
    cfg = load_config(TrainConfig, name)
    assert cfg.algo == name
    text = dump_toml(cfg.to_dict())
    (tmp_path / "c.toml").write_text(text)
    assert load_config(TrainConfig, tmp_path / "c.toml") == cfg
    build_scenario(cfg.scenario)


def test_results_config_resolves_rows():
    cfg = load_config(ResultsConfig, "results")
    rows = cfg.train_configs()
    algos = {r.algo for runs in rows.values() for r in runs}
    assert algos == {"ppo", "sac", "td3", "recurrent_ppo"}
    for name, runs in rows.items():
        assert [r.seed for r in runs] == [0, 1, 2], name  # 3 training seeds per row
        assert all(r.name == name and r.version == "v1" for r in runs)
        assert len({r.out_dir for r in runs}) == 1 and " " not in runs[0].out_dir
        assert runs[0].eval["horizon"] == cfg.eval["horizon"]  # curves use the results' protocol
    assert {r.residual.get("base") for runs in rows.values() for r in runs} >= {"pd", "kfilter"}


def test_results_seeds_are_checked():
    with pytest.raises(ConfigError, match="seeds must be a nonempty list"):
        ResultsConfig.from_dict({"train": {"a": {"config": "ppo", "seeds": [1, 1]}}})
    with pytest.raises(ConfigError, match="jobs must be an integer"):
        ResultsConfig.from_dict({"train": {"a": {"config": "ppo"}}, "jobs": 0})


# ---------------------------------------------------------------------------- scenarios
def test_scenario_specs():
    sc = build_scenario({"graph": "star", "manipulators": [1, 3], "theta_spread": 0.3})
    assert sc.graph.n_edges == 3 and sc.theta_spread == 0.3
    assert [a.family for a in sc.agents] == ["ship", "manipulator", "ship", "manipulator"]
    assert build_scenario({}).to_dict() == build_scenario({"graph": "paper"}).to_dict()
    with pytest.raises(ConfigError, match="scenario.graph must be one of"):
        build_scenario({"graph": "mesh"})
    with pytest.raises(ConfigError, match="unknown key"):
        build_scenario({"thetaspread": 0.1})
    with pytest.raises(ConfigError, match="theta_spread"):
        build_scenario({"theta_spread": 1.5})
    split = default_eval_scenarios({"theta_spread": 0.2})
    assert list(split) == ["train", "params", "topology", "mixed"]
    assert all(build_scenario(s).graph.is_acyclic() for s in split.values())


# ---------------------------------------------------------------------------- metrics
def test_metrics_on_synthetic_trajectory():
    dt, n_steps, n = 0.01, 1000, 2
    t = np.arange(n_steps) * dt
    r = np.sin(t)
    y = r[:, None] + np.where(t[:, None] < 5.0, 1.0, 0.1) * np.array([1.0, -1.0])
    q = np.zeros((n_steps, n))
    q[::2, 0] = 2.0  # agent 0 toggles 0 <-> 2 every step: n_steps switches; Q^2 = 4 half the time
    reward = -np.ones((n_steps, n))
    m = episode_metrics(Trajectory(t, y, r, q, reward, dt), settle=5.0)
    assert m["rms_error"] == pytest.approx(0.1) and m["max_error"] == pytest.approx(0.1)
    assert m["energy"] == pytest.approx(4.0 * 500 * dt / n)
    assert m["switch_rate"] == pytest.approx(n_steps / (n * n_steps * dt))
    # v0-weight score over periods j = 0..998 (error at the period's end, Q held over it):
    # e^2 = 1 for t_{j+1} < 5 (499 periods), 0.01 after (500), both agents; 0.01 Q^2 = 0.04 on
    # agent 0's 500 even periods
    assert m["mean_reward"] == pytest.approx(-(2 * (499 + 500 * 0.01) + 500 * 0.04) / (999 * n))
    assert m["train_reward"] == -1.0 and m["diverged"] == 0.0
    agg = aggregate([m, {**m, "rms_error": 0.3}, {**m, "diverged": 1.0, "rms_error": 99.0}])
    assert agg["diverged"][0] == pytest.approx(1 / 3)
    assert agg["rms_error"] == pytest.approx((0.2, 0.1))  # diverged seed excluded


# ---------------------------------------------------------------------------- analytic policies
def test_same_seeds_give_same_episodes_and_pd_beats_zero():
    sc = build_scenario({"theta_spread": 0.2, "y0_spread": 0.1})
    seeds = [7, 8, 9]
    pd = rollout(PDConsensus(), sc, seeds, horizon=6.0)
    zero = rollout(ZeroInput(), sc, seeds, horizon=6.0)
    y0 = np.array([tr.y[0] for tr in pd])
    assert np.array_equal(y0, np.array([tr.y[0] for tr in zero]))  # same draws per seed
    assert not np.allclose(y0[0], y0[1])  # ... and different seeds differ
    m_pd = aggregate([episode_metrics(tr, 3.0) for tr in pd])
    m_zero = aggregate([episode_metrics(tr, 3.0) for tr in zero])
    assert m_pd["rms_error"][0] < 0.5 * m_zero["rms_error"][0]
    assert m_zero["energy"][0] == 0.0 and m_pd["energy"][0] > 0


def test_pd_validates_gains():
    with pytest.raises(ValueError, match="kp must be a finite number >= 0"):
        PDConsensus(kp=-1.0)
    with pytest.raises(ValueError, match="policy 'nope'"):
        build_policy("nope")


# ---------------------------------------------------------------------------- training smoke
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One tiny run per algorithm, through the CLI entry point."""
    root = tmp_path_factory.mktemp("runs")
    runs = {}
    for algo, extra in TINY.items():
        d = root / algo
        rc = cli_main(["train", "--config", algo, "--run-dir", str(d), *TINY_ENV, *extra])
        assert rc == 0
        runs[algo] = d
    return runs


@pytest.mark.parametrize("algo", list(TINY))
def test_train_writes_run_folder(trained, algo):
    from mas_quant_baselines.runs import RunFolder

    d = trained[algo]
    for f in (*RunFolder.FILES, "model.zip", "vecnormalize.pkl"):  # the common layout, then SB3's own files
        assert (d / f).is_file(), f
    run = RunFolder(d)
    assert run.backend == "sb3" and run.complete
    assert (d / "seed.txt").read_text() == f"{load_config(TrainConfig, d / 'config.toml').seed}\n"
    assert any((d / "tb").rglob("events.out.tfevents*"))
    info = json.loads((d / "train_info.json").read_text())
    assert info["agent_steps"] >= load_config(TrainConfig, d / "config.toml").total_timesteps
    assert info["torch_threads"] == 1
    v = json.loads((d / "versions.json").read_text())["versions"]
    assert v["stable-baselines3"] and v["torch"]


def test_run_folder_writer(tmp_path):
    """One writer for every trainer: what identifies the run first, train_info.json last."""
    from mas_quant_baselines.runs import RunFolder

    run = RunFolder.create("rllib", {"name": "x", "seed": 3}, 3, out_dir=tmp_path, name="x")
    assert run.path == tmp_path / "x" and sorted(p.name for p in run.path.iterdir()) == sorted(RunFolder.IDENTITY)
    assert (run.path / "seed.txt").read_text() == "3\n" and run.backend == "rllib" and not run.complete
    assert RunFolder.create("sb3", {}, 0, out_dir=tmp_path, name="x").path == tmp_path / "x-2"
    run.write_versions({"versions": {}})
    (run.path / "tb").mkdir()
    run.clear()  # an interrupted start that begins again keeps what identifies the run
    assert sorted(p.name for p in run.path.iterdir()) == sorted(RunFolder.IDENTITY)
    run.write_versions({"versions": {}})
    run.write_train_info({"seed": 3})
    assert run.complete and all((run.path / f).is_file() for f in RunFolder.FILES)
    with pytest.raises(ValueError, match="backend"):
        RunFolder.create("tune", {}, 0, path=tmp_path / "bad")
    with pytest.raises(ConfigError, match="not empty"):
        RunFolder.create("sb3", {}, 0, path=run.path)
    # a folder without backend.txt (from before it existed, or killed right after config.toml):
    # the configuration says, RLlib's has iterations
    (run.path / "backend.txt").unlink()
    assert run.backend == "sb3"  # {"name": "x", "seed": 3}
    (run.path / "config.toml").write_text("iterations = 2\n")
    assert run.backend == "rllib"
    (run.path / "config.toml").write_text("not toml [")
    assert run.backend == "sb3"
    (run.path / "backend.txt").write_text("tune\n")
    with pytest.raises(ConfigError, match="unknown back end"):
        _ = run.backend


def test_run_folder_from_before_the_backend_record_still_resumes(trained, tmp_path, capsys):
    """An SB3 run folder without seed.txt and backend.txt (written before them) resumes as SB3."""
    legacy = tmp_path / "legacy"
    shutil.copytree(trained["ppo"], legacy)
    for f in ("seed.txt", "backend.txt"):
        (legacy / f).unlink()
    assert cli_main(["train", "--resume", str(legacy)]) == 0
    assert "is complete (train_info.json): nothing to resume" in capsys.readouterr().out
    (legacy / "train_info.json").unlink()  # interrupted before its first checkpoint
    assert cli_main(["train", "--resume", str(legacy)]) == 0
    assert "no checkpoint yet: training it from the start" in capsys.readouterr().out
    assert (legacy / "train_info.json").is_file() and (legacy / "model.zip").is_file()
    assert not (legacy / "seed.txt").exists()  # the folder keeps its old layout


@pytest.mark.parametrize("algo", list(TINY))
def test_reloaded_model_gives_identical_actions(trained, algo):
    from mas_quant_baselines.sb3 import make_vec_env, probe_actions

    d = trained[algo]
    # actions recorded in-process right after training == actions of the reloaded model
    info = json.loads((d / "train_info.json").read_text())
    p1, p2 = SB3Policy(d), SB3Policy(d)
    cfg = p1.config
    assert probe_actions(cfg, p1.model, p1.normalize) == info["probe"]["actions"]
    # two reloads act identically along a closed-loop rollout (recurrent state included)
    venv = make_vec_env(cfg, n_copies=2)
    obs = venv.reset()
    meas = venv.measurements()
    p1.reset(venv.scenario, 2)
    p2.reset(venv.scenario, 2)
    for _ in range(5):
        a1, a2 = p1.act(obs, meas), p2.act(obs, meas)
        assert a1.shape == (2, venv.n_agents) and np.all(np.abs(a1) <= 1.0)
        np.testing.assert_array_equal(a1, a2)
        obs, *_ = venv.step(a1.reshape(-1, 1))
        meas = venv.measurements()


def test_evaluate_saved_model_with_analytic_baselines(trained, tmp_path):
    cfg = EvalConfig(n_seeds=2, horizon=1.0, settle=0.5)
    specs = [str(trained["ppo"]), str(trained["recurrent_ppo"]), "kfilter", "pd", "zero"]
    res = evaluate_config(cfg, specs, out_dir=tmp_path / "eval")
    assert res.policies == ["ppo", "recurrent_ppo", "K-filter (practical)", "PD consensus", "zero input"]
    assert res.scenarios == ["train", "params", "topology", "mixed"]
    for p in res.policies:
        for s in res.scenarios:
            for m in METRICS:
                assert math.isfinite(res.summary[p][s][m][0]), (p, s, m)
    table = metrics_table(res, "train")
    assert table.count("\n") == 1 + len(res.policies) and "—" not in table
    for f in ("results.md", "results.json", "tracking_error.png", "metrics.png"):
        assert (tmp_path / "eval" / f).stat().st_size > 0
    # every policy saw the same initial states on the same seeds
    y0 = {p: np.array([tr.y[0] for tr in res.trajectories[p]["params"]]) for p in res.policies}
    for p in res.policies:
        np.testing.assert_array_equal(y0[p], y0["zero input"])
    # every policy describes itself in the results; learned ones with their input scale
    desc = {d["name"]: d for d in json.loads((tmp_path / "eval" / "results.json").read_text())["settings"]["policies"]}
    assert desc["ppo"]["class"] == "SB3Policy" and desc["ppo"]["algo"] == "ppo" and desc["ppo"]["u_max"] == 10.0
    assert desc["recurrent_ppo"]["env_options"]["observation"] == "output"
    assert (desc["PD consensus"]["kp"], desc["PD consensus"]["kd"]) == (100.0, 15.0)
    assert desc["K-filter (practical)"]["tuning"] == "practical"
    assert desc["zero input"] == {"name": "zero input", "class": "ZeroInput", "raw": True, "action_repeat": 1}


def test_evaluate_refuses_corrupt_run_folders(trained, tmp_path, capsys):
    """A corrupt config, model or VecNormalize file: one line naming the file, exit 2, nothing written."""
    import shutil

    for f, content in (
        ("model.zip", b"not a zip"),
        ("vecnormalize.pkl", b"not a pickle"),
        ("config.toml", b"algo = ["),
    ):
        d = tmp_path / f.replace(".", "_")
        shutil.copytree(trained["ppo"], d)
        (d / f).write_bytes(content)
        out = tmp_path / f"eval_{d.name}"
        assert cli_main(["evaluate", str(d), "--baselines", "zero", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and " evaluate: error: " in err and f in err, err
        assert not out.exists()


def test_evaluate_cli(trained, tmp_path, capsys):
    out = tmp_path / "ev"
    rc = cli_main(
        [
            "evaluate",
            str(trained["sac"]),
            "--baselines",
            "pd,zero",
            "--out",
            str(out),
            "--set",
            "n_seeds=1",
            "--set",
            "horizon=0.5",
            "--set",
            "settle=0.2",
        ]
    )
    assert rc == 0
    assert "| sac |" in capsys.readouterr().out
    assert (out / "results.md").is_file()


def test_kfilter_on_cyclic_graph_is_reported_not_applicable():
    from mas_quant_baselines.policies import KFilterPolicy
    from mas_quant_baselines.report import results_markdown

    res = evaluate(
        [KFilterPolicy(), PDConsensus()], {"ring": build_scenario({"graph": "ring"})}, [0], horizon=0.5, settle=0.2
    )
    assert "directed cycle" in res.settings["not_applicable"]["K-filter (practical)"]["ring"]
    assert math.isfinite(res.summary["PD consensus"]["ring"]["rms_error"][0])
    md = results_markdown(res)
    assert "| K-filter (practical) | n/a |" in md and "n/a: `K-filter (practical)` on `ring`" in md


def test_evaluate_rejects_mismatched_settings():
    sc = build_scenario({})
    with pytest.raises(ValueError, match="unique"):
        evaluate([ZeroInput(), ZeroInput()], {"a": sc}, [0], horizon=1.0, settle=0.5)
    with pytest.raises(ValueError, match="same control period"):
        evaluate([ZeroInput()], {"a": sc, "b": build_scenario({"dt": 0.02})}, [0], 1.0, 0.5)


# ---------------------------------------------------------------------------- slow
@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ppo_v1_beats_pd_on_every_training_seed(tmp_path, seed):
    """What the documented results claim (docs/baselines.md): PPO on consensus_tracking_v1 (the built-in
    ``ppo_v1`` config, its full budget) beats PD consensus (saturated at u_max, the results'
    reference row) on both the RMS tracking error and
    the v0-weight reward, on each of the 3 training seeds, under the results protocol (scenario
    ``train``, evaluation seeds 1000-1004, 20 s, RMS over t >= 5 s).

    Run with ``pytest -m slow tests/test_baselines.py -k ppo_v1`` (one training per seed; the
    wall time per seed is in the README's budgets table).
    """
    d = tmp_path / "ppo"
    rc = cli_main(["train", "--config", "ppo_v1", "--run-dir", str(d), "progress_bar=false", f"seed={seed}"])
    assert rc == 0
    cfg = load_config(ResultsConfig, "results")
    ev = EvalConfig.from_dict(cfg.eval)
    sc = {"train": build_scenario(load_config(TrainConfig, "ppo_v1").scenario)}
    pd_gains = dict(ev.pd)  # the results' PD reference: saturated at u_max as the learned policies are
    assert pd_gains.get("u_max") == load_config(TrainConfig, "ppo_v1").env["u_max"]
    res = evaluate([SB3Policy(d), PDConsensus(**pd_gains)], sc, ev.seeds, horizon=ev.horizon, settle=ev.settle)
    ppo, pd = res.summary["ppo_v1"]["train"], res.summary["PD consensus"]["train"]
    assert ppo["diverged"][0] == 0.0
    assert ppo["rms_error"][0] < pd["rms_error"][0], (ppo["rms_error"], pd["rms_error"])
    assert ppo["mean_reward"][0] > pd["mean_reward"][0], (ppo["mean_reward"], pd["mean_reward"])


def test_results_command_tiny(tmp_path):
    """The README results route end to end with tiny budgets (same code path as the docs run,
    two trainings at a time in worker processes, learning curves on)."""
    cfg = load_config(ResultsConfig, "results")
    readme = tmp_path / "README.md"
    readme.write_text("# title\n\n<!-- results: begin -->\nold\n<!-- results: end -->\n\nafter\n")
    over = [
        f"out_dir={tmp_path / 'res'}",
        f"docs_dir={tmp_path / 'docs'}",
        f"readme={readme}",
        "eval.n_seeds=2",
        "eval.horizon=0.6",
        "eval.settle=0.3",
        "jobs=2",
    ]
    for row, runs in cfg.train_configs().items():
        over += [f"train.{row}.{kv}" for kv in TINY[runs[0].algo] + TINY_ENV + ["seeds=[0, 1]", "curve_points=2"]]
    assert cli_main(["results", "--config", "results", *over]) == 0
    text = (tmp_path / "docs" / "results.md").read_text()
    for row in [
        *cfg.train_configs(),
        "K-filter (practical)",
        "K-filter (practical_v1) @5",
        "PD consensus",
        "PD consensus @5",
        "zero input",
    ]:
        assert f"| {row} |" in text, row
    assert "| 0.05 s | 2 |" in text and "| 0.01 s | 1 |" in text  # decision periods, runs per row
    assert "unsaturated except PD consensus (clipped to ±10), PD consensus @5 (clipped to ±10)." in text
    for img in ("learning_curves", "reward_vs_rms", "tracking_error"):
        assert f"(img/{img}.png)" in text and (tmp_path / "docs" / "img" / f"{img}.png").is_file()
    block = readme.read_text()
    assert (
        block.startswith("# title\n\n<!-- results: begin -->\n<!-- written by")
        and block.endswith("<!-- results: end -->\n\nafter\n")
        and "old" not in block
    )
    assert "(docs/img/reward_vs_rms.png)" in block and "| PD consensus |" in block and "## Results" not in block
    curve = json.loads(next((tmp_path / "res" / "train").glob("ppo-state/seed1/learning_curve.json")).read_text())
    assert [p["agent_steps"] for p in curve][0] == 0 and len(curve) >= 2


def test_readme_block_is_replaced_only_between_its_markers(tmp_path):
    from mas_quant_baselines.study import readme_block

    p = tmp_path / "R.md"
    p.write_text("a\n<!-- results: begin -->\nx\ny\n<!-- results: end -->\nb `<!-- results: end -->`\n")
    assert readme_block(p, "new\n") == (
        "a\n<!-- results: begin -->\nnew\n<!-- results: end -->\nb `<!-- results: end -->`\n"
    )  # a marker inside a line is text
    p.write_bytes(b"a\r\n<!-- results: begin -->\r\nx\r\n<!-- results: end -->\r\n")
    assert readme_block(p, "n1\nn2") == "a\r\n<!-- results: begin -->\r\nn1\r\nn2\r\n<!-- results: end -->\r\n"
    for bad in (
        "a\n",
        "<!-- results: end -->\n<!-- results: begin -->\n",
        "<!-- results: begin -->\n<!-- results: begin -->\n<!-- results: end -->\n",
    ):
        p.write_text(bad)
        with pytest.raises(ConfigError, match="results.readme"):
            readme_block(p, "new")


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_results_reuses_only_runs_of_the_same_config(tmp_path, algo):
    """A run is reused only under its own config (SAC writes use_sde into the policy_kwargs it is
    given: the run's config.toml must still be the config as asked for)."""
    from mas_quant_baselines.sb3 import train
    from mas_quant_baselines.study import reusable

    kw = {"n_steps": 8, "batch_size": 16, "n_epochs": 1} if algo == "ppo" else {"learning_starts": 16, "batch_size": 16}
    cfg = TrainConfig.from_dict(
        {
            "algo": algo,
            "total_timesteps": 64,
            "n_copies": 2,
            "progress_bar": False,
            "env": {"max_cycles": 20},
            "algo_kwargs": {**kw, "policy_kwargs": {"net_arch": [8]}},
        }
    )
    run = train(cfg, run_dir=tmp_path / "run")
    assert cfg.algo_kwargs["policy_kwargs"] == {"net_arch": [8]}
    assert reusable(run, cfg) and reusable(run, TrainConfig.from_dict({**cfg.to_dict(), "progress_bar": True}))
    assert not reusable(run, TrainConfig.from_dict({**cfg.to_dict(), "seed": 1}))
    (run / "model.zip").unlink()
    assert not reusable(run, cfg)


def test_results_replaces_only_run_folders(tmp_path):
    from mas_quant_baselines.study import fresh_run_dir

    run = tmp_path / "PPO"
    run.mkdir()
    (run / "config.toml").write_text("algo = 'ppo'\n")
    assert not fresh_run_dir(run).exists()
    other = tmp_path / "mine"
    other.mkdir()
    with pytest.raises(FileExistsError, match="not a run folder"):
        fresh_run_dir(other)
