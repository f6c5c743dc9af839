"""``mas-quant-env search``: the config and its refusals (every bad value by name, tuning seeds
that overlap the leaderboard's), the seeded sampler, continuing a stopped search (a finished
trial is kept, an interrupted one runs again with its setting), and a tiny search through the
command line, whose ``best_config.toml`` is a training config with the best trial's setting.

The sampler and resumption tests score trials with a stand-in for training (a function of the
parameters); one test trains for real, at a tiny size (2,048 agent-steps per run).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mas_quant_baselines import search
from mas_quant_baselines.config import TrainConfig, load_config
from mas_quant_baselines.errors import ConfigError
from mas_quant_baselines.search import SearchConfig

from mas_quant_env.cli import main as cli_main

ROOT = Path(__file__).resolve().parent.parent
HAS_OPTUNA = importlib.util.find_spec("optuna") is not None

#: ppo_v1 at a tiny size (8 slots, rollouts of 1,024 agent-steps), one 1 s tuning episode
TINY = [
    "agent_steps=2048",
    "train_seeds=[100]",
    "eval.n_seeds=1",
    "eval.horizon=1.0",
    "eval.settle=0.5",
    "overrides.n_copies=2",
    "overrides.algo_kwargs.n_steps=128",
    "overrides.algo_kwargs.batch_size=256",
    "overrides.algo_kwargs.n_epochs=1",
    "space.n_steps={choices=[128, 256]}",
    "space.batch_size={choices=[256, 512]}",
    "space.n_epochs={choices=[1, 2]}",
]


def _config(tmp_path, *overrides) -> SearchConfig:
    return load_config(SearchConfig, "ppo_search_v1", [*TINY, f"out_dir={json.dumps(str(tmp_path / 's'))}", *overrides])


def _run_cli(argv):
    """(exit code, stdout, stderr) of ``mas-quant-env *argv``."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli_main(argv)
        except SystemExit as e:
            rc = e.code
    return rc, out.getvalue(), err.getvalue()


# ---------------------------------------------------------------------------- the config
def test_the_builtin_search_config():
    """ppo_search_v1 searches ppo_v1 on paper, its seeds apart from the leaderboard's, trial 0 being
    ppo_v1's own setting (inside the space), the same budget for every n_steps (whole rollouts)."""
    cfg = load_config(SearchConfig, "ppo_search_v1")
    assert (cfg.base, cfg.task, cfg.enqueue_base) == ("ppo_v1", "paper", True)
    lb_train, lb_eval = search.leaderboard_seeds()
    assert lb_train == [0, 1, 2, 3, 4] and lb_eval == list(range(1000, 1020))
    assert not set(cfg.train_seeds) & set(lb_train) and not set(cfg.eval_seeds) & set(lb_eval)
    base = load_config(TrainConfig, "ppo_v1")
    params = search.base_params(base.algo_kwargs, cfg.space)
    assert search.setting_of(params) == {
        **{k: base.algo_kwargs[k] for k in ("learning_rate", "n_steps", "batch_size", "n_epochs", "clip_range")},
        **{k: base.algo_kwargs[k] for k in ("gamma", "gae_lambda", "ent_coef")},
        "policy_kwargs": base.algo_kwargs["policy_kwargs"],
    }
    slots = base.n_copies * 4
    assert all(cfg.agent_steps % (n * slots) == 0 for n in cfg.space["n_steps"]["choices"])


def test_the_tuned_config_is_ppo_v1_with_other_algo_kwargs():
    tuned, v1 = load_config(TrainConfig, "ppo_tuned_v1"), load_config(TrainConfig, "ppo_v1")
    assert (tuned.name, tuned.total_timesteps) == ("ppo_tuned_v1", 5_000_000)
    assert tuned.algo_kwargs != v1.algo_kwargs
    same = {k: v for k, v in tuned.to_dict().items() if k not in ("name", "total_timesteps", "algo_kwargs")}
    assert same == {k: v for k, v in v1.to_dict().items() if k in same}


@pytest.mark.parametrize(
    "override, words",
    [
        ("n_trials=0", ["search.n_trials", "in [1, 10000]"]),
        ("agent_steps=0", ["search.agent_steps", ">= 1"]),
        ("agent_steps=1.5", ["search.agent_steps", "integer"]),
        ("task=nope", ["search.task", "paper"]),
        ("base=nope", ["config 'nope'"]),
        ("base=sac_v1", ["search.base must be a PPO config", "sac"]),
        ("diverged_rms=0", ["search.diverged_rms", "> 0"]),
        ("sampler_seed=-1", ["search.sampler_seed", ">= 0"]),
        ("n_startup_trials=-1", ["search.n_startup_trials", ">= 0"]),
        ("enqueue_base=1", ["search.enqueue_base", "true or false"]),
        ("train_seeds=[]", ["search.train_seeds", "nonempty list"]),
        ("train_seeds=[100, 100]", ["search.train_seeds", "distinct"]),
        ("train_seeds=[-5]", ["search.train_seeds[]", ">= 0"]),
        ("eval.n_seeds=0", ["search.eval.n_seeds", "in [1, 10000]"]),
        ("eval.horizon=0", ["search.eval.horizon", "> 0"]),
        ("eval.settle=30", ["search.eval.settle", "< search.eval.horizon"]),
        ("eval.seeds=[1]", ["search.eval", "unknown key", "seeds"]),
        ("lr=1", ["search: unknown key", "lr"]),
        ("out_dir=''", ["search.out_dir", "folder path"]),
        ("overrides.seed=3", ["search.overrides", "seed", "set by the search"]),
        ("overrides.n_copies=0", ["search.base", "train.n_copies", "in [1, 1000000]"]),
        ("space={}", ["search.space", "at least one parameter"]),
        ("space.lr={low=1e-4, high=1e-3}", ["search.space: unknown parameter 'lr'"]),
        (
            "space.learning_rate={low=1e-3, high=1e-4}",
            ["search.space.learning_rate.high", "> search.space.learning_rate.low"],
        ),
        ("space.learning_rate={low=0, high=1e-3, log=true}", ["search.space.learning_rate.low", "> 0 on a log scale"]),
        ("space.learning_rate={low=1e-4, high=1e-3, step=1}", ["search.space.learning_rate", "unknown key", "step"]),
        ("space.learning_rate={low=1e-4, high=1e-3, choices=[1e-4]}", ["search.space.learning_rate", "not both"]),
        ("space.n_epochs={choices=[]}", ["search.space.n_epochs.choices", "nonempty list"]),
        ("space.n_epochs={choices=[0, 5]}", ["search.space.n_epochs.choices[]", ">= 1"]),
        ("space.n_epochs={low=1.5, high=5}", ["search.space.n_epochs.low", "integer"]),
        ("space.net_arch={choices=['64-64']}", ["search.space.net_arch.choices[]", "'x'"]),
        ("space.net_arch={low=1, high=2}", ["search.space.net_arch needs choices"]),
        ("space.gamma={low=0.9, high=0.99}", ["search.space", "gamma or one_minus_gamma"]),
        ("space.clip_range={low=-1.0, high=0.3}", ["search.space.clip_range", "-1.0", "train.algo_kwargs.clip_range"]),
        ("space.one_minus_gamma={low=1e-3, high=1.5}", ["search.space.one_minus_gamma", "train.algo_kwargs.gamma"]),
        ("space.batch_size={choices=[256, 4096]}", ["search.space.batch_size", "largest batch (4,096)", "1,024"]),
        (
            "space.learning_rate={low=1e-3, high=1e-2}",
            ["search.space.learning_rate", "base config's value 0.0003", "enqueue_base"],
        ),
    ],
)
def test_bad_values_are_refused_by_name(tmp_path, override, words):
    with pytest.raises(ConfigError) as e:
        _config(tmp_path, override)
    for w in words:
        assert w in str(e.value), (override, w, str(e.value))


