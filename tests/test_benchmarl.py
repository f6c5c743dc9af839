"""The v1 tasks inside BenchMARL: the batched TorchRL env, the task family, tiny MAPPO and IPPO
runs evaluated by this package's evaluation.

BenchMARL pins ``torchrl<0.12``, so these run in their own environment (``.ci/run``:
``.venv-benchmarl``); elsewhere the tests that need it are skipped, and the config checks run.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from mas_quant_baselines.benchmarl.config import BenchmarlConfig
from mas_quant_baselines.errors import ConfigError
from mas_quant_baselines.tomlio import read_toml

from mas_quant_env import consensus_tracking_v1
from mas_quant_env.catalog import TASK_NAMES

#: a run of two tiny batches: 16 copies of 8 decisions (4 agents: 512 agent-steps per batch)
TINY = {"slots": 64, "n_steps": 8, "minibatches": 2, "epochs": 1, "evaluations": 1, "num_cells": [8]}


def _benchmarl():
    pytest.importorskip("benchmarl", reason="BenchMARL runs in its own environment (.venv-benchmarl)")


# ------------------------------------------------------------------------------ the config
def test_config_is_ppo_v1_where_benchmarl_has_the_knob():
    ppo = read_toml("ppo_v1")
    for name in ("benchmarl_mappo_v1", "benchmarl_ippo_v1"):
        cfg = BenchmarlConfig.from_dict(read_toml(name))
        ak = ppo["algo_kwargs"]
        assert (cfg.lr, cfg.gamma, cfg.lmbda, cfg.clip_epsilon) == (
            ak["learning_rate"],
            ak["gamma"],
            ak["gae_lambda"],
            ak["clip_range"],
        )
        assert cfg.epochs == ak["n_epochs"] and cfg.n_steps == ak["n_steps"]
        assert list(cfg.num_cells) == ak["policy_kwargs"]["net_arch"]
        assert cfg.initial_scale == pytest.approx(np.exp(ak["policy_kwargs"]["log_std_init"]), abs=0.005)
        # 512 slots: 65,536 agent-steps per batch in 8 minibatches, as ppo_v1's 128 copies x 4 agents
        assert cfg.frames_per_batch * cfg.n_agents == ak["n_steps"] * ppo["n_copies"] * 4
        assert cfg.frames_per_batch * cfg.n_agents // cfg.minibatches == ak["batch_size"]
        assert cfg.agent_steps >= cfg.total_timesteps == read_toml("leaderboard")["learned"]["total_timesteps"]
        assert cfg.agent_steps - cfg.total_timesteps < cfg.frames_per_batch * cfg.n_agents
    mixed = BenchmarlConfig(task="mixed")
    assert mixed.copies == 512 // 6 and mixed.frames % mixed.frames_per_batch == 0


@pytest.mark.parametrize(
    "key,value,what",
    [
        ("algorithm", "qmix", "benchmarl.algorithm must be one of ['mappo', 'ippo']"),
        ("task", "nope", "benchmarl.task must be one of"),
        ("seed", -1, "benchmarl.seed must be an integer >= 0"),
        ("lr", 0.0, "benchmarl.lr must be a finite number > 0 and <= 1"),
        ("num_cells", [], "benchmarl.num_cells must be a non-empty list"),
        ("num_cells", [8, 0], "benchmarl.num_cells[] must be an integer >= 1"),
        ("epochs", True, "benchmarl.epochs must be an integer >= 1"),
        ("env", {"task": "mixed"}, "benchmarl.env must be a table of env keywords without task"),
        ("overrides", ["seed"], "benchmarl.overrides must be a list of Hydra overrides"),
        ("minibatches", 10**9, "benchmarl.minibatches must be at most the frames per batch"),
        ("epoch", 3, "benchmarl: unknown keys ['epoch']"),
    ],
)
def test_bad_config_is_named(key, value, what):
    with pytest.raises(ConfigError) as e:
        BenchmarlConfig.from_dict({key: value})
    assert what in str(e.value)


def test_task_yamls_are_the_leaderboard_learned_rows_env():
    from pathlib import Path

    import mas_quant_baselines

    env = read_toml("ppo_v1")["env"]
    conf = Path(mas_quant_baselines.__file__).parent / "benchmarl" / "conf" / "task" / "mas_quant"
    assert sorted(p.stem for p in conf.glob("*.yaml")) == sorted(TASK_NAMES)
    yaml = pytest.importorskip("yaml")
    for t in TASK_NAMES:
        assert yaml.safe_load((conf / f"{t}.yaml").read_text()) == {"task": t, **env}


# ------------------------------------------------------------------------------ the env
@pytest.mark.parametrize("task", TASK_NAMES)
def test_torchrl_env_specs_and_copies_are_the_parallel_env(task):
    _benchmarl()
    from mas_quant_baselines.benchmarl.env import ConsensusTorchRLEnv
    from torchrl.envs.utils import check_env_specs

    kw = {"task": task, "max_cycles": 6, "u_max": 10.0, "observation": "state"}
    b = 3
    env = ConsensusTorchRLEnv(b, seed=11, **kw)
    check_env_specs(env)
    env.set_seed(11)
    td = env.reset()
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (9, b, env.n_agents, 1)).astype(np.float32)
    pes = [consensus_tracking_v1.parallel_env(**kw) for _ in range(b)]
    obs = [pe.reset(seed=11 + k)[0] for k, pe in enumerate(pes)]
    import torch

    for step in range(9):  # past the end of the first episode: the copies restart on "_reset"
        for k, pe in enumerate(pes):
            np.testing.assert_array_equal(td["agents", "observation"][k].numpy(), np.stack(list(obs[k].values())))
            np.testing.assert_array_equal(td["state"][k].numpy(), pe.state())
        td["agents", "action"] = torch.from_numpy(acts[step])
        out, td = env.step_and_maybe_reset(td)
        for k, pe in enumerate(pes):
            obs[k], rew, term, trunc, _ = pe.step(dict(zip(pe.agents, acts[step, k])))
            np.testing.assert_array_equal(
                out["next", "agents", "reward"][k, :, 0].numpy(), np.float32(list(rew.values()))
            )
            ended = any(term.values()) or any(trunc.values())
            assert bool(out["next", "done"][k]) == ended and bool(out["next", "truncated"][k]) == any(trunc.values())
            if ended:
                obs[k] = pe.reset()[0]


def test_partial_reset_restarts_only_the_marked_copies():
    _benchmarl()
    import torch
    from mas_quant_baselines.benchmarl.env import ConsensusTorchRLEnv

    env = ConsensusTorchRLEnv(3, seed=0, task="paper", max_cycles=50)
    td = env.reset()
    td["agents", "action"] = torch.full((3, 4, 1), 0.5)
    td = env.step(td)["next"]
    before = td["state"].clone()
    again = env.reset(td.set("_reset", torch.tensor([[False], [True], [False]])))
    assert torch.equal(again["state"][[0, 2]], before[[0, 2]])
    assert float(again["state"][1, -1]) == 0.0 and float(before[1, -1]) > 0  # t restarted at 0
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        ConsensusTorchRLEnv(0)


# ------------------------------------------------------------------------------ the family
def test_every_task_is_registered_and_loads_from_yaml():
    _benchmarl()
    from benchmarl.environments import task_config_registry
    from mas_quant_baselines.benchmarl.task import MasQuantTask

    assert [t.name.lower() for t in MasQuantTask] == list(TASK_NAMES)
    for t in TASK_NAMES:
        task = task_config_registry[f"mas_quant/{t}"].get_from_yaml()
        env = task.get_env_fun(2, True, 0, "cpu")()
        assert task.max_steps(env) == 200 and task.group_map(env) == {
            "agents": [f"agent_{i}" for i in range(env.n_agents)]
        }
        assert task.state_spec(env)["state"].shape == (3 * env.n_agents + 4,)
        assert task.observation_spec(env)["agents", "observation"].shape == (env.n_agents, 11)


# ------------------------------------------------------------------------------ tiny runs
@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    """Tiny MAPPO runs on every task and a tiny IPPO run on ``cyclic``, from the command line."""
    _benchmarl()
    out = tmp_path_factory.mktemp("benchmarl")
    sets = [f"--set={k}={json.dumps(v)}" for k, v in TINY.items()]
    for name, tasks in (("benchmarl_mappo_v1", TASK_NAMES), ("benchmarl_ippo_v1", ["cyclic"])):
        argv = [
            "--config",
            name,
            "--tasks",
            *tasks,
            "--seeds",
            "0",
            "--out-dir",
            str(out / name),
            "--set=total_timesteps=1",
        ]
        argv += ["--ship", str(out / "zoo" / name)]
        cmd = [sys.executable, "-m", "mas_quant_baselines.benchmarl", *argv, *sets]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stderr[-3000:]
    return out


def test_tiny_runs_export_and_evaluate_with_the_protocol(tiny_runs):
    from mas_quant_baselines.evaluate import build_policy, evaluate

    from mas_quant_env.tasks import get_task

    for name, tasks in (("benchmarl_mappo_v1", TASK_NAMES), ("benchmarl_ippo_v1", ["cyclic"])):
        for task in tasks:
            run = tiny_runs / "zoo" / name / task / "seed0"  # shipped: no BenchMARL folder, all else
            assert not (run / "benchmarl").exists() and (tiny_runs / name / task / "seed0" / "benchmarl").is_dir()
            info = json.loads((run / "train_info.json").read_text())
            n = get_task(task).scenario.n_agents
            assert info["agent_steps"] == info["frames"] * n and info["frames"] == (64 // n) * 8
            marl = json.loads((run / "marl_eval.json").read_text())
            assert "mas_quant" in marl
            pol = build_policy(str(run))
            res = evaluate([pol], {task: get_task(task).scenario}, [1000, 1001], horizon=1.0, settle=0.5)
            eps = res.per_seed[pol.name][task]
            assert len(eps) == 2 and all(np.isfinite(e["rms_error"]) for e in eps)
            assert res.settings["decision_period"][pol.name] == pytest.approx(0.05)
            assert pol.algo == name.split("_")[1]


def test_exported_actor_is_the_benchmarl_policy(tmp_path):
    _benchmarl()
    import torch
    from mas_quant_baselines.benchmarl.train import (
        actor_layers,
        build_experiment,
        check_exportable,
        deterministic_actions,
        export,
    )
    from mas_quant_baselines.exported import ExportedPolicy
    from test_exported import exported_run

    for algorithm in ("mappo", "ippo"):
        exp = build_experiment(BenchmarlConfig(algorithm=algorithm, total_timesteps=1, **TINY), tmp_path / algorithm)
        with torch.no_grad():  # away from the initialization, so that the check is not about zeros
            for p in exp.policy.parameters():
                p.add_(0.3 * torch.randn_like(p))
        obs = np.random.default_rng(0).normal(0, 2, (5, 4, 11)).astype(np.float32)
        layers, act, squash = actor_layers(exp)
        assert squash == "tanh"
        pol = ExportedPolicy(exported_run(tmp_path / f"{algorithm}-run", layers, act, squash))
        np.testing.assert_allclose(
            pol.forward(obs.reshape(-1, 11)).reshape(5, 4, 1), deterministic_actions(exp, obs), rtol=0, atol=1e-6
        )
        export(exp, tmp_path / f"{algorithm}.npz")  # checks itself against BenchMARL's actions
        with np.load(tmp_path / f"{algorithm}.npz") as f:
            np.testing.assert_array_equal(f["weight_0"], layers[0][0])
    # a Gaussian actor without the tanh squash exports as "clip" and still matches
    cfg = BenchmarlConfig(total_timesteps=1, overrides=("algorithm.use_tanh_normal=false",), **TINY)
    exp = build_experiment(cfg, tmp_path / "normal")
    assert actor_layers(exp)[2] == "clip"
    export(exp, tmp_path / "normal.npz")
    # an actor this cannot export is refused before training
    cfg = BenchmarlConfig(total_timesteps=1, overrides=("experiment.share_policy_params=false",), **TINY)
    with pytest.raises(ValueError, match="shared parameters"):
        check_exportable(build_experiment(cfg, tmp_path / "unshared"))


def test_an_interrupted_run_resumes_from_its_checkpoint(tmp_path):
    """A run whose folder lost its completion mark (``train_info.json``) resumes from BenchMARL's
    last checkpoint instead of starting again; a folder of another config is refused."""
    _benchmarl()
    from mas_quant_baselines.benchmarl.train import train

    cfg = BenchmarlConfig(total_timesteps=2048, **TINY)  # 4 batches, a checkpoint after each
    run = train(cfg, tmp_path / "run").path
    assert json.loads((run / "train_info.json").read_text())["resumed_from"] is None
    (run / "train_info.json").unlink()
    ckpts = sorted(run.glob("benchmarl/*/checkpoints/checkpoint_*.pt"), key=lambda p: int(p.stem.split("_")[-1]))
    ckpts[-1].unlink()  # killed before the last checkpoint: the last batch is trained again
    ckpts[-2].write_bytes(ckpts[-2].read_bytes()[:100])  # and while writing this one: truncated, skipped
    info = json.loads((train(cfg, run).path / "train_info.json").read_text())
    assert info["resumed_from"] == ckpts[-3].relative_to(run).as_posix()
    assert info["frames"] == cfg.frames and info["iterations"] == cfg.iterations
    with pytest.raises(ConfigError, match="run_dir .* is not empty"):
        train(BenchmarlConfig(total_timesteps=4096, **TINY), run)


def test_hydra_entry_point_runs_a_task(tmp_path):
    _benchmarl()
    cmd = [
        sys.executable,
        "-m",
        "mas_quant_baselines.benchmarl.run",
        "algorithm=mappo",
        "task=mas_quant/mixed",
        "experiment.max_n_frames=96",
        "experiment.on_policy_collected_frames_per_batch=96",
        "experiment.on_policy_n_envs_per_worker=12",
        "experiment.on_policy_minibatch_size=48",
        "experiment.on_policy_n_minibatch_iters=1",
        "experiment.evaluation_interval=96",
        "experiment.evaluation_episodes=2",
        "model.num_cells=[8]",
        "critic_model.num_cells=[8]",
        f"experiment.save_folder={tmp_path}",
        f"hydra.run.dir={tmp_path / 'hydra'}",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    (folder,) = [p for p in tmp_path.iterdir() if p.name.startswith("mappo_mixed")]
    assert (folder / f"{folder.name}.json").is_file()


@pytest.mark.parametrize(
    "args,what",
    [
        (["--jobs", "0"], "--jobs must be an integer >= 1"),
        (["--seeds", "-1"], "--seeds must be integers >= 0"),
        (["--set", "lr=5"], "benchmarl.lr must be a finite number > 0 and <= 1"),
        (["--tasks", "nope"], "invalid choice: 'nope'"),
        (["--config", "no_such_config"], "neither a file nor a built-in"),
    ],
)
def test_cli_answers_a_bad_option_in_one_line(args, what, tmp_path):
    """Checked before anything trains (no BenchMARL needed): one line, exit code 2."""
    cmd = [sys.executable, "-m", "mas_quant_baselines.benchmarl", "--out-dir", str(tmp_path / "o"), *args]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and what in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()
