"""The leaderboard's parts: the one ``beats`` rule, the PD grid that widens past its edges, the
same-rate K-filter search and its refusals, the rows of the two tracks and the scores."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mas_quant_baselines import leaderboard as lbm
from mas_quant_baselines.study import beats


def _summary(rms, reward, diverged=0.0):
    return {
        "rms_error": {"mean": rms},
        "mean_reward": {"mean": reward},
        "diverged": {"mean": diverged},
    }


# ---------------------------------------------------------------- one beats rule
def test_beats_rule():
    ref = _summary(0.1, -0.2)
    assert beats(_summary(0.09, -0.19), [ref])
    assert not beats(_summary(0.1, -0.19), [ref])  # strictly better, not equal
    assert not beats(_summary(0.09, -0.21), [ref])  # better on RMS only
    assert beats(_summary(0.09, -0.21), [ref], ("rms_error",))
    assert not beats(_summary(0.09, -0.19, diverged=0.05), [ref])  # a run that diverged beats no one
    assert not beats(_summary(math.nan, -0.19), [ref])  # NaN is never better
    # a reference that diverged on some episode is beaten by a run that never did, whatever its
    # surviving episodes' means
    assert beats(_summary(0.5, -1.0), [_summary(0.01, -0.01, diverged=0.5)])
    assert beats(_summary(0.09, -0.19), [])  # every reference refused: nothing to beat


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0.001, 1.0), st.floats(-1.0, -0.001), st.sampled_from([0.0, 0.2])), max_size=4),
    st.floats(0.001, 1.0),
    st.floats(-1.0, -0.001),
)
def test_beats_every_is_beats_of_each(refs, rms, reward):
    """Beating every reference is beating each one; the order of references does not matter."""
    run = _summary(rms, reward)
    summaries = [_summary(*r) for r in refs]
    assert beats(run, summaries) == all(beats(run, [s]) for s in summaries)
    assert beats(run, summaries[::-1]) == beats(run, summaries)


def test_the_results_tables_and_the_leaderboard_share_the_rule():
    from mas_quant_baselines import run_results

    assert run_results.beats is beats and lbm.beats is beats


# ---------------------------------------------------------------- searches
TUNE = {"seeds": [2000, 2001], "horizon": 3.0, "settle": 1.0, "u_max": 10.0}


def test_pd_grid_widens_past_its_edge_and_stops_inside():
    """A one-point grid is on every edge: it grows past the edge the best point is on (x2 past
    the largest gain, /2 below the smallest, 1 past kd = 0) at most ``widen`` times; a point
    inside the grid is not widened."""
    item = {"entry": "paper", "track": "same_rate", "action_repeat": 5, "kp": [1.0], "kd": [0.0], "widen": 2, **TUNE}
    r = lbm.pd_search_job(item)
    kp, kd = r["kp_grid"], r["kd_grid"]
    assert 1.0 in kp and 0.0 in kd and 1 < len(kp) <= 3 and 1 < len(kd) <= 3  # at most widen = 2 growths
    assert all(b / a == 2 for a, b in zip(kp, kp[1:]))  # each growth doubles or halves past the edge
    assert len(r["grid"]) == len(kp) * len(kd)
    assert r["interior"] == (not lbm._edge(kp, kd, r))
    best = max((g for g in r["grid"] if g["diverged"] == 0), key=lambda g: g["mean_reward"])
    assert (r["kp"], r["kd"]) == (best["kp"], best["kd"])
    # widen = 0 keeps the grid as given
    r0 = lbm.pd_search_job({**item, "kp": [20.0, 50.0, 100.0], "kd": [20.0, 40.0, 80.0], "widen": 0})
    assert r0["kp_grid"] == [20.0, 50.0, 100.0] and r0["kd_grid"] == [20.0, 40.0, 80.0]
    assert r0["interior"] == (not (r0["kp"] in (20.0, 100.0) or r0["kd"] in (20.0, 80.0)))


def test_kfilter_search_picks_a_bounded_tuning_or_says_why_not():
    common = {"action_repeat": 5, "start": "practical_v1", "samples": 2, "refine": 1, "seed": 0, **TUNE}
    r = lbm.kfilter_search_job({"entry": "paper", **common})
    assert r["tried"] == 4 and r["bounded"] >= 1 and r["tuning"]["diverged"] == 0
    ok = [c for c in r["candidates"] if c["diverged"] == 0]
    assert r["tuning"]["mean_reward"] == max(c["mean_reward"] for c in ok)
    assert set(r["gains"]) >= {"tau", "g1", "g2", "k1", "k2", "gamma", "mu_hat0"}
    cyc = lbm.kfilter_search_job({"entry": "cyclic", **common})
    assert "E28" in cyc["not_applicable"] and cyc["tried"] == 0
    few = lbm.kfilter_search_job({"entry": "paper", **common, "samples": 0, "refine": 2})  # refines fewer than 3
    assert few["tried"] == 3
    deep = lbm.kfilter_search_job({"entry": "large", **common})  # the transient grows hop by hop (E27)
    assert deep["bounded"] == 0 and "no stable tuning at 0.05 s: none of the 4 candidates" in deep["not_applicable"]


# ---------------------------------------------------------------- rows and scores
def test_analytic_rows_of_the_two_tracks():
    cfg = lbm.LeaderboardConfig.from_dict({"tasks": ["paper"]})
    pd = {t: {"kp": 50.0, "kd": 80.0} for t in lbm.TRACKS}
    rows = lbm.analytic_rows(cfg, pd, {"gains": {"tau": 1.5}})
    names = [r["row"] for r in rows]
    assert len(set(names)) == len(names) == 7
    same = [r for r in rows if "same_rate" in r["tracks"]]
    best = [r for r in rows if "best_rate" in r["tracks"]]
    assert {r["action_repeat"] for r in same[1:]} == {5} and {r["action_repeat"] for r in best[1:]} == {1}
    assert [r["kind"] for r in same] == [r["kind"] for r in best] == ["zero", "open", "pd", "kfilter"]
    kf = next(r for r in same if r["kind"] == "kfilter")
    assert kf["gains"] == {"tuning": "practical_v1", "tau": 1.5}
    refused = lbm.analytic_rows(cfg, pd, {"not_applicable": "ill-posed (errata E28)"})
    assert next(r for r in refused if r["row"].startswith("K-filter searched"))["not_applicable"]
    pols = [lbm.make_policy(r) for r in rows]
    assert [p.name for p in pols] == names and [p.action_repeat for p in pols] == [r["action_repeat"] for r in rows]


def test_an_imported_row_is_read_against_the_track_where_its_input_changes_and_names_its_base():
    from mas_quant_baselines.leaderboard_doc import _base_every_plant_period, _base_gains, own_track

    cfg = lbm.LeaderboardConfig.from_dict({"tasks": ["paper"]})
    assert own_track(cfg, 0.05) == "same_rate" and own_track(cfg, 0.01) == "best_rate"
    assert own_track(cfg, 0.02) == "same_rate"  # neither track's period
    assert own_track(cfg, 0.05, base_every_plant_period=True) == "best_rate"

    def out(residual):
        return {"imported": {"row": {"paper/seed0": {"config": {"name": "c", "residual": residual}}}}}

    assert _base_every_plant_period(out({"base": "pd"}), "row")
    assert not _base_every_plant_period(out({"base": "pd", "base_at_decisions": True}), "row")
    assert not _base_every_plant_period(out(None), "row") and not _base_every_plant_period(out(None), "other")
    # and the base's gains in the protocol text
    assert _base_gains({"kp": 10.0, "kd": 40.0, "u_max": 10.0}) == " (kp 10, kd 40)"
    assert _base_gains({"tau": 1.0, "k1": 1.4}) == " (with gains set in its config)"
    assert _base_gains({}) == _base_gains({"max_substep": 0.01}) == ""


def test_scores_are_zero_at_the_zero_input_and_one_at_the_best_analytic_row():
    from mas_quant_baselines.metrics import METRICS

    def ep(rms, div=0):
        return {**dict.fromkeys(METRICS, 0.0), "rms_error": rms, "mean_reward": -rms, "diverged": div}

    per_seed = {
        "zero input": [ep(1.0)],
        "open loop (0.05 s)": [ep(0.8)],
        "PD consensus (0.05 s)": [ep(0.2)],
        "K-filter searched (0.05 s)": [ep(0.1)],
        "run a": [ep(0.05)],
        "run b": [ep(math.nan, 1)],
    }
    kinds = {"zero input": "zero", "open loop (0.05 s)": "open", "PD consensus (0.05 s)": "pd"}
    kinds["K-filter searched (0.05 s)"] = "kfilter"
    rows = [
        {"row": n, "kind": k, "not_applicable": None, "summary": lbm.run_summary(per_seed, [n])}
        for n, k in kinds.items()
    ]
    entry = {"rows": rows, "tracks": {"same_rate": {"rows": list(kinds)}}, "per_seed": per_seed}
    scores = lbm.score_table({"paper": entry}, "same_rate", {"PPO": {"paper": ["run a", "run b"]}})
    assert scores["K-filter"].tolist() == [[1.0]] and scores["open loop"][0, 0] == pytest.approx(0.2 / 0.9)
    np.testing.assert_allclose(scores["PPO"][:, 0], [0.95 / 0.9, 0.0])  # the diverged run scores 0


def test_entries_without_a_defined_score_are_left_out_with_the_reason():
    from mas_quant_baselines.metrics import METRICS

    def entry(pd_rms, pd_div=0):
        per_seed = {
            "zero input": [{**dict.fromkeys(METRICS, 0.0), "rms_error": 0.5}],
            "PD consensus (0.05 s)": [{**dict.fromkeys(METRICS, 0.0), "rms_error": pd_rms, "diverged": pd_div}],
        }
        kinds = {"zero input": "zero", "PD consensus (0.05 s)": "pd"}
        rows = [
            {"row": n, "kind": k, "not_applicable": None, "summary": lbm.run_summary(per_seed, [n])}
            for n, k in kinds.items()
        ]
        return {"rows": rows, "tracks": {"same_rate": {"rows": list(kinds)}}, "per_seed": per_seed}

    ok, left = lbm.usable_entries({"a": entry(0.1), "b": entry(0.6), "c": entry(math.nan, 1)}, "same_rate")
    assert list(ok) == ["a"]
    assert left == {
        "b": "no closed-loop analytic row tracks better than zero input",
        "c": "no closed-loop analytic row ran without diverging",
    }


def test_a_row_the_design_refuses_is_aggregated_over_the_other_tasks():
    """The K-filter refused on a cyclic graph has no score there (NaN), unlike a search that
    found no stable tuning (0); its IQM and the learned rows' P(> K-filter) use the other tasks."""
    from mas_quant_baselines.metrics import METRICS

    def ep(rms):
        return {**dict.fromkeys(METRICS, 0.0), "rms_error": rms, "mean_reward": -rms}

    def entry(kf_reason):
        per_seed = {
            "zero input": [ep(1.0)],
            "PD consensus (0.05 s)": [ep(0.2)],
            "run 0": [ep(0.1)],
            "run 1": [ep(0.3)],
        }
        specs = {"zero input": "zero", "PD consensus (0.05 s)": "pd", "K-filter searched (0.05 s)": "kfilter"}
        rows = [
            {
                "row": n,
                "kind": k,
                "not_applicable": kf_reason if k == "kfilter" else None,
                "summary": lbm.run_summary(per_seed, [n]),
            }
            for n, k in specs.items()
        ]
        return {"rows": rows, "tracks": {"same_rate": {"rows": list(specs)}}, "per_seed": per_seed}

    entries = {
        "a": entry("the graph has a directed cycle ... (errata E28)"),
        "b": entry("no stable tuning at 0.05 s: none of the 4 candidates ..."),
    }
    learned = {"PPO": {"a": ["run 0", "run 1"], "b": ["run 0", "run 1"]}}
    scores = lbm.score_table(entries, "same_rate", learned)
    assert np.isnan(scores["K-filter"][0, 0]) and scores["K-filter"][0, 1] == 0.0
    np.testing.assert_allclose(scores["PD consensus"], [[1.0, 1.0]])
