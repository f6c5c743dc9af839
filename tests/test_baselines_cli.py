"""baselines/ as a package: a one-way import stack, relative imports and package data (it
installs under another name, even zipped), Python 3.10's tomli, missing extras, the versions
record that leaves ``.git`` alone, evaluation folders that are never overwritten, and the
commands' answer to bad input (one line, exit code 2, no traceback, before any work).

These tests need neither SB3 nor torch, except the evaluate ones (skipped without SB3).
"""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from test_import_graph import _find_cycle  # the cycle finder of the whole-project import test

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "baselines"
HAS_SB3 = importlib.util.find_spec("stable_baselines3") is not None


# ---------------------------------------------------------------------------- import graph
def _module_name(path: Path, pkg_dir: Path, pkg: str) -> str:
    rel = path.relative_to(pkg_dir).with_suffix("")
    parts = [pkg, *rel.parts]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph(pkg_dir: Path, pkg: str) -> tuple[dict, list]:
    """module -> set of intra-package modules it imports (anywhere in the file), and the
    (module, line, text) of every intra-package import that is not at module level or absolute."""
    modules = {_module_name(p, pkg_dir, pkg): p for p in pkg_dir.rglob("*.py")}
    graph, offenders = {}, []
    for name, path in modules.items():
        tree = ast.parse(path.read_text())
        top = set(map(id, tree.body))
        is_pkg = path.name == "__init__.py"
        deps = set()
        for node in ast.walk(tree):
            targets = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[: len(base) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            hits = {t for t in targets if t in modules and t != name}
            if hits:
                deps |= hits
                absolute = isinstance(node, ast.Import) or not node.level
                if id(node) not in top or absolute:
                    offenders.append((name, node.lineno, ast.unparse(node)))
        graph[name] = deps
    return graph, offenders


#: modules whose handlers import what they run, so that ``mas-quant-env --help`` loads no
#: kernel: the commands (top of the stack; the BenchMARL trainer's, whose workers import torch)
#: and the package's lazy exports (PEP 562)
LAZY_IMPORTERS = {"baselines.cli", "baselines", "baselines.benchmarl.cli"}


def test_baselines_imports_point_down_only():
    """No import cycle among baselines' modules (function-local imports counted too), and every
    intra-package import is relative and at module level (none hides a cycle), but in the
    command module and the package's lazy exports, whose function-local imports the cycle check
    still follows."""
    graph, offenders = import_graph(PKG, "baselines")
    assert len(graph) > 20 and graph["baselines.cli"]  # the walker saw the package
    assert _find_cycle(graph) is None, _find_cycle(graph)
    lazy = [o for o in offenders if o[0] in LAZY_IMPORTERS and o[2].startswith("from .")]
    assert lazy, "the command module imports its handlers' modules when they run"
    assert [o for o in offenders if o not in lazy] == []


# ---------------------------------------------------------------------------- installable
def test_installs_under_another_name_from_a_zip(tmp_path, run_python):
    """The package, zipped and imported as ``mas_quant_baselines``: every module imports (no
    absolute ``baselines`` import) and the built-in configs load through importlib.resources."""
    archive = tmp_path / "site.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for f in PKG.rglob("*"):
            if f.is_file() and "__pycache__" not in f.parts:
                z.write(f, "mas_quant_baselines/" + f.relative_to(PKG).as_posix())
    names = sorted(
        _module_name(p, PKG, "mas_quant_baselines") for p in PKG.rglob("*.py") if not p.name == "__main__.py"
    )
    if importlib.util.find_spec("benchmarl") is None:  # its env, task family and trainer need it
        names = [
            m for m in names if m.rpartition(".")[2] not in ("env", "task", "run", "train") or ".benchmarl." not in m
        ]
    code = f"""
import importlib, sys
sys.path.insert(0, {str(archive)!r})
sys.path = [p for p in sys.path if p not in ("", {str(ROOT)!r})]
for m in {names!r}:
    importlib.import_module(m)
assert not [m for m in sys.modules if m == "baselines" or m.startswith("baselines.")]
from mas_quant_baselines.config import TrainConfig, load_config
from mas_quant_baselines.tomlio import builtin_configs, read_toml
from mas_quant_baselines.rllib import load_rllib_config
assert load_config(TrainConfig, "ppo").n_copies == 128
assert load_rllib_config("rllib_ppo").iterations == 244
print(builtin_configs())
"""
    r = run_python(code, timeout=240)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(
        [
            "ablation_v1",
            "benchmarl_ippo_v1",
            "benchmarl_mappo_v1",
            "imitation_pd_best_v1",
            "leaderboard",
            "observation_v1",
            "ppo",
            "ppo_mixture_v1",
            "ppo_search_v1",
            "ppo_tuned_v1",
            "ppo_v1",
            "ppo_v1_output",
            "recurrent_ppo",
            "recurrent_ppo_v1",
            "residual_kfilter_best_v1",
            "residual_kfilter_same_v1",
            "residual_kfilter_v1",
            "residual_pd_cyclic_v1",
            "residual_pd_v1",
            "results",
            "rllib_ppo",
            "rllib_ppo_v1",
            "sac",
            "sac_v1",
            "td3",
            "td3_v1",
        ]
    )


def test_python_310_reads_toml_with_tomli(run_python):
    """Without tomllib (Python 3.10) the configs are read by tomli (here: a module standing in for it)."""
    code = f"""
import sys, tomllib
sys.path.insert(0, {str(ROOT)!r})
sys.modules["tomli"] = type(sys)("tomli")
sys.modules["tomli"].__dict__.update(loads=tomllib.loads, TOMLDecodeError=tomllib.TOMLDecodeError)
sys.modules["tomllib"] = None  # import tomllib now raises ImportError, as on 3.10
from mas_quant_baselines import tomlio
from mas_quant_baselines.config import TrainConfig, load_config
assert tomlio.tomllib is sys.modules["tomli"]
assert load_config(TrainConfig, "sac", ["seed=3"]).seed == 3
assert tomlio.parse_value("[1, 2]") == [1, 2]
"""
    r = run_python(code, timeout=240)
    assert r.returncode == 0, r.stderr


def test_missing_extra_names_the_extra(tmp_path, run_python):
    from mas_quant_baselines.errors import MissingExtra, require

    with pytest.raises(MissingExtra, match=r'the thing needs no_such_module_xyz.*pip install "mas_quant_env\[train\]"'):
        require("no_such_module_xyz", "train", "the thing")
    assert issubclass(MissingExtra, ImportError)
    # the commands: one line naming the extra, exit code 2, nothing written
    for mods, argv, extra in (
        (["stable_baselines3"], ["train", f"--run-dir={tmp_path / 'r'}", "progress_bar=false"], "train"),
        (["ray"], ["train", "--backend", "rllib", f"--run-dir={tmp_path / 'r'}"], "rllib"),
        (["matplotlib"], ["evaluate", "--baselines", "zero", f"--out={tmp_path / 'e'}"], "plot"),
    ):
        code = (
            f"import sys\nfor m in {mods!r}: sys.modules[m] = None\nsys.path.insert(0, {str(ROOT)!r})\n"
            f"from mas_quant_baselines.__main__ import main\nsys.exit(main({argv!r}))"
        )
        r = run_python(code, timeout=240)
        assert r.returncode == 2, (argv, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and f'pip install "mas_quant_env[{extra}]"' in lines[0], r.stderr
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------- versions record
@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_versions_record_commit_without_touching_the_index(tmp_path):
    from mas_quant_baselines.runs import git_commit, git_dirty

    env = {
        **os.environ,
        "GIT_AUTHOR_NAME": "t",
        "GIT_AUTHOR_EMAIL": "t@t",
        "GIT_COMMITTER_NAME": "t",
        "GIT_COMMITTER_EMAIL": "t@t",
    }

    def git(*a):
        return subprocess.run(
            ["git", "-C", str(tmp_path), *a], check=True, capture_output=True, text=True, env=env
        ).stdout.strip()

    git("init", "-q")
    (tmp_path / "a.txt").write_text("1\n")
    git("add", "a.txt")
    git("commit", "-q", "-m", "one")
    head = git("rev-parse", "HEAD")
    index = tmp_path / ".git" / "index"

    def stale_index():
        """Rewrite a.txt with the same content and a new mtime: a plain `git status` refreshes
        and rewrites the index then."""
        (tmp_path / "a.txt").write_text("1\n")
        t = index.stat().st_mtime + 5
        os.utime(tmp_path / "a.txt", (t, t))
        os.utime(index, (t - 10, t - 10))
        return index.read_bytes(), index.stat().st_mtime_ns

    before = stale_index()
    assert git_commit(tmp_path) == head
    assert git_dirty(tmp_path) is False
    assert (index.read_bytes(), index.stat().st_mtime_ns) == before
    git("status", "--porcelain")  # control: a plain git status does rewrite the stale index
    assert index.stat().st_mtime_ns != before[1]
    # packed refs, a dirty tree, a detached HEAD, not a repository
    git("pack-refs", "--all")
    assert git_commit(tmp_path) == head
    (tmp_path / "a.txt").write_text("2\n")
    before = (index.read_bytes(), index.stat().st_mtime_ns)
    assert git_dirty(tmp_path) is True
    assert (index.read_bytes(), index.stat().st_mtime_ns) == before
    git("checkout", "-q", "--detach")
    assert git_commit(tmp_path) == head
    assert git_commit(tmp_path / "nowhere") is None


# ---------------------------------------------------------------------------- evaluate folders
def test_eval_out_dir_never_reuses_a_folder(tmp_path):
    from mas_quant_baselines.cli import eval_out_dir
    from mas_quant_baselines.errors import ConfigError

    run = tmp_path / "run"
    run.mkdir()
    assert eval_out_dir(None, [str(run)], False) == run / "eval"
    (run / "eval").mkdir()
    assert eval_out_dir(None, [str(run)], False) == run / "eval-2"
    (run / "eval-2").mkdir()
    assert eval_out_dir(None, [str(run)], False) == run / "eval-3"
    assert eval_out_dir(None, [str(run)], True) == run / "eval"
    (run / "eval" / "results.md").write_text("x")
    with pytest.raises(ConfigError, match="--out .* is not empty.*--force"):
        eval_out_dir(str(run / "eval"), [], False)
    assert eval_out_dir(str(run / "eval"), [], True) == run / "eval"
    assert eval_out_dir(str(run / "eval-2"), [], False) == run / "eval-2"  # empty: fine
    with pytest.raises(ConfigError, match="is a file"):
        eval_out_dir(str(run / "eval" / "results.md"), [], True)


@pytest.mark.skipif(not HAS_SB3, reason="needs the train extra")
def test_second_evaluation_keeps_the_first(tmp_path, monkeypatch, capsys):
    from mas_quant_baselines.__main__ import main

    monkeypatch.chdir(tmp_path)
    ev = [
        "evaluate",
        "--baselines",
        "zero",
        "--set",
        "n_seeds=1",
        "--set",
        "horizon=0.2",
        "--set",
        "settle=0.1",
        "--set",
        "scenarios={nominal={}}",
    ]
    assert main(ev) == 0
    first = (tmp_path / "runs" / "eval" / "results.json").read_bytes()
    assert main(ev + ["--set", "first_seed=5"]) == 0
    assert (tmp_path / "runs" / "eval" / "results.json").read_bytes() == first
    assert json.loads((tmp_path / "runs" / "eval-2" / "results.json").read_text())["seeds"] == [5]
    capsys.readouterr()
    assert main(ev + ["--out", "runs/eval"]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(ev + ["--out", "runs/eval", "--force", "--set", "first_seed=7"]) == 0
    assert json.loads((tmp_path / "runs" / "eval" / "results.json").read_text())["seeds"] == [7]


# ---------------------------------------------------------------------------- bad input
def _cases(tmp: Path):
    empty = tmp / "empty_run"
    empty.mkdir()
    broken = tmp / "broken_run"
    broken.mkdir()
    (broken / "config.toml").write_text("algo = [\n")
    (broken / "model.zip").write_text("not a zip")
    afile = tmp / "a_file"
    afile.write_text("x")
    tiny = ["progress_bar=false", "total_timesteps=64", "n_copies=2"]
    return [
        # (argv, words the one-line message must contain)
        (["train", "algo_kwargs.learning_rate=abc", *tiny], ["train.algo_kwargs.learning_rate", "finite number"]),
        (["train", "algo_kwargs.n_steps=0", *tiny], ["train.algo_kwargs.n_steps", ">= 1"]),
        (["train", "algo_kwargs.gamma=abc", *tiny], ["train.algo_kwargs.gamma", "<= 1"]),
        (["train", "n_copies=100000000", "progress_bar=false"], ["train.n_copies", "1000000"]),
        (["train", "total_timesteps=0"], ["train.total_timesteps", ">= 1"]),
        (["train", "algo=dqn"], ["train.algo", "ppo"]),
        (["train", "--config", "nope"], ["config 'nope'", "built-in"]),
        (["train", "--config", str(broken / "config.toml")], ["invalid TOML"]),
        (["train", "novalue"], ["key=value"]),
        (["train", "lr=1"], ["unknown key", "lr"]),
        (["train", "--run-dir", str(afile), *tiny], ["--run-dir", "is a file"]),
        (["train", "--run-dir", str(broken), *tiny], ["--run-dir", "not empty"]),
        (["train", "--num-env-runners", "2"], ["only apply to --backend rllib"]),
        (["train", "--backend", "rllib", "iterations=0"], ["rllib.iterations", ">= 1"]),
        (["train", "--backend", "rllib", "minibatch_size=9999"], ["rllib.minibatch_size"]),
        (["evaluate", str(tmp / "missing_run")], ["missing_run", "no such file"]),
        (["evaluate", str(empty)], ["empty_run", "neither an SB3 run folder"]),
        (["evaluate", "--baselines", "zero,nope"], ["policy 'nope'", "kfilter"]),
        (["evaluate", str(broken)], ["invalid TOML"]),
        (["evaluate", "--baselines", "zero", "--out", str(afile)], ["--out", "is a file"]),
        (["evaluate", "--baselines", "zero", "--out", str(afile / "sub")], ["--out", "is a file"]),
        (["train", f"out_dir={json.dumps(str(afile))}", *tiny], ["out_dir", "is a file"]),
        (["results", f"out_dir={json.dumps(str(afile))}"], ["results.out_dir", "is a file"]),
        (["evaluate", "--baselines", "zero", "--set", "n_seeds=0"], ["eval.n_seeds", ">= 1"]),
        (["evaluate", "--baselines", "zero", "--set", "horizon=1", "--set", "settle=2"], ["eval.settle"]),
        (["evaluate", "--baselines", ""], ["nothing to evaluate"]),
        (["evaluate", "--config", "nope", "--baselines", "zero"], ["config 'nope'"]),
        (["evaluate", "--baselines", "pd", "--set", "pd={kp=-1}"], ["kp", ">= 0"]),
        (["results", "train.PPO (state).n_copies=0"], ["train.n_copies", "in [1, 1000000]"]),
        (["results", "train.PPO (state).seeds=[0, -1]"], ["seeds[]", ">= 0"]),
        (["results", 'train.PPO (state).residual={base="lqr"}'], ["train.residual", "lqr"]),
        (["results", "train.X.seed=1"], ["results.train.X needs config"]),
        (["results", f"readme={json.dumps(str(afile))}"], ["results.readme", "needs one line"]),
        (["results", "readme=1"], ["results.readme", "path string"]),
    ]


def test_bad_commands_exit_2_with_one_line_before_any_work(tmp_path, run_python):
    """Each bad invocation: exit code 2, one ``error:`` line naming the option, no traceback,
    and nothing written (the run and output folders are checked before any work starts)."""
    cases = _cases(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    code = (
        f"import sys, json\nsys.path.insert(0, {str(ROOT)!r})\nfrom baselines.__main__ import main\n"
        "for argv in json.loads(sys.argv[1]):\n"
        "    try:\n        rc = main(argv)\n    except SystemExit as e:\n        rc = e.code\n"
        "    print(json.dumps(rc), flush=True)\n    print('@@', file=sys.stderr, flush=True)\n"
    )
    r = run_python(
        code,
        json.dumps([c[0] for c in cases]),
        timeout=600,
        env={"NUMBA_CACHE_DIR": os.environ.get("NUMBA_CACHE_DIR", str(tmp_path / "nb"))},
    )
    rcs = [json.loads(x) for x in r.stdout.split()]
    errs = r.stderr.split("@@\n")
    assert len(rcs) == len(cases), r.stderr[-3000:]
    for (argv, words), rc, err in zip(cases, rcs, errs):
        lines = err.strip().splitlines()
        assert rc == 2 and len(lines) == 1 and f" {argv[0]}: error: " in lines[0], (argv, rc, err)
        assert "Traceback" not in err
        for w in words:
            assert w in lines[0], (argv, w, lines[0])
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != "nb") == before
    assert not (tmp_path / "runs").exists()


def test_scenario_files_in_specs_and_commands(tmp_path, capsys):
    """``scenario.file`` (what ``--scenario FILE`` writes) builds the file's Scenario, with scalar
    and table keys on top; preset keys cannot be combined with it."""
    from mas_quant_baselines.__main__ import main
    from mas_quant_baselines.errors import ConfigError
    from mas_quant_baselines.scenarios import build_scenario

    from mas_quant_env import Scenario

    example = ROOT / "examples" / "scenarios" / "paper_section4.toml"
    assert build_scenario({"file": str(example)}) == Scenario.paper()
    assert build_scenario({"file": str(example), "theta_spread": 0.2}).theta_spread == 0.2
    for bad, word in [
        ({"file": str(example), "graph": "ring"}, "cannot be combined"),
        ({"file": 3}, "scenario.file"),
        ({"file": str(tmp_path / "none.toml")}, "cannot be read"),
    ]:
        with pytest.raises(ConfigError, match=word):
            build_scenario(bad)
    if not HAS_SB3:
        pytest.skip("evaluate needs the train extra")
    out = tmp_path / "ev"
    assert (
        main(
            [
                "evaluate",
                "--baselines",
                "zero",
                "--scenario",
                str(example),
                "--set",
                "n_seeds=1",
                "--set",
                "horizon=0.2",
                "--set",
                "settle=0.1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert json.loads((out / "results.json").read_text())["scenarios"] == ["paper_section4"]


def test_evaluate_records_a_video(tmp_path):
    """``evaluate --video`` writes one episode of the first policy; a bad path is refused first."""
    pytest.importorskip("matplotlib")
    if not HAS_SB3:
        pytest.skip("evaluate needs the train extra")
    from mas_quant_baselines.__main__ import main
    from PIL import Image

    common = [
        "evaluate",
        "--baselines",
        "pd",
        "--set",
        "n_seeds=1",
        "--set",
        "horizon=0.5",
        "--set",
        "settle=0.1",
        "--set",
        "scenarios={nominal={}}",
    ]
    gif = tmp_path / "pd.gif"
    assert main(common + ["--out", str(tmp_path / "e"), "--video", str(gif), "--video-every", "10"]) == 0
    with Image.open(gif) as im:
        assert im.size[0] > 100 and im.n_frames >= 2  # the reset frame, every 10th step, the last
    for bad in (str(tmp_path / "x.avi"), str(tmp_path / "no" / "x.gif")):
        assert main(common + ["--out", str(tmp_path / "f"), "--video", bad]) == 2
    assert not (tmp_path / "f").exists()  # refused before any work
