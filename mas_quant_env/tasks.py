"""The task suite of ``consensus_tracking_v1``: named, frozen Scenarios of graded difficulty.

Every view takes ``task="<name>"`` (``consensus_tracking_v1.parallel_env(task="cyclic")``,
``gymnasium.make("mas_quant_env/ConsensusTracking-cyclic-v1")``, ``vec_env(B, task=...)``),
scenario files take a ``task = "<name>"`` key, and the command line ``--task``. A task is a
:class:`~mas_quant_env.scenario.Scenario`; the env options are the version's (v1: a decision
per 0.05 s, consensus reward, z_i1 history). Scenario fields given beside ``task`` apply on
top of it (``task="large", horizon=10.0``), like fields given beside ``scenario``. The v0 views
accept ``task`` too (the same Scenario at v0's options); the suite and its leaderboard are v1's.

| Task | N | What makes it hard |
|---|---|---|
| ``paper`` | 4 | Section 4 as printed: ships, the errata E20 graph, rho = 0.2, epsilon = 0.6 |
| ``mixed`` | 6 | ships and single-link manipulators (gravity term, other theta) on one depth-3 graph |
| ``large`` | 16 | a random acyclic digraph of depth 7: the initial transient grows hop by hop (errata E27) |
| ``coarse`` | 4 | quantizer rho = 0.5, epsilon = 0.3 (dead zone 2.5x, level ratio 3.3x) and disturbances that reach their Assumption 3 bound w_bar = 1 |
| ``uncertain`` | 4 | theta x U(0.5, 1.5), y_i(0) +- 0.5 and disturbance phases drawn at every reset |
| ``cyclic`` | 6 | a directed ring with two chords, agent 0 pinned: strongly connected, so the K-filter design is ill-posed (errata E28) |

Frozen: the suite is part of the v1 task. ``examples/scenarios/tasks/<name>.toml`` holds each
task as written by :func:`mas_quant_env.scenario_file.write_task_files` and the tests check
that the definitions below still produce them; changing a task means a new env version (see
the Version History).
"""

from __future__ import annotations

from dataclasses import dataclass

from .catalog import SUITE_VERSION as SUITE_VERSION  # re-exported: the suite's version
from .catalog import TASK_NAMES, task_gym_id
from .disturbance import Disturbance
from .models import AgentModel
from .quantizer import QuantizerSpec
from .scenario import Scenario, paper_ships
from .topology import Graph

#: seed of the ``large`` task's random graph: seed 0 gives depth 7 (the issue asks for >= 4)
LARGE_GRAPH_SEED = 0
#: single-link manipulator of the ``mixed`` task (as the evaluation's held-out ``mixed`` column)
MANIPULATOR = dict(damping=0.5, inertia=0.5, gravity=2.0)


@dataclass(frozen=True)
class Task:
    """A named problem of the suite.

    Attributes
    ----------
    name : str
    purpose : str
        One line: what the task tests.
    scenario : Scenario
    kfilter : str
        ``"applicable"``, or why the paper's K-filter design cannot be used (``cyclic``).
    """

    name: str
    purpose: str
    scenario: Scenario
    kfilter: str = "applicable"

    @property
    def gym_id(self) -> str:
        """The Gymnasium id of the task (``paper`` is also ``ConsensusTracking-v1``)."""
        return task_gym_id(self.name)


def _paper() -> Scenario:
    return Scenario.paper()


def _mixed() -> Scenario:
    graph = Graph.from_edges(6, [(0, 1), (0, 2), (1, 3), (2, 4), (3, 5), (4, 5)], pinned=[0])
    ships = paper_ships(6)
    agents = tuple(AgentModel.manipulator(**MANIPULATOR) if i % 2 else ships[i] for i in range(6))
    return Scenario(graph=graph, agents=agents)


def _large() -> Scenario:
    return Scenario(graph=Graph.random(16, LARGE_GRAPH_SEED, mean_in_degree=2.0, acyclic=True))


def _coarse() -> Scenario:
    # one sinusoid per component: |w_ic| reaches w_bar / sqrt(2), so ||w_i|| comes up to w_bar
    return Scenario(
        quantizer=QuantizerSpec("hysteresis", rho=0.5, epsilon=0.3),
        disturbance=Disturbance("random", bound=1.0, n_modes=1, max_frequency=3.0),
    )


def _uncertain() -> Scenario:
    return Scenario(theta_spread=0.5, y0_spread=0.5, disturbance=Disturbance("paper", randomize_phase=True))


def _cyclic() -> Scenario:
    ring = [(k, (k + 1) % 6) for k in range(6)]
    return Scenario(graph=Graph.from_edges(6, ring + [(0, 3), (4, 1)], pinned=[0]))


_E28 = (
    "ill-posed: the graph has directed cycles, so the K-filter control laws form an algebraic "
    "loop through beta_i (errata E25, E28)"
)

_DEFINITIONS = (
    ("paper", "Section 4 of the paper: 4 ship-course agents, the errata E20 graph", _paper, "applicable"),
    (
        "mixed",
        "heterogeneous families: 3 ships and 3 single-link manipulators on one 6-agent graph",
        _mixed,
        "applicable",
    ),
    (
        "large",
        "16 ships on a random acyclic digraph of depth 7 (hop-by-hop transient growth, errata E27)",
        _large,
        "applicable",
    ),
    (
        "coarse",
        "coarse quantizer (rho 0.5, epsilon 0.3) and disturbances up to their bound w_bar = 1",
        _coarse,
        "applicable",
    ),
    ("uncertain", "theta +-50 %, y_i(0) +-0.5 and disturbance phases drawn at every reset", _uncertain, "applicable"),
    (
        "cyclic",
        "strongly connected 6-agent digraph (ring + 2 chords, agent 0 pinned): no K-filter design",
        _cyclic,
        _E28,
    ),
)

_CACHE: dict = {}


def get_task(name) -> Task:
    """The task called ``name``; ValueError naming the allowed names otherwise."""
    if not isinstance(name, str) or name not in TASK_NAMES:
        raise ValueError(f"task must be one of {list(TASK_NAMES)}, got {name!r}")
    if name not in _CACHE:
        _, purpose, build, kfilter = next(d for d in _DEFINITIONS if d[0] == name)
        _CACHE[name] = Task(name, purpose, build(), kfilter)
    return _CACHE[name]


def all_tasks() -> dict:
    """Every task of the suite, by name."""
    return {name: get_task(name) for name in TASK_NAMES}