@pytest.mark.parametrize(
    "override, words",
    [
        ("train_seeds=[4, 100]", ["search.train_seeds", "training seeds [0, 1, 2, 3, 4]", "shared: [4]"]),
        ("train_seeds=[0]", ["search.train_seeds", "disjoint"]),
        ("eval.first_seed=1000", ["search.eval seeds [1000, 1009]", "evaluation seeds [1000, 1019]"]),
        ("eval.first_seed=995", ["search.eval seeds", "shared: 1000 ... 1004"]),  # with eval.n_seeds=10 below
        ("eval.first_seed=1019", ["search.eval", "shared: 1019"]),
        # copy b of a run with seed s trains on the episodes of seed s + b (2 copies here)
        ("train_seeds=[999]", ["search.train_seeds", "seed 999", "999-1000", "leaderboard's evaluation seeds 1000"]),
        ("train_seeds=[2999]", ["search.train_seeds", "2999-3000", "search.eval seeds 3000", "miss 3000-3009"]),
    ],
)
def test_tuning_seeds_that_overlap_the_leaderboards_are_refused(tmp_path, override, words):
    """Tuning on the episodes the leaderboard ranks on would defeat the point of a search."""
    with pytest.raises(ConfigError) as e:
        _config(tmp_path, "eval.n_seeds=10", override)
    for w in words:
        assert w in str(e.value), (override, w, str(e.value))
    _config(tmp_path, "train_seeds=[5, 998]", "eval.first_seed=1020")  # next to them: fine


def test_bad_options_exit_2_with_one_line_and_write_nothing(tmp_path):
    out_dir = f"out_dir={json.dumps(str(tmp_path / 's'))}"
    for argv, word in (
        (["search", "n_trials=0", out_dir], "search.n_trials"),
        (["search", "--config", "nope", out_dir], "config 'nope'"),
        (["search", "train_seeds=[1]", out_dir], "search.train_seeds"),
        (["search", "novalue", out_dir], "key=value"),
        (["search", "--nope", out_dir], "unrecognized arguments"),
        (["search", f"out_dir={json.dumps(str(Path(__file__)))}"], "is a file"),
    ):
        rc, out, err = _run_cli(argv)
        lines = err.strip().splitlines()
        prefix = "mas-quant-env: error: " if argv[1].startswith("--nope") else "mas-quant-env search: error: "
        assert rc == 2 and len(lines) == 1 and lines[0].startswith(prefix), (argv, err)
        assert word in lines[0] and "Traceback" not in err, (argv, err)
    assert list(tmp_path.iterdir()) == []


def test_a_missing_optuna_names_the_extra(tmp_path, run_python):
    code = (
        "import sys\nsys.modules['optuna'] = None\n"
        "from mas_quant_env.cli import main\n"
        f"sys.exit(main(['search', 'out_dir={tmp_path / 's'}']))"
    )
    r = run_python(code, timeout=240)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "mas-quant-env search needs optuna" in lines[0] and 'pip install "mas_quant_env[search]"' in lines[0]
    assert not (tmp_path / "s").exists()


def test_help_imports_neither_optuna_nor_torch(run_python):
    code = (
        "import sys\nfrom mas_quant_env.cli import main\n"
        "try:\n    main(['search', '--help'])\nexcept SystemExit as e:\n    rc = e.code\n"
        "print(rc, sorted(m for m in ('optuna', 'torch', 'stable_baselines3', 'numba') if m in sys.modules))\n"
    )
    r = run_python(code)
    assert r.stdout.strip().splitlines()[-1] == "0 []", r.stdout[-500:] + r.stderr[-2000:]


