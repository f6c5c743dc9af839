"""Every bad configuration is refused at construction with the field's name.

A table of invalid configurations across Graph, AgentModel, Disturbance, Reference, the
quantizers, Scenario and Scenario.from_dict/from_json: each must raise ValueError or TypeError
at construction, and the message must name the field. Hypothesis tests then feed wrong-typed
values to every Scenario field and to every field of the parts, and check that nothing but a
ValueError/TypeError naming the field ever comes out.
"""

import json
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mas_quant_env import (
    AgentModel,
    BatchedSystem,
    Disturbance,
    Graph,
    QuantizerSpec,
    Reference,
    Scenario,
    consensus_tracking_v0,
)
from mas_quant_env.gym_vector_env import ConsensusTrackingVectorEnv
from mas_quant_env.quantizer import HysteresisQuantizer, LogarithmicQuantizer, UniformQuantizer
from mas_quant_env.scenario import MAX_STATE_BOUND, MAX_STEPS, MAX_SUBSTEPS

SHIP = AgentModel.ship(0.2, 0.1, 0.3)
G2 = [[0, 0], [1, 0]]  # 0 -> 1, agent 0 pinned below


def sc_dict(**changes):
    """The paper Scenario's dict with some entries changed."""
    return {**Scenario.paper().to_dict(), **changes}


