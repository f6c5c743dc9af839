"""What a new user meets in the first hour: a missing extra named before any work, error lists
that hold every accepted key and suggest close ones, observation bounds a normalizer can use,
and a command line with --version, defaults in its help and one error style."""

import subprocess
import sys

import numpy as np
import pytest

from mas_quant_env import Graph, consensus_tracking_v1
from mas_quant_env.cli import main as cli_main

#: run a snippet with some modules made unimportable, as on a machine without their extra
BLOCK = """
import sys, importlib.abc
class _Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {blocked!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
sys.meta_path.insert(0, _Block())
"""


def _without(blocked) -> str:
    """The snippet that makes the modules ``blocked`` unimportable (prepended to a test's code)."""
    return BLOCK.format(blocked=set(blocked))


def _one_line(r):
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def test_simulate_plot_without_matplotlib_names_the_extra_before_simulating(tmp_path, run_python):
    code = (
        "from mas_quant_env.cli import main; "
        "raise SystemExit(main(['simulate', '--horizon', '5', '--csv', 'out.csv', '--plot', 'out.png']))"
    )
    r = run_python(_without({"matplotlib"}) + code)
    assert r.returncode == 2, r.stderr
    line = _one_line(r)
    assert line.startswith("mas-quant-env simulate: error: simulate --plot needs matplotlib")
    assert 'pip install "mas_quant_env[plot]"' in line
    assert r.stdout == "" and list(tmp_path.iterdir()) == []  # nothing simulated, nothing written


def test_render_mode_without_matplotlib_is_refused_at_construction(run_python):
    code = (
        "from mas_quant_env import consensus_tracking_v1\n"
        "try:\n    consensus_tracking_v1.parallel_env(render_mode='rgb_array')\n"
        "except ImportError as e:\n    print('refused:', e)\n"
    )
    r = run_python(_without({"matplotlib"}) + code)
    assert r.returncode == 0 and "refused: render_mode='rgb_array' needs matplotlib" in r.stdout, r.stdout + r.stderr


def test_bench_checks_extras_and_its_output_path_before_timing(tmp_path, run_python):
    code = "from mas_quant_env.bench import main; raise SystemExit(main(['--only', 'compare', '--repeats', '1']))"
    r = run_python(_without({"vmas", "mpe2"}) + code)
    assert r.returncode == 2 and "bench section 'compare' needs mpe2" in _one_line(r)
    assert r.stdout == ""
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mas_quant_env.bench",
            "--only",
            "core",
            "--repeats",
            "1",
            "--json",
            "no/such/dir/b.json",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "--json 'no/such/dir/b.json'" in _one_line(r) and r.stdout == ""


def test_evaluate_without_matplotlib_names_the_extra_before_evaluating(tmp_path, run_python):
    pytest.importorskip("stable_baselines3")
    code = (
        "from mas_quant_env.cli import main; "
        "raise SystemExit(main(['evaluate', 'pd', '--out', 'ev', '--set', 'n_seeds=1']))"
    )
    r = run_python(_without({"matplotlib"}) + code)
    assert r.returncode == 2 and "needs matplotlib" in _one_line(r) and "[plot]" in r.stderr
    assert not (tmp_path / "ev").exists()


# ------------------------------------------------------------------------- error lists
def test_keyword_errors_suggest_and_explain(capsys):
    with pytest.raises(TypeError, match=r"\['umax'\] \(did you mean 'u_max'\?\)"):
        consensus_tracking_v1.parallel_env(umax=5.0)
    with pytest.raises(TypeError, match=r"'horizon' for 'horzion', 'max_cycles' for 'max_cylces'"):
        consensus_tracking_v1.parallel_env(horzion=3.0, max_cylces=4)
    with pytest.raises(TypeError, match=r"number of agents N is not an option: it comes from the graph") as e:
        consensus_tracking_v1.parallel_env(n_agents=8)
    assert "task=" in str(e.value) and "did you mean" not in str(e.value)
    env = consensus_tracking_v1.parallel_env(graph=Graph.chain(8))  # what the message proposes
    assert len(env.possible_agents) == 8


def test_scenario_file_errors_list_every_accepted_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[controler]\nkind = "practical"\n')
    with pytest.raises(SystemExit) as e:
        cli_main(["simulate", "--scenario", str(bad)])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "unknown key(s) ['controler'] (did you mean 'controller'?)" in err
    assert "'controller'" in err and "'task'" in err and len(err.strip().splitlines()) == 1
    good = tmp_path / "good.toml"
    good.write_text('task = "paper"\nhorizon = 0.05\n[controller]\nkind = "practical_v1"\n')
    assert cli_main(["simulate", "--scenario", str(good), "--dt", "0.05"]) == 0


def test_simulate_offers_every_tuning(capsys):
    for kind in ("paper", "practical", "practical_v1"):
        assert (
            cli_main(
                ["simulate", "--controller", kind, "--dt", "1e-5" if kind == "paper" else "0.01", "--horizon", "0.01"]
            )
            == 0
        )
        assert f"{kind} gains" in capsys.readouterr().out