def test_episode_values_cap_the_rms_and_count_divergence():
    assert search.episode_rms({"rms_error": 0.2, "diverged": 0.0}, 1.0) == 0.2
    assert search.episode_rms({"rms_error": 3.0, "diverged": 0.0}, 1.0) == 1.0  # capped
    assert search.episode_rms({"rms_error": 0.2, "diverged": 1.0}, 1.0) == 1.0
    assert search.episode_rms({"rms_error": math.nan, "diverged": 1.0}, 1.0) == 1.0


# ---------------------------------------------------------------------------- the study, without training
def _stand_in(fail_at=None, calls=None):
    """A stand-in for :func:`search.run_trial`: the objective is a smooth function of the
    parameters; it raises KeyboardInterrupt (Ctrl-C) on the call numbered ``fail_at``."""

    def run_trial(cfg, params, folder, log=print):
        if calls is not None:
            calls.append((folder.name, dict(params)))
            if fail_at is not None and len(calls) == fail_at + 1:
                raise KeyboardInterrupt
        value = (
            abs(math.log10(params["learning_rate"]) + 3.0) + 0.1 * params["n_epochs"] + abs(params["log_std_init"] + 1)
        )
        return {
            "per_seed": [{"seed": s, "value": value} for s in cfg.train_seeds],
            "objective": value,
            "wall_seconds": 0.0,
        }

    return run_trial


def _params(res) -> list:
    return [t["params"] for t in res["trials"] if t["state"] == "COMPLETE"]


def test_the_sampler_is_seeded_and_a_continued_search_samples_what_one_session_would(tmp_path, monkeypatch):
    """The same config twice proposes the same settings (random draws, then TPE); one seed more,
    others; 3 trials, then continued to 7, are the 7 trials of one session."""
    pytest.importorskip("optuna")
    pytest.importorskip("torch")
    monkeypatch.setattr(search, "run_trial", _stand_in())
    quiet = {"log": lambda *a: None}
    common = ["n_startup_trials=3", "n_trials=7"]
    a = search.run_search(_config(tmp_path / "a", *common), **quiet)
    b = search.run_search(_config(tmp_path / "b", *common), **quiet)
    assert _params(a) == _params(b) and len(_params(a)) == 7
    assert a["trials"][0]["base"] and a["trials"][0]["setting"]["learning_rate"] == 3e-4  # ppo_v1's own
    assert len({json.dumps(p, sort_keys=True) for p in _params(a)}) == 7
    other = search.run_search(_config(tmp_path / "c", *common, "sampler_seed=1"), **quiet)
    assert _params(other)[0] == _params(a)[0] and _params(other)[1:] != _params(a)[1:]
    search.run_search(_config(tmp_path / "d", "n_startup_trials=3", "n_trials=3"), **quiet)
    d = search.run_search(_config(tmp_path / "d", *common), **quiet)
    assert _params(d) == _params(a)
    assert a["best"]["objective"] == min(t["objective"] for t in a["trials"])


def test_an_interrupted_trial_runs_again_with_its_setting(tmp_path, monkeypatch):
    """Ctrl-C in trial 2: the search stops with the command that continues it; continued, trial
    2 is failed, trial 3 runs its setting in its folder, and the result is one session's."""
    pytest.importorskip("optuna")
    pytest.importorskip("torch")
    quiet = {"log": lambda *a: None}
    common = ["n_startup_trials=2", "n_trials=5"]
    monkeypatch.setattr(search, "run_trial", _stand_in())
    whole = search.run_search(_config(tmp_path / "whole", *common), **quiet)
    calls = []
    monkeypatch.setattr(search, "run_trial", _stand_in(fail_at=2, calls=calls))
    cfg = _config(tmp_path / "cut", *common)
    with pytest.raises(search.SearchInterrupted, match="interrupted in trial 2.*continue with: mas-quant-env search"):
        search.run_search(cfg, command="mas-quant-env search ...", **quiet)
    with search.search_lock(Path(cfg.out_dir)):  # released on the way out
        pass
    res = search.run_search(cfg, **quiet)
    assert [t["state"] for t in res["trials"]] == ["COMPLETE", "COMPLETE", "FAIL", "COMPLETE", "COMPLETE", "COMPLETE"]
    assert res["trials"][3]["rerun_of"] == 2 and calls[3] == ("trial002", calls[2][1])
    assert _params(res) == _params(whole)


