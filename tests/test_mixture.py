"""Training on a mixture of tasks: the mixture VecEnv is its tasks' VecEnvs side by side."""

import pickle

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from mas_quant_baselines.config import ConfigError, TrainConfig
from mas_quant_baselines.mixture import MixtureVecEnv, mixture_copies

from mas_quant_env.tasks import get_task
from mas_quant_env.vec_env import ConsensusVecEnv

OPTIONS = dict(action_repeat=5, reward="consensus", history=2, history_signal="z1", observation="state", max_cycles=8)


def _config(**kw):
    return TrainConfig.from_dict(
        {
            "algo": "ppo",
            "version": "v1",
            "progress_bar": False,
            "total_timesteps": 64,
            "env": {"max_cycles": 8, "observation": "state"},
            "algo_kwargs": {"n_steps": 4, "batch_size": 16, "n_epochs": 1},
            "mixture": {"tasks": ["paper", "cyclic"], "slots": 16},
            **kw,
        }
    )


def test_copies_split_the_slots_equally_between_the_tasks():
    assert mixture_copies([4, 6, 16, 4, 4, 6], 512) == [21, 14, 5, 21, 21, 14]
    assert mixture_copies([4, 16], 8) == [1, 1]  # at least one copy of every task
    assert mixture_copies([4, 4], 16) == [2, 2]


def test_each_task_s_slots_are_that_task_s_own_env():
    """Slot for slot the mixture steps exactly as the tasks' own VecEnvs, seeded as it seeds
    them (task k from seed + the copies of the tasks before it), across episode ends."""
    tasks, copies, seed = ["paper", "cyclic"], [2, 1], 5
    envs = [ConsensusVecEnv(c, task=t, **OPTIONS) for t, c in zip(tasks, copies)]
    mix = MixtureVecEnv(envs, tasks)
    assert mix.num_envs == 2 * 4 + 6 and mix.observation_space.shape == (11,)
    assert mix.seed(seed)[:8] == [5] * 4 + [6] * 4 and mix.seed(seed)[8:] == [7] * 6
    alone = [ConsensusVecEnv(c, task=t, **OPTIONS) for t, c in zip(tasks, copies)]
    alone[0].seed(seed)
    alone[1].seed(seed + 2)
    obs = mix.reset()
    np.testing.assert_array_equal(obs, np.concatenate([e.reset() for e in alone]))
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-1, 1, (mix.num_envs, 1)).astype(np.float32)
        got = mix.step(a)
        want = [alone[0].step(a[:8]), alone[1].step(a[8:])]
        for k in range(3):
            np.testing.assert_array_equal(got[k], np.concatenate([w[k] for w in want]))
        for mine, theirs in zip(got[3], want[0][3] + want[1][3], strict=True):
            assert mine.keys() == theirs.keys()
            for key in mine:
                np.testing.assert_array_equal(mine[key], theirs[key])
    assert mix.observation_space.contains(obs[0]) and all(mix.observation_space.contains(o) for o in got[0])
    assert mix.get_attr("n_agents") == [4] * 8 + [6] * 6 and mix.get_attr("n_agents", [9]) == [6]
    pickle.loads(pickle.dumps(mix))  # checkpoints pickle the training env


def test_mixture_refuses_tasks_that_observe_differently():
    envs = [ConsensusVecEnv(1, task="paper", **OPTIONS), ConsensusVecEnv(1, task="cyclic", **{**OPTIONS, "history": 0})]
    with pytest.raises(ValueError, match="same observation entries"):
        MixtureVecEnv(envs, ["paper", "cyclic"])


def test_mixture_config_is_checked_by_name():
    for mixture, match in [
        ({"tasks": ["paper"], "slots": 8}, "two or more distinct names"),
        ({"tasks": ["paper", "nope"], "slots": 8}, "two or more distinct names"),
        ({"tasks": ["paper", "paper"], "slots": 8}, "two or more distinct names"),
        ({"tasks": ["paper", "mixed"], "slots": 0}, r"slots must be an integer in \[1, "),
        ({"tasks": ["paper", "mixed"]}, "missing \\['slots'\\]"),
        ({"tasks": ["paper", "mixed"], "slots": 8, "weights": [1, 2]}, "unknown \\['weights'\\]"),
    ]:
        with pytest.raises(ConfigError, match=match):
            _config(mixture=mixture)


def test_a_policy_trained_on_a_mixture_is_evaluated_on_any_task(tmp_path):
    from mas_quant_baselines.rollout import rollout
    from mas_quant_baselines.sb3 import SB3Policy, make_vec_env, train

    cfg = _config()
    venv = make_vec_env(cfg)
    assert isinstance(venv, MixtureVecEnv) and [e.batch_size for e in venv.envs] == [2, 1]
    run = train(cfg, run_dir=tmp_path / "run")
    policy = SB3Policy(run)
    for task in ("paper", "large"):  # large: a task it did not train on, 16 agents
        (tr,) = rollout(policy, get_task(task).scenario, [3], horizon=0.5)
        assert tr.y.shape == (50, get_task(task).scenario.n_agents) and np.isfinite(tr.y).all()
