"""The held-out split of ``consensus_tracking_v1``: procedurally generated test scenarios.

The six tasks of :mod:`mas_quant_env.tasks` are what policies train and are tuned on. The
held-out split is what they are *tested* on, as in Procgen and SMACv2: every scenario is
drawn from fixed ranges by a published seed, no policy trains on any of them, and a
leaderboard row reports the mean over the split (one :func:`describe` row per scenario). A
policy that only fits the six tasks (one graph, one N, one quantizer) shows it here.

``heldout_scenario(seed)`` draws one :class:`~mas_quant_env.scenario.Scenario` from
``numpy.random.default_rng(seed)``; ``heldout_split()`` gives the published split, by name
(``"heldout-7000"``, ...), in seed order. Each is a plain Scenario: pass it as ``scenario=``
to every view (``consensus_tracking_v1.parallel_env(scenario=sc)``, ``vec_env(B,
scenario=sc)``) to get the v1 options (a decision per 0.05 s, consensus reward, z_i1 history).

Ranges (:data:`HELDOUT_RANGES`, a :class:`HeldoutRanges`; U(a, b) uniform, U{a..b} uniform
integers, both ends included), in the draw order:

1. N, the number of agents: U{3..12}, from below the ``paper`` task (4) to twice ``mixed`` (6).
2. Mean in-degree: U(1, 2), from a spanning tree (``mixed``: 6 edges, 6 agents) up to
   ``large``'s 2.
3. Pinned agents: U{1..2}, one root as every task, or two.
4. The graph: ``Graph.random(N, rng, mean_in_degree, acyclic=True, n_pinned)``, a random DAG as
   ``large``'s: every agent reachable from a pinned one (Assumption 1), no directed cycle (the
   K-filter needs one, errata E28).
5. The family of each agent: manipulator with probability 0.5, else ship (mixed families, as
   ``mixed``).
6. Physical parameters: nominal x U(0.7, 1.3), each entry; ship: the Section 4 ship of agent
   i mod 4 (Omega, M, l of eq. 40); manipulator: ``mixed``'s (B, M, mgl) = (0.5, 0.5, 2.0).
7. Quantizer rho: U(0.2, 0.5), from ``paper``'s fine quantizer (0.2) to ``coarse``'s (0.5).
8. Quantizer epsilon: U(0.3, 0.6), from ``coarse`` (0.3) to ``paper`` (0.6).
9. Disturbance bound w_bar: U(0.4, 1.0), from the ``paper`` disturbance's largest norm (0.1 i,
   i = 4) to ``coarse``'s bound 1.
10. theta_spread: U(0, 0.5), from none to ``uncertain``'s +-50 %.
11. y0_spread: U(0, 0.5), from none to ``uncertain``'s +-0.5.

Step 6 draws an (N, 3) block of factors whatever the families (a manipulator uses its first
three), so the families do not shift the later draws. The quantizer is the hysteresis
quantizer of eq. (2); the disturbance is ``Disturbance("random", bound=w_bar, n_modes=1,
max_frequency=3.0)``, the ``coarse`` task's kind: one sinusoid per component, so ||w_i|| comes
up to w_bar (Assumption 3), frequencies and phases drawn at every reset. Everything else is
the Scenario default, as in the v1 tasks: y_r = sin t cos 2t, y_i(0) = 0.1 i, x_i2(0) = 0,
dt = 0.01 s, 2 RK4 substeps, horizon 30 s, state_bound 1e6.

Seeds: :data:`HELDOUT_SEEDS` = 7000, ..., 7007 (offset 7000, away from the small seeds that
training and evaluation runs use).

Versioning. The split belongs to the suite version :data:`SUITE_VERSION` (``"v1"``). The
ranges, the draw order above and the generator (numpy's PCG64 through ``default_rng``, and
:meth:`Graph.random <mas_quant_env.topology.Graph.random>`'s own draws) are all part of it:
any change that alters a drawn scenario (a range, the order, one more draw, a numpy release
that changes a Generator stream, a change to ``Graph.random``) makes a new suite version, and
the tests pin a digest of the whole split to catch one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import ConfigTypeError, integer, sequence, show
from .catalog import SUITE_VERSION as SUITE_VERSION  # re-exported: the split's version
from .disturbance import Disturbance
from .models import AgentModel
from .quantizer import QuantizerSpec
from .scenario import PAPER_L, PAPER_M, PAPER_OMEGA, Scenario
from .topology import Graph

#: the published seeds of the split (7000 + 0..7)
HELDOUT_SEEDS: tuple[int, ...] = tuple(7000 + k for k in range(8))
#: name prefix of a held-out scenario: ``"heldout-7000"``
PREFIX = "heldout-"


@dataclass(frozen=True)
class HeldoutRanges:
    """The ranges each draw of :func:`heldout_scenario` comes from (module docstring: table).

    Pairs are closed intervals ``(low, high)``: integers for ``n_agents`` and ``n_pinned``
    (U{low..high}), reals otherwise (U(low, high)).

    Attributes
    ----------
    n_agents, mean_in_degree, n_pinned
        The graph: N, the mean in-degree and the number of pinned agents of ``Graph.random``.
    p_manipulator : float
        Probability that an agent is a single-link manipulator (else a ship).
    param_factor : (float, float)
        Each physical parameter is its nominal value times a factor from this range.
    ship_nominal : tuple of (Omega, M, l)
        Nominal ship of agent i: entry ``i % 4`` (the Section 4 ships, eq. 40).
    manipulator_nominal : (B, M, mgl)
        Nominal manipulator (damping, inertia, gravity): the ``mixed`` task's.
    rho, epsilon
        Hysteresis quantizer of eq. (2).
    disturbance_bound
        w_bar of Assumption 3 for the random disturbance.
    disturbance_modes, disturbance_max_frequency
        Fixed: sinusoids per component and highest angular frequency (rad/s), as ``coarse``.
    theta_spread, y0_spread
        The Scenario's per-reset randomization.
    """

    n_agents: tuple[int, int] = (3, 12)
    mean_in_degree: tuple[float, float] = (1.0, 2.0)
    n_pinned: tuple[int, int] = (1, 2)
    p_manipulator: float = 0.5
    param_factor: tuple[float, float] = (0.7, 1.3)
    ship_nominal: tuple[tuple[float, float, float], ...] = tuple(zip(PAPER_OMEGA, PAPER_M, PAPER_L))
    manipulator_nominal: tuple[float, float, float] = (0.5, 0.5, 2.0)  # tasks.MANIPULATOR
    rho: tuple[float, float] = (0.2, 0.5)
    epsilon: tuple[float, float] = (0.3, 0.6)
    disturbance_bound: tuple[float, float] = (0.4, 1.0)
    disturbance_modes: int = 1
    disturbance_max_frequency: float = 3.0
    theta_spread: tuple[float, float] = (0.0, 0.5)
    y0_spread: tuple[float, float] = (0.0, 0.5)

    def nominal(self, family: str, i: int) -> tuple[float, float, float]:
        """Nominal physical parameters of agent ``i`` (0-based) of ``family``."""
        if family == "ship":
            return self.ship_nominal[i % len(self.ship_nominal)]
        return self.manipulator_nominal


#: the ranges of the published split (frozen with the suite version)
HELDOUT_RANGES = HeldoutRanges()


def _seed(seed, name: str = "heldout_scenario seed") -> int:
    """``seed`` as an int >= 0 (a numpy seed); bools, floats and strings refused."""
    return integer(seed, name, 0)


def heldout_scenario(seed: int) -> Scenario:
    """The held-out scenario of ``seed``: the same seed gives the same Scenario.

    Parameters
    ----------
    seed : int
        Any integer >= 0 (the published split uses :data:`HELDOUT_SEEDS`).

    Returns
    -------
    Scenario
        Drawn from ``numpy.random.default_rng(seed)`` in the order of the module docstring's
        table, from :data:`HELDOUT_RANGES`.

    Raises
    ------
    TypeError
        ``seed`` is not an integer (a :class:`~mas_quant_env.ConfigTypeError`, also a
        ValueError).
    ValueError
        ``seed`` is negative.
    """
    seed = _seed(seed)
    r = HELDOUT_RANGES
    rng = np.random.default_rng(seed)
    # the order of these draws is part of the split's version (module docstring)
    n = int(rng.integers(r.n_agents[0], r.n_agents[1] + 1))  # 1
    mean_in_degree = float(rng.uniform(*r.mean_in_degree))  # 2
    n_pinned = int(rng.integers(r.n_pinned[0], r.n_pinned[1] + 1))  # 3
    graph = Graph.random(n, rng, mean_in_degree=mean_in_degree, acyclic=True, n_pinned=n_pinned)  # 4, a DAG (E28)
    manipulator = rng.random(n) < r.p_manipulator  # 5
    factors = rng.uniform(*r.param_factor, size=(n, 3))  # 6, whatever the families
    agents = []
    for i in range(n):
        family = "manipulator" if manipulator[i] else "ship"
        p = np.asarray(r.nominal(family, i)) * factors[i]
        build = AgentModel.manipulator if manipulator[i] else AgentModel.ship
        agents.append(build(*(float(v) for v in p)))
    rho = float(rng.uniform(*r.rho))  # 7
    epsilon = float(rng.uniform(*r.epsilon))  # 8
    w_bar = float(rng.uniform(*r.disturbance_bound))  # 9
    theta_spread = float(rng.uniform(*r.theta_spread))  # 10
    y0_spread = float(rng.uniform(*r.y0_spread))  # 11
    return Scenario(
        graph=graph,
        agents=tuple(agents),
        quantizer=QuantizerSpec("hysteresis", rho=rho, epsilon=epsilon),
        # one sinusoid per component: |w_ic| reaches w_bar / sqrt(2), so ||w_i|| comes up to w_bar
        disturbance=Disturbance(
            "random", bound=w_bar, n_modes=r.disturbance_modes, max_frequency=r.disturbance_max_frequency
        ),
        theta_spread=theta_spread,
        y0_spread=y0_spread,
    )


def heldout_name(seed: int) -> str:
    """The split's name of the scenario of ``seed``: ``"heldout-7000"``."""
    return f"{PREFIX}{_seed(seed, 'heldout_name seed')}"


