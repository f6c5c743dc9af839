"""Ray RLlib path (the baselines/rllib/ sub-package).

Config, CLI and resource-check tests run everywhere (the package imports without Ray). The
training tests run only where the ``rllib`` extra is installed next to the ``train`` extra
(``pip install ".[train,rllib]"``; the evaluation's batched env is an SB3 VecEnv):
one PPO iteration with 0 EnvRunners and one with 2, each producing a checkpoint that the
``mas-quant-env evaluate`` command loads and scores on fixed seeds.
"""

import argparse
import csv
import importlib.util
import json
import os
import shutil
import tempfile
import time

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

import numpy as np
import pytest
from mas_quant_baselines import checkpoint
from mas_quant_baselines.cli import add_rllib_train_args
from mas_quant_baselines.errors import ConfigError
from mas_quant_baselines.rllib import (
    POLICY_ID,
    RLlibTrainConfig,
    find_checkpoint,
    make_parallel_env,
    shared_policy_mapping,
)
from mas_quant_baselines.rllib.cli import config_from_args
from mas_quant_baselines.rllib.cluster import check_env_runner_cpus
from mas_quant_baselines.runs import RunFolder


def _has_rllib() -> bool:
    """ray[rllib], and stable-baselines3 for the evaluation's batched VecEnv (train extra)."""
    if importlib.util.find_spec("ray") is None or importlib.util.find_spec("stable_baselines3") is None:
        return False
    try:
        return importlib.util.find_spec("ray.rllib") is not None
    except ImportError:
        return False


requires_rllib = pytest.mark.skipif(
    not _has_rllib(), reason="needs the rllib and train extras: pip install '.[train,rllib]'"
)

# small enough for 2 shared cores: 200 env steps (= 800 agent steps) per iteration
SMALL = dict(
    iterations=1,
    train_batch_size=200,
    minibatch_size=200,
    num_epochs=1,
    hiddens=[16, 16],
    env={"max_cycles": 50},
    eval={"first_seed": 7, "n_seeds": 2, "horizon": 0.5, "settle": 0.25},
)


# ---------------------------------------------------------------------------- no Ray needed
def test_cpu_check_counts_driver_and_runners():
    assert check_env_runner_cpus(0, 1.0, 1.0) == 1.0
    assert check_env_runner_cpus(1, 1.0, 2.0) == 2.0
    assert check_env_runner_cpus(7, 1.0, 8.0) == 8.0
    # one CPU per runner: the rule num_env_runners < available CPUs
    with pytest.raises(ConfigError, match=r"num_env_runners=8 .*9 CPUs.* 8 CPUs available.*\[0, 7\]"):
        check_env_runner_cpus(8, 1.0, 8.0)
    with pytest.raises(ConfigError, match=r"num_env_runners=2 .*\[0, 1\].*num_cpus_per_env_runner"):
        check_env_runner_cpus(2, 1.0, 2.0)
    # fractional runners fit next to the driver
    assert check_env_runner_cpus(2, 0.5, 2.0) == 2.0
    with pytest.raises(ConfigError, match=r"\[0, 2\]"):
        check_env_runner_cpus(3, 0.5, 2.0)
    with pytest.raises(ConfigError, match=r"\[0, 0\]"):
        check_env_runner_cpus(1, 1.0, 1.0)


@pytest.mark.parametrize(
    "field,value",
    [
        ("num_env_runners", -1),
        ("num_env_runners", 1.5),
        ("num_cpus_per_env_runner", 0),
        ("train_batch_size", 0),
        ("minibatch_size", True),
        ("iterations", 0),
        ("gamma", 1.5),
        ("lr", float("nan")),
        ("hiddens", []),
        ("hiddens", [16, 0]),
        ("activation", "gelu"),
        ("env", 3),
        ("name", "a/b"),
    ],
)
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ConfigError, match=f"rllib.{field}"):
        RLlibTrainConfig(**{field: value})


def test_config_rejects_unknown_keys_and_scenario_in_env():
    with pytest.raises(ConfigError, match=r"rllib.minibatch_size must be in \[1, train_batch_size = 400\]"):
        RLlibTrainConfig(train_batch_size=400, minibatch_size=512)
    with pytest.raises(ConfigError, match="unknown key.*num_workers"):
        RLlibTrainConfig.from_dict({"num_workers": 2})
    with pytest.raises(ConfigError, match="scenario"):
        RLlibTrainConfig(env={"scenario_spec": {}})
    with pytest.raises(ConfigError, match="eval.n_seeds"):
        RLlibTrainConfig(eval={"n_seeds": 0})


