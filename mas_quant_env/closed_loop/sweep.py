"""Theorem 1 in practice: the controller on randomized heterogeneous scenarios.

:func:`random_scenario` draws a heterogeneous MAS: ship (40) and manipulator agents mixed,
every physical parameter perturbed by up to +-``spread`` (default 50 %) around its nominal
value, a random digraph that contains a spanning tree rooted at a pinned agent (acyclic by
default; cyclic on request, errata E28), random bounded disturbances (Assumption 3) and random
initial outputs. :func:`theorem1_sweep` runs the faithful closed loop on many of them.
"""

from __future__ import annotations

import numpy as np

from ..controller import KFilterBackstepping
from ..disturbance import Disturbance
from ..fanout import fan_out
from ..models import AgentModel
from ..scenario import PAPER_L, PAPER_M, PAPER_OMEGA, Scenario
from ..topology import Graph
from .driver import simulate

MANIPULATOR_NOMINAL = (0.5, 1.0, 2.0)  # B, M, m g l


def random_scenario(
    rng,
    n_agents: int | None = None,
    spread: float = 0.5,
    acyclic: bool = True,
    disturbance_bound: float = 0.5,
    manipulator_fraction: float = 0.5,
) -> Scenario:
    """A random heterogeneous scenario (see module docstring); ``rng`` a Generator or seed."""
    rng = np.random.default_rng(rng)
    if not 0 <= spread < 1:
        raise ValueError(f"spread must be in [0, 1), got {spread}")
    n = int(rng.integers(3, 6)) if n_agents is None else int(n_agents)
    for _ in range(100):
        g = Graph.random(
            n,
            rng,
            mean_in_degree=float(rng.uniform(1.0, min(2.0, n - 1))),
            acyclic=acyclic,
            n_pinned=int(rng.integers(1, 3)) if n > 2 else 1,
        )
        if acyclic or not g.is_acyclic():
            break
        if not acyclic:  # force a cycle: close the spanning path back to the root
            a = np.array(g.adjacency)
            order = [i for i in range(n)]
            a[order[0], order[-1]] = 1.0
            g2 = Graph(a, g.pinning)
            if not g2.is_acyclic():
                g = g2
                break
    pert = lambda v: float(v * rng.uniform(1 - spread, 1 + spread))  # noqa: E731
    agents = []
    for i in range(n):
        if rng.uniform() < manipulator_fraction:
            b, m, mgl = MANIPULATOR_NOMINAL
            agents.append(AgentModel.manipulator(pert(b), pert(m), pert(mgl)))
        else:
            k = i % 4
            agents.append(AgentModel.ship(pert(PAPER_OMEGA[k]), pert(PAPER_M[k]), pert(PAPER_L[k])))
    y0 = tuple(float(v) for v in rng.uniform(-0.5, 0.5, n))
    dist = Disturbance("random", bound=disturbance_bound, n_modes=3, max_frequency=3.0)
    return Scenario(graph=g, agents=tuple(agents), y0=y0, disturbance=dist)


def theorem1_sweep(
    n_scenarios: int = 20,
    seed: int = 0,
    tau: float = 2.0,
    horizon: float = 20.0,
    acyclic: bool = True,
    tol: float = 0.4,
    max_steps: int = 4_000_000,
    jobs: int = 1,
    use_ray: bool | None = False,
    **controller_kw,
) -> list[dict]:
    """Run the faithful closed loop on ``n_scenarios`` random scenarios; one dict per run with
    ``n_agents``, ``families``, ``status`` ("ok", "diverged", or "step limit" when the
    adaptive period needed more than ``max_steps`` samples), ``bounded``, ``t_end``,
    ``max_err_late`` (max abs(y_i - y_r) over the last third of the horizon, worst agent),
    ``rms_late``, ``max_u`` and ``depth`` (:meth:`Graph.depth`, longest path from a pinned
    agent).

    Scenario k draws from its own seed (taken from ``seed`` in order), so the runs are
    independent jobs: ``jobs`` processes or Ray (``use_ray``, :func:`mas_quant_env.fanout.fan_out`;
    None: Ray if ``$RAY_ADDRESS`` is set) give the same rows as one process.
    """
    root = np.random.default_rng(seed)
    items = [
        dict(
            index=k,
            seed=int(root.integers(2**63)),
            tau=tau,
            horizon=horizon,
            acyclic=acyclic,
            tol=tol,
            max_steps=max_steps,
            controller_kw=controller_kw,
        )
        for k in range(n_scenarios)
    ]
    return fan_out(theorem1_run, items, jobs=jobs, use_ray=use_ray)


def theorem1_run(item: dict) -> dict:
    """One run of :func:`theorem1_sweep` (its row), from the scenario's own seed."""
    rng = np.random.default_rng(item["seed"])
    horizon = item["horizon"]
    sc = random_scenario(rng, acyclic=item["acyclic"])
    ctrl = KFilterBackstepping(sc, tau=item["tau"], allow_cyclic=not item["acyclic"], **item["controller_kw"])
    r = simulate(sc, ctrl, horizon=horizon, tol=item["tol"], rng=rng, max_steps=item["max_steps"])
    t0 = 2.0 * horizon / 3.0
    m = r.metrics(windows=((t0, None),), rms_window=(t0, None))
    ke = [key for key in m if key.startswith("max_err")][0]
    kr = [key for key in m if key.startswith("rms")][0]
    return dict(
        index=item["index"],
        n_agents=sc.n_agents,
        n_edges=sc.graph.n_edges,
        families="".join(a.family[0] for a in sc.agents),
        acyclic=sc.graph.is_acyclic(),
        depth=sc.graph.depth(),
        status=r.status,
        bounded=r.bounded,
        t_end=r.t_end,
        max_err_late=float(np.nanmax(m[ke])) if r.bounded else np.nan,
        rms_late=float(np.nanmax(m[kr])) if r.bounded else np.nan,
        max_u=float(np.nanmax(m["max_u"])),
        steps=r.total_steps,
        wall=r.wall_time,
    )