def test_a_trial_left_running_by_a_kill_runs_again(tmp_path, monkeypatch):
    """A killed search leaves its trial RUNNING in the journal: the next session marks it failed
    and runs its setting again (trial 0, ppo_v1's, stays the base)."""
    optuna = pytest.importorskip("optuna")
    pytest.importorskip("torch")
    cfg = _config(tmp_path, "n_trials=2")
    Path(cfg.out_dir).mkdir(parents=True)
    study = search.open_study(cfg, "cmd")
    killed = study.ask()  # what a session killed during trial 0's training leaves
    params = search.suggest(killed, cfg.space)
    calls = []
    monkeypatch.setattr(search, "run_trial", _stand_in(calls=calls))
    res = search.run_search(cfg, log=lambda *a: None)
    assert study.get_trials()[0].state == optuna.trial.TrialState.FAIL
    assert [(t["state"], t["base"], t["rerun_of"]) for t in res["trials"][:2]] == [
        ("FAIL", True, None),
        ("COMPLETE", True, 0),
    ]
    assert calls[0] == ("trial000", params) and res["trials"][1]["setting"]["learning_rate"] == 3e-4


def test_a_search_with_other_settings_is_not_continued(tmp_path, monkeypatch):
    pytest.importorskip("optuna")
    pytest.importorskip("torch")
    monkeypatch.setattr(search, "run_trial", _stand_in())
    search.run_search(_config(tmp_path, "n_trials=1"), log=lambda *a: None)
    with pytest.raises(ConfigError, match=r"holds a search with other settings \(they differ in: agent_steps, space\)"):
        search.run_search(_config(tmp_path, "n_trials=2", "agent_steps=4096", "space.n_epochs={choices=[1]}"))


@pytest.mark.parametrize("step", ["enqueue_trial", "set_user_attr"])
def test_a_search_killed_while_its_study_is_set_up_continues_with_one_base_trial(tmp_path, monkeypatch, step):
    """Killed at the base trial's enqueueing or at the settings' record: run again, the study is
    set up with exactly one base trial; run again with other settings, it is refused."""
    optuna = pytest.importorskip("optuna")
    cfg = _config(tmp_path)
    Path(cfg.out_dir).mkdir(parents=True)
    real = getattr(optuna.study.Study, step)

    def killed(self, *a, **k):
        if step == "enqueue_trial" or a[0] == "search":
            raise SystemExit("killed")
        return real(self, *a, **k)

    with monkeypatch.context() as m:
        m.setattr(optuna.study.Study, step, killed)
        with pytest.raises(SystemExit):
            search.open_study(cfg, "first")
    with pytest.raises(ConfigError, match=r"holds a search with other settings \(they differ in: agent_steps\)"):
        search.open_study(_config(tmp_path, "agent_steps=4096"), "other")
    study = search.open_study(cfg, "second")
    trials = study.get_trials(deepcopy=False)
    assert len(trials) == 1 and trials[0].user_attrs == {"base": True}
    assert study.user_attrs["search"] == json.loads(json.dumps(cfg.identity()))
    assert len(search.open_study(cfg, "third").get_trials(deepcopy=False)) == 1


