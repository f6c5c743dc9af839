"""The task suite of consensus_tracking_v1: every task in every view, its frozen file,
the cyclic task's refusal of the K-filter design, and the leaderboard command end to end."""

import hashlib
import json
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test

import mas_quant_env
from mas_quant_env import KFilterBackstepping, Scenario, consensus_tracking_v1
from mas_quant_env.cli import main as cli_main
from mas_quant_env.fanout import fan_out
from mas_quant_env.models import FAMILIES
from mas_quant_env.options import TASK_DEFAULTS, split_kwargs
from mas_quant_env.registration import task_gym_ids
from mas_quant_env.scenario_file import load_scenario, task_file_text
from mas_quant_env.tasks import TASK_NAMES, all_tasks, get_task

ROOT = Path(__file__).resolve().parents[1]
TASK_FILES = ROOT / "examples" / "scenarios" / "tasks"


# ---------------------------------------------------------------- every task in every view
@pytest.mark.parametrize("name", TASK_NAMES)
def test_every_view_of_every_task_passes_the_checkers(name):
    sc = get_task(name).scenario
    n = sc.n_agents
    parallel_api_test(consensus_tracking_v1.parallel_env(task=name, max_cycles=30), num_cycles=30)
    api_test(consensus_tracking_v1.env(task=name, max_cycles=10, observation="state"), num_cycles=10)
    env = gymnasium.make(task_gym_ids()[name], max_cycles=20)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.scenario == sc and env.unwrapped.options.action_repeat == 5
    assert env.observation_space.shape == (n * 9,)
    vec = gymnasium.make_vec(task_gym_ids()[name], num_envs=2, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (2, n * 9) and vec.scenario == sc
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SB3 suggests a symmetric, normalized Box: ours is by design
        sb3_check_env(env.unwrapped, warn=False)
    venv = consensus_tracking_v1.vec_env(3, task=name, observation="state")
    obs = venv.reset()
    assert sb3 and obs.shape == (3 * n, 11) and venv.scenario == sc  # state layout: 11 entries
    obs, rew, done, infos = venv.step(np.zeros((3 * n, 1), dtype=np.float32))
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew)) and len(infos) == 3 * n


def test_task_keyword_rules():
    sc, opts = split_kwargs({"task": "large", "horizon": 5.0, **TASK_DEFAULTS["v1"]})
    assert sc == get_task("large").scenario.replace(horizon=5.0) and opts.reward == "consensus"
    assert consensus_tracking_v1.parallel_env(task="paper").scenario == Scenario.paper()
    with pytest.raises(ValueError, match=r"task must be one of \['paper', 'mixed'"):
        consensus_tracking_v1.parallel_env(task="Paper")
    with pytest.raises(TypeError, match="either task .* or scenario"):
        consensus_tracking_v1.parallel_env(task="paper", scenario=Scenario())
    with pytest.raises(ValueError, match="task must be one of"):
        gymnasium.make(mas_quant_env.GYM_IDS["v1"], task=3)


def test_gym_ids_and_spec_of_every_task():
    ids = task_gym_ids()
    assert list(ids) == list(TASK_NAMES)
    for name, gym_id in ids.items():
        spec = gymnasium.spec(gym_id)
        assert spec.kwargs["task"] == name and spec.max_episode_steps is None  # the env ends episodes
        assert gymnasium.make(gym_id).unwrapped.max_cycles == 600
        assert get_task(name).gym_id == gym_id


# ---------------------------------------------------------------- what each task is
def test_task_definitions_match_the_issue():
    t = all_tasks()
    assert t["paper"].scenario == Scenario.paper()
    fams = {a.family for a in t["mixed"].scenario.agents}
    assert fams == {"ship", "manipulator"} and t["mixed"].scenario.graph.is_acyclic()
    large = t["large"].scenario.graph
    assert large.n_agents >= 16 and large.is_acyclic() and large.depth() >= 4
    coarse, paper = t["coarse"].scenario, t["paper"].scenario
    assert coarse.quantizer.rho > paper.quantizer.rho and coarse.quantizer.epsilon < paper.quantizer.epsilon
    assert coarse.disturbance.kind == "random" and coarse.disturbance.n_modes == 1
    u = t["uncertain"].scenario
    assert u.theta_spread == 0.5 and u.y0_spread > 0 and u.disturbance.randomize_phase
    d1, d2 = u.sample(np.random.default_rng(1)), u.sample(np.random.default_rng(2))
    assert not np.allclose(d1.theta, d2.theta) and not np.allclose(d1.x0, d2.x0)
    cyc = t["cyclic"].scenario.graph
    assert not cyc.is_acyclic() and cyc.pinning.tolist().count(1.0) == 1
    reach = np.linalg.matrix_power(np.eye(cyc.n_agents) + (cyc.adjacency > 0), cyc.n_agents)
    assert np.all(reach > 0)  # strongly connected
    for name in TASK_NAMES:
        assert all(a.family in FAMILIES for a in t[name].scenario.agents)
        assert (t[name].kfilter == "applicable") == t[name].scenario.graph.is_acyclic()


