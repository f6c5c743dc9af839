"""The benchmark sections run and report what they claim (tiny sizes; no timing is asserted),
and the ``bench`` extra's packages import and run under the names the bench uses."""

import importlib
import importlib.metadata
import json
import re
import sys
from pathlib import Path

import pytest

from mas_quant_env import bench
from mas_quant_env.bench import compare

#: import name of each distribution of the ``bench`` extra
BENCH_IMPORTS = {"mpe2": "mpe2", "vmas": "vmas", "stable-baselines3": "stable_baselines3"}


def _rates_positive(rows):
    for r in rows:
        for k, v in r.items():
            if isinstance(v, dict) and "median" in v:
                assert 0 < v["min"] <= v["median"] <= v["max"], (k, v)


def _bench_extra():
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    pyproject = Path(__file__).resolve().parents[1] / "pyproject.toml"
    extras = tomllib.loads(pyproject.read_text())["project"]["optional-dependencies"]
    return [re.split(r"[<>=!~\[; ]", spec, maxsplit=1)[0].lower() for spec in extras["bench"]]


def test_sections_at_tiny_sizes():
    pytest.importorskip("stable_baselines3")  # the VecEnv
    rows = (
        bench.bench_parallel(1, sizes=(4, 16), steps=20)
        + bench.bench_vec(1, batches=(1, 4), agent_steps=64)
        + bench.bench_core(1, batches=(1, 4), agent_steps=64, substeps=(1, 2))
        + bench.bench_breakdown(1, b=4, agent_steps=64)
        + bench.bench_limit(1, b=4, agent_steps=64)
        + bench.bench_parts(1, b=4, steps=20)
    )
    _rates_positive(rows)
    parts = [r for r in rows if r["bench"] == "parts"]
    assert [sorted(r) for r in parts] == [
        sorted(["bench", "path", "step_us", "kernel_call_us", "five_dicts_us", "actions_us"]),
        sorted(["bench", "path", "step_us", "kernel_call_us"]),
        sorted(["bench", "path", "evaluation_us"]),
    ]
    assert all(v > 0 for r in parts for k, v in r.items() if k.endswith("_us"))
    limit = next(r for r in rows if r["bench"] == "limit")
    assert limit["bench"] == "limit" and limit["cores"] >= 1
    for name, per_core in bench.LIMIT_MODEL.items():  # the fraction is the rate over the model's
        assert limit[f"fraction of {name}"] == pytest.approx(
            limit["agent_steps_per_s"]["median"] / (per_core * limit["cores"])
        )
    assert {r["variant"] for r in rows if r["bench"] == "breakdown"} == {
        "default",
        "no disturbance",
        "no quantizer",
        "neither",
        "1 RK4 substep",
    }


def test_ratios_are_the_compare_rows_pairs():
    """Each ratio is the median of its compare row's pairs of windows; the keys say the sizes,
    and rows without a measurement (a package not installed) give none."""

    def row(env, n, median, **size):
        return {"bench": "compare", "env": env, "N": n, **size, "ratio": {"median": median, "min": 1.0, "max": 99.0}}

    sections = {
        "parallel": [{"bench": "parallel", "N": 4, "env_steps_per_s": {"median": 1.0, "min": 1.0, "max": 1.0}}],
        "compare": [
            row("mpe2 simple_spread_v4 N=4", 4, 50.0),
            row("mpe2 simple_spread_v4 N=3", 3, 32.0),
            row("vmas simple_spread (cpu) N=4", 4, 11.0, B=4096),
            row("vmas simple_spread (cpu) N=3", 3, 8.0, B=4096),
            {"bench": "compare", "vmas": "not installed"},
        ],
    }
    assert bench.ratios(sections) == {
        "parallel_N4_over_mpe2": 50.0,
        "parallel_N4_over_mpe2_N3": 32.0,
        "vec_B4096_over_vmas": 11.0,
        "vec_B4096_over_vmas_N3": 8.0,
    }


