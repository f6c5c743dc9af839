"""What ``mas-quant-env train`` and ``evaluate`` tell their user: the budget rounded up to whole
rollouts (a line, and both numbers in ``train_info.json``), a progress bar counting the
agent-steps really trained, simulated time at the decision period, a printed summary without
the reload probe and with the command that evaluates the run, a ``--help`` listing every
version's built-in configs (v1 first, ``ppo_v1`` the default), and ``evaluate``'s progress lines.

Tiny budgets (about a thousand agent-steps) through the CLI entry point users call.
"""

from __future__ import annotations

import contextlib
import io
import json
import re

import pytest

pytest.importorskip("stable_baselines3")

import mas_quant_baselines.cli as bcli
import mas_quant_baselines.sb3 as sb3
from mas_quant_baselines.config import TrainConfig, load_config
from mas_quant_baselines.errors import ConfigError
from mas_quant_baselines.tomlio import builtin_configs, read_toml

from mas_quant_env.cli import main as cli_main

#: ppo_v1 at a tiny size: 2 copies x 4 agents = 8 slots, rollouts of 128 x 8 = 1,024 agent-steps
TINY_PPO_V1 = ["n_copies=2", "algo_kwargs.n_steps=128", "algo_kwargs.batch_size=256", "algo_kwargs.n_epochs=1"]
TINY_SAC_V1 = [
    "n_copies=2",
    "algo_kwargs.learning_starts=64",
    "algo_kwargs.batch_size=32",
    "algo_kwargs.buffer_size=1000",
    "algo_kwargs.policy_kwargs={net_arch=[8]}",
    "progress_bar=false",
]


def _run_cli(argv):
    """(exit code, stdout, stderr) of ``mas-quant-env *argv``."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli_main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def ppo_v1_run(tmp_path_factory):
    """``train --config ppo_v1 total_timesteps=1000`` (one 1,024-step rollout) with the progress
    bar on; the progress callbacks it made are recorded."""
    run = tmp_path_factory.mktemp("train") / "ppo_v1"
    made = []
    real = sb3.progress_callback

    def recording(total, initial=0):
        cb = real(total, initial)
        made.append(cb)
        return cb

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sb3, "progress_callback", recording)
        rc, out, err = _run_cli(
            [
                "train",
                "--config",
                "ppo_v1",
                "--run-dir",
                str(run),
                "total_timesteps=1000",
                *TINY_PPO_V1,
                "progress_bar=true",
            ]
        )
    assert rc == 0, err[-3000:]
    info = json.loads((run / "train_info.json").read_text())
    return {"run": run, "out": out, "err": err, "info": info, "callbacks": made}


# ---------------------------------------------------------------------------- 1. budget rounding
def test_rounded_budget_is_announced_and_recorded(ppo_v1_run):
    out, info = ppo_v1_run["out"], ppo_v1_run["info"]
    line = "[train] total_timesteps=1,000 is rounded up to 1 rollout of 128 steps x 8 slots = 1,024 agent-steps"
    assert out.splitlines()[0] == line, out
    assert out.count("[train] total_timesteps=") == 1
    assert info["requested_agent_steps"] == 1000 and info["agent_steps"] == 1024
    assert info["env_steps"] == 128 and info["slots"] == 8


def test_no_budget_line_when_the_budget_is_whole_rollouts(tmp_path):
    run = tmp_path / "whole"
    rc, out, err = _run_cli(
        [
            "train",
            "--config",
            "ppo_v1",
            "--run-dir",
            str(run),
            "total_timesteps=1024",
            *TINY_PPO_V1,
            "progress_bar=false",
        ]
    )
    assert rc == 0, err[-3000:]
    assert "rounded up" not in out
    info = json.loads((run / "train_info.json").read_text())
    assert info["requested_agent_steps"] == info["agent_steps"] == 1024


def _model(config_name, overrides):
    cfg = load_config(TrainConfig, config_name, overrides)
    return cfg, sb3.build_model(cfg, sb3.make_vec_env(cfg))


def test_trained_budget_of_each_algorithm():
    """On-policy: whole rollouts of n_steps x slots; off-policy: whole collections of
    train_freq steps x slots (one environment step by default), rounded up only when needed."""
    _, ppo = _model("ppo_v1", TINY_PPO_V1)
    assert sb3.trained_budget(ppo, 1000) == (1024, "1 rollout of 128 steps x 8 slots")
    assert sb3.trained_budget(ppo, 2049) == (3072, "3 rollouts of 128 steps x 8 slots")
    assert sb3.budget_message(2048, *sb3.trained_budget(ppo, 2048)) is None
    for algo in ("sac_v1", "td3_v1"):
        _, m = _model(algo, TINY_SAC_V1)
        assert sb3.trained_budget(m, 100) == (104, "13 environment steps x 8 slots")
        assert sb3.budget_message(96, *sb3.trained_budget(m, 96)) is None  # 12 whole steps: no line
        assert sb3.budget_message(100, *sb3.trained_budget(m, 100)) == (
            "[train] total_timesteps=100 is rounded up to 13 environment steps x 8 slots = 104 agent-steps"
        )
    _, m = _model("sac_v1", TINY_SAC_V1 + ["algo_kwargs.train_freq=4"])
    assert sb3.trained_budget(m, 100) == (128, "4 collections of 4 steps (train_freq) x 8 slots")


def test_off_policy_rounding_through_the_cli(tmp_path):
    run = tmp_path / "sac"
    rc, out, err = _run_cli(["train", "--config", "sac_v1", "--run-dir", str(run), "total_timesteps=100", *TINY_SAC_V1])
    assert rc == 0, err[-3000:]
    assert out.splitlines()[0] == (
        "[train] total_timesteps=100 is rounded up to 13 environment steps x 8 slots = 104 agent-steps"
    )
    info = json.loads((run / "train_info.json").read_text())
    assert (info["requested_agent_steps"], info["agent_steps"]) == (100, 104)


# ---------------------------------------------------------------------------- 2. progress bar
def test_progress_bar_counts_the_trained_agent_steps(ppo_v1_run):
    (cb,) = ppo_v1_run["callbacks"]
    info = ppo_v1_run["info"]
    assert cb.total == info["agent_steps"] == 1024  # the rounded budget, not the requested 1,000
    assert cb.pbar.total == cb.pbar.n == 1024
    assert cb.pbar.smoothing == 0  # rate: agent-steps so far / elapsed, as in train_info.json
    bars = [s for s in re.split(r"[\r\n]", ppo_v1_run["err"]) if s.startswith("[train]")]
    assert bars and "1,024/1,024 agent-steps" in bars[-1], bars[-3:]
    rate = float(re.search(r"([\d,.]+) agent-steps/s", bars[-1]).group(1).replace(",", ""))
    assert rate == pytest.approx(info["agent_steps_per_second"], rel=0.25), (bars[-1], info)
    assert "/1,000" not in ppo_v1_run["err"]


# ---------------------------------------------------------------------------- 3. simulated time
def test_simulated_seconds_count_decision_periods_on_v1(ppo_v1_run):
    """v1 decides every 5 plant periods of 0.01 s: 128 decisions per copy are 6.4 s, not 1.28 s."""
    info = ppo_v1_run["info"]
    cfg = load_config(TrainConfig, ppo_v1_run["run"] / "config.toml")
    assert cfg.env_options["action_repeat"] == 5
    assert info["decision_period"] == pytest.approx(0.05)
    assert info["simulated_seconds_per_copy"] == pytest.approx(128 * 0.05)


@pytest.mark.parametrize(
    "name", [n for n in builtin_configs() if "algo" in read_toml(n) and "train" not in read_toml(n)]
)
def test_decision_period_of_every_builtin_training_env(name):
    """dt x the config's action_repeat, residual envs included (their inner env steps every
    plant period) and task mixtures (every task's env decides at that period)."""
    cfg = load_config(TrainConfig, name, ["n_copies=1"])
    venv = sb3.make_vec_env(cfg, n_copies=1)
    for env in getattr(venv, "envs", [venv]):
        assert sb3.venv_decision_period(venv) == pytest.approx(env.scenario.dt * cfg.options.action_repeat)


# ---------------------------------------------------------------------------- 4. and 6. the summary
def test_summary_leaves_out_the_probe_and_names_the_next_command(ppo_v1_run):
    out, run = ppo_v1_run["out"], ppo_v1_run["run"]
    assert "probe" in ppo_v1_run["info"]  # the reload check stays in the file (documented in sb3)
    assert "probe" not in out and "12345" not in out
    assert f"run folder: {run}" in out
    assert out.strip().splitlines()[-1] == f"next: mas-quant-env evaluate {run}"


def test_summary_of_any_backend(tmp_path, capsys):
    """The printing function both backends call: an RLlib-like train_info, a path with a space."""
    run = tmp_path / "my run"
    run.mkdir()
    (run / "train_info.json").write_text(json.dumps({"algo": "rllib_ppo", "agent_steps": 4096}))
    bcli._print_run(run, False, 12.3)
    out = capsys.readouterr().out
    assert f"run folder: {run}  (12.3 s)" in out and '"agent_steps": 4096' in out
    assert out.strip().splitlines()[-1] == f"next: mas-quant-env evaluate '{run}'"


# ---------------------------------------------------------------------------- 5. --help, the default
def test_train_help_lists_every_version_v1_first(capsys):
    with pytest.raises(SystemExit) as e:
        cli_main(["train", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "default: ppo_v1" in out and "ppo_v1 (default)" in out
    train_names = [n for n in builtin_configs() if "algo" in read_toml(n) or "iterations" in read_toml(n)]
    assert {"ppo", "ppo_v1", "sac_v1", "td3", "rllib_ppo", "rllib_ppo_v1"} <= set(train_names)
    epilog = out[out.index("built-in configs") :]
    for name in train_names:
        assert re.search(rf"\b{name}\b", epilog), name
    for name in ("results", "leaderboard", "ablation_v1"):  # not training configs
        assert not re.search(rf"\b{name}\b", epilog), name
    sb3_part = epilog[: epilog.index("RLlib")]
    assert sb3_part.index("v1 (consensus_tracking_v1, recommended)") < sb3_part.index("v0 (")
    assert sb3_part.index("ppo_v1") < sb3_part.index(" ppo,")
    groups = bcli.builtin_train_configs()
    assert groups["sb3"]["v1"][0] == "ppo_v1" and "ppo" in groups["sb3"]["v0"]
    assert groups["rllib"] == {"v1": ["rllib_ppo_v1"], "v0": ["rllib_ppo"]}


def test_train_defaults_to_ppo_v1_and_ppo_still_works(monkeypatch, capsys):
    seen = []

    def stop(cfg, **kw):
        seen.append(cfg)
        raise ConfigError("stop here")

    monkeypatch.setattr(sb3, "train", stop)  # as the train command finds it when it runs
    assert cli_main(["train", "seed=1"]) == 2
    assert cli_main(["train", "--config", "ppo", "total_timesteps=2048"]) == 2
    assert "stop here" in capsys.readouterr().err
    assert (seen[0].name, seen[0].version, seen[0].seed) == ("ppo_v1", "v1", 1)
    assert (seen[1].name, seen[1].version, seen[1].total_timesteps) == ("ppo", "v0", 2048)


# ---------------------------------------------------------------------------- 7. evaluate progress
def test_evaluate_prints_progress_lines(tmp_path, capsys):
    out_dir = tmp_path / "ev"
    common = [
        "--set",
        "n_seeds=1",
        "--set",
        "horizon=0.2",
        "--set",
        "settle=0.1",
        "--set",
        "scenarios={nominal={}, spread={theta_spread=0.2}}",
    ]
    assert cli_main(["evaluate", "--baselines", "pd,zero", "--out", str(out_dir), *common]) == 0
    out = capsys.readouterr().out
    lines = [s for s in out.splitlines() if s.startswith("[evaluate]")]
    assert lines[0] == "[evaluate] 2 policies x 2 scenarios, 1 seed of 0.2 s each"
    assert len(lines) == 5 and out.index(lines[-1]) < out.index("# Evaluation")
    for k, (p, s) in enumerate(
        [("PD consensus", "nominal"), ("PD consensus", "spread"), ("zero input", "nominal"), ("zero input", "spread")],
        1,
    ):
        assert re.fullmatch(rf"\[evaluate\] {k}/4 {p} on {s}: \d+\.\d s  \[\d+\.\d s elapsed\]", lines[k]), lines[k]
    # the same numbers without the progress lines
    from mas_quant_baselines.config import EvalConfig
    from mas_quant_baselines.evaluate import evaluate_config

    cfg = EvalConfig(n_seeds=1, horizon=0.2, settle=0.1, scenarios={"nominal": {}, "spread": {"theta_spread": 0.2}})
    quiet = evaluate_config(cfg, ["pd", "zero"])
    assert capsys.readouterr().out == ""
    assert json.loads((out_dir / "results.json").read_text())["summary"] == json.loads(json.dumps(quiet.summary))