# ---------------------------------------------------------------- frozen files, round trip
#: sha256 of each task's Scenario (canonical JSON) as released with v1: a failure here means a
#: task changed, which needs a new env version (not a new hash)
FROZEN = {
    "paper": "5bb8b0747832515d624483f4dd87d55f8307f7bcc3cfd3dcfef3e1541b139a4a",
    "mixed": "5e42c0a1bbca172fe52c1d4967dca99a09507783baa8512faf83f839a65388f2",
    "large": "58d31b1ceddcee30357adc90da8cb5455161af28760935525040ebf2e2f7f51f",
    "coarse": "17e74341a57e4353bdee46ba7886f58aedcc9d3a7ed346bdc87a26823a43bb1b",
    "uncertain": "be113fbeb3b3311b8413610827792e8c78125247735a3746be0e3487a3e1d68c",
    "cyclic": "bcebd55644ff9f3a15ae93bd0aa95859183b97897afdb2bb69a7d7e5a050c82b",
}


def test_the_suite_is_frozen():
    assert list(FROZEN) == list(TASK_NAMES)
    for name, digest in FROZEN.items():
        text = get_task(name).scenario.to_json(sort_keys=True).encode()
        assert hashlib.sha256(text).hexdigest() == digest, f"task {name!r} changed: that is a new env version"


@pytest.mark.parametrize("name", TASK_NAMES)
def test_task_file_is_frozen_and_round_trips(name):
    path = TASK_FILES / f"{name}.toml"
    assert path.read_text(encoding="utf-8") == task_file_text(name), (
        f"{path} differs from the definition of task {name!r}: tasks are frozen per env version "
        "(a change needs a new version; regenerate with `mas-quant-env tasks --write` only then)"
    )
    scenario, controller = load_scenario(path)
    assert scenario == get_task(name).scenario and controller == {"kind": "paper"}
    assert Scenario.from_json(scenario.to_json()) == scenario


def test_scenario_file_with_a_task_key(tmp_path):
    p = tmp_path / "coarse_short.toml"
    p.write_text('task = "coarse"\nhorizon = 5.0\n[disturbance]\nbound = 0.5\n')
    sc, _ = load_scenario(p)
    base = get_task("coarse").scenario
    assert sc.horizon == 5.0 and sc.quantizer == base.quantizer
    assert sc.disturbance.kind == "random" and sc.disturbance.bound == 0.5 and sc.disturbance.n_modes == 1
    p.write_text('task = "nope"\n')
    with pytest.raises(ValueError, match="task must be one of"):
        load_scenario(p)


def test_cli_tasks_and_task_option(tmp_path, capsys):
    assert cli_main(["tasks", "--write", str(tmp_path / "t")]) == 0
    out = capsys.readouterr().out
    assert all(f"| {n} |" in out for n in TASK_NAMES) and "ill-posed (E28)" in out
    for name in TASK_NAMES:
        assert (tmp_path / "t" / f"{name}.toml").read_text() == task_file_text(name)
    assert cli_main(["open-loop", "--task", "mixed", "--horizon", "0.5"]) == 0
    assert "task 'mixed'" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        cli_main(["simulate", "--task", "cyclic", "--practical", "--dt", "0.01", "--horizon", "0.1"])
    assert e.value.code == 2 and "errata E28" in capsys.readouterr().err
    for argv in (
        ["open-loop", "--task", "nope"],
        ["open-loop", "--task", "paper", "--scenario", str(TASK_FILES / "paper.toml")],
    ):
        with pytest.raises(SystemExit) as e:
            cli_main(argv)
        err = capsys.readouterr().err
        assert e.value.code == 2 and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------- cyclic: the K-filter is refused
def test_cyclic_task_refuses_the_kfilter_with_the_e28_message():
    sc = get_task("cyclic").scenario
    for build in (KFilterBackstepping.practical, KFilterBackstepping.paper, KFilterBackstepping):
        with pytest.raises(ValueError, match=r"directed cycle.*ill-posed.*errata E28"):
            build(sc)
    assert "E28" in get_task("cyclic").kfilter
    for name in TASK_NAMES:
        if name != "cyclic":
            KFilterBackstepping.practical(get_task(name).scenario)


# ---------------------------------------------------------------- fan-out
def _square(x):
    return x * x


