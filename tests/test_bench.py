"""The benchmark sections run and report what they claim (tiny sizes; no timing is asserted)."""

import json

import pytest

pytest.importorskip("stable_baselines3")

from mas_quant_env import bench  # noqa: E402


def _rates_positive(rows):
    for r in rows:
        for k, v in r.items():
            if isinstance(v, dict) and "median" in v:
                assert 0 < v["min"] <= v["median"] <= v["max"], (k, v)


def test_sections_at_tiny_sizes():
    rows = (bench.bench_parallel(1, sizes=(4, 16), steps=20)
            + bench.bench_vec(1, batches=(1, 4), agent_steps=64)
            + bench.bench_core(1, batches=(1, 4), agent_steps=64, substeps=(1, 2))
            + bench.bench_breakdown(1, b=4, agent_steps=64))
    _rates_positive(rows)
    assert {r["variant"] for r in rows if r["bench"] == "breakdown"} == {
        "default", "no disturbance", "no quantizer", "neither", "1 RK4 substep"}
    ratios = bench.ratios({"parallel": rows[:2], "vec": rows[2:4],
                           "compare": [{"bench": "compare", "env": "mpe2 simple_spread_v3",
                                        "env_steps_per_s":
                                        {"median": 10.0, "min": 10.0, "max": 10.0}}]})
    assert ratios["parallel_N4_over_mpe2"] == pytest.approx(
        rows[0]["env_steps_per_s"]["median"] / 10.0)


def test_cli_writes_json(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert bench.main(["--only", "memory", "--repeats", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["machine"]["cpus"] >= 1 and data["sections"]["memory"][0]["peak_rss_mib"] > 0
    assert "peak_rss_mib" in capsys.readouterr().out