def test_one_search_at_a_time_per_folder(tmp_path):
    """The lock is the operating system's: held while a search runs (here in another process),
    gone with its process when that is killed; a pid left in the file holds nothing."""
    out = tmp_path / "s"
    out.mkdir()
    code = (
        "import sys, time\nfrom pathlib import Path\nfrom mas_quant_baselines import search\n"
        "with search.search_lock(Path(sys.argv[1])):\n    print('held', flush=True)\n    time.sleep(120)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ConfigError, match=rf"another search \(pid {holder.pid}\) is running"):
            with search.search_lock(out):
                pass
        assert (out / search.LOCK_FILE).read_text().strip() == str(holder.pid)  # the refused one wrote nothing
    finally:
        holder.kill()
        holder.wait()
    with search.search_lock(out):  # its lock went with the killed process
        assert (out / search.LOCK_FILE).read_text().strip() == str(os.getpid())
        with pytest.raises(ConfigError, match=rf"pid {os.getpid()}\)"):  # not twice, in one process either
            with search.search_lock(out):
                pass
    with search.search_lock(out):  # released when the search ends
        pass


# ---------------------------------------------------------------------------- a tiny search, trained
@pytest.mark.skipif(
    not HAS_OPTUNA or importlib.util.find_spec("stable_baselines3") is None, reason="needs optuna and SB3"
)
def test_a_tiny_search_through_the_command_line(tmp_path):
    """One trial (ppo_v1's setting), then continued to two: one new trial trains, the first is
    kept; ``search.json`` records both and ``best_config.toml`` is a TrainConfig with the best
    trial's setting."""
    pytest.importorskip("optuna")
    out = tmp_path / "s"
    argv = ["search", *TINY, f"out_dir={json.dumps(str(out))}"]
    rc, stdout, err = _run_cli([*argv, "n_trials=1"])
    assert rc == 0, err[-3000:]
    first = json.loads((out / "search.json").read_text())
    model = out / "trials" / "trial000" / "seed100" / "model.zip"
    stamp = model.stat().st_mtime_ns
    rc, stdout, err = _run_cli([*argv, "n_trials=2"])
    assert rc == 0, err[-3000:]
    assert stdout.count("seed 100: RMS") == 1 and "trial 1:" in stdout and "trial 0 (base)" not in stdout
    assert model.stat().st_mtime_ns == stamp and sorted(p.name for p in (out / "trials").iterdir()) == [
        "trial000",
        "trial001",
    ]
    res = json.loads((out / "search.json").read_text())
    assert res["finished"] and [t["state"] for t in res["trials"]] == ["COMPLETE", "COMPLETE"]
    assert res["trials"][0] == first["trials"][0] and res["trials"][0]["base"]
    for t in res["trials"]:
        (seed,) = t["per_seed"]
        assert seed["seed"] == 100 and seed["agent_steps"] >= 2048 and seed["diverged"] == 0
        assert t["objective"] == seed["value"] and 0 < seed["value"] <= 1.0 and t["wall_seconds"] > 0
    best = min(res["trials"], key=lambda t: t["objective"])
    assert res["best"] == best
    tc = load_config(TrainConfig, out / "best_config.toml")
    text = (out / "best_config.toml").read_text()
    assert text.startswith("# The best setting of `mas-quant-env search --config ppo_search_v1 ")
    assert f"objective {best['objective']:.4g}" in text
    assert tc.name == "ppo_v1_searched" and tc.scenario == {"task": "paper"} and tc.n_copies == 2
    assert tc.total_timesteps == load_config(TrainConfig, "ppo_v1").total_timesteps
    setting = search.setting_of(best["params"])
    assert best["setting"] == json.loads(json.dumps(setting))
    for k, v in setting.items():
        if k != "policy_kwargs":
            assert tc.algo_kwargs[k] == v, k
    assert tc.algo_kwargs["policy_kwargs"] == {
        **load_config(TrainConfig, "ppo_v1").algo_kwargs["policy_kwargs"],
        **setting["policy_kwargs"],
    }
    assert (
        "| 0 (base)" in stdout
        and f"next: mas-quant-env train --config {out / 'best_config.toml'} --task paper" in stdout
    )