def test_fan_out_keeps_order_and_matches_serial():
    items = list(range(7))
    assert fan_out(_square, items, jobs=1, use_ray=False) == [x * x for x in items]
    assert fan_out(_square, items, jobs=2, use_ray=False) == [x * x for x in items]
    with pytest.raises(ValueError, match="jobs must be an integer >= 1"):
        fan_out(_square, items, jobs=0, use_ray=False)


def test_theorem1_sweep_is_the_same_in_processes():
    from mas_quant_env.closed_loop import theorem1_sweep

    drop = lambda rows: [{k: v for k, v in r.items() if k != "wall"} for r in rows]  # noqa: E731
    serial = theorem1_sweep(2, seed=3, tau=2.0, horizon=1.0)
    assert same(drop(serial), drop(theorem1_sweep(2, seed=3, tau=2.0, horizon=1.0, jobs=2)))


# ---------------------------------------------------------------- the leaderboard, end to end
TINY = [
    'tasks=["paper","cyclic"]',
    "heldout=[7002]",
    'heldout_tuned_on="cyclic"',  # not the task of the learned row that --only re-runs below
    "learned.seeds=[0,1]",
    "learned.total_timesteps=1024",
    "learned.slots=16",
    "learned.overrides={algo_kwargs={n_steps=16, batch_size=128, n_epochs=1}, progress_bar=false}",
    "pd_search.kp=[20.0,100.0]",
    "pd_search.kd=[5.0]",
    "pd_search.n_seeds=2",
    "pd_search.widen=0",
    "kfilter_search.samples=2",
    "kfilter_search.refine=1",
    "eval.n_seeds=2",
    "eval.horizon=1.0",
    "eval.settle=0.5",
    "stats.reps=200",
    'readme=""',
    'ship=""',
    "imported=[]",  # the built-in rows' runs are the repository's; the tiny run makes its own
]


def same(a, b) -> bool:
    """Equal as JSON (so NaN equals NaN: a diverged episode has NaN metrics)."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def _leaderboard(root, name, jobs, *extra):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("rliable")
    pytest.importorskip("matplotlib")
    out = root / name
    argv = ["leaderboard", f"out_dir={out}", f"docs={out / 'docs' / 'leaderboard.md'}", f"jobs={jobs}", *TINY, *extra]
    assert cli_main(argv) == 0
    return out, json.loads((out / "leaderboard.json").read_text())


@pytest.fixture(scope="module")
def tiny_leaderboard(tmp_path_factory):
    """One tiny leaderboard run (two tasks, one held-out scenario), shared by the tests below."""
    root = tmp_path_factory.mktemp("leaderboard")
    out, lb = _leaderboard(root, "serial", 1, f'ship="{root / "zoo" / "ppo_v1"}"', _imported_rows(root))
    return root, out, lb


def _row(lb: dict, task: str, name: str) -> dict:
    return next(r for r in lb["tasks"][task]["rows"] if r["row"] == name)


def _imported_rows(root) -> str:
    """The tiny leaderboard's imported rows: exported networks and an SB3 run."""
    rows = [_imported(root / "imported"), _imported_sb3(root / "residual"), _imported_mixture(root / "mixture")]
    return f"imported=[{', '.join(rows)}]"


def _imported_mixture(runs) -> str:
    """Two tiny SB3 runs on a mixture of ``paper`` and ``cyclic``, as a shared imported row (one
    policy per seed for every task, also evaluated on the held-out split)."""
    from mas_quant_baselines.config import TrainConfig, load_config
    from mas_quant_baselines.sb3 import train

    for s in (0, 1):
        d = runs / f"seed{s}"
        if not d.exists():
            overrides = ["total_timesteps=64", "progress_bar=false", "algo_kwargs.n_steps=4", f"seed={s}"]
            overrides += ["algo_kwargs.batch_size=16", 'mixture={tasks = ["paper", "cyclic"], slots = 16}']
            train(load_config(TrainConfig, "ppo_mixture_v1", overrides), run_dir=d, verbose=False)
    return f'{{label="PPO mixture (test)", runs="{runs}", tasks=["paper", "cyclic"], seeds=[0, 1], shared=true}}'


def _imported(runs) -> str:
    """Two exported runs on ``paper`` (as the BenchMARL trainer writes them), as an imported row."""
    from test_exported import exported_run, random_layers

    for s in (0, 1):
        if not (runs / "paper" / f"seed{s}").exists():
            exported_run(runs / "paper" / f"seed{s}", random_layers(np.random.default_rng(s), scale=0.2), seed=s)
    return f'{{label="MAPPO (test)", runs="{runs}", tasks=["paper"], seeds=[0, 1]}}'


