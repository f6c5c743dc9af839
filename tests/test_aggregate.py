"""baselines/aggregate.py: normalized scores, rliable's IQM / probability of improvement /
performance profiles (seeded, reproducible), and the marl-eval JSON export."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st
from mas_quant_baselines import aggregate as A
from mas_quant_baselines.metrics import METRICS

HAS_RLIABLE = importlib.util.find_spec("rliable") is not None
HAS_MPL = importlib.util.find_spec("matplotlib") is not None
needs_rliable = pytest.mark.skipif(not HAS_RLIABLE, reason="rliable not installed (the train extra)")
REPS = 200  # enough for the checks, fast on a busy machine


def _scores(seed=0, rows=3, runs=5, tasks=4):
    rng = np.random.default_rng(seed)
    return {f"r{i}": rng.normal(0.2 * i, 0.3, size=(runs, tasks)) for i in range(rows)}


# ---------------------------------------------------------------------------- normalized score
def test_normalized_score_endpoints_and_arrays():
    assert A.normalized_score(0.5, 0.5, 0.1) == 0.0  # the zero input
    assert A.normalized_score(0.1, 0.5, 0.1) == 1.0  # the best analytic row
    assert A.normalized_score(0.05, 0.5, 0.1) > 1.0
    assert A.normalized_score(0.9, 0.5, 0.1) < 0.0
    zero, best = np.array([0.5, 2.0]), np.array([0.1, 1.0])
    rms = np.array([[0.5, 1.0], [0.1, 2.0], [np.nan, np.inf]])  # (runs, tasks)
    s = A.normalized_score(rms, zero, best)
    np.testing.assert_allclose(s, [[0.0, 1.0], [1.0, 0.0], [0.0, 0.0]])  # diverged -> 0
    assert A.normalized_score(np.nan, 0.5, 0.1, diverged_score=-1.0) == -1.0


@pytest.mark.parametrize(
    "args, name",
    [
        ((0.2, 0.1, 0.1), "rms_zero must be > rms_best_analytic"),
        ((0.2, 0.1, 0.3), "rms_zero must be > rms_best_analytic"),
        ((0.2, np.nan, 0.1), "rms_zero must be finite"),
        ((0.2, 0.5, np.inf), "rms_best_analytic must be finite"),
        ((-0.2, 0.5, 0.1), "rms must be >= 0"),
    ],
)
def test_normalized_score_errors(args, name):
    with pytest.raises(ValueError, match=name):
        A.normalized_score(*args)


# ---------------------------------------------------------------------------- score matrix
def test_score_matrix_shape_order_and_errors():
    m = A.score_matrix({"b": [1, 2, 3], "a": [4, 5, 6]}, tasks=["a", "b"])
    np.testing.assert_array_equal(m, [[4, 1], [5, 2], [6, 3]])
    assert A.score_matrix([[1.0], [2.0]]).shape == (1, 2)  # a one-run (analytic) row
    with pytest.raises(ValueError, match="same number of runs"):
        A.score_matrix({"a": [1, 2], "b": [1, 2, 3]})
    with pytest.raises(ValueError, match="same number of runs"):
        A.score_matrix({"a": [], "b": []})
    with pytest.raises(ValueError, match="at least one task"):
        A.score_matrix({})
    with pytest.raises(KeyError, match="'c'"):
        A.score_matrix({"a": [1]}, tasks=["a", "c"])
    with pytest.raises(ValueError, match="finite"):
        A.score_matrix({"a": [np.nan]})


# ---------------------------------------------------------------------------- IQM
@needs_rliable
def test_iqm_interval_point_interval_and_reproducible():
    sd = _scores()
    sd["analytic"] = np.full((1, 4), 0.7)
    np.random.seed(123)  # noqa: NPY002 (the legacy global state, which rliable draws from)
    expected = np.random.random(3)  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    out = A.iqm_interval(sd, reps=REPS, seed=3)
    assert np.array_equal(np.random.random(3), expected)  # noqa: NPY002 (the caller's state restored)
    for row, (iqm, lo, hi) in out.items():
        assert iqm == pytest.approx(scipy.stats.trim_mean(sd[row].ravel(), 0.25), rel=1e-12)
        assert lo <= iqm <= hi
    assert out["analytic"] == (0.7, 0.7, 0.7)  # one run: nothing to resample
    assert A.iqm_interval(sd, reps=REPS, seed=3) == out  # bit-identical
    assert A.iqm_interval(sd, reps=REPS, seed=4) != out


@needs_rliable
def test_iqm_interval_errors():
    with pytest.raises(ValueError, match="empty"):
        A.iqm_interval({})
    with pytest.raises(ValueError, match="same number of tasks"):
        A.iqm_interval({"a": np.zeros((2, 3)), "b": np.zeros((2, 4))}, reps=10)
    with pytest.raises(ValueError, match="non-finite"):
        A.iqm_interval({"a": np.array([[np.nan]])}, reps=10)
    with pytest.raises(ValueError, match=r"\(runs, tasks\)"):
        A.iqm_interval({"a": np.zeros(3)}, reps=10)
    with pytest.raises(ValueError, match="reps"):
        A.iqm_interval({"a": np.zeros((2, 3))}, reps=0)


# ---------------------------------------------------------------------------- probability of improvement
@needs_rliable
def test_probability_of_improvement_dominance_identity_and_rliable():
    from rliable import metrics

    sd = _scores()
    sd["hi"] = sd["r0"] + 10.0  # dominates r0 on every task
    sd["one"] = sd["r1"][:1]  # a one-run (deterministic) row
    pairs = [("hi", "r0"), ("r0", "hi"), ("r1", "r1"), ("r2", "one"), ("r2", "r1")]
    out = A.probability_of_improvement(sd, pairs, reps=REPS, seed=1)
    assert out[("hi", "r0")] == (1.0, 1.0, 1.0)
    assert out[("r0", "hi")] == (0.0, 0.0, 0.0)
    assert out[("r1", "r1")][0] == 0.5
    for (x, y), (p, lo, hi) in out.items():
        assert p == metrics.probability_of_improvement(sd[x], sd[y])  # rliable's statistic, exactly
        assert lo <= p <= hi
    # a deterministic row repeated to the other's run count: the same statistic
    assert A._improvement(sd["r2"], np.repeat(sd["one"], 5, axis=0)) == out[("r2", "one")][0]
    assert A.probability_of_improvement(sd, pairs, reps=REPS, seed=1) == out
    with pytest.raises(KeyError, match="nope"):
        A.probability_of_improvement(sd, [("hi", "nope")])
    with pytest.raises(ValueError, match="pairs"):
        A.probability_of_improvement(sd, [])


@needs_rliable
@settings(max_examples=25, deadline=None)
@given(
    st.integers(1, 4),
    st.integers(1, 4),
    st.integers(1, 3),
    st.integers(0, 2**31 - 1),
)
def test_probability_of_improvement_complement(nx, ny, tasks, seed):
    """P(X > Y) + P(Y > X) = 1 without ties (continuous scores), and 0 <= P <= 1."""
    rng = np.random.default_rng(seed)
    sd = {"x": rng.normal(size=(nx, tasks)), "y": rng.normal(size=(ny, tasks))}
    out = A.probability_of_improvement(sd, [("x", "y"), ("y", "x")], reps=5, seed=0)
    pxy, pyx = out[("x", "y")][0], out[("y", "x")][0]
    assert pxy + pyx == pytest.approx(1.0, abs=1e-12)
    assert 0.0 <= pxy <= 1.0


# ---------------------------------------------------------------------------- performance profile
@needs_rliable
def test_performance_profile_values_and_reproducible():
    from rliable import library

    sd = _scores()
    taus, prof = A.performance_profile(sd, reps=REPS, seed=2)
    assert taus.size == 81 and taus[0] <= 0.0 and taus[-1] >= 1.0
    for row, (p, lo, hi) in prof.items():
        np.testing.assert_array_equal(p, library.score_distributions(sd[row], taus))
        assert np.all(lo <= p + 1e-12) and np.all(p <= hi + 1e-12)
    taus2, prof2 = A.performance_profile(sd, reps=REPS, seed=2)
    assert all(np.array_equal(a, b) for r in prof for a, b in zip(prof[r], prof2[r]))
    with pytest.raises(ValueError, match="taus"):
        A.performance_profile(sd, taus=[], reps=10)


@needs_rliable
@pytest.mark.skipif(not HAS_MPL, reason="matplotlib not installed")
def test_performance_profile_figure_written(tmp_path):
    sd = _scores()
    sd["analytic"] = np.ones((1, 4))
    path = A.performance_profile_figure(sd, tmp_path / "profile.png", reps=50)
    assert path == tmp_path / "profile.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["profile.png"]  # no temporary left


# ---------------------------------------------------------------------------- marl-eval
def _episode(k: float) -> dict:
    return {m: float(k) for m in METRICS} | {"mean_reward": -k, "diverged": 0.0}


def _per_task(n_ep=3, seeds=(0, 1, 2)):
    return {
        task: {
            "PD consensus (tuned)": {"PD consensus (tuned)": [_episode(0.1 * e) for e in range(n_ep)]},
            "PPO (state)": {s: [_episode(s + 0.01 * e) for e in range(n_ep)] for s in seeds},
        }
        for task in ("paper", "mixed")
    }


def test_marl_eval_json_structure():
    data = A.marl_eval_json(_per_task(), {"PD consensus (tuned)": 0, "PPO (state)": 10_000})
    assert list(data) == ["mas_quant_env"]
    env = data["mas_quant_env"]
    assert list(env) == ["paper", "mixed"]
    for task in env.values():
        assert list(task) == ["PD consensus (tuned)", "PPO (state)"]
        for row, runs in task.items():
            assert list(runs) == ["seed_0", "seed_1", "seed_2"]  # the analytic run repeated
            for run in runs.values():
                assert list(run) == ["step_0", "absolute_metrics"]
                assert run["step_0"]["step_count"] == (0 if row.startswith("PD") else 10_000)
                assert set(run["absolute_metrics"]) == set(A.MARL_EVAL_METRICS) >= {"return", "rms_error"}
                for block in (run["step_0"], run["absolute_metrics"]):
                    for name, v in block.items():
                        if name != "step_count":
                            assert isinstance(v, list) and len(v) == 3  # one value per episode
    ppo = env["paper"]["PPO (state)"]["seed_1"]["step_0"]
    assert ppo["return"] == [-1.0, -1.01, -1.02] and ppo["rms_error"] == [1.0, 1.01, 1.02]
    pd_runs = env["mixed"]["PD consensus (tuned)"]
    assert pd_runs["seed_0"] == pd_runs["seed_2"]
    json.loads(json.dumps(data))  # serializable


def test_marl_eval_json_errors():
    steps = {"PD consensus (tuned)": 0, "PPO (state)": 1}
    bad = _per_task()
    bad["mixed"]["PPO (state)"] = {0: [_episode(0)] * 3, 5: [_episode(0)] * 3}
    with pytest.raises(ValueError, match="same runs"):
        A.marl_eval_json(bad, steps)
    bad = _per_task()
    bad["mixed"]["PPO (state)"][1] = [_episode(0)] * 2
    with pytest.raises(ValueError, match="same number of episodes"):
        A.marl_eval_json(bad, steps)
    bad = _per_task()
    del bad["mixed"]["PPO (state)"]
    with pytest.raises(ValueError, match="same rows"):
        A.marl_eval_json(bad, steps)
    with pytest.raises(KeyError, match="PPO"):
        A.marl_eval_json(_per_task(), {"PD consensus (tuned)": 0})
    with pytest.raises(ValueError, match="non-negative integer"):
        A.marl_eval_json(_per_task(), steps | {"PPO (state)": -1})
    bad = {"paper": {"PD, tuned": {"x": [_episode(0)]}}}
    with pytest.raises(ValueError, match="commas"):
        A.marl_eval_json(bad, {"PD, tuned": 0})
    bad = {"paper": {"PD": {"x": [_episode(0)]}, "pd": {"x": [_episode(0)]}}}
    with pytest.raises(ValueError, match="case"):
        A.marl_eval_json(bad, {"PD": 0, "pd": 0})
    bad = {"paper": {"PD": {"x": [{"rms_error": 1.0}]}}}
    with pytest.raises(ValueError, match="mean_reward"):
        A.marl_eval_json(bad, {"PD": 0})


#: an unpacked id-marl-eval source, and a Python with numpy and colorama to run it (marl-eval pins
#: pandas 1.4, so it is not installed here): set both to check the export with marl-eval's loader
MARL_EVAL_SRC = os.environ.get("MARL_EVAL_SRC")
MARL_EVAL_PYTHON = os.environ.get("MARL_EVAL_PYTHON", sys.executable)
MARL_EVAL_CHECK = """
import json, sys
from marl_eval.utils.data_processing_utils import create_matrices_for_rliable, data_process_pipeline
from marl_eval.utils.diagnose_data_errors import DiagnoseData
raw = json.load(open(sys.argv[1]))
checks = DiagnoseData(raw).check_data()["mas_quant_env"]
assert all(checks.values()), checks
processed = data_process_pipeline(raw, metrics_to_normalize=["return"])
assert "extra" in processed and processed["extra"]["number_of_runs"] == 3, processed.get("extra")
matrices, tensors = create_matrices_for_rliable(processed, "mas_quant_env", ["return"])
assert matrices["mean_norm_return"]["ppo (state)"].shape == (3, 2)
assert tensors["mean_rms_error"]["pd consensus (tuned)"].shape == (3, 2, 1)
print(sorted(matrices))
"""


@pytest.mark.skipif(not MARL_EVAL_SRC, reason="MARL_EVAL_SRC not set (an unpacked id-marl-eval source)")
def test_marl_eval_loader_reads_export(tmp_path):
    """marl-eval's own checks and processing (DiagnoseData, data_process_pipeline,
    create_matrices_for_rliable) accept the export."""
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps(A.marl_eval_json(_per_task(), {"PD consensus (tuned)": 0, "PPO (state)": 10})))
    r = subprocess.run(
        [MARL_EVAL_PYTHON, "-c", MARL_EVAL_CHECK, str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": MARL_EVAL_SRC},
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "mean_norm_return" in r.stdout and "mean_rms_error" in r.stdout


def test_module_is_not_imported_by_the_package(run_python):
    r = run_python(
        "import sys, mas_quant_env; print([m for m in sys.modules if m.endswith('aggregate') or 'rliable' in m])"
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
