"""The imitation warm start: DAgger of an analytic controller into a PPO actor, then PPO."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch  # after the skip: the train extra
from mas_quant_baselines.config import ConfigError, TrainConfig, load_config
from mas_quant_baselines.policies import analytic_policy
from mas_quant_baselines.sb3 import (
    build_model,
    make_vec_env,
    train,
    training_env,
    warm_start,
)
from mas_quant_baselines.threads import set_threads

PD = {"expert": "pd", "gains": {"kp": 5.0, "kd": 20.0, "u_max": 10.0}}


def _config(imitation: dict, **kw) -> TrainConfig:
    return TrainConfig.from_dict(
        {
            "version": "v1",
            "total_timesteps": 64,
            "n_copies": 4,
            "progress_bar": False,
            "env": {"max_cycles": 40, "u_max": 10.0, "observation": "state"},
            "algo_kwargs": {"n_steps": 8, "batch_size": 32, "n_epochs": 1, "policy_kwargs": {"log_std_init": -3.0}},
            "imitation": imitation,
            **kw,
        }
    )


def _started(cfg):
    set_threads(cfg.threads)  # as train() does: on 2 shared cores torch's default threads crawl
    venv = make_vec_env(cfg)
    env = training_env(cfg, venv)
    model = build_model(cfg, env)
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    return venv, env, model, before, warm_start(cfg, model, venv, env)


def test_the_expert_round_is_the_experts_own_closed_loop():
    """Round 0 (beta = 1) lets the expert act on every copy: the training env then follows the
    expert's closed loop exactly, so the labels are the inputs that acted, u / u_max."""
    cfg = _config({**PD, "rounds": 1, "steps_per_round": 30, "epochs": 1})
    venv, _, _, _, record = _started(cfg)
    ref = make_vec_env(cfg)  # the same env, seeded as make_vec_env seeds it
    ref.reset()
    pd = analytic_policy("pd", PD["gains"], action_repeat=cfg.options.action_repeat)
    pd.reset(ref.scenario, ref.batch_size)
    for _ in range(30):
        u = pd.act(None, ref.measurements())
        ref.step(np.clip(u / 10.0, -1, 1).reshape(-1, 1).astype(np.float32))
    np.testing.assert_array_equal(venv.measurements()["y"], ref.measurements()["y"])
    np.testing.assert_array_equal(venv.state(), ref.state())
    assert record["imitation"]["rounds"][0]["expert_share"] == 1.0
    assert record["imitation"]["agent_steps"] == 30 * venv.num_envs


def test_dagger_fits_the_actor_alone_and_the_clone_approaches_the_expert():
    cfg = _config({**PD, "rounds": 4, "steps_per_round": 40, "epochs": 30, "batch_size": 64, "beta_decay": 0.5})
    _, env, model, before, record = _started(cfg)
    after = model.policy.state_dict()
    actor = {k for k in before if k.startswith(("mlp_extractor.policy_net", "action_net"))}
    assert actor and all(not torch.equal(before[k], after[k]) for k in actor)
    assert all(torch.equal(before[k], after[k]) for k in before if k not in actor)  # critic and log_std
    rounds = record["imitation"]["rounds"]
    assert [r["beta"] for r in rounds] == [1.0, 0.5, 0.25, 0.125]
    assert [r["labels"] for r in rounds] == [40 * 16 * (k + 1) for k in range(4)]
    assert 0.0 < rounds[2]["expert_share"] < 0.5
    # the clone, on the states it visits itself, is far closer to the expert than the random actor
    assert rounds[-1]["gap_before"] < 0.2 * rounds[0]["gap_before"]
    assert "critic_warmup" not in record


def test_the_critic_warm_up_fits_the_value_network_on_the_clones_rollouts_and_the_run_records_both(tmp_path):
    cfg = _config({**PD, "rounds": 2, "steps_per_round": 20, "epochs": 2, "critic_warmup": 64})
    cfg.algo_kwargs["n_epochs"] = 3  # the warm-up's epochs: the loss falls within its one rollout
    _, _, model, before, record = _started(cfg)
    after = model.policy.state_dict()
    warm = record["critic_warmup"]
    assert warm["agent_steps"] == 128 and warm["value_loss_last_epoch"] < warm["value_loss_first_epoch"]
    assert all(not torch.equal(before[k], after[k]) for k in after if k.startswith("value_net"))
    assert torch.equal(before["log_std"], after["log_std"])  # PPO starts from the configured spread
    run = train(cfg, run_dir=tmp_path / "run")
    info = json.loads((run / "train_info.json").read_text())
    assert info["imitation"]["expert"]["kp"] == 5.0 and len(info["imitation"]["rounds"]) == 2
    assert info["critic_warmup"]["agent_steps"] == 128 and info["agent_steps"] == 128  # one rollout
    assert info["wall_seconds"] >= info["imitation"]["seconds"] + info["critic_warmup"]["seconds"]


@pytest.mark.parametrize(
    "imitation,kw,match",
    [
        ({"expert": "zero"}, {}, "imitation.expert must be 'pd'"),
        ({"expert": "mpc"}, {}, "analytic policy must be one of"),
        ({**PD, "rounds": 0}, {}, r"imitation.rounds must be an integer in \[1, 1000\]"),
        ({**PD, "beta_decay": 1.5}, {}, "imitation.beta_decay must be a finite number >= 0 and <= 1"),
        ({**PD, "learning_rate": 0}, {}, "imitation.learning_rate must be a finite number > 0"),
        ({**PD, "critic_warmup": -1}, {}, "imitation.critic_warmup must be an integer >= 0"),
        ({**PD, "steps_per_round": 0}, {}, "imitation.steps_per_round must be an integer >= 1"),
        ({**PD, "epochs": 0}, {}, "imitation.epochs must be an integer >= 1"),
        ({**PD, "batch_size": 0}, {}, "imitation.batch_size must be an integer >= 1"),
        ({**PD, "gains": 5}, {}, "imitation.gains must be a table"),
        ({**PD, "epoch": 3}, {}, r"unknown key\(s\) \['epoch'\]"),
        (PD, {"algo": "sac"}, "imitation needs algo 'ppo'"),
        (PD, {"residual": {"base": "pd"}}, "cannot be combined with train.residual"),
        (
            PD,
            {"mixture": {"tasks": ["paper", "mixed"], "slots": 16}},
            "cannot be combined with train.residual or train.mixture",
        ),
    ],
)
def test_imitation_options_are_checked_by_name(imitation, kw, match):
    with pytest.raises(ConfigError, match=match):
        _config(imitation, **({"algo_kwargs": {}} if "algo" in kw else {}), **kw)


def test_imitation_needs_a_bounded_action():
    with pytest.raises(ConfigError, match="imitation needs train.env.u_max"):
        TrainConfig.from_dict({"env": {"u_max": None}, "imitation": PD})


def test_the_builtin_imitation_config_loads():
    cfg = load_config(TrainConfig, "imitation_pd_best_v1")
    assert cfg.imitation["expert"] == "pd" and cfg.options.action_repeat == 1