def _imported_sb3(runs) -> str:
    """One tiny SB3 residual run on ``cyclic`` (as ``mas-quant-env train --task cyclic`` writes it),
    as an imported row."""
    from mas_quant_baselines.config import TrainConfig, load_config
    from mas_quant_baselines.sb3 import train

    d = runs / "cyclic" / "seed0"
    if not d.exists():
        overrides = ["total_timesteps=64", "n_copies=2", "progress_bar=false", "algo_kwargs.n_steps=8"]
        overrides += ["algo_kwargs.batch_size=16", "residual.zero_init=true", "residual.critic_warmup=64"]
        cfg = load_config(TrainConfig, "residual_pd_v1", [*overrides, 'scenario={task = "cyclic"}'])
        train(cfg, run_dir=d, verbose=False)
    return f'{{label="residual (test)", runs="{runs}", tasks=["cyclic"], seeds=[0]}}'


def test_leaderboard_command_end_to_end(tiny_leaderboard):
    root, out, lb = tiny_leaderboard
    md = (out / "docs" / "leaderboard.md").read_text()
    assert md == (out / "leaderboard.md").read_text()
    for part in (
        "## Summary, same rate",
        "## Summary, best rate",
        "## `paper`",
        "## `cyclic`",
        "## Held-out split",
        "## Generalization",
        "## Reproducing a row",
        "PD consensus (kp ",
        "K-filter (practical)",
        "K-filter (searched)",
        "open loop",
        "ill-posed",
        "errata E28",
        "PPO (state)",
        "| `cyclic` |",
        "| `heldout-7002` |",
        "IQM normalized score",
        "P(> PD consensus)",
        "leaderboard_profile_same_rate.png",
    ):
        assert part in md, part
    assert set(lb["generalization"]) == {"paper", "cyclic"}
    assert all(set(row) == {"paper", "cyclic", "heldout-7002"} for row in lb["generalization"].values())
    cyc = {r["row"]: r for r in lb["tasks"]["cyclic"]["rows"]}
    assert "E28" in cyc["K-filter practical (0.01 s)"]["not_applicable"]
    assert "E28" in cyc["K-filter searched (0.05 s)"]["not_applicable"]
    assert cyc["PPO (state)"]["period"] == pytest.approx(0.05)
    assert cyc["PD consensus (0.05 s)"]["period"] == pytest.approx(0.05)
    assert cyc["PD consensus (0.01 s)"]["period"] == pytest.approx(0.01)
    for track in ("same_rate", "best_rate"):
        rows = lb["tasks"]["paper"]["tracks"][track]["rows"]
        assert rows[0] == "zero input" and rows[-3:] == ["PPO (state)", "MAPPO (test)", "PPO mixture (test)"]
        assert len(rows) == 7
        cyclic = lb["tasks"]["cyclic"]["tracks"][track]["rows"]
        assert cyclic[-3:] == ["PPO (state)", "residual (test)", "PPO mixture (test)"]
        beats = lb["tasks"]["paper"]["tracks"][track]["beats_all_imported"]["MAPPO (test)"]
        assert set(beats) == {"rms", "reward", "both"} and all(0 <= v <= 2 for v in beats.values())
        periods = {r["period"] for r in lb["tasks"]["paper"]["rows"] if r["row"] in rows[1:-3]}
        assert periods == {0.05 if track == "same_rate" else 0.01}
        pd = lb["pd_search"]["paper"][track]
        assert pd["kp"] in (20.0, 100.0) and len(pd["grid"]) == 2
    # every run's record: resolved config and its hash, seed, commit, versions, CPU, cost
    for task in ("paper", "cyclic"):
        for s in (0, 1):
            assert (out / "train" / task / f"seed{s}" / "model.zip").is_file()
            assert (root / "zoo" / "ppo_v1" / task / f"seed{s}" / "model.zip").is_file()
            assert not (root / "zoo" / "ppo_v1" / task / f"seed{s}" / "checkpoints").exists()
            rec = lb["runs"][f"{task}/seed{s}"]
            assert rec["seed"] == s and rec["agent_steps"] >= 1024 and rec["wall_seconds"] > 0
            assert len(rec["config_sha256"]) == 64 and rec["versions"]["torch"] and rec["cpu"]
    # the imported row: evaluated on its task only, with its runs' records
    mappo = next(r for r in lb["tasks"]["paper"]["rows"] if r["row"] == "MAPPO (test)")
    assert mappo["kind"] == "imported" and mappo["period"] == pytest.approx(0.05) and len(mappo["runs"]) == 2
    assert "MAPPO (test) [paper] (seed 1)" in lb["tasks"]["paper"]["per_seed"]
    assert not any("MAPPO" in run for run in lb["tasks"]["cyclic"]["per_seed"])
    rec = lb["imported"]["MAPPO (test)"]["paper/seed1"]
    assert rec["seed"] == 1 and rec["backend"] == "benchmarl" and len(rec["policy_sha256"]) == 64
    # an SB3 run folder as an imported row: its model.zip is the policy, its warm-up recorded
    res = lb["imported"]["residual (test)"]["cyclic/seed0"]
    assert res["backend"] == "sb3" and res["critic_warmup"]["agent_steps"] == 96  # a rollout of 8 x 12 slots
    model = root / "residual" / "cyclic" / "seed0" / "model.zip"
    assert res["policy_sha256"] == hashlib.sha256(model.read_bytes()).hexdigest()
    assert _row(lb, "cyclic", "residual (test)")["kind"] == "imported"
    assert "residual (test)" not in {r["row"] for r in lb["tasks"]["paper"]["rows"]}
    assert "a residual on `pd`, starting at exactly zero" in md
    # a shared row: one policy per seed on every task and on the held-out split
    for entry in ("paper", "cyclic", "heldout-7002"):
        runs = [f"PPO mixture (test) [{entry}] (seed {s})" for s in (0, 1)]
        rows = (lb["tasks"] if entry in lb["tasks"] else lb["heldout"])[entry]["rows"]
        assert next(r for r in rows if r["row"] == "PPO mixture (test)")["runs"] == runs
    assert set(lb["imported"]["PPO mixture (test)"]) == {"seed0", "seed1"}
    assert "PPO mixture (test)" in lb["aggregate"]["heldout"]["iqm"]
    assert "| PPO mixture (test) | " in md.split("## Generalization")[1]
    assert "and PPO mixture (test) (mean over" in md and "one policy trained on a mixture of `paper`, `cyclic`" in md
    assert "## Learned rows trained outside this command" in md and "| `paper` | MAPPO (test) | 2 |" in md
    # the marl-eval export: every entry, the same rows, one list entry per evaluation episode
    me = json.loads((out / "docs" / "leaderboard_marl_eval.json").read_text())["mas_quant_env"]
    assert set(me) == {"paper", "cyclic", "heldout-7002"}
    assert len({tuple(sorted(rows)) for rows in me.values()}) == 1
    run = me["paper"]["PPO (state) [trained on paper]"]["seed_0"]
    assert len(run["absolute_metrics"]["rms_error"]) == 2
    assert run["step_0"]["step_count"] == lb["runs"]["paper/seed0"]["agent_steps"] >= 1024  # whole rollouts
    for track in ("same_rate", "best_rate"):
        assert (out / "docs" / f"leaderboard_profile_{track}.png").stat().st_size > 1000
        agg = lb["aggregate"][track]
        assert set(agg["iqm"]) == {
            "open loop",
            "PD consensus",
            "K-filter",
            "PPO (state)",
            "MAPPO (test)",
            "residual (test)",
            "PPO mixture (test)",
        }
        assert agg["entries_of"]["MAPPO (test)"] == ["paper"] and agg["runs"]["MAPPO (test)"] == 2
        assert set(agg["improvement"]["MAPPO (test)"]) == {"open loop", "PD consensus", "K-filter", "PPO (state)"}
        assert agg["runs"]["PPO (state)"] == 2 and agg["runs"]["PD consensus"] == 1
        lo, hi = agg["improvement"]["PPO (state)"]["PD consensus"][1:]
        assert 0 <= lo <= hi <= 1
    assert set(lb["aggregate"]["heldout"]["iqm"]) >= {"PPO (state) [trained on paper]", "PD consensus"}
    # two worker processes give the same numbers as one
    _, lb2 = _leaderboard(root, "pool", 2, _imported_rows(root))
    assert same(lb2["pd_search"], lb["pd_search"]) and same(lb2["kfilter_search"], lb["kfilter_search"])
    for task in ("paper", "cyclic"):
        assert same(lb2["tasks"][task]["per_seed"], lb["tasks"][task]["per_seed"])
    assert same(lb2["aggregate"], lb["aggregate"])