def heldout_split(seeds=HELDOUT_SEEDS) -> dict[str, Scenario]:
    """The held-out scenarios of ``seeds`` (default the published split), by name, in seed order.

    Raises
    ------
    TypeError
        ``seeds`` is not a sequence of integers.
    ValueError
        ``seeds`` is empty, holds a negative seed or holds a seed twice.
    """
    seeds = sequence(seeds, "heldout_split seeds (a sequence of integer seeds >= 0)")
    if not seeds:
        raise ValueError("heldout_split seeds must hold at least one seed, got an empty sequence")
    checked = [_seed(s, f"heldout_split seeds[{k}]") for k, s in enumerate(seeds)]
    twice = sorted({s for s in checked if checked.count(s) > 1})
    if twice:
        raise ValueError(f"heldout_split seeds must be distinct (one scenario per name), got {twice} more than once")
    return {heldout_name(s): heldout_scenario(s) for s in checked}


def _disturbance_bound(scenario: Scenario) -> float:
    """w_bar of Assumption 3: the random kind's bound, the paper kind's largest 0.1 i."""
    d = scenario.disturbance
    if d.kind == "random":
        return float(d.bound)
    if d.kind == "paper":
        return 0.1 * scenario.n_agents  # errata E19: w_i = [0, 0.1 i sin(i t)], 1-based i
    return 0.0