def test_paired_rates_alternate_the_two_sides(monkeypatch):
    """Each side's rate is its own units over its own window, and each ratio is taken within a
    pair: with a clock that the runs advance by known durations, every figure is exact."""
    from types import SimpleNamespace

    from mas_quant_env.bench import timing

    clock = [0.0]
    monkeypatch.setattr(timing, "time", SimpleNamespace(perf_counter=lambda: clock[0]))
    calls = []
    ours_s = iter([9.0, 1.0, 2.0, 4.0])  # the untimed run, then the three windows
    theirs_s = iter([9.0, 10.0, 5.0, 10.0])

    def side(name, durations):
        def run():
            calls.append(name)
            clock[0] += next(durations)

        return run

    a, b, r = timing.paired_rates(side("ours", ours_s), side("theirs", theirs_s), (100, 20), 3)
    assert calls == ["ours", "theirs"] * 4  # one untimed run of each, then the pairs
    assert a == {"median": 50.0, "min": 25.0, "max": 100.0}  # 100 units in 1, 2, 4 s
    assert b == {"median": 2.0, "min": 2.0, "max": 4.0}  # 20 units in 10, 5, 10 s
    # 100/2, 50/4, 25/2 within each pair (the quotient of the medians would be 25)
    assert r == {"median": 12.5, "min": 12.5, "max": 50.0}


def test_coldstart_section_times_new_processes():
    from mas_quant_env.bench.sections import COLD_PATHS, bench_coldstart

    code = "import mas_quant_env\nprint('a last line of its own')"
    compiles = "from numba import njit\nassert njit(lambda x: x + 1)(1) == 2"
    paths = {
        "import": (code, ()),
        "absent": ("raise SystemExit(1)", (("no_such_module_xyz", "bench"),)),
        "compile": (compiles, ()),
    }
    rows = bench_coldstart(1, paths=paths)  # the real paths compile for minutes
    assert [r["path"] for r in rows] == ["import", "absent", "compile", "mas-quant-env --help"]
    first = rows[0]
    assert 0 < first["empty_cache_s"] < first["empty_cache_process_s"]
    assert 0 < first["warm_cache_s"]["median"] < first["warm_cache_process_s"]["median"]
    assert (first["compiled_functions"], first["llvm_ir_instructions"]) == (0, 0)  # the import compiles nothing
    assert "no_such_module_xyz" in rows[1]["skipped"] and "empty_cache_s" not in rows[1]
    assert rows[2]["compiled_functions"] == 1 and 10 < rows[2]["llvm_ir_instructions"] < 5000
    assert rows[3]["beyond_python_start_s"] > 0
    assert set(COLD_PATHS) >= {"ParallelEnv v1: reset + step", "VecEnv B=4096: reset + step"}
    assert all(needs == () for name, (_, needs) in COLD_PATHS.items() if "VecEnv" not in name)


def test_train_section_mirrors_ppo_v1_and_accounts_for_the_loop():
    pytest.importorskip("torch")
    from mas_quant_baselines.config import TrainConfig, load_config

    from mas_quant_env.bench.sections import PPO_V1, bench_train

    cfg = load_config(TrainConfig, "ppo_v1")
    assert (
        PPO_V1
        == {
            "n_copies": cfg.n_copies,
            "threads": cfg.threads,
            "env": cfg.env,
            "scenario": cfg.scenario,
            "algo_kwargs": cfg.algo_kwargs,
        }
        and cfg.version == "v1"
        and cfg.normalize
        and cfg.norm_reward
    )
    tiny = {
        **PPO_V1,
        "n_copies": 2,
        "algo_kwargs": {**PPO_V1["algo_kwargs"], "n_steps": 8, "batch_size": 16, "n_epochs": 1},
    }
    rows = bench_train(1, config=tiny, rollouts=1)
    assert [r["what"] for r in rows] == [
        "environment only",
        "environment + policy inference",
        "PPO loop (rollouts + updates)",
        "learner compute floor",
    ]
    assert all(r["agent_steps_per_s"]["median"] > 0 for r in rows[:3])
    from mas_quant_env.options import TASK_DEFAULTS
    from mas_quant_env.vec_env import ConsensusVecEnv

    obs_dim = ConsensusVecEnv(1, **{**TASK_DEFAULTS["v1"], **PPO_V1["env"]}).observation_space.shape[0]
    forward = 2 * 2 * (obs_dim * 64 + 64 * 64 + 64)
    assert rows[3]["flop_per_agent_step"] == forward * (1 + 3 * 1)
    assert rows[3]["agent_steps_per_s_at_floor"] == pytest.approx(rows[3]["matmul_gflop_per_s"] * 1e9 / (forward * 4))