@pytest.mark.parametrize(
    "row",
    [
        "paper:PPO (state)",
        "paper:PD consensus (0.05 s)",
        "paper:K-filter searched (0.05 s)",
        "cyclic:zero input",
        "paper:MAPPO (test)",
        "cyclic:residual (test)",
        "cyclic:PPO mixture (test)",
    ],
)
def test_leaderboard_reruns_one_row_and_reproduces_it(tiny_leaderboard, tmp_path, capsys, row):
    """``--only TASK:ROW`` re-runs one row (its training on every seed, or its search) with the
    recorded config and finds the recorded numbers; a changed recording is reported, exit 1."""
    _, out, lb = tiny_leaderboard
    rec = out / "leaderboard.json"
    assert cli_main(["leaderboard", "--only", row, "--from-json", str(rec), f"out_dir={tmp_path}"]) == 0
    assert f"{row} reproduces" in capsys.readouterr().out
    if row == "paper:MAPPO (test)":  # a policy file that is not the recorded one is reported
        bad = json.loads(rec.read_text())
        bad["imported"]["MAPPO (test)"]["paper/seed0"]["policy_sha256"] = "0" * 64
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        argv = ["leaderboard", "--only", row, "--from-json", str(tmp_path / "bad.json"), f"out_dir={tmp_path}"]
        assert cli_main(argv) == 1
        assert "differs from the recorded policy" in capsys.readouterr().out
    if row != "paper:PPO (state)":
        return
    task, _, name = row.partition(":")
    bad = json.loads(rec.read_text())
    bad["tasks"][task]["per_seed"][f"PPO (state) [{task}] (seed 1)"][0]["rms_error"] += 1e-9
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    argv = ["leaderboard", "--only", row, "--from-json", str(tmp_path / "bad.json"), f"out_dir={tmp_path / 'b'}"]
    assert cli_main(argv) == 1
    text = capsys.readouterr().out
    assert "PPO (state) [paper] (seed 1): the per-episode metrics differ" in text and "does NOT reproduce" in text
    for bad_row, what in (("paper", "TASK:ROW"), ("paper:nope", "the recorded rows of 'paper'")):
        assert cli_main(["leaderboard", "--only", bad_row, "--from-json", str(rec), f"out_dir={tmp_path}"]) == 2
        assert what in capsys.readouterr().err


