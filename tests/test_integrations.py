"""The scripts of docs/integrations.md (examples/integrations/) run at tiny size on
consensus_tracking_v1 and do what the page says; each is skipped only where its library is not
installed.

The CleanRL-style PPO needs only torch and runs in the default test run, and so does the SB3
one (the ``train`` extra).
"""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "examples" / "integrations"


def _script(name):
    spec = importlib.util.spec_from_file_location(f"integration_{name}", SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_script_is_on_the_page():
    page = (SCRIPTS.parents[1] / "docs" / "integrations.md").read_text()
    scripts = sorted(p.name for p in SCRIPTS.glob("*.py"))
    assert len(scripts) >= 6
    for name in scripts:
        assert f"examples/integrations/{name}" in page, name


def test_scripts_use_v1_and_state_their_run_time():
    for path in sorted(SCRIPTS.glob("*.py")):
        text = path.read_text()
        assert "consensus_tracking_v1" in text and "consensus_tracking_v0" not in text, path.name
        doc = text.split('"""')[1]
        assert "Run time on 2 shared CPU cores" in doc, path.name


def test_cleanrl_ppo():
    pytest.importorskip("torch")
    out = _script("cleanrl_ppo").main(
        ["--steps", "64", "--num-steps", "32", "--max-cycles", "20", "--epochs", "1", "--minibatches", "2"]
    )
    assert out["updates"] == 2 and out["env_steps"] == 64 and out["obs_dim"] == 9
    assert len(out["episode_returns"]) == 3  # episodes of 20 steps ended within 64 steps
    assert all(math.isfinite(r) and r < 0 for r in out["episode_returns"])


def test_sb3_counts_each_agent_slot_as_an_episode(sb3_log_in_tmp_path):
    pytest.importorskip("stable_baselines3")
    out = _script("sb3_vecenv_episodes").main(["--steps", "128", "--copies", "2", "--max-cycles", "8"])
    assert out["slots"] == 8 and out["episodes"] == 8  # 2 copies x 4 agents
    assert out["team_return"] == pytest.approx(4 * out["ep_rew_mean"], rel=1e-5)
    assert out["timesteps"] >= 128


def test_torchrl_mappo():
    pytest.importorskip("torchrl")
    pytest.importorskip("tensordict")
    out = _script("torchrl_mappo").main(["--steps", "80", "--frames", "40", "--max-cycles", "30"])
    assert out["batches"] == 2 and out["obs_shape"] == (4, 9)  # (N agents, 9 entries)
    assert all(math.isfinite(r) and r < 0 for r in out["mean_reward"])


def test_tianshou_collect():
    pytest.importorskip("tianshou")
    out = _script("tianshou_collect").main(["--steps", "96", "--envs", "2", "--max-cycles", "10"])
    assert out["steps"] >= 96 and out["episodes"] >= 2
    assert set(out["lens"]) == {40}  # AEC: 10 control steps x 4 agents' turns


def test_supersuit_wrappers_and_sb3_fixes(sb3_log_in_tmp_path):
    pytest.importorskip("supersuit")
    pytest.importorskip("stable_baselines3")
    module = _script("supersuit_sb3")
    out = module.main(["--steps", "64", "--copies", "2", "--max-cycles", "6"])
    assert out["wrappers"] == list(module.WRAPPERS)
    assert out["fixed_truncated"] is True and out["timesteps"] >= 64
    assert isinstance(out["unfixed_truncated"], bool)  # what SuperSuit itself reports
    # normalize_obs_v0 with the env's Box bounds: y and z1 (bounds 1e6, 4e6) lose their spread;
    # with explicit bounds (bounded_obs) every entry keeps one
    std = dict(zip(out["names"], out["squashed_std"]))
    assert max(std["y"], std["z1"], std["z1_prev_1"], std["z1_prev_2"]) < 1e-5
    assert min(out["bounded_std"]) > 0.1


def test_agilerl_ippo():
    pytest.importorskip("agilerl")
    pytest.importorskip("peft")  # imported by agilerl, not declared by it
    out = _script("agilerl_ippo").main(["--steps", "64", "--learn-step", "32", "--max-cycles", "8"])
    assert out["steps"] >= 64
    assert np.isfinite(np.asarray(out["fitness"], dtype=float)).all()