def test_cli_flags_and_overrides():
    p = add_rllib_train_args(argparse.ArgumentParser())
    args = p.parse_args(
        [
            "--num-env-runners",
            "2",
            "--iterations",
            "3",
            "--name",
            "x y",
            "env.max_cycles=20",
            'scenario.graph="ring"',
            "num_cpus_per_env_runner=0.5",
            "--address",
            "auto",
            "--ray-tmp-dir",
            "/tmp/r",
        ]
    )
    cfg = config_from_args(args)
    assert (cfg.num_env_runners, cfg.iterations, cfg.name) == (2, 3, "x y")
    assert cfg.env == {"max_cycles": 20} and cfg.scenario == {"graph": "ring"}
    assert cfg.num_cpus_per_env_runner == 0.5
    assert (args.address, args.ray_tmp_dir) == ("auto", "/tmp/r")
    with pytest.raises(ConfigError, match="rllib.num_env_runners"):
        config_from_args(p.parse_args(["--num-env-runners", "-2"]))


def _cli_parser():
    from mas_quant_baselines.cli import add_commands

    parser = argparse.ArgumentParser(prog="mas-quant-env")
    add_commands(parser.add_subparsers(dest="command", required=True))
    return parser


def test_train_command_backend_switch(monkeypatch, capsys):
    """``mas-quant-env train --backend rllib``: one train command, two backends."""
    import mas_quant_baselines.cli as cli
    import mas_quant_baselines.rllib.cli as rcli

    parser = _cli_parser()
    seen = {}
    monkeypatch.setattr(cli, "RLLIB_NEEDS", ())  # runs without Ray: train itself is replaced
    monkeypatch.setattr(
        rcli, "train", lambda cfg, **kw: seen.update(cfg=cfg, **kw) or (_ for _ in ()).throw(ConfigError("stop here"))
    )
    args = parser.parse_args(
        [
            "train",
            "--backend",
            "rllib",
            "--num-env-runners",
            "2",
            "--address",
            "auto",
            "iterations=3",
            "env.max_cycles=20",
        ]
    )
    assert args.func(args) == 2 and "stop here" in capsys.readouterr().err
    assert (seen["cfg"].num_env_runners, seen["cfg"].iterations, seen["cfg"].env) == (2, 3, {"max_cycles": 20})
    assert seen["address"] == "auto" and seen["run_dir"] is None
    # Ray options are refused with the SB3 backend, before any training starts
    args = parser.parse_args(["train", "--num-env-runners", "2"])
    assert args.func(args) == 2 and "--num-env-runners only apply to --backend rllib" in capsys.readouterr().err
    # --backend sb3 (default) trains the SB3 config named by --config, ppo by default
    import mas_quant_baselines.sb3 as sb3

    monkeypatch.setattr(  # as the train command finds it when it runs
        sb3, "train", lambda cfg, **kw: seen.update(sb3=cfg) or (_ for _ in ()).throw(ConfigError("stop sb3"))
    )
    for argv, algo in ((["train", "seed=1"], "ppo"), (["train", "--config", "sac"], "sac")):
        a = parser.parse_args(argv)
        assert a.func(a) == 2 and "stop sb3" in capsys.readouterr().err
        assert seen["sb3"].algo == algo


def test_rllib_command_refuses_bad_values_before_ray(tmp_path):
    """``python -m mas_quant_baselines.rllib``: a bad value is one line and exit code 2, before
    Ray is imported."""
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "mas_quant_baselines.rllib", "iterations=0", "--out-dir", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip() == (
        "python -m mas_quant_baselines.rllib: error: rllib.iterations must be an integer >= 1, got 0"
    ), r.stderr
    assert list(tmp_path.iterdir()) == []


def test_builtin_config_loads_builds_its_env_and_round_trips(tmp_path):
    from mas_quant_baselines.rllib import load_rllib_config
    from mas_quant_baselines.tomlio import dump_toml

    cfg = load_rllib_config("rllib_ppo")
    env = make_parallel_env(cfg.env_config())
    assert env.observation_space("agent_0").shape == (9,)  # observation = "state"
    budget = cfg.iterations * cfg.train_batch_size * len(env.possible_agents)
    assert abs(budget - 1_000_000) < cfg.train_batch_size * len(env.possible_agents)  # the comment's ~1M
    (tmp_path / "c.toml").write_text(dump_toml(cfg.to_dict()))
    assert load_rllib_config(tmp_path / "c.toml") == cfg
    assert load_rllib_config("rllib_ppo", ["num_env_runners=3"]).num_env_runners == 3