def describe(scenario: Scenario) -> dict:
    """A JSON-ready summary of one (held-out) scenario: one row of the leaderboard's table.

    Keys: ``n_agents``, ``graph_depth`` (the longest chain of in-neighbour hops from a root,
    :meth:`Graph.depth <mas_quant_env.topology.Graph.depth>`, -1 if cyclic; errata E27: the
    initial transient grows with it), ``n_edges``, ``n_pinned``, ``n_ships``,
    ``n_manipulators``, ``quantizer`` (its kind), ``rho``, ``epsilon``, ``disturbance_bound``
    (w_bar), ``theta_spread``, ``y0_spread``. Works for any Scenario.
    """
    if not isinstance(scenario, Scenario):
        raise ConfigTypeError(f"describe scenario must be a Scenario, got {show(scenario)} ({type(scenario).__name__})")
    families = [a.family for a in scenario.agents]
    return {
        "n_agents": int(scenario.n_agents),
        "graph_depth": int(scenario.graph.depth()),
        "n_edges": int(scenario.graph.n_edges),
        "n_pinned": int(np.count_nonzero(scenario.graph.pinned)),
        "n_ships": families.count("ship"),
        "n_manipulators": families.count("manipulator"),
        "quantizer": scenario.quantizer.kind,
        "rho": float(scenario.quantizer.rho),
        "epsilon": float(scenario.quantizer.epsilon),
        "disturbance_bound": _disturbance_bound(scenario),
        "theta_spread": float(scenario.theta_spread),
        "y0_spread": float(scenario.y0_spread),
    }