def test_a_shipped_policy_evaluates_by_name(tiny_leaderboard, tmp_path, monkeypatch):
    """``zoo:<name>`` names a policy shipped by ``leaderboard.ship``; an unknown name lists them."""
    from mas_quant_baselines import evaluate as ev
    from mas_quant_baselines.errors import ConfigError
    from mas_quant_baselines.sb3 import SB3Policy

    root, out, lb = tiny_leaderboard
    monkeypatch.setattr(ev, "ZOO", root / "zoo")
    assert ev.shipped_policies() == [f"ppo_v1/{t}/seed{s}" for t in ("cyclic", "paper") for s in (0, 1)]
    pol = ev.build_policy("zoo:ppo_v1/paper/seed0")
    assert isinstance(pol, SB3Policy)
    res = ev.evaluate([pol], {"paper": get_task("paper").scenario}, [1000, 1001], 1.0, 0.5)
    want = lb["tasks"]["paper"]["per_seed"]["PPO (state) [paper] (seed 0)"]
    assert same(res.per_seed[pol.name]["paper"], want)
    with pytest.raises(ConfigError, match="no shipped policy of that name; shipped: ppo_v1/cyclic/seed0"):
        ev.build_policy("zoo:ppo_v1/paper/seed9")


def test_leaderboard_writes_its_readme_block_and_rerenders_from_json(tiny_leaderboard, tmp_path, capsys):
    """The README block comes from the leaderboard's own output; ``--from-json`` rewrites every
    document of a recorded run exactly as the run wrote them, without training."""
    _, out, lb = tiny_leaderboard
    readme = tmp_path / "README.md"
    readme.write_text("# x\n\n<!-- leaderboard: begin -->\nold\n<!-- leaderboard: end -->\n\nafter\n")
    docs = tmp_path / "docs2" / "leaderboard.md"
    argv = [
        "leaderboard",
        "--from-json",
        str(out / "leaderboard.json"),
        f"out_dir={tmp_path / 'again'}",
        f"docs={docs}",
        f"readme={readme}",
    ]
    assert cli_main(argv) == 0
    assert docs.read_text() == (out / "leaderboard.md").read_text()
    assert same(json.loads(docs.with_suffix(".json").read_text()), lb)
    assert (docs.parent / "leaderboard_marl_eval.json").read_bytes() == (
        out / "leaderboard_marl_eval.json"
    ).read_bytes()
    text = readme.read_text()
    assert text.startswith("# x\n\n<!-- leaderboard: begin -->\n<!-- written by `mas-quant-env leaderboard")
    assert text.endswith("<!-- leaderboard: end -->\n\nafter\n") and "old" not in text
    own = {t: _row(lb, t, "PPO (state)")["summary"]["rms_error"]["mean"] for t in ("paper", "cyclic")}
    for task in ("paper", "cyclic"):
        row = next(line for line in text.splitlines() if line.startswith(f"| `{task}` |"))
        assert f"{own[task]:.3g}" in row, row
    assert "same rate" in text and "best rate" in text
    # the block of a README without markers, and a file that is no leaderboard, are one-line errors
    capsys.readouterr()
    bare = tmp_path / "bare.md"
    bare.write_text("# no markers\n")
    bad_json = tmp_path / "bad.json"
    bad_json.write_text('{"command": 1}')
    for args, what in (
        ([str(out / "leaderboard.json"), f"readme={bare}"], "leaderboard.readme"),
        ([str(bad_json), 'readme=""'], "is not a leaderboard.json"),
        ([str(tmp_path / "missing.json"), 'readme=""'], "is not a leaderboard.json"),
    ):
        assert cli_main(["leaderboard", "--from-json", args[0], f"out_dir={tmp_path / 'x'}", 'docs=""', *args[1:]]) == 2
        err = capsys.readouterr().err
        assert what in err and len(err.strip().splitlines()) == 1, err
    assert bare.read_text() == "# no markers\n"