# (id, thunk that must raise, text the message must contain)
CASES = (
    [
        # ---------------------------------------------------------------- Graph
        ("graph-ragged", lambda: Graph([[0, 1], [0]], [1, 0]), "adjacency"),
        ("graph-adj-str", lambda: Graph("abc", [1]), "adjacency"),
        ("graph-adj-none", lambda: Graph(None, [1]), "adjacency"),
        ("graph-adj-str-entry", lambda: Graph([[0, "1"], [0, 0]], [1, 0]), "adjacency"),
        ("graph-adj-none-entry", lambda: Graph([[0, None], [0, 0]], [1, 0]), "adjacency"),
        ("graph-adj-bool-entries", lambda: Graph([[0, True], [False, 0]], [1, 0]), "adjacency"),
        ("graph-adj-bool-array", lambda: Graph(np.zeros((2, 2), bool), [1, 0]), "adjacency"),
        ("graph-adj-complex", lambda: Graph([[0, 1j], [0, 0]], [1, 0]), "adjacency"),
        ("graph-adj-dict", lambda: Graph({"a": 1}, [1]), "adjacency"),
        ("graph-adj-not-square", lambda: Graph(np.zeros((2, 3)), [1, 0]), "adjacency"),
        ("graph-adj-1d", lambda: Graph(np.zeros(3), [1, 0, 0]), "adjacency"),
        ("graph-adj-empty", lambda: Graph(np.zeros((0, 0)), []), "adjacency"),
        ("graph-weight-1e40", lambda: Graph([[0, 0], [1e40, 0]], [1, 0]), "adjacency"),
        ("graph-weight-above-limit", lambda: Graph([[0, 0], [1e6 * 1.01, 0]], [1, 0]), "adjacency"),
        ("graph-weight-inf", lambda: Graph([[0, 0], [np.inf, 0]], [1, 0]), "adjacency"),
        ("graph-weight-negative", lambda: Graph([[0, 0], [-1, 0]], [1, 0]), "adjacency"),
        ("graph-self-loop", lambda: Graph([[1, 0], [1, 0]], [1, 0]), "adjacency"),
        ("graph-weight-huge-int", lambda: Graph([[0, 0], [10**400, 0]], [1, 0]), "adjacency"),
        ("graph-pin-1e300", lambda: Graph(G2, [1e300, 0]), "pinning"),
        ("graph-pin-nan", lambda: Graph(G2, [np.nan, 0]), "pinning"),
        ("graph-pin-negative", lambda: Graph(G2, [-1, 0]), "pinning"),
        ("graph-pin-shape", lambda: Graph(G2, [1, 0, 0]), "pinning"),
        ("graph-pin-2d", lambda: Graph(G2, [[1, 0]]), "pinning"),
        ("graph-pin-str", lambda: Graph(G2, "10"), "pinning"),
        ("graph-pin-bools", lambda: Graph(G2, [True, False]), "pinning"),
        ("graph-unpinned", lambda: Graph(G2, [0, 0]), "pinning"),
        ("graph-unreachable", lambda: Graph([[0, 0], [0, 0]], [1, 0]), "pinning"),
        ("chain-bool", lambda: Graph.chain(True), "n"),
        ("chain-float", lambda: Graph.chain(2.0), "number of agents"),
        ("chain-str", lambda: Graph.chain("3"), "number of agents"),
        ("chain-zero", lambda: Graph.chain(0), "number of agents"),
        ("ring-one", lambda: Graph.ring(1), "number of agents"),
        ("star-huge", lambda: Graph.star(10**9), "number of agents"),
        ("random-too-many", lambda: Graph.random(5000, 0), "number of agents"),
        ("random-degree-str", lambda: Graph.random(5, 0, mean_in_degree="2"), "mean_in_degree"),
        ("random-degree-high", lambda: Graph.random(5, 0, mean_in_degree=10), "mean_in_degree"),
        ("random-degree-nan", lambda: Graph.random(5, 0, mean_in_degree=np.nan), "mean_in_degree"),
        ("random-acyclic-str", lambda: Graph.random(5, 0, acyclic="yes"), "acyclic"),
        ("random-pinned-zero", lambda: Graph.random(5, 0, n_pinned=0), "n_pinned"),
        ("random-pinned-bool", lambda: Graph.random(5, 0, n_pinned=True), "n_pinned"),
        ("random-pinned-many", lambda: Graph.random(5, 0, n_pinned=6), "n_pinned"),
        ("random-rng-str", lambda: Graph.random(5, "seed"), "rng"),
        ("random-rng-negative", lambda: Graph.random(5, -1), "rng"),
        ("edges-float-index", lambda: Graph.from_edges(3, [(0, 1.5)], [0]), "edge"),
        ("edges-triple", lambda: Graph.from_edges(3, [(0, 1, 2)], [0]), "edges"),
        ("edges-str", lambda: Graph.from_edges(3, "01", [0]), "edges"),
        ("edges-int", lambda: Graph.from_edges(3, 5, [0]), "edges"),
        ("edges-outside", lambda: Graph.from_edges(3, [(0, 3)], [0]), "edge"),
        ("edges-weight-big", lambda: Graph.from_edges(2, [(0, 1)], [0], weights=[1e7]), "weights"),
        ("edges-weight-str", lambda: Graph.from_edges(2, [(0, 1)], [0], weights=["a"]), "weights"),
        ("edges-weight-count", lambda: Graph.from_edges(2, [(0, 1)], [0], weights=[1, 2]), "weights"),
        ("edges-pinned-outside", lambda: Graph.from_edges(3, [(0, 1), (1, 2)], [5]), "pinned"),
        ("edges-pinned-int", lambda: Graph.from_edges(3, [(0, 1), (1, 2)], 0), "pinned"),
        ("edges-pinned-float", lambda: Graph.from_edges(3, [(0, 1), (1, 2)], [0.0]), "pinned"),
        ("edges-gain-zero", lambda: Graph.from_edges(2, [(0, 1)], [0], pinning_gain=0), "pinning_gain"),
        ("edges-gain-bool", lambda: Graph.from_edges(2, [(0, 1)], [0], pinning_gain=True), "pinning_gain"),
        ("edges-gain-big", lambda: Graph.from_edges(2, [(0, 1)], [0], pinning_gain=1e9), "pinning_gain"),
        ("graph-dict-list", lambda: Graph.from_dict([]), "Graph"),
        ("graph-dict-missing", lambda: Graph.from_dict({"adjacency": [[0]]}), "pinning"),
        ("graph-dict-unknown", lambda: Graph.from_dict({"adjacency": [[0]], "pinning": [1], "nodes": 1}), "nodes"),
        # ---------------------------------------------------------------- AgentModel
        ("agent-family-unknown", lambda: AgentModel("rocket", (1, 2, 3)), "family"),
        ("agent-family-list", lambda: AgentModel(["ship"], (1, 2, 3)), "family"),
        ("agent-family-none", lambda: AgentModel(None, (1, 2, 3)), "family"),
        ("agent-theta-short", lambda: AgentModel("ship", (1, 2)), "theta"),
        ("agent-theta-str", lambda: AgentModel("ship", "123"), "theta"),
        ("agent-theta-scalar", lambda: AgentModel("ship", 1.0), "theta"),
        ("agent-theta-2d", lambda: AgentModel("ship", [[1, 2, 3]]), "theta"),
        ("agent-theta-bool", lambda: AgentModel("ship", (1, True, 3)), "theta"),
        ("agent-theta-none", lambda: AgentModel("ship", (1, None, 3)), "theta"),
        ("agent-theta-nan", lambda: AgentModel("ship", (1, np.nan, 3)), "theta"),
        ("agent-theta-big", lambda: AgentModel("ship", (1, 1e7, 3)), "theta"),
        ("agent-phi-str", lambda: AgentModel("ship", (1, 2, 3), phi="1"), "phi"),
        ("agent-phi-bool", lambda: AgentModel("ship", (1, 2, 3), phi=True), "phi"),
        ("agent-phi-none", lambda: AgentModel("ship", (1, 2, 3), phi=None), "phi"),
        ("agent-phi-zero", lambda: AgentModel("ship", (1, 2, 3), phi=0.0), "phi"),
        ("agent-phi-tiny", lambda: AgentModel("ship", (1, 2, 3), phi=1e-9), "phi"),
        ("agent-phi-inf", lambda: AgentModel("ship", (1, 2, 3), phi=np.inf), "phi"),
        ("agent-phi-complex", lambda: AgentModel("ship", (1, 2, 3), phi=1 + 1j), "phi"),
        ("ship-omega-str", lambda: AgentModel.ship("0.2", 0.1, 0.3), "omega"),
        ("manipulator-inertia-zero", lambda: AgentModel.manipulator(0.5, 0.0, 1.0), "inertia"),
        ("manipulator-inertia-str", lambda: AgentModel.manipulator(0.5, "2", 1.0), "inertia"),
        ("manipulator-damping-none", lambda: AgentModel.manipulator(None, 2.0, 1.0), "damping"),
        ("agent-dict-missing", lambda: AgentModel.from_dict({"family": "ship"}), "theta"),
        ("agent-dict-unknown", lambda: AgentModel.from_dict({"family": "ship", "theta": [1, 2, 3], "mass": 1}), "mass"),
        ("agent-dict-list", lambda: AgentModel.from_dict(["ship", [1, 2, 3]]), "AgentModel"),
        # ---------------------------------------------------------------- Disturbance
        ("dist-kind-unknown", lambda: Disturbance("wind"), "kind"),
        ("dist-kind-int", lambda: Disturbance(3), "kind"),
        ("dist-kind-list", lambda: Disturbance(["paper"]), "kind"),
        ("dist-bound-negative", lambda: Disturbance(bound=-1), "bound"),
        ("dist-bound-str", lambda: Disturbance(bound="0.5"), "bound"),
        ("dist-bound-bool", lambda: Disturbance(bound=True), "bound"),
        ("dist-bound-big", lambda: Disturbance(bound=1e7), "bound"),
        ("dist-bound-nan", lambda: Disturbance(bound=np.nan), "bound"),
        ("dist-modes-bool", lambda: Disturbance(n_modes=True), "n_modes"),
        ("dist-modes-float", lambda: Disturbance(n_modes=2.0), "n_modes"),
        ("dist-modes-zero", lambda: Disturbance(n_modes=0), "n_modes"),
        ("dist-modes-huge", lambda: Disturbance(n_modes=10**8), r"n_modes.*GiB"),
        ("dist-freq-zero", lambda: Disturbance(max_frequency=0), "max_frequency"),
        ("dist-freq-str", lambda: Disturbance(max_frequency="3"), "max_frequency"),
        ("dist-freq-huge", lambda: Disturbance(max_frequency=1e9), "max_frequency"),
        ("dist-phase-str", lambda: Disturbance(randomize_phase="false"), "randomize_phase"),
        ("dist-phase-int", lambda: Disturbance(randomize_phase=0), "randomize_phase"),
        ("dist-phase-none", lambda: Disturbance(randomize_phase=None), "randomize_phase"),
        ("dist-dict-phase-str", lambda: Disturbance.from_dict({"randomize_phase": "false"}), "randomize_phase"),
        ("dist-dict-str", lambda: Disturbance.from_dict("paper"), "Disturbance"),
        ("dist-dict-unknown", lambda: Disturbance.from_dict({"amplitude": 1}), "amplitude"),
        # ---------------------------------------------------------------- Reference
        ("ref-kind-unknown", lambda: Reference("ramp"), "kind"),
        ("ref-kind-int", lambda: Reference(1), "kind"),
        ("ref-sin-1e308", lambda: Reference.sinusoid(1e308, 1e308), "params"),
        ("ref-sin-ddot-too-big", lambda: Reference.sinusoid(1e10, 1e3), "params"),
        ("ref-sin-str", lambda: Reference.sinusoid("1"), "params"),
        ("ref-sin-bool", lambda: Reference.sinusoid(True), "params"),
        ("ref-sin-none", lambda: Reference.sinusoid(None), "params"),
        ("ref-sin-nan", lambda: Reference.sinusoid(np.nan), "params"),
        ("ref-sin-phase-huge", lambda: Reference.sinusoid(1.0, 1.0, 1e300), "params"),
        ("ref-const-big", lambda: Reference.constant(1e16), "params"),
        ("ref-const-list", lambda: Reference.constant([1, 2]), "params"),
        ("ref-params-scalar", lambda: Reference("constant", 0.5), "params"),
        ("ref-params-count", lambda: Reference("paper", (1.0,)), "params"),
        ("ref-step-duration-zero", lambda: Reference.smooth_step(duration=0), "duration"),
        ("ref-step-duration-tiny", lambda: Reference.smooth_step(0, 1, 0, 1e-300), "params"),
        ("ref-fn-not-custom", lambda: Reference("paper", fn=np.sin), "fn"),
        ("ref-custom-not-callable", lambda: Reference.custom(3), "fn"),
        ("ref-custom-one-output", lambda: Reference.custom(lambda t: t), "fn"),
        ("ref-custom-nan", lambda: Reference.custom(lambda t: (t, t, t * np.nan)), "fn"),
        ("ref-custom-raises", lambda: Reference.custom(lambda t: 1 / 0), "fn"),
        ("ref-custom-strings", lambda: Reference.custom(lambda t: ("a", "b", "c")), "fn"),
        ("ref-dict-params-str", lambda: Reference.from_dict({"kind": "sinusoid", "params": "1234"}), "params"),
        ("ref-dict-list", lambda: Reference.from_dict(["paper"]), "Reference"),
        ("ref-dict-unknown", lambda: Reference.from_dict({"kind": "paper", "fn": 1}), "fn"),
        # ---------------------------------------------------------------- quantizers
        ("q-kind-unknown", lambda: QuantizerSpec("mu-law"), "kind"),
        ("q-kind-list", lambda: QuantizerSpec(["hysteresis"]), "kind"),
        ("q-rho-bool", lambda: QuantizerSpec(rho=True), "rho"),
        ("q-rho-str", lambda: QuantizerSpec(rho="0.2"), "rho"),
        ("q-rho-none", lambda: QuantizerSpec(rho=None), "rho"),
        ("q-rho-zero", lambda: QuantizerSpec(rho=0), "rho"),
        ("q-rho-big", lambda: QuantizerSpec(rho=1e13), "rho"),
        ("q-rho-inf", lambda: QuantizerSpec(rho=np.inf), "rho"),
        ("q-eps-one", lambda: QuantizerSpec(epsilon=1.0), "epsilon"),
        ("q-eps-zero", lambda: QuantizerSpec(epsilon=0), "epsilon"),
        ("q-eps-bool", lambda: QuantizerSpec(epsilon=True), "epsilon"),
        ("q-eps-near-one", lambda: QuantizerSpec(epsilon=1 - 1e-12), "epsilon"),
        ("q-eps-str", lambda: QuantizerSpec(epsilon="0.6"), "epsilon"),
        ("q-step-zero", lambda: QuantizerSpec("uniform", step=0), "step"),
        ("q-step-tiny", lambda: QuantizerSpec("uniform", step=1e-13), "step"),
        ("q-step-list", lambda: QuantizerSpec("uniform", step=[0.1]), "step"),
        ("hysteresis-rho-negative", lambda: HysteresisQuantizer(rho=-1), "rho"),
        ("logarithmic-eps-two", lambda: LogarithmicQuantizer(epsilon=2), "epsilon"),
        ("uniform-step-str", lambda: UniformQuantizer("0.1"), "step"),
        ("q-dict-unknown", lambda: QuantizerSpec.from_dict({"levels": 3}), "levels"),
        ("q-dict-none", lambda: QuantizerSpec.from_dict(None), "quantizer"),
        # ---------------------------------------------------------------- Scenario
        ("sc-dt-1e-300", lambda: Scenario(dt=1e-300), "dt"),
        ("sc-dt-zero", lambda: Scenario(dt=0), "dt"),
        ("sc-dt-negative", lambda: Scenario(dt=-1), "dt"),
        ("sc-dt-nan", lambda: Scenario(dt=np.nan), "dt"),
        ("sc-dt-inf", lambda: Scenario(dt=np.inf), "dt"),
        ("sc-dt-bool", lambda: Scenario(dt=True), "dt"),
        ("sc-dt-str", lambda: Scenario(dt="0.01"), "dt"),
        ("sc-dt-none", lambda: Scenario(dt=None), "dt"),
        ("sc-dt-complex", lambda: Scenario(dt=0.01 + 0j), "dt"),
        ("sc-horizon-below-dt", lambda: Scenario(dt=0.01, horizon=0.005), "horizon"),
        ("sc-horizon-steps-overflow", lambda: Scenario(horizon=1e308, dt=1e-9), "horizon"),
        ("sc-horizon-too-many-steps", lambda: Scenario(horizon=MAX_STEPS * 1e-3 * 1.5, dt=1e-3), "horizon"),
        ("sc-horizon-inf", lambda: Scenario(horizon=np.inf), "horizon"),
        ("sc-horizon-zero", lambda: Scenario(horizon=0), "horizon"),
        ("sc-horizon-bool", lambda: Scenario(horizon=True), "horizon"),
        ("sc-horizon-str", lambda: Scenario(horizon="30"), "horizon"),
        ("sc-substeps-huge", lambda: Scenario(substeps=10**9), r"substeps.*GiB"),
        ("sc-substeps-limit", lambda: Scenario(substeps=MAX_SUBSTEPS + 1), "substeps"),
        ("sc-substeps-zero", lambda: Scenario(substeps=0), "substeps"),
        ("sc-substeps-float", lambda: Scenario(substeps=2.0), "substeps"),
        ("sc-substeps-bool", lambda: Scenario(substeps=True), "substeps"),
        ("sc-substeps-str", lambda: Scenario(substeps="2"), "substeps"),
        ("sc-theta-spread-one", lambda: Scenario(theta_spread=1.0), "theta_spread"),
        ("sc-theta-spread-negative", lambda: Scenario(theta_spread=-0.1), "theta_spread"),
        ("sc-theta-spread-bool", lambda: Scenario(theta_spread=True), "theta_spread"),
        ("sc-theta-spread-nan", lambda: Scenario(theta_spread=np.nan), "theta_spread"),
        ("sc-y0-spread-negative", lambda: Scenario(y0_spread=-0.1), "y0_spread"),
        ("sc-y0-spread-above-bound", lambda: Scenario(y0_spread=2e6), "y0_spread"),
        ("sc-y0-spread-reaches-bound", lambda: Scenario(state_bound=1.0, y0_spread=0.6), "y0_spread"),
        ("sc-y0-spread-str", lambda: Scenario(y0_spread="0"), "y0_spread"),
        ("sc-y0-spread-inf", lambda: Scenario(y0_spread=np.inf), "y0_spread"),
        ("sc-bound-zero", lambda: Scenario(state_bound=0), "state_bound"),
        ("sc-bound-1e300", lambda: Scenario(state_bound=1e300), "state_bound"),
        ("sc-bound-above-limit", lambda: Scenario(state_bound=MAX_STATE_BOUND * 2), "state_bound"),
        ("sc-bound-bool", lambda: Scenario(state_bound=True), "state_bound"),
        ("sc-bound-str", lambda: Scenario(state_bound="1e6"), "state_bound"),
        ("sc-bound-none", lambda: Scenario(state_bound=None), "state_bound"),
        ("sc-bound-below-y0", lambda: Scenario(state_bound=0.3), "y0"),
        ("sc-y0-2x2", lambda: Scenario(y0=[[0.1, 0.2], [0.3, 0.4]]), "y0"),
        ("sc-y0-scalar", lambda: Scenario(y0=0.5), "y0"),
        ("sc-y0-scalar-one-agent", lambda: Scenario(graph=Graph.chain(1), y0=0.5), "y0"),
        ("sc-y0-str", lambda: Scenario(y0="0.1"), "y0"),
        ("sc-y0-bool-entry", lambda: Scenario(y0=(0.1, 0.2, True, 0.4)), "y0"),
        ("sc-y0-none-entry", lambda: Scenario(y0=(0.1, None, 0.3, 0.4)), "y0"),
        ("sc-y0-short", lambda: Scenario(y0=(0.1, 0.2)), "y0"),
        ("sc-y0-outside-bound", lambda: Scenario(y0=(0.1, 0.2, 0.3, 2e6)), "y0"),
        ("sc-y0-dict", lambda: Scenario(y0={"a": 1}), "y0"),
        ("sc-x2-inf", lambda: Scenario(x2_0=(0, 0, np.inf, 0)), "x2_0"),
        ("sc-x2-scalar", lambda: Scenario(x2_0=0.0), "x2_0"),
        ("sc-x2-str-entries", lambda: Scenario(x2_0=["a"] * 4), "x2_0"),
        ("sc-x2-complex", lambda: Scenario(x2_0=[1j] * 4), "x2_0"),
        ("sc-agents-str", lambda: Scenario(agents="ship"), "agents"),
        ("sc-agents-int", lambda: Scenario(agents=5), "agents"),
        ("sc-agents-count", lambda: Scenario(agents=(SHIP,)), "agents"),
        ("sc-agents-strs", lambda: Scenario(agents=("ship",) * 4), "agents"),
        ("sc-agents-dicts", lambda: Scenario(agents=[SHIP.to_dict()] * 4), "agents"),
        ("sc-graph-array", lambda: Scenario(graph=np.eye(4)), "graph"),
        ("sc-graph-str", lambda: Scenario(graph="paper"), "graph"),
        ("sc-graph-none", lambda: Scenario(graph=None), "graph"),
        ("sc-reference-str", lambda: Scenario(reference="paper"), "reference"),
        ("sc-disturbance-none", lambda: Scenario(disturbance=None), "disturbance"),
        ("sc-quantizer-str", lambda: Scenario(quantizer="hysteresis"), "quantizer"),
        ("sc-paper-ydot-str", lambda: Scenario.paper(ydot_zero="yes"), "ydot_zero"),
        ("sc-replace-unknown", lambda: Scenario().replace(tau=3), "tau"),
        # ---------------------------------------------------------------- from_dict / from_json
        ("dict-list", lambda: Scenario.from_dict([]), "Scenario"),
        ("dict-none", lambda: Scenario.from_dict(None), "Scenario"),
        ("dict-unknown-key", lambda: Scenario.from_dict({"tau": 6}), "tau"),
        ("dict-graph-preset-name", lambda: Scenario.from_dict({"graph": "paper"}), "graph"),
        (
            "dict-graph-ragged",
            lambda: Scenario.from_dict({"graph": {"adjacency": [[0, 1], [0]], "pinning": [1, 0]}}),
            "adjacency",
        ),
        ("dict-graph-missing-pinning", lambda: Scenario.from_dict({"graph": {"adjacency": [[0]]}}), "pinning"),
        ("dict-agents-str", lambda: Scenario.from_dict({"agents": "ship"}), "agents"),
        ("dict-agents-missing-theta", lambda: Scenario.from_dict({"agents": [{"family": "ship"}] * 4}), "theta"),
        ("dict-agents-ints", lambda: Scenario.from_dict({"agents": [1, 2, 3, 4]}), "agents"),
        ("dict-reference-str", lambda: Scenario.from_dict({"reference": "paper"}), "reference"),
        (
            "dict-reference-huge",
            lambda: Scenario.from_dict({"reference": {"kind": "sinusoid", "params": [1e308, 1e308, 0, 0]}}),
            "params",
        ),
        (
            "dict-dist-phase-str",
            lambda: Scenario.from_dict(sc_dict(disturbance={"randomize_phase": "false"})),
            "randomize_phase",
        ),
        ("dict-dist-modes-bool", lambda: Scenario.from_dict({"disturbance": {"n_modes": True}}), "n_modes"),
        ("dict-q-rho-str", lambda: Scenario.from_dict({"quantizer": {"rho": "0.2"}}), "rho"),
        ("dict-y0-2x2", lambda: Scenario.from_dict(sc_dict(y0=[[0.1, 0.2], [0.3, 0.4]])), "y0"),
        ("dict-y0-scalar", lambda: Scenario.from_dict({"y0": 0.5}), "y0"),
        ("dict-dt-bool", lambda: Scenario.from_dict({"dt": True}), "dt"),
        ("json-list", lambda: Scenario.from_json("[]"), "Scenario"),
        ("json-number", lambda: Scenario.from_json("3"), "Scenario"),
        ("json-string", lambda: Scenario.from_json('"paper"'), "Scenario"),
        ("json-null", lambda: Scenario.from_json("null"), "Scenario"),
        ("json-broken", lambda: Scenario.from_json("{"), "JSON"),
        ("json-bad-bytes", lambda: Scenario.from_json(b"\xff\xfe\x00"), "JSON"),
        ("json-not-text", lambda: Scenario.from_json(None), "from_json"),
        ("json-dt-nan", lambda: Scenario.from_json('{"dt": NaN}'), "dt"),
        ("json-substeps-float", lambda: Scenario.from_json('{"substeps": 1e9}'), "substeps"),
        (
            "json-phase-str",
            lambda: Scenario.from_json('{"disturbance": {"randomize_phase": "false"}}'),
            "randomize_phase",
        ),
        ("json-phase-int", lambda: Scenario.from_json('{"disturbance": {"randomize_phase": 1}}'), "randomize_phase"),
        ("json-graph-str", lambda: Scenario.from_json('{"graph": "paper"}'), "graph"),
        ("json-bound-1e300", lambda: Scenario.from_json('{"state_bound": 1e300}'), "state_bound"),
        ("json-horizon-overflow", lambda: Scenario.from_json('{"horizon": 1e308, "dt": 1e-9}'), "horizon"),
        ("json-y0-true", lambda: Scenario.from_json('{"y0": [0.1, true, 0.3, 0.4]}'), "y0"),
        (
            "json-weight-1e40",
            lambda: Scenario.from_json(json.dumps({"graph": {"adjacency": [[0, 0], [1e40, 0]], "pinning": [1, 0]}})),
            "adjacency",
        ),
    ]
    + [  # ---------------------------------------------------------------- env keywords, batch sizes
        (f"env-{name}", (lambda kw: lambda: consensus_tracking_v0.parallel_env(**kw))(kw), field)
        for name, kw, field in [
            ("u_max-0", {"u_max": 0}, "u_max"),
            ("u_max-neg", {"u_max": -1}, "u_max"),
            ("u_max-inf", {"u_max": float("inf")}, "u_max"),
            ("u_max-true", {"u_max": True}, "u_max"),
            ("u_max-str", {"u_max": "10"}, "u_max"),
            ("u_max-1e300", {"u_max": 1e300}, "u_max"),
            ("max_cycles-0", {"max_cycles": 0}, "max_cycles"),
            ("max_cycles-float", {"max_cycles": 10.0}, "max_cycles"),
            ("max_cycles-huge", {"max_cycles": 10**30}, "max_cycles"),
            ("max_cycles-true", {"max_cycles": True}, "max_cycles"),
            ("observation-full", {"observation": "full"}, "observation"),
            ("observation-none", {"observation": None}, "observation"),
            ("history-neg", {"history": -1}, "history"),
            ("history-huge", {"history": 10**6}, "history"),
            ("history-float", {"history": 1.0}, "history"),
            ("history_signal", {"history_signal": "x2"}, "history_signal"),
            ("input_weight-neg", {"input_weight": -1.0}, "input_weight"),
            ("tracking_weight-nan", {"tracking_weight": float("nan")}, "tracking_weight"),
            ("tracking_weight-str", {"tracking_weight": "1"}, "tracking_weight"),
            ("reward", {"reward": "sparse"}, "reward"),
            ("action_repeat-0", {"action_repeat": 0}, "action_repeat"),
            ("action_repeat-huge", {"action_repeat": 10**5}, "action_repeat"),
            ("render_mode", {"render_mode": "ansi"}, "render_mode"),
            ("unknown", {"bogus": 1}, "bogus"),
            ("scenario-str", {"scenario": "paper"}, "scenario"),
            ("state_bound-float32", {"state_bound": 1e300}, "state_bound"),
            ("graph-preset-name", {"graph": "paper"}, "graph"),
        ]
    ]
    + [
        ("batch-true", lambda: BatchedSystem(Scenario(), True), "batch_size"),
        ("batch-0", lambda: BatchedSystem(Scenario(), 0), "batch_size"),
        ("batch-float", lambda: BatchedSystem(Scenario(), 2.0), "batch_size"),
        ("batch-huge", lambda: BatchedSystem(Scenario(), 10**9), "batch_size.*GiB"),
        ("vecenv-batch-huge", lambda: _vec_env(10**8), "batch_size.*GiB"),
        ("vecenv-batch-str", lambda: _vec_env("4"), "batch_size"),
        ("vecenv-render", lambda: _vec_env(2, render_mode="human"), "render_mode"),
        ("gym-vector-num_envs", lambda: ConsensusTrackingVectorEnv(0), "num_envs"),
        ("gym-vector-max_episode_steps", lambda: ConsensusTrackingVectorEnv(2, max_episode_steps=0), "max_cycles"),
    ]
)


def _vec_env(b, **kw):
    from mas_quant_env.vec_env import ConsensusVecEnv

    return ConsensusVecEnv(b, **kw)


def test_table_is_large_and_unique():
    ids = [c[0] for c in CASES]
    assert len(ids) >= 100 and len(set(ids)) == len(ids)


@pytest.mark.parametrize("thunk, field", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_invalid_configuration_refused(thunk, field):
    with pytest.raises((ValueError, TypeError)) as info:
        thunk()
    assert re.search(field, str(info.value)), str(info.value)
    assert "\n" not in str(info.value)  # one line


def test_type_errors_are_also_value_errors():
    """Wrong types raise a TypeError that ``except ValueError`` also catches (as before)."""
    with pytest.raises(TypeError, match="dt") as info:
        Scenario(dt="0.01")
    assert isinstance(info.value, ValueError)


# ---------------------------------------------------------------------------- valid edges
def test_limits_themselves_are_accepted():
    sc = Scenario(
        dt=1e-9,
        horizon=1e-9,
        substeps=MAX_SUBSTEPS,
        state_bound=MAX_STATE_BOUND,
        graph=Graph([[0, 0], [1e6, 0]], [1e6, 0]),
        y0=(0.0, 0.0),
        reference=Reference.sinusoid(1e5, 1e5),
        theta_spread=0.99,
        disturbance=Disturbance("random", bound=1e6, n_modes=1024, max_frequency=1e6),
    )
    assert sc.max_steps == 1 and sc.substeps == MAX_SUBSTEPS
    assert Scenario(dt=1e-3, horizon=MAX_STEPS * 1e-3).max_steps == MAX_STEPS
    QuantizerSpec(rho=1e-300, epsilon=1 - 1e-9)
    QuantizerSpec("uniform", step=1e-12)
    AgentModel("ship", (1e6, -1e6, 0.0), phi=-1e-6)


def test_numpy_scalars_and_containers_still_accepted():
    sc = Scenario(
        dt=np.float32(0.02),
        substeps=np.int64(3),
        horizon=np.float64(2.0),
        y0=np.array([0.1, 0.2, 0.3, 0.4]),
        x2_0=[0, 0, 0, 1],
        agents=[SHIP] * 4,
        disturbance=Disturbance(n_modes=np.int8(2), randomize_phase=np.bool_(True)),
    )
    assert sc.substeps == 3 and type(sc.substeps) is int and sc.x2_0 == (0.0, 0.0, 0.0, 1.0)
    assert sc.disturbance.randomize_phase is True and type(sc.disturbance.n_modes) is int
    assert Scenario.from_json(sc.to_json()) == sc
    assert Graph.chain(np.int64(3)).n_agents == 3
    g = Graph.from_edges(2, [np.array([0, 1])], [np.int64(0)], weights=np.array([2.0]))
    assert g.adjacency[1, 0] == 2.0
    assert Scenario.from_dict({"graph": Graph.chain(2)}).n_agents == 2  # objects pass through


# ---------------------------------------------------------------------------- hypothesis
WRONG_SCALARS = st.one_of(
    st.text(max_size=5),
    st.none(),
    st.booleans(),
    st.complex_numbers(allow_nan=False),
    st.lists(st.floats(), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    st.binary(max_size=3),
    st.just(object()),
    st.just(np.bool_(True)),
    st.just(np.array([0.1, 0.2])),
    st.just(np.array("x")),
)
WRONG_VECTORS = st.one_of(
    st.text(max_size=5),
    st.booleans(),
    st.floats(),
    st.integers(),
    st.complex_numbers(),
    st.lists(st.text(max_size=2), min_size=4, max_size=4),
    st.lists(st.lists(st.floats(-1, 1), min_size=2, max_size=2), min_size=2, max_size=2),
    st.lists(st.one_of(st.none(), st.booleans(), st.text(max_size=1)), min_size=4, max_size=4),
    st.lists(st.floats(-1, 1), min_size=0, max_size=3),
    st.dictionaries(st.text(max_size=2), st.floats()),
    st.just(object()),
)
WRONG_PARTS = st.one_of(
    WRONG_SCALARS, st.integers(), st.floats(), st.just(np.eye(4)), st.just(Scenario), st.just(AgentModel.ship(1, 1, 1))
)
WRONG_AGENTS = st.one_of(
    st.text(max_size=5),
    st.booleans(),
    st.floats(),
    st.integers(),
    st.complex_numbers(),
    st.lists(
        st.one_of(st.text(max_size=3), st.integers(), st.none(), st.just({"family": "ship"})), min_size=1, max_size=5
    ),
    st.dictionaries(st.text(max_size=2), st.floats()),
    st.just(object()),
)
FIELD_VALUES = {
    "graph": WRONG_PARTS,
    "reference": WRONG_PARTS,
    "disturbance": WRONG_PARTS,
    "quantizer": WRONG_PARTS,
    "agents": WRONG_AGENTS,
    "y0": WRONG_VECTORS,
    "x2_0": WRONG_VECTORS,
    "dt": WRONG_SCALARS,
    "substeps": st.one_of(WRONG_SCALARS, st.floats()),
    "horizon": WRONG_SCALARS,
    "theta_spread": WRONG_SCALARS,
    "y0_spread": WRONG_SCALARS,
    "state_bound": WRONG_SCALARS,
}


def _refused(thunk, field):
    try:
        thunk()
    except (ValueError, TypeError) as e:
        assert field in str(e), f"message does not name {field!r}: {e}"
        return
    raise AssertionError(f"accepted a wrong {field!r}")


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_wrong_typed_scenario_fields_name_the_field(data):
    field = data.draw(st.sampled_from(sorted(FIELD_VALUES)))
    value = data.draw(FIELD_VALUES[field])
    _refused(lambda: Scenario(**{field: value}), field)


def test_every_scenario_field_is_fuzzed():
    import dataclasses

    assert set(FIELD_VALUES) == {f.name for f in dataclasses.fields(Scenario)}


ANY = st.one_of(
    st.text(max_size=4),
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(),
    st.complex_numbers(),
    st.lists(st.one_of(st.floats(), st.text(max_size=1)), max_size=4),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
    st.just(object()),
)
PART_FIELDS = [
    (Disturbance, {}, ("kind", "bound", "n_modes", "max_frequency", "randomize_phase")),
    (QuantizerSpec, {}, ("kind", "rho", "epsilon", "step")),
    (AgentModel, {"family": "ship", "theta": (1, 2, 3)}, ("family", "theta", "phi")),
    (Reference, {"kind": "sinusoid", "params": (1, 1, 0, 0)}, ("kind", "params")),
    (Graph, {"adjacency": G2, "pinning": [1, 0]}, ("adjacency", "pinning")),
]


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(PART_FIELDS), st.data())
def test_any_value_for_a_part_field_constructs_or_names_the_field(part, data):
    cls, base, fields = part
    field = data.draw(st.sampled_from(fields))
    value = data.draw(ANY)
    try:
        obj = cls(**{**base, field: value})
    except (ValueError, TypeError) as e:
        assert field in str(e), f"{cls.__name__}.{field}={value!r}: {e}"
    else:  # accepted: then it round-trips and is a valid part of a Scenario
        again = cls.from_dict(obj.to_dict())
        assert again == obj


@settings(max_examples=300, deadline=None)
@given(
    st.sampled_from(
        [
            "graph",
            "agents",
            "reference",
            "disturbance",
            "quantizer",
            "y0",
            "x2_0",
            "dt",
            "substeps",
            "horizon",
            "theta_spread",
            "y0_spread",
            "state_bound",
        ]
    ),
    st.recursive(
        st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=3)),
        lambda c: st.one_of(st.lists(c, max_size=4), st.dictionaries(st.text(max_size=8), c, max_size=3)),
        max_leaves=8,
    ),
)
def test_json_values_never_escape_as_other_errors(field, value):
    """Any JSON value for any key: a Scenario, or a ValueError/TypeError (never KeyError etc.)."""
    try:
        text = json.dumps({field: value})
    except ValueError:
        return
    try:
        Scenario.from_json(text)
    except (ValueError, TypeError) as e:
        assert field in str(e) or "Scenario" in str(e), str(e)


def test_message_helpers():
    from mas_quant_env._checks import interval, nbytes, num

    assert nbytes(100) == "100 B" and nbytes(3e9) == "2.79 GiB" and nbytes(2**70) == "1.05e+06 PiB"
    assert num(1e6) == "1e6" and num(1 - 1e-9) == "0.999999999" and num(10**12) == "1e12"
    assert interval(0, 1, low_open=True) == "in (0, 1]" and interval(1e-9) == ">= 1e-9"


def test_zero_d_numeric_arrays_are_numbers():
    sc = Scenario(dt=np.asarray(0.02), substeps=np.asarray(3), horizon=np.asarray(1.0))
    assert (sc.dt, sc.substeps, sc.horizon) == (0.02, 3, 1.0) and type(sc.substeps) is int
    with pytest.raises(TypeError, match="dt"):
        Scenario(dt=np.asarray("0.02"))


def test_randomized_sample_needs_a_generator():
    sc = Scenario(y0_spread=0.1)
    with pytest.raises(ValueError, match="Generator"):
        sc.sample()
    with pytest.raises(TypeError, match="Generator"):
        sc.sample(np.random.RandomState(0))


@settings(max_examples=400, deadline=None)
@given(
    st.floats(), st.floats(), st.one_of(st.integers(-5, 20_000), st.integers()), st.floats(), st.floats(), st.floats()
)
def test_numeric_fields_accept_only_safe_values(dt, horizon, substeps, bound, spread, theta_spread):
    """Any numbers: either a Scenario whose step count, substeps and bounds are safe, or a
    ValueError naming one of the fields involved."""
    kw = dict(
        dt=dt,
        horizon=horizon,
        substeps=substeps,
        state_bound=bound,
        y0_spread=spread,
        theta_spread=theta_spread,
        y0=(0.0,) * 4,
    )
    try:
        sc = Scenario(**kw)
    except ValueError as e:
        assert any(f"Scenario.{k}" in str(e) for k in kw), str(e)
        return
    assert 1 <= sc.max_steps <= MAX_STEPS and 1 <= sc.substeps <= MAX_SUBSTEPS
    assert 0 < sc.state_bound <= MAX_STATE_BOUND and 0 <= sc.y0_spread < sc.state_bound
    assert sc.dt >= 1e-9 and 0 <= sc.theta_spread < 1


def test_leftovers_of_the_hardening_pass_name_the_argument():
    """A bool among the ParallelEnv's actions, a scenario name where a Scenario goes, a string
    seed: each refused with the argument's name, nothing changed."""
    from mas_quant_env import BatchedSystem, consensus_tracking_v1
    from mas_quant_env.vec_env import ConsensusVecEnv

    env = consensus_tracking_v1.parallel_env()
    env.reset(seed=0)
    before = env.state().copy()
    for bad in (True, np.bool_(False), np.array([True])):
        actions = {a: np.array([0.1], dtype=np.float32) for a in env.agents}
        actions["agent_2"] = bad
        with pytest.raises(TypeError, match="action of agent_2 .*dtype bool"):
            env.step(actions)
    np.testing.assert_array_equal(env.state(), before)
    with pytest.raises(TypeError, match="BatchedSystem scenario must be a mas_quant_env.Scenario"):
        BatchedSystem("paper", 4)
    with pytest.raises(TypeError, match=r"seed must be an integer >= 0, got 'abc'"):
        ConsensusVecEnv(2).seed("abc")


def test_a_bool_among_the_actions_of_any_view_is_refused():
    import gymnasium

    import mas_quant_env
    from mas_quant_env.vec_env import ConsensusVecEnv

    env = gymnasium.make(mas_quant_env.GYM_IDS["v1"])
    env.reset(seed=0)
    for bad in ([True, 0.5, 0.5, 0.5], [True, 0, 0, 0]):  # among floats or integers
        with pytest.raises(TypeError, match="a bool among them"):
            env.step(bad)
    venv = ConsensusVecEnv(1)
    venv.reset()
    with pytest.raises(TypeError, match="a bool among them"):
        venv.step([[True], [0.5], [0.5], [0.5]])
    par = mas_quant_env.consensus_tracking_v1.parallel_env()
    par.reset(seed=0)
    for bad in ([True], (True,), np.ma.array([True])):
        with pytest.raises(TypeError, match="action of agent_1"):
            par.step({a: (bad if a == "agent_1" else np.array([0.1])) for a in par.agents})


_ACTION_VALUES = st.one_of(
    st.floats(width=32).map(lambda v: np.array([v], dtype=np.float32)),
    st.floats().map(lambda v: np.array([v])),
    st.floats().map(np.float64),
    st.floats(width=32).map(np.float32),
    st.floats(),
    st.integers(-(2**70), 2**70),
    st.booleans(),
    st.just(np.array([True])),
    st.just(np.array([3], dtype=np.int16)),
    st.just(np.array([0.5, 0.5])),
    st.just(np.zeros(0)),
    st.just(np.array([1 + 2j])),
)


@settings(max_examples=300, deadline=None)
@given(st.lists(_ACTION_VALUES, min_size=1, max_size=5))
def test_the_fast_conversion_of_an_action_list_agrees_with_the_general_one(values):
    """``as_actions`` converts a list of float arrays in one step; the same values as a tuple
    take the general checks. Both accept the same inputs with the same float64 values, and
    refuse the same ones with the same error."""
    from mas_quant_env.views import as_actions

    shape = (1, len(values))

    def outcome(seq):
        try:
            return as_actions(seq, shape)
        except (TypeError, ValueError) as e:
            return type(e), str(e)

    fast, general = outcome(list(values)), outcome(tuple(values))
    if isinstance(general, np.ndarray):
        assert isinstance(fast, np.ndarray) and fast.dtype == np.float64 and fast.shape == shape
        np.testing.assert_array_equal(fast, general)
    else:
        assert fast == general
