"""The held-out split (mas_quant_env.heldout): deterministic, inside its stated ranges, valid for
every view, frozen (a digest pins the published split), and strict about its seeds."""

from __future__ import annotations

import hashlib
import json
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mas_quant_env.heldout import (
    HELDOUT_RANGES,
    HELDOUT_SEEDS,
    SUITE_VERSION,
    describe,
    heldout_name,
    heldout_scenario,
    heldout_split,
)
from mas_quant_env.reference import Reference
from mas_quant_env.scenario import Scenario, paper_ships
from mas_quant_env.tasks import MANIPULATOR, get_task

#: sha256 of the published split (see _digest): a change here is a new suite version
SPLIT_DIGEST = "b7c8c9da569ea661d9a415a52c82fb38ea1a066b3b29a88fbee18215579a00da"


def _digest(split: dict) -> str:
    text = json.dumps({k: sc.to_dict() for k, sc in split.items()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _reachable_from_pinned(graph) -> np.ndarray:
    reached = graph.pinned.copy()
    queue = deque(np.flatnonzero(reached))
    while queue:
        j = queue.popleft()
        for i in np.flatnonzero(graph.adjacency[:, j] > 0):  # j -> i
            if not reached[i]:
                reached[i] = True
                queue.append(i)
    return reached


def _physical(agent) -> np.ndarray:
    """The (Omega, M, l) of a ship or the (B, M, mgl) of a manipulator back from theta, phi."""
    if agent.family == "ship":
        assert agent.phi == 1.0
        return np.array(agent.theta)
    inertia = 1.0 / agent.phi
    return np.array([agent.theta[0] * inertia, inertia, agent.theta[1] * inertia])


def _inside(v, lo_hi) -> bool:
    return lo_hi[0] <= v <= lo_hi[1]


def check_valid(sc: Scenario) -> None:
    """Every draw of ``sc`` lies inside HELDOUT_RANGES; the rest is the v1 tasks' default."""
    r = HELDOUT_RANGES
    n = sc.n_agents
    g = sc.graph
    assert _inside(n, r.n_agents)
    assert g.is_acyclic() and 0 <= g.depth() <= n - 1
    assert _reachable_from_pinned(g).all()
    assert _inside(int(g.pinned.sum()), r.n_pinned)
    assert set(np.unique(g.adjacency)) <= {0.0, 1.0} and set(np.unique(g.pinning)) <= {0.0, 1.0}
    assert n - 1 <= g.n_edges <= round(r.mean_in_degree[1] * n)  # a spanning tree plus extra edges
    for i, a in enumerate(sc.agents):
        assert a.family in ("ship", "manipulator")
        factor = _physical(a) / np.array(r.nominal(a.family, i))
        assert np.all(factor >= r.param_factor[0] - 1e-12) and np.all(factor <= r.param_factor[1] + 1e-12), (i, factor)
    q = sc.quantizer
    assert q.kind == "hysteresis" and _inside(q.rho, r.rho) and _inside(q.epsilon, r.epsilon)
    d = sc.disturbance
    assert d.kind == "random" and _inside(d.bound, r.disturbance_bound)
    assert d.n_modes == r.disturbance_modes and d.max_frequency == r.disturbance_max_frequency
    assert _inside(sc.theta_spread, r.theta_spread) and _inside(sc.y0_spread, r.y0_spread)
    default = Scenario(graph=g, agents=sc.agents)
    assert (sc.dt, sc.substeps, sc.horizon, sc.state_bound) == (0.01, 2, 30.0, 1e6)
    assert sc.y0 == default.y0 and sc.x2_0 == default.x2_0
    assert sc.reference.to_dict() == Reference.paper().to_dict()


@pytest.fixture(scope="module")
def split():
    return heldout_split()


def test_published_seeds_and_names(split):
    assert HELDOUT_SEEDS == tuple(range(7000, 7008))
    assert list(split) == [f"heldout-{s}" for s in HELDOUT_SEEDS]
    assert heldout_name(7003) == "heldout-7003" and SUITE_VERSION == "v1"


def test_same_seed_same_scenario(split):
    for seed, (name, sc) in zip(HELDOUT_SEEDS, split.items()):
        assert heldout_scenario(seed).to_dict() == sc.to_dict(), name
        assert Scenario.from_dict(sc.to_dict()).to_dict() == sc.to_dict()  # writable as a scenario file
    assert _digest(heldout_split()) == _digest(split)


def test_published_split_is_frozen(split):
    """The digest of the whole split: a failure means a drawn scenario changed (a range, the
    draw order, Graph.random or numpy's streams), which needs a new suite version."""
    assert _digest(split) == SPLIT_DIGEST


def test_different_seeds_different_scenarios(split):
    texts = {json.dumps(sc.to_dict(), sort_keys=True) for sc in split.values()}
    assert len(texts) == len(split)
    assert heldout_scenario(0).to_dict() != heldout_scenario(1).to_dict()


def test_every_published_scenario_is_in_range(split):
    for sc in split.values():
        check_valid(sc)
    rows = [describe(sc) for sc in split.values()]
    assert sum(r["n_ships"] for r in rows) > 0 and sum(r["n_manipulators"] for r in rows) > 0
    assert any(r["n_ships"] and r["n_manipulators"] for r in rows)  # mixed inside one scenario too
    assert len({r["n_agents"] for r in rows}) > 1 and len({r["graph_depth"] for r in rows}) > 1


def test_ranges_cover_the_suite():
    """The ranges state what they do: their ends are the suite's tasks."""
    r = HELDOUT_RANGES
    paper, coarse, uncertain = (get_task(k).scenario for k in ("paper", "coarse", "uncertain"))
    assert (r.rho[0], r.epsilon[1]) == (paper.quantizer.rho, paper.quantizer.epsilon)
    assert (r.rho[1], r.epsilon[0]) == (coarse.quantizer.rho, coarse.quantizer.epsilon)
    assert r.disturbance_bound == (0.1 * paper.n_agents, coarse.disturbance.bound)
    assert r.disturbance_max_frequency == coarse.disturbance.max_frequency
    assert r.disturbance_modes == coarse.disturbance.n_modes
    assert (r.theta_spread[1], r.y0_spread[1]) == (uncertain.theta_spread, uncertain.y0_spread)
    assert r.manipulator_nominal == (MANIPULATOR["damping"], MANIPULATOR["inertia"], MANIPULATOR["gravity"])
    assert [a.theta for a in paper_ships(4)] == [tuple(s) for s in r.ship_nominal]
    assert r.mean_in_degree[1] == get_task("large").scenario.graph.n_edges / 16


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_any_seed_gives_a_valid_scenario(seed):
    sc = heldout_scenario(seed)
    check_valid(sc)
    assert heldout_scenario(seed).to_dict() == sc.to_dict()
    row = describe(sc)
    assert json.loads(json.dumps(row)) == row


def test_describe(split):
    sc = split["heldout-7000"]
    row = describe(sc)
    assert json.loads(json.dumps(row)) == row
    assert row["n_agents"] == sc.n_agents == row["n_ships"] + row["n_manipulators"]
    assert row["graph_depth"] == sc.graph.depth() and row["n_edges"] == sc.graph.n_edges
    assert (row["rho"], row["epsilon"]) == (sc.quantizer.rho, sc.quantizer.epsilon)
    assert row["disturbance_bound"] == sc.disturbance.bound
    assert (row["theta_spread"], row["y0_spread"]) == (sc.theta_spread, sc.y0_spread)
    assert describe(get_task("large").scenario)["graph_depth"] == 7  # the task suite's helper
    assert describe(Scenario.paper())["disturbance_bound"] == pytest.approx(0.4)
    with pytest.raises(TypeError, match="describe scenario must be a Scenario"):
        describe(sc.to_dict())


def test_views_step_every_scenario(split):
    """Each held-out scenario builds the v1 VecEnv and steps it with finite values."""
    from mas_quant_env import consensus_tracking_v1

    rng = np.random.default_rng(0)
    for name, sc in split.items():
        env = consensus_tracking_v1.vec_env(2, scenario=sc)
        assert env.num_envs == 2 * sc.n_agents
        env.seed(1)
        obs = env.reset()
        assert np.all(np.isfinite(obs)), name
        for _ in range(5):
            obs, rew, done, infos = env.step(rng.uniform(-1, 1, (env.num_envs, 1)).astype(np.float32))
            assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew)) and not done.any(), name
        assert np.all(np.isfinite(env.state())), name
        env.close()