def test_cli_writes_json(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")  # the memory section builds the VecEnv
    out = tmp_path / "b.json"
    assert bench.main(["--only", "memory", "--repeats", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["machine"]["cpus"] >= 1 and data["sections"]["memory"][0]["peak_rss_mib"] > 0
    printed = capsys.readouterr().out
    assert "peak_rss_mib" in printed
    assert f"numpy={importlib.metadata.version('numpy')}" in printed
    packages = data["machine"]["packages"]
    assert set(packages) == set(bench.RECORDED_PACKAGES)
    assert packages["gymnasium"] == importlib.metadata.version("gymnasium")


def test_package_version():
    assert bench.package_version("numpy") == importlib.metadata.version("numpy")
    assert bench.package_version("surely-not-a-distribution-name") is None


@pytest.mark.parametrize("dist", sorted(BENCH_IMPORTS))
def test_bench_extra_imports(dist):
    """Every package of the ``bench`` extra imports (skipped only where it is not installed)."""
    assert set(_bench_extra()) == set(BENCH_IMPORTS), "update BENCH_IMPORTS with the bench extra"
    if bench.package_version(dist) is None:
        pytest.skip(f"{dist} is not installed (pip install 'mas_quant_env[bench]')")
    importlib.import_module(BENCH_IMPORTS[dist])


def test_compare_runs_mpe2_and_vmas():
    """With the bench extra installed, compare measures both (no "not installed") and records
    their versions; the MPE2 env is whichever simple_spread module this mpe2 has."""
    pytest.importorskip("mpe2")
    pytest.importorskip("vmas")
    module, name = bench.simple_spread_module()
    assert name in bench.SIMPLE_SPREAD_MODULES and callable(module.parallel_env)
    rows = bench.bench_compare(1, batches=(2, 3), steps=5, agent_steps=12, our_agent_steps=24)
    assert [(r["env"], r.get("B")) for r in rows] == [
        (f"mpe2 {name} N=4", None),
        (f"mpe2 {name} N=3", None),
        ("vmas simple_spread (cpu) N=4", 2),
        ("vmas simple_spread (cpu) N=4", 3),
        ("vmas simple_spread (cpu) N=3", 3),  # their default N at the largest B only
    ]
    assert all(r["mpe2_version"] == importlib.metadata.version("mpe2") for r in rows[:2])
    assert all(r["vmas_version"] == importlib.metadata.version("vmas") for r in rows[2:])
    assert [r["ours"] for r in rows] == ["ParallelEnv N=4"] * 2 + ["VecEnv B=2 N=4"] + ["VecEnv B=3 N=4"] * 2
    _rates_positive(rows)
    ratios = bench.ratios({"compare": rows})
    assert sorted(ratios) == sorted(
        [
            "parallel_N4_over_mpe2",
            "parallel_N4_over_mpe2_N3",
            "vec_B2_over_vmas",
            "vec_B3_over_vmas",
            "vec_B3_over_vmas_N3",
        ]
    )
    assert all(v > 0 for v in ratios.values())


def test_simple_spread_module_names(monkeypatch):
    pytest.importorskip("mpe2")
    _, name = bench.simple_spread_module()
    monkeypatch.setattr(compare, "SIMPLE_SPREAD_MODULES", ("simple_spread_v99", name))
    assert bench.simple_spread_module()[1] == name  # falls back to the next name
    monkeypatch.setattr(compare, "SIMPLE_SPREAD_MODULES", ("simple_spread_v99",))
    with pytest.raises(ImportError, match=r"mpe2 .* has none of \['simple_spread_v99'\].*bench\.compare\.SIMPLE"):
        bench.simple_spread_module()


def test_compare_without_the_packages(monkeypatch):
    for mod in ("mpe2", "vmas"):
        monkeypatch.setitem(sys.modules, mod, None)  # import raises ImportError
    assert bench.simple_spread_module() == (None, None)
    assert bench.bench_compare(1, batches=(1,), steps=2) == [
        {"bench": "compare", "mpe2": "not installed"},
        {"bench": "compare", "vmas": "not installed"},
    ]


def test_nothing_in_mas_quant_env_imports_the_bench():
    """The bench sits above the environments: its modules import them, never the reverse
    (``mas-quant-env bench`` joins the command line through an entry point)."""
    from test_import_graph import _edges, _modules

    graph = _edges(_modules())
    importers = sorted(
        m
        for m, deps in graph.items()
        if not m.startswith("mas_quant_env.bench")
        and any(d == "mas_quant_env.bench" or d.startswith("mas_quant_env.bench.") for d in deps)
    )
    assert importers == [], importers
    assert {"mas_quant_env.bench.cli", "mas_quant_env.bench.sections"} <= set(graph)