def test_progress_row_and_empty_iteration_warning():
    from mas_quant_baselines.rllib.train import empty_iteration_warning, progress_row

    cfg = RLlibTrainConfig(sample_timeout_s=60)
    ok = {
        "training_iteration": 2,
        "num_env_steps_sampled_lifetime": 400,
        "env_runners": {
            "num_env_steps_sampled": 200,
            "episode_return_mean": -8.0,
            "num_agent_steps_sampled_lifetime": {f"agent_{i}": 400 for i in range(4)},
        },
        "learners": {POLICY_ID: {"policy_loss": 0.1, "num_module_steps_trained": 800}},
    }
    row = progress_row(ok, n_agents=4)
    assert (row["env_steps"], row["env_steps_this_iter"], row["agent_steps"]) == (400, 200, 1600)
    assert row["episode_return_per_agent_mean"] == -2.0 and row["module_steps_trained"] == 800
    assert empty_iteration_warning(row, cfg) is None
    # what RLlib returns when the remote runners missed sample_timeout_s: no env-runner results
    empty = progress_row({"training_iteration": 1, "num_env_steps_sampled_lifetime": 0}, n_agents=4)
    assert np.isnan(empty["episode_return_mean"]) and empty["env_steps_this_iter"] == 0
    assert "iteration 1 sampled no env steps" in empty_iteration_warning(empty, cfg)
    assert "sample_timeout_s=60" in empty_iteration_warning(empty, cfg)


def test_env_config_and_shared_mapping():
    cfg = RLlibTrainConfig(env={"max_cycles": 5}, scenario={"graph": "ring", "n_agents": 3})
    env = make_parallel_env(cfg.env_config())
    assert env.possible_agents == ["agent_0", "agent_1", "agent_2"] and env.max_cycles == 5
    assert {shared_policy_mapping(a, None) for a in env.possible_agents} == {POLICY_ID}
    assert cfg.env_config()["scenario_spec"] == {"graph": "ring", "n_agents": 3}
    with pytest.raises(FileNotFoundError, match="rllib_checkpoint.json"):
        find_checkpoint("/nonexistent/run")


# ---------------------------------------------------------------------------- with the rllib extra
@pytest.fixture
def ray_tmp(monkeypatch):
    """A short Ray temp folder (Ray's socket paths must stay under ~107 characters); the tests
    start their own local Ray instance even where RAY_ADDRESS names a cluster."""
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    d = tempfile.mkdtemp(prefix="ray-", dir="/tmp")
    yield d
    shutil.rmtree(d, ignore_errors=True)


def _evaluate_command(run, out):
    """``mas-quant-env evaluate RUN --baselines zero ...`` through the evaluate command itself."""
    parser = _cli_parser()
    args = parser.parse_args(
        [
            "evaluate",
            str(run),
            "--baselines",
            "zero",
            "--out",
            str(out),
            "--set",
            "first_seed=7",
            "--set",
            "n_seeds=2",
            "--set",
            "horizon=0.5",
            "--set",
            "settle=0.25",
        ]
    )
    assert args.func(args) == 0
    return json.loads((out / "results.json").read_text())


def _check_run(run, cfg, runners):
    ckpt = run / "checkpoint"
    assert (ckpt / "rllib_checkpoint.json").is_file()
    assert (ckpt / "learner_group" / "learner" / "rl_module" / POLICY_ID).is_dir()
    for f in (*RunFolder.FILES, "progress.csv", "result.json"):  # the common layout, then RLlib's own files
        assert (run / f).is_file(), f
    assert RunFolder(run).backend == "rllib" and RunFolder(run).complete
    assert (run / "seed.txt").read_text() == f"{cfg.seed}\n"
    assert any((run / "tb").iterdir())
    rows = list(csv.DictReader(open(run / "progress.csv")))
    assert len(rows) == cfg.iterations
    # train_batch_size counts env steps; the shared module saw N = 4 times as many agent steps
    assert float(rows[0]["env_steps"]) == cfg.train_batch_size
    assert all(float(r["env_steps_this_iter"]) == cfg.train_batch_size for r in rows)
    assert float(rows[0]["agent_steps"]) == 4 * cfg.train_batch_size
    assert np.isfinite(float(rows[0]["policy_loss"])) and np.isfinite(float(rows[0]["vf_loss"]))
    info = json.loads((run / "train_info.json").read_text())
    assert info["num_env_runners"] == runners and info["healthy_env_runners"] == runners
    ver = json.loads((run / "versions.json").read_text())
    assert ver["versions"]["ray"] and ver["ray"]["cpus_needed"] <= ver["ray"]["available_cpus"]
    return info


def _check_scored(res, name):
    assert res["policies"] == [name, "zero input"]
    assert res["seeds"] == [7, 8]
    for sc in res["scenarios"]:
        per_seed = res["per_seed"][name][sc]
        assert len(per_seed) == 2
        for m in per_seed:
            assert m["diverged"] == 0.0 and np.isfinite(m["rms_error"]) and np.isfinite(m["mean_reward"])
            assert m["energy"] > 0  # the policy acts (zero input has energy 0)


@requires_rllib
def test_one_iteration_no_env_runners_then_evaluate(tmp_path, ray_tmp):
    import ray
    from mas_quant_baselines.evaluate import rollout
    from mas_quant_baselines.rllib import RLlibPolicy, train

    from mas_quant_env import consensus_tracking_v0
    from mas_quant_env.scenario import Scenario

    # two iterations here, to also check an intermediate checkpoint (checkpoint_every=1)
    cfg = RLlibTrainConfig(
        name="rl0", num_env_runners=0, out_dir=str(tmp_path), **{**SMALL, "iterations": 2, "checkpoint_every": 1}
    )
    ray_results = os.path.expanduser("~/ray_results")
    before = set(os.listdir(ray_results)) if os.path.isdir(ray_results) else set()
    t0 = time.perf_counter()
    run = train(cfg, ray_tmp_dir=ray_tmp, num_cpus=2)
    wall = time.perf_counter() - t0
    assert not ray.is_initialized()  # the Ray instance it started is shut down
    assert any(n.startswith("session_") for n in os.listdir(ray_tmp))  # Ray's temp folder is ours
    # results only in the run folder: nothing new in ~/ray_results, no leftover Trainable logdir
    assert (set(os.listdir(ray_results)) if os.path.isdir(ray_results) else set()) == before
    assert not (run / "ray_logdir").exists()
    info = _check_run(run, cfg, 0)
    print(
        f"\n0 env runners: train() {wall:.1f} s, setup {info['setup_seconds']} s, "
        f"iterations {info['iteration_seconds']} s"
    )

    res = _evaluate_command(run, tmp_path / "eval")
    _check_scored(res, "rl0")
    # the RLlib row carries its own description (checkpoint, module, input scale)
    desc = res["settings"]["policies"][0]
    assert desc["class"] == "RLlibPolicy" and desc["algo"] == "rllib_ppo" and desc["module_id"] == POLICY_ID
    assert desc["checkpoint"] == str(run / "checkpoint") and desc["u_max"] == 10.0
    assert res["summary"]["rl0"]["train"]["rms_error"] != res["summary"]["zero input"]["train"]["rms_error"]

    # the adapter acts on the batched evaluation env exactly as on the PettingZoo env RLlib
    # trained on (same observation layout, agent order and action scaling)
    policy = RLlibPolicy(run)
    assert policy.env_options == {} and policy.config == cfg
    sc = Scenario()
    traj = rollout(policy, sc, [7], 0.3)[0]
    env = consensus_tracking_v0.parallel_env(scenario=sc)
    obs, _ = env.reset(seed=7)
    ys = []
    for _ in range(len(traj.t)):
        ys.append(env.measurements()["y"])
        obs, *_ = env.step(policy.act_dict(obs))
    np.testing.assert_allclose(np.array(ys), traj.y, rtol=0, atol=1e-12)
    # SB3-style predict: (B, 1) clipped actions, deterministic = the mean
    o = np.stack(list(obs.values()))
    a, state = policy.predict(o)
    assert a.shape == (4, 1) and a.dtype == np.float32 and state is None
    assert np.all(np.abs(a) <= 1)
    np.testing.assert_array_equal(a, policy.predict(o)[0])
    with pytest.raises(ValueError, match="observation must have shape"):
        policy.predict(np.zeros((4, 9), np.float32))
    # a path relative to the working directory loads the same module (Ray alone would read it
    # as a URI without a scheme)
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(run.parent)
        np.testing.assert_array_equal(RLlibPolicy(type(run)(run.name)).predict(o)[0], a)
    # the intermediate checkpoint finds its run's config and holds the weights before the
    # last update: its actions differ from the final ones
    early = RLlibPolicy(run / "checkpoints" / "iter_1")
    assert early.run_dir == run and early.name == "rl0"
    assert not np.array_equal(early.predict(o)[0], a)
    assert not (run / "checkpoints" / "iter_2").exists()  # the last one is checkpoint/


@requires_rllib
def test_one_iteration_two_env_runners_then_evaluate(tmp_path, ray_tmp):
    from mas_quant_baselines.rllib import train

    # 2 runners x 0.5 CPU + 1 CPU for the driver = 2 CPUs: fits on 2 cores
    cfg = RLlibTrainConfig(name="rl2", num_env_runners=2, num_cpus_per_env_runner=0.5, out_dir=str(tmp_path), **SMALL)
    t0 = time.perf_counter()
    run = train(cfg, ray_tmp_dir=ray_tmp, num_cpus=2)
    wall = time.perf_counter() - t0
    info = _check_run(run, cfg, 2)
    print(
        f"\n2 env runners: train() {wall:.1f} s, setup {info['setup_seconds']} s, "
        f"iteration {info['iteration_seconds'][0]} s"
    )
    _check_scored(_evaluate_command(run, tmp_path / "eval"), "rl2")


@requires_rllib
def test_too_many_env_runners_fail_fast_instead_of_hanging(tmp_path, ray_tmp):
    import ray
    from mas_quant_baselines.rllib import train

    cfg = RLlibTrainConfig(name="too_many", num_env_runners=2, out_dir=str(tmp_path), **SMALL)
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"num_env_runners=2 .* 2 CPUs available.*\[0, 1\]"):
        train(cfg, ray_tmp_dir=ray_tmp, num_cpus=2)
    assert time.perf_counter() - t0 < 60
    assert not ray.is_initialized()
    assert not (tmp_path / "too_many").exists()  # refused before the run folder is made


@requires_rllib
def test_interrupted_run_resumes_from_its_last_checkpoint(tmp_path, ray_tmp, monkeypatch, capsys):
    """Stopped right after the checkpoint of iteration 1 (as a kill there would), the run
    continues from it: iterations 2 and 3 are trained, progress.csv keeps row 1."""
    import importlib

    rllib_train = importlib.import_module("mas_quant_baselines.rllib.train")  # the module, not the function
    cfg = RLlibTrainConfig(
        name="rl", num_env_runners=0, out_dir=str(tmp_path), **{**SMALL, "iterations": 3, "checkpoint_every": 1}
    )
    real = rllib_train._save

    def save_then_die(algo, path):
        real(algo, path)
        if path.name == "iter_1":
            raise SystemExit("killed")

    monkeypatch.setattr(rllib_train, "_save", save_then_die)
    with pytest.raises(SystemExit):
        rllib_train.train(cfg, ray_tmp_dir=ray_tmp, num_cpus=2, run_dir=tmp_path / "run")
    monkeypatch.setattr(rllib_train, "_save", real)
    run = tmp_path / "run"
    assert (
        not (run / "train_info.json").exists()
        and checkpoint.latest(run, rllib_train.CHECKPOINT_PREFIX).name == "iter_1"
    )
    (run / "backend.txt").unlink()  # as a folder written before the record: seed.txt still says RLlib
    args = _cli_parser().parse_args(["train", "--resume", str(run), "--ray-tmp-dir", ray_tmp, "--num-cpus", "2"])
    assert args.func(args) == 0
    assert f"resuming {run} from iter_1" in capsys.readouterr().out
    info = _check_run(run, cfg, 0)
    assert info["resumed_from_iteration"] == 1
    rows = list(csv.DictReader(open(run / "progress.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    assert float(rows[-1]["env_steps"]) == 3 * cfg.train_batch_size  # RLlib's counters came back
    _check_scored(_evaluate_command(run, tmp_path / "eval"), "rl")


def test_an_unfinished_rllib_run_is_not_evaluated(tmp_path):
    """A run folder with its final checkpoint but no train_info.json (killed while finishing):
    evaluate says how to finish it instead of scoring it."""
    from mas_quant_baselines.config import EvalConfig
    from mas_quant_baselines.errors import ConfigError
    from mas_quant_baselines.evaluate import build_policy

    run = tmp_path / "run"
    (run / "checkpoint").mkdir(parents=True)
    (run / "checkpoint" / "rllib_checkpoint.json").write_text("{}")
    (run / "config.toml").write_text('name = "x"\n')
    (run / "seed.txt").write_text("0\n")
    with pytest.raises(ConfigError, match="not a finished run .* train --resume"):
        build_policy(str(run), EvalConfig())