# ------------------------------------------------------------------------- observation bounds
def test_state_bound_gives_bounds_a_normalizer_can_use():
    """The Box bounds follow state_bound; with a bound near the reachable range, bound-based
    normalization keeps observations readable, and leaving the bound ends the episode."""
    default = consensus_tracking_v1.parallel_env()
    tight = consensus_tracking_v1.parallel_env(state_bound=5.0)
    names = list(tight.observation_names)
    hi_d = default.observation_space("agent_0").high
    lo, hi = tight.observation_space("agent_0").low, tight.observation_space("agent_0").high
    y, z1 = names.index("y"), names.index("z1")
    assert hi[y] == 5.0 and hi_d[y] == 1e6 and hi[z1] == pytest.approx(hi_d[z1] * 5e-6, rel=1e-6)
    obs, _ = tight.reset(seed=0)
    for _ in range(100):
        obs, *_ = tight.step({a: np.array([0.2], dtype=np.float32) for a in tight.agents})
    normalized = {a: 2 * (o - lo) / (hi - lo) - 1 for a, o in obs.items()}  # SuperSuit's normalize_obs
    scale = max(abs(normalized["agent_3"][z1]), abs(normalized["agent_3"][y]))
    assert 1e-3 < scale <= 1.0  # with the default bounds the same entries are ~1e-6
    assert all(o.dtype == np.float32 for o in obs.values())
    # a state beyond the bound ends the episode as a divergence
    tight.reset(seed=0)
    terminated = {}
    for _ in range(200):
        _, _, terminated, _, infos = tight.step({a: np.array([1.0], dtype=np.float32) for a in tight.agents})
        if any(terminated.values()):
            break
    assert all(terminated.values()) and infos["agent_0"]["diverged"]


# ------------------------------------------------------------------------- the command line
def test_version_and_help(capsys):
    import mas_quant_env

    with pytest.raises(SystemExit) as e:
        cli_main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"mas-quant-env {mas_quant_env.__version__}"
    with pytest.raises(SystemExit):
        cli_main(["--help"])
    out = capsys.readouterr().out
    assert "``" not in out and "mas-quant-env COMMAND --help" in out
    with pytest.raises(SystemExit):
        cli_main(["simulate", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for default in ("(default: 30.0)", "(default: 0.4)", "(default: 0.001)"):
        assert default in out, default
    with pytest.raises(SystemExit):
        cli_main(["bench", "--help"])
    assert "``" not in capsys.readouterr().out


def test_errors_have_one_prefix_style(tmp_path, capsys):
    """Every command answers ``mas-quant-env <command>: error: ...``."""
    pytest.importorskip("stable_baselines3")
    for argv in (
        ["simulate", "--tau", "0"],
        ["train", "--config", "nope"],
        ["evaluate", str(tmp_path / "none")],
        ["results", "--config", "nope"],
        ["leaderboard", "--config", "nope"],
        ["tasks", "--write", __file__],
    ):
        try:
            rc = cli_main(argv)
        except SystemExit as e:
            rc = e.code
        err = capsys.readouterr().err
        assert rc == 2 and err.startswith(f"mas-quant-env {argv[0]}: error: "), (argv, err)
        assert len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize(
    "argv",
    [
        ["--help"],
        ["tasks"],
        ["open-loop", "--horizon", "0.05"],
        ["simulate", "--practical", "--dt", "0.01", "--horizon", "0.05"],
    ],
    ids=["help", "tasks", "open-loop", "simulate"],
)
def test_commands_that_do_not_train_never_import_torch(argv, run_python):
    code = (
        "import sys\nfrom mas_quant_env.cli import main\n"
        f"try:\n    rc = main({argv!r})\nexcept SystemExit as e:\n    rc = e.code\n"
        "heavy = sorted(m for m in ('torch', 'stable_baselines3', 'matplotlib', 'ray') if m in sys.modules)\n"
        "print(rc, heavy)\n"
    )
    r = run_python(code)
    assert r.stdout.strip().splitlines()[-1] in ("0 []", "None []"), r.stdout[-500:] + r.stderr[-2000:]


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["--version"], *([c, "--help"] for c in ("train", "evaluate", "results", "leaderboard", "bench"))],
    ids=lambda a: " ".join(a),
)
def test_help_loads_no_kernel(argv, run_python):
    """Help and the version answer without importing numba (or anything that defines a kernel),
    so they return in a fraction of a second; ``import mas_quant_env`` alone does not either."""
    code = (
        "import sys\nimport mas_quant_env\nassert 'numba' not in sys.modules\n"
        "from mas_quant_env.cli import main\n"
        f"try:\n    rc = main({argv!r})\nexcept SystemExit as e:\n    rc = e.code\n"
        "print(rc, sorted(m for m in ('numba', 'torch') if m in sys.modules))\n"
    )
    r = run_python(code)
    assert r.stdout.strip().splitlines()[-1] in ("0 []", "None []"), r.stdout[-500:] + r.stderr[-2000:]


def test_output_cut_short_by_its_reader_is_no_traceback(tmp_path):
    """``mas-quant-env tasks | head -1``: a reader that went away ends the command quietly
    (here the pipe's read end is closed before the command writes, so every write fails)."""
    import os

    read, write = os.pipe()
    os.close(read)
    try:
        r = subprocess.run(
            [sys.executable, "-m", "mas_quant_env", "tasks"],
            cwd=tmp_path,
            stdout=write,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    finally:
        os.close(write)
    assert r.returncode == 141 and "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr
