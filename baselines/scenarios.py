"""Scenario specs: small TOML-friendly tables that build a :class:`mas_quant_env.Scenario`.

A spec is a dict; every key is optional::

    graph = "paper"          # paper | chain | ring | star | random   (topology presets)
    n_agents = 4             # for chain / ring / star / random (paper is 4 agents)
    graph_seed = 0           # for random
    manipulators = [1, 3]    # agent indices that use the manipulator family instead of ships
    manipulator = {damping = 0.5, inertia = 0.5, gravity = 2.0}
    disturbance = {kind = "paper", randomize_phase = true}
    quantizer = {kind = "hysteresis", rho = 0.2, epsilon = 0.6}
    reference = {kind = "paper", params = []}
    theta_spread = 0.2       # ... and any scalar Scenario field: y0_spread, dt, substeps,
                             #     horizon, state_bound, y0, x2_0

or a scenario file (``mas-quant-env train|evaluate --scenario FILE`` writes this key)::

    file = "my_system.toml"  # a Scenario file (mas_quant_env.scenario_file); the scalar and
                             # table keys above may follow and apply on top of it (a table
                             # merges into the file's: disturbance = {bound = 0.5})

or a task of the suite (``--task NAME`` writes this key; :mod:`mas_quant_env.tasks`)::

    task = "cyclic"          # paper | mixed | large | coarse | uncertain | cyclic; the scalar and
                             # table keys above may follow and apply on top of it, as for file

:func:`default_eval_scenarios` gives the generalization split used by the evaluation: the
training scenario and held-out variations (parameter draws, topology, mixed families).
"""

from __future__ import annotations

import copy

from mas_quant_env.disturbance import Disturbance
from mas_quant_env.models import AgentModel
from mas_quant_env.quantizer import QuantizerSpec
from mas_quant_env.reference import Reference
from mas_quant_env.scenario import Scenario, paper_ships
from mas_quant_env.scenario_file import load_scenario, on_top
from mas_quant_env.tasks import MANIPULATOR, TASK_NAMES, get_task
from mas_quant_env.topology import Graph

from .errors import ConfigError

GRAPHS = ("paper", "chain", "ring", "star", "random")
SPEC_KEYS = (
    "graph",
    "n_agents",
    "graph_seed",
    "manipulators",
    "manipulator",
    "disturbance",
    "quantizer",
    "reference",
    "file",
    "task",
)
PRESET_KEYS = ("graph", "n_agents", "graph_seed", "manipulators", "manipulator")  # not with "file" or "task"
SCALAR_FIELDS = ("theta_spread", "y0_spread", "dt", "substeps", "horizon", "state_bound", "y0", "x2_0")
#: spec keys that are Scenario fields given as tables, and the class that reads each
TABLE_FIELDS = {"disturbance": Disturbance, "quantizer": QuantizerSpec, "reference": Reference}
DEFAULT_MANIPULATOR = dict(MANIPULATOR)  # the `mixed` task's, and the held-out `mixed` column's


def build_graph(name: str, n_agents: int = 4, seed: int = 0) -> Graph:
    """A topology preset by name (see :data:`GRAPHS`)."""
    if name == "paper":
        if n_agents != 4:
            raise ConfigError(f'scenario.n_agents must be 4 for graph = "paper", got {n_agents}')
        return Graph.paper()
    if name == "random":
        return Graph.random(n_agents, seed)
    if name in ("chain", "ring", "star"):
        return getattr(Graph, name)(n_agents)
    raise ConfigError(f"scenario.graph must be one of {list(GRAPHS)}, got {name!r}")


def build_scenario(spec: dict | None = None) -> Scenario:
    """Build a validated Scenario from a spec (see the module docstring)."""
    spec = dict(spec or {})
    unknown = set(spec) - set(SPEC_KEYS) - set(SCALAR_FIELDS)
    if unknown:
        raise ConfigError(f"scenario: unknown key(s) {sorted(unknown)}; allowed: {sorted(SPEC_KEYS + SCALAR_FIELDS)}")
    if "file" in spec and "task" in spec:
        raise ConfigError("scenario: give either file or task, not both")
    if "file" in spec or "task" in spec:
        return _from_base(spec)
    n = spec.get("n_agents", 4)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"scenario.n_agents must be an integer >= 1, got {n!r}")
    try:
        graph = build_graph(spec.get("graph", "paper"), n, spec.get("graph_seed", 0))
        agents = list(paper_ships(n))
        manip = spec.get("manipulators", [])
        if not isinstance(manip, list) or not all(isinstance(i, int) and 0 <= i < n for i in manip):
            raise ConfigError(f"scenario.manipulators must be a list of agent indices in [0, {n - 1}], got {manip!r}")
        mp = {**DEFAULT_MANIPULATOR, **spec.get("manipulator", {})}
        if set(mp) != set(DEFAULT_MANIPULATOR):
            raise ConfigError(f"scenario.manipulator keys must be {sorted(DEFAULT_MANIPULATOR)}, got {sorted(mp)}")
        for i in manip:
            agents[i] = AgentModel.manipulator(mp["damping"], mp["inertia"], mp["gravity"])
        return Scenario(graph=graph, agents=tuple(agents), **_field_overrides(spec))
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"scenario spec {spec}: {exc}") from exc


def _field_overrides(spec: dict) -> dict:
    """The Scenario fields of a spec: tables in their plain-dict form, scalars as is."""
    kw = {k: (tuple(spec[k]) if k in ("y0", "x2_0") else spec[k]) for k in SCALAR_FIELDS if k in spec}
    kw.update({k: cls.from_dict(spec[k]) for k, cls in TABLE_FIELDS.items() if k in spec})
    return kw


def _from_base(spec: dict) -> Scenario:
    """The Scenario of ``scenario.file`` or ``scenario.task``, the spec's fields on top."""
    key = "file" if "file" in spec else "task"
    both = [k for k in PRESET_KEYS if k in spec]
    if both:
        raise ConfigError(f"scenario: {both} cannot be combined with scenario.{key} (the {key} defines the system)")
    if key == "task" and spec["task"] not in TASK_NAMES:
        raise ConfigError(f"scenario.task must be one of {list(TASK_NAMES)}, got {spec['task']!r}")
    if key == "file" and not isinstance(spec["file"], str):
        raise ConfigError(f"scenario.file must be a path (string), got {spec['file']!r}")
    try:
        scenario = get_task(spec["task"]).scenario if key == "task" else load_scenario(spec["file"])[0]
        # as in a scenario file with a task key: a table merges into the base's
        return on_top(scenario, {k: spec[k] for k in (*SCALAR_FIELDS, *TABLE_FIELDS) if k in spec})
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"scenario.{key}: {exc}") from exc


def default_eval_scenarios(train_spec: dict | None = None) -> dict[str, dict]:
    """The generalization split: column name -> scenario spec.

    - ``train``: the training scenario itself (new seeds).
    - ``params``: other parameter draws: theta scaled by U(0.6, 1.4), y_i(0) shifted by
      U(-0.3, 0.3), random disturbance phases.
    - ``topology``: the star preset instead of the training graph (chain if training used the
      star); both acyclic, so the K-filter design stays well-posed (errata E28).
    - ``mixed``: agents 1 and 3 replaced by single-link manipulators.

    A training spec built on a ``file`` or a ``task`` defines its own system and randomization:
    its split is ``train`` alone (the leaderboard's task x task matrix is the held-out test).
    """
    base = copy.deepcopy(train_spec or {})
    if "file" in base or "task" in base:
        return {"train": base}
    params = {
        **base,
        "theta_spread": 0.4,
        "y0_spread": 0.3,
        "disturbance": {**base.get("disturbance", {}), "randomize_phase": True},
    }
    topology = {**base, "graph": "chain" if base.get("graph") == "star" else "star"}
    mixed = {**base, "manipulators": [1, 3]}
    return {"train": base, "params": params, "topology": topology, "mixed": mixed}