@pytest.mark.parametrize("seed", [-1, -7000])
def test_negative_seed_is_refused(seed):
    with pytest.raises(ValueError, match="heldout_scenario seed must be an integer >= 0"):
        heldout_scenario(seed)


@pytest.mark.parametrize("seed", [1.5, 7000.0, "7000", None, True, [7000]])
def test_non_integer_seed_is_refused(seed):
    with pytest.raises(TypeError, match="heldout_scenario seed must be an integer"):
        heldout_scenario(seed)


def test_numpy_integer_seed_is_accepted():
    assert heldout_scenario(np.int64(7000)).to_dict() == heldout_scenario(7000).to_dict()


@pytest.mark.parametrize(
    ("seeds", "err", "match"),
    [
        ([], ValueError, "at least one seed"),
        ([7000, 7000], ValueError, "distinct"),
        ([7000, -1], ValueError, r"seeds\[1\] must be an integer >= 0"),
        ([7000, 2.0], TypeError, r"seeds\[1\] must be an integer"),
        (7000, TypeError, "heldout_split seeds"),
        ("7000", TypeError, "heldout_split seeds"),
    ],
)
def test_bad_split_seeds_are_refused(seeds, err, match):
    with pytest.raises(err, match=match):
        heldout_split(seeds)


def test_package_import_does_not_load_the_split(run_python):
    code = (
        "import sys, mas_quant_env\n"
        "assert 'mas_quant_env.heldout' not in sys.modules\n"
        "assert mas_quant_env.heldout.HELDOUT_SEEDS[0] == 7000\n"  # a lazy submodule
        "print('ok')\n"
    )
    r = run_python(code)
    assert r.returncode == 0 and r.stdout.strip().endswith("ok"), r.stderr[-2000:]
