"""A policy network exported to arrays (the BenchMARL runs' actors), evaluated with NumPy."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mas_quant_baselines.errors import ConfigError
from mas_quant_baselines.evaluate import build_policy, evaluate
from mas_quant_baselines.exported import POLICY_FILE, ExportedPolicy, save_mlp
from mas_quant_baselines.policies import ZeroInput
from mas_quant_baselines.runs import RunFolder

from mas_quant_env.tasks import get_task

#: the env table of the BenchMARL task YAMLs (the leaderboard's learned rows' options)
ENV = {"task": "paper", "max_cycles": 200, "u_max": 10.0, "observation": "state"}
#: entries of the "state" observation of v1 (the exported actors' input)
OBS_DIM = 11


def exported_run(path, layers, activation="tanh", squash="tanh", env=ENV, seed=0, name="mappo_v1"):
    """A complete run folder as :mod:`mas_quant_baselines.benchmarl.train` writes it."""
    run = RunFolder.create("benchmarl", {"name": name, "algorithm": "mappo", "seed": seed, "env": env}, seed, path=path)
    save_mlp(run.path / POLICY_FILE, layers, activation, squash)
    run.write_versions({"versions": {"git_commit": None, "git_dirty": None}, "benchmarl": "1.5.2", "torchrl": "0.11.1"})
    run.write_train_info({"frames": 128, "agent_steps": 512, "wall_seconds": 1.0, "cpu": "test"})
    return run.path


def random_layers(rng, sizes=(OBS_DIM, 8, 8, 2), scale=0.5):
    return [(rng.normal(0, scale, (o, i)), rng.normal(0, scale, o)) for i, o in zip(sizes[:-1], sizes[1:])]


@pytest.mark.parametrize("activation,squash", [("tanh", "tanh"), ("relu", "clip")])
def test_forward_is_the_network_by_hand(tmp_path, activation, squash):
    rng = np.random.default_rng(1)
    layers = random_layers(rng)
    pol = ExportedPolicy(exported_run(tmp_path / "run", layers, activation, squash))
    obs = rng.normal(0, 2, (13, OBS_DIM)).astype(np.float32)
    h = obs.astype(np.float64)
    for k, (w, b) in enumerate(layers):
        h = h @ w.T + b
        if k < len(layers) - 1:
            h = np.tanh(h) if activation == "tanh" else np.maximum(h, 0)
    want = np.tanh(h[:, :1]) if squash == "tanh" else np.clip(h[:, :1], -1, 1)
    np.testing.assert_allclose(pol.forward(obs), want, rtol=0, atol=2e-6)
    assert pol.forward(obs).dtype == np.float32
    assert pol.env_options["observation"] == "state" and pol.env_options["u_max"] == 10.0
    assert pol.action_repeat == 5  # v1's decision period


def test_zero_network_reproduces_the_zero_input_row_exactly(tmp_path):
    """An actor whose output is 0 acts as u = 0: the evaluation path of the exported policy
    (its env options, observations, action scaling) gives the zero-input row's episodes."""
    layers = [(np.zeros((8, OBS_DIM)), np.zeros(8)), (np.zeros((2, 8)), np.zeros(2))]
    pol = build_policy(str(exported_run(tmp_path / "run", layers)))
    assert isinstance(pol, ExportedPolicy)
    zero = ZeroInput(name="zero", action_repeat=5)
    res = evaluate([pol, zero], {"paper": get_task("paper").scenario}, [3, 4], horizon=1.0, settle=0.5)
    drop = lambda eps: [{k: v for k, v in e.items() if k != "train_reward"} for e in eps]  # noqa: E731
    got, want = res.per_seed[pol.name]["paper"], res.per_seed["zero"]["paper"]
    assert json.dumps(drop(got)) == json.dumps(drop(want))  # train_reward: each row's own env reward (v1 / v0)
    assert res.settings["decision_period"][pol.name] == pytest.approx(0.05)


def test_random_network_is_evaluated_with_finite_metrics(tmp_path):
    pol = build_policy(str(exported_run(tmp_path / "run", random_layers(np.random.default_rng(2)))))
    res = evaluate([pol], {"mixed": get_task("mixed").scenario}, [0], horizon=1.0, settle=0.5)
    (ep,) = res.per_seed[pol.name]["mixed"]
    assert np.isfinite(ep["rms_error"]) and np.isfinite(ep["mean_reward"])


def test_incomplete_run_and_bad_export_options_are_refused(tmp_path):
    run = exported_run(tmp_path / "run", random_layers(np.random.default_rng(3)))
    (run / "train_info.json").unlink()
    with pytest.raises(ConfigError, match="train_info.json.*run its python -m mas_quant_baselines.benchmarl command"):
        ExportedPolicy(run)
    layers = random_layers(np.random.default_rng(3))
    with pytest.raises(ValueError, match="activation must be one of"):
        save_mlp(tmp_path / "p.npz", layers, "gelu", "tanh")
    with pytest.raises(ValueError, match="squash must be one of"):
        save_mlp(tmp_path / "p.npz", layers, "tanh", "sigmoid")
    assert not (tmp_path / "p.npz").exists()


def test_evaluate_command_takes_an_exported_run(tmp_path):
    """``mas-quant-env evaluate RUN``: the run's own task is the ``train`` column."""
    pytest.importorskip("matplotlib")  # the results' figures
    from mas_quant_env.cli import main as cli_main

    run = exported_run(tmp_path / "run", random_layers(np.random.default_rng(4)), env={**ENV, "task": "cyclic"})
    out = tmp_path / "ev"
    argv = ["evaluate", str(run), "--baselines", "zero", "--set", "n_seeds=1", "--set", "horizon=1.0"]
    assert cli_main([*argv, "--set", "settle=0.5", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text())
    assert res["settings"]["scenario_specs"]["train"] == {"task": "cyclic"}
    assert set(res["per_seed"]) == {"mappo_v1", "zero input"}


def test_a_shipped_exported_run_evaluates_by_name(tmp_path, monkeypatch):
    """``zoo:<config>/<task>/seed<k>`` names an exported run as it names an SB3 one."""
    from mas_quant_baselines import evaluate as ev

    exported_run(tmp_path / "zoo" / "mappo_v1" / "paper" / "seed0", random_layers(np.random.default_rng(5)))
    monkeypatch.setattr(ev, "ZOO", tmp_path / "zoo")
    assert ev.shipped_policies() == ["mappo_v1/paper/seed0"]
    assert isinstance(ev.build_policy("zoo:mappo_v1/paper/seed0"), ExportedPolicy)