def test_documented_leaderboard_rerenders_identically(tmp_path):
    """docs/leaderboard.md and the README's task table are what the recorded docs/leaderboard.json
    renders to (so the summary in the README comes from the leaderboard command)."""
    pytest.importorskip("stable_baselines3")
    root = Path(__file__).resolve().parents[1]
    readme = tmp_path / "README.md"
    readme.write_text((root / "README.md").read_text(encoding="utf-8"), encoding="utf-8")
    docs = tmp_path / "leaderboard.md"
    argv = [
        "leaderboard",
        "--from-json",
        str(root / "docs" / "leaderboard.json"),
        f"out_dir={tmp_path / 'out'}",
        f"docs={docs}",
        f"readme={readme}",
    ]
    assert cli_main(argv) == 0
    assert docs.read_text(encoding="utf-8") == (root / "docs" / "leaderboard.md").read_text(encoding="utf-8")
    assert readme.read_text(encoding="utf-8") == (root / "README.md").read_text(encoding="utf-8")


def test_leaderboard_bad_options_are_one_line(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    (tmp_path / "folder.md").mkdir()
    for bad, what in (
        ('tasks=["nope"]', "leaderboard.tasks"),
        ("learned.slots=0", "leaderboard.learned.slots"),
        ("pd_search.kp=[-1.0]", "leaderboard.pd_search.kp[]"),
        ("jobs=0", "leaderboard.jobs"),
        ("learned.extra=1", "leaderboard.learned: unknown key"),
        ('kfilter.tuning="nope"', "leaderboard.kfilter.tuning"),
        ("learned.config=123", "leaderboard.learned.config"),
        (f"docs={json.dumps(str(tmp_path / 'folder.md'))}", "leaderboard.docs"),
        ("eval.extra=1", "leaderboard.eval: unknown key"),
        ("eval.settle=100.0", "leaderboard.eval.settle"),
        ('learned.config="ppo"', 'needs version = "v1"'),
        ("learned.overrides={n_copies=8}", "leaderboard.learned.overrides cannot set ['n_copies']"),
        ("learned.overrides={threads=0}", "leaderboard.learned (config + overrides): train.threads"),
        ("heldout=[-1]", "leaderboard.heldout[]"),
        ("heldout=[1,1]", "leaderboard.heldout must be a list of distinct"),
        ("tracks.same_rate=4", "leaderboard.tracks.same_rate must be the learned rows' decision period"),
        ("tracks.best_rate=0", "leaderboard.tracks.best_rate"),
        ("tracks.fast=1", "leaderboard.tracks: unknown key"),
        ("pd_search.widen=-1", "leaderboard.pd_search.widen"),
        ("pd_search.kd=[5.0,5.0]", "leaderboard.pd_search.kd must be a nonempty list of distinct"),
        ('kfilter_search.start="nope"', "leaderboard.kfilter_search.start"),
        ("kfilter_search.samples=-1", "leaderboard.kfilter_search.samples"),
        ("stats.reps=5", "leaderboard.stats.reps"),
        ("tracks.best_rate=5", "leaderboard.tracks.same_rate and best_rate must differ"),
        ('learned.label="PPO, 5M"', "leaderboard.learned.label must be a nonempty string without commas"),
        ('learned.label="Zero input"', "unlike the analytic rows' names"),
        ('kfilter_search.start="paper"', "leaderboard.kfilter_search.start must be one of ['practical'"),
        ('kfilter.tuning="for_env"', "leaderboard.kfilter.tuning must be one of"),
        ("pd_search.first_seed=1000", "must be disjoint from the evaluation seeds 1000-1001"),
        ('heldout_tuned_on="large"', "leaderboard.heldout_tuned_on must be one of the leaderboard's tasks"),
    ):
        # on top of the tiny budget: a check that missed would cost seconds, not a full run
        assert cli_main(["leaderboard", f"out_dir={tmp_path / 'lb'}", *TINY, bad]) == 2
        err = capsys.readouterr().err
        assert what in err and len(err.strip().splitlines()) == 1, err


def test_ray_is_chosen_by_flag_or_ray_address(monkeypatch):
    from mas_quant_env.fanout import ray_requested

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert not ray_requested(None) and ray_requested(True)
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:6379")
    assert ray_requested(None) and not ray_requested(False)


def test_ray_fan_out_without_ray_names_the_extra():
    try:
        import ray
    except ImportError:
        ray = None
    if ray is not None:
        pytest.skip("Ray is installed here (tests/test_ray_fanout.py covers it)")
    with pytest.raises(ImportError, match=r"mas_quant_env\[rllib\]"):
        fan_out(_square, [1, 2], use_ray=True)


# ---------------------------------------------------------------- the task in training and evaluation specs
def test_spec_with_a_task_merges_like_a_scenario_file():
    from mas_quant_baselines.errors import ConfigError
    from mas_quant_baselines.scenarios import build_scenario, default_eval_scenarios

    sc = build_scenario({"task": "coarse", "horizon": 5.0, "disturbance": {"bound": 0.5}})
    assert sc.horizon == 5.0 and sc.quantizer == get_task("coarse").scenario.quantizer
    assert sc.disturbance.kind == "random" and sc.disturbance.n_modes == 1 and sc.disturbance.bound == 0.5
    assert build_scenario({"task": "large"}) == get_task("large").scenario
    for bad, word in (
        ({"task": "nope"}, "scenario.task must be one of"),
        ({"task": "paper", "graph": "ring"}, "cannot be combined with scenario.task"),
        ({"task": "paper", "file": "x.toml"}, "either file or task"),
    ):
        with pytest.raises(ConfigError, match=word):
            build_scenario(bad)
    assert default_eval_scenarios({"task": "cyclic"}) == {"train": {"task": "cyclic"}}
    assert set(default_eval_scenarios({})) == {"train", "params", "topology", "mixed"}


def test_train_and_evaluate_take_a_task(tmp_path, capsys, monkeypatch):
    pytest.importorskip("stable_baselines3")
    run = tmp_path / "run"
    argv = [
        "train",
        "--task",
        "cyclic",
        "--run-dir",
        str(run),
        "scenario.horizon=5.0",
        "total_timesteps=256",
        "n_copies=2",
        "algo_kwargs.n_steps=16",
        "algo_kwargs.batch_size=64",
        "algo_kwargs.n_epochs=1",
        "progress_bar=false",
    ]
    assert cli_main(argv) == 0
    cfg = (run / "config.toml").read_text()
    assert 'version = "v1"' in cfg and 'task = "cyclic"' in cfg and "horizon = 5.0" in cfg  # ppo_v1, override kept
    out = tmp_path / "eval"
    assert (
        cli_main(
            [
                "evaluate",
                str(run),
                "--baselines",
                "pd,kfilter",
                "--task",
                "cyclic",
                "--out",
                str(out),
                "--set",
                "n_seeds=1",
                "--set",
                "horizon=1.0",
                "--set",
                "settle=0.5",
            ]
        )
        == 0
    )
    res = json.loads((out / "results.json").read_text())
    assert res["scenarios"] == ["cyclic"] and "E28" in json.dumps(res["settings"]["not_applicable"])
    # the RLlib backend gets the task too (its training is stubbed: Ray is not needed here)
    import mas_quant_baselines.cli as bcli
    import mas_quant_baselines.rllib.cli as rcli

    seen = {}

    def fake_train(args, cfg):
        seen["cfg"] = cfg
        raise SystemExit(0)

    monkeypatch.setattr(bcli, "require_all", lambda *a, **k: None)
    monkeypatch.setattr(rcli, "train_from_args", fake_train)
    with pytest.raises(SystemExit):
        cli_main(
            [
                "train",
                "--backend",
                "rllib",
                "--task",
                "large",
                "--run-dir",
                str(tmp_path / "rl"),
                "scenario.horizon=4.0",
            ]
        )
    assert (
        seen["cfg"].scenario == {"task": "large", "horizon": 4.0} and seen["cfg"].env["action_repeat"] == 5
    )  # rllib_ppo_v1


def test_the_catalog_names_the_tasks_the_suite_defines():
    """``mas_quant_env.catalog`` (what registration and the command line read without loading
    a kernel) lists the suite's tasks in its order, with their Gymnasium ids."""
    from mas_quant_env import catalog, tasks

    assert tuple(d[0] for d in tasks._DEFINITIONS) == catalog.TASK_NAMES
    assert all(tasks.get_task(n).gym_id == catalog.task_gym_id(n) for n in catalog.TASK_NAMES)
    assert catalog.TASK_DEFAULTS is __import__("mas_quant_env.options").options.TASK_DEFAULTS
