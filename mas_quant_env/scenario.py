"""The Scenario: one frozen, validated description of a consensus-tracking problem."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field

import numpy as np

from .disturbance import Disturbance
from .models import FAMILIES, AgentModel
from .quantizer import QuantizerSpec
from .reference import Reference
from .topology import Graph

# Section 4, eq. (40): [Omega_i], [M_i], [l_i]
PAPER_OMEGA = (0.21, 0.2, 0.23, 0.21)
PAPER_M = (0.08, 0.1, 0.12, 0.15)
PAPER_L = (0.28, 0.3, 0.35, 0.25)


def paper_ships(n: int) -> tuple:
    """n ship-course agents with the Section 4 parameters, cycled when n > 4."""
    return tuple(AgentModel.ship(PAPER_OMEGA[i % 4], PAPER_M[i % 4], PAPER_L[i % 4]) for i in range(n))


@dataclass(frozen=True)
class ScenarioDraw:
    """Per-episode numbers drawn from a Scenario (randomization applied)."""

    theta: np.ndarray  # (N, S), zero padded
    phi: np.ndarray  # (N,)
    x0: np.ndarray  # (N, 2)
    w_amp: np.ndarray  # (N, 2, K)
    w_freq: np.ndarray
    w_phase: np.ndarray


@dataclass(frozen=True)
class Scenario:
    """Everything that defines a problem instance.

    Attributes
    ----------
    graph : Graph
        Communication digraph and pinning gains (Assumption 1 checked).
    agents : tuple of AgentModel, optional
        One model per agent (family, theta, phi); families may be mixed. Default: ship
        models with the Section 4 parameters (cycled when N > 4).
    reference : Reference
        y_r(t) with two analytic derivatives.
    disturbance : Disturbance
        w_i(t), bounded (Assumption 3).
    quantizer : QuantizerSpec
        The quantizer between every controller and its plant (eq. 2 by default).
    y0, x2_0 : tuple of float, optional
        Initial outputs y_i(0) and second states x_i2(0); default 0.1 i (1-based) and 0, the
        paper's reading of errata E21.
    dt : float
        Control period (> 0): the input is held constant (zero-order hold) over it.
    substeps : int
        RK4 steps per control period (>= 1). The default 2 keeps the plant's integration error
        at 0.01 s below 6e-10 for |u| <= 10 (``examples/integration_error.py``).
    horizon : float
        Episode length in seconds (> 0).
    theta_spread : float
        Per-reset randomization: each theta entry is scaled by U(1 - s, 1 + s), 0 <= s < 1.
    y0_spread : float
        Per-reset randomization: y_i(0) += U(-s, s), s >= 0.
    state_bound : float
        A state with |x| above this (or non-finite) counts as diverged (> 0).
    """

    graph: Graph = field(default_factory=Graph.paper)
    agents: tuple | None = None
    reference: Reference = field(default_factory=Reference.paper)
    disturbance: Disturbance = field(default_factory=Disturbance)
    quantizer: QuantizerSpec = field(default_factory=QuantizerSpec)
    y0: tuple | None = None
    x2_0: tuple | None = None
    dt: float = 0.01
    substeps: int = 2
    horizon: float = 30.0
    theta_spread: float = 0.0
    y0_spread: float = 0.0
    state_bound: float = 1e6

    def __post_init__(self):
        if not isinstance(self.graph, Graph):
            raise ValueError(f"Scenario.graph must be a Graph, got {type(self.graph).__name__}")
        n = self.graph.n_agents
        if self.agents is None:
            object.__setattr__(self, "agents", paper_ships(n))
        if self.y0 is None:
            object.__setattr__(self, "y0", tuple((i + 1) / 10 for i in range(n)))
        if self.x2_0 is None:
            object.__setattr__(self, "x2_0", (0.0,) * n)
        agents = tuple(self.agents)
        if not all(isinstance(a, AgentModel) for a in agents):
            raise ValueError("Scenario.agents must be a sequence of AgentModel")
        if len(agents) != n:
            raise ValueError(f"Scenario.agents must have one model per agent ({n}), got {len(agents)}")
        object.__setattr__(self, "agents", agents)
        for name, types in (("reference", Reference), ("disturbance", Disturbance),
                            ("quantizer", QuantizerSpec)):
            if not isinstance(getattr(self, name), types):
                raise ValueError(f"Scenario.{name} must be a {types.__name__}")
        for name in ("y0", "x2_0"):
            v = np.asarray(getattr(self, name), dtype=float).ravel()
            if v.shape != (n,):
                raise ValueError(f"Scenario.{name} must have {n} entries, got {v.size}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"Scenario.{name} must be finite, got {v.tolist()}")
            if np.any(np.abs(v) >= self.state_bound):
                raise ValueError(f"Scenario.{name} must lie inside state_bound={self.state_bound}")
            object.__setattr__(self, name, tuple(float(x) for x in v))
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"Scenario.dt must be > 0 (seconds), got {self.dt}")
        if not (isinstance(self.substeps, (int, np.integer)) and not isinstance(self.substeps, bool)
                and self.substeps >= 1):
            raise ValueError(f"Scenario.substeps must be an integer >= 1, got {self.substeps!r}")
        if not (np.isfinite(self.horizon) and self.horizon > 0):
            raise ValueError(f"Scenario.horizon must be > 0 (seconds), got {self.horizon}")
        if not (0.0 <= self.theta_spread < 1.0):
            raise ValueError(f"Scenario.theta_spread must be in [0, 1), got {self.theta_spread}")
        if not (np.isfinite(self.y0_spread) and self.y0_spread >= 0.0):
            raise ValueError(f"Scenario.y0_spread must be >= 0, got {self.y0_spread}")
        if not (np.isfinite(self.state_bound) and self.state_bound > 0):
            raise ValueError(f"Scenario.state_bound must be > 0, got {self.state_bound}")
        for name in ("dt", "horizon", "theta_spread", "y0_spread", "state_bound"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "substeps", int(self.substeps))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def paper(cls, ydot_zero: bool = False, **overrides) -> "Scenario":
        """Section 4: four ship-course agents, graph of errata E20, y_r = sin t cos 2t,
        w_i = [0, 0.1 i sin(i t)], rho = 0.2, eps = 0.6, y_i(0) = 0.1 i.

        ``ydot_zero=True`` reads "all other initial conditions zero" as y_i'(0) = 0
        (x_i2(0) = Omega_i y_i(0)) instead of x_i2(0) = 0 (errata E21).
        """
        s = cls(**overrides)
        if ydot_zero:
            x2 = tuple(a.theta[0] * y for a, y in zip(s.agents, s.y0))  # x2 = y' - f1 theta
            s = s.replace(x2_0=x2)
        return s

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed (validated again)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise TypeError(f"unknown Scenario field(s) {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ derived
    @property
    def n_agents(self) -> int:
        return self.graph.n_agents

    @property
    def n_params(self) -> int:
        """S: the common (padded) length of theta."""
        return max(FAMILIES[a.family].n_params for a in self.agents)

    @property
    def family_codes(self) -> np.ndarray:
        return np.array([FAMILIES[a.family].code for a in self.agents], dtype=np.int64)

    @property
    def max_steps(self) -> int:
        """Control steps in one horizon."""
        return int(round(self.horizon / self.dt))

    @property
    def is_random(self) -> bool:
        return self.theta_spread > 0 or self.y0_spread > 0 or self.disturbance.is_random

    def nominal_theta(self) -> np.ndarray:
        theta = np.zeros((self.n_agents, self.n_params))
        for i, a in enumerate(self.agents):
            theta[i, : len(a.theta)] = a.theta
        return theta

    def sample(self, rng: np.random.Generator | None = None) -> ScenarioDraw:
        """Draw one episode's parameters; ``rng`` is needed only if randomization is on."""
        if self.is_random and rng is None:
            raise ValueError("this Scenario randomizes at reset: pass a numpy Generator")
        n = self.n_agents
        theta = self.nominal_theta()
        if self.theta_spread > 0:
            theta = theta * rng.uniform(1 - self.theta_spread, 1 + self.theta_spread, theta.shape)
        y0 = np.array(self.y0)
        if self.y0_spread > 0:
            y0 = y0 + rng.uniform(-self.y0_spread, self.y0_spread, n)
        x0 = np.stack([y0, np.array(self.x2_0)], axis=1)
        amp, freq, phase = self.disturbance.tables(n, rng)
        phi = np.array([a.phi for a in self.agents])
        return ScenarioDraw(theta, phi, x0, amp, freq, phase)

    # ------------------------------------------------------------------ serialization
    def to_dict(self) -> dict:
        """Plain-Python (JSON-ready) form; :meth:`from_dict` inverts it."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "agents":
                out[f.name] = [a.to_dict() for a in v]
            elif hasattr(v, "to_dict"):
                out[f.name] = v.to_dict()
            elif isinstance(v, tuple):
                out[f.name] = list(v)
            else:
                out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "Scenario":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown Scenario key(s) {sorted(unknown)}; allowed: {sorted(names)}")
        kw = dict(d)
        if "graph" in kw:
            kw["graph"] = Graph.from_dict(kw["graph"])
        if "agents" in kw:
            kw["agents"] = tuple(AgentModel(**a) for a in kw["agents"])
        if "reference" in kw:
            kw["reference"] = Reference.from_dict(kw["reference"])
        if "disturbance" in kw:
            kw["disturbance"] = Disturbance.from_dict(kw["disturbance"])
        if "quantizer" in kw:
            kw["quantizer"] = QuantizerSpec.from_dict(kw["quantizer"])
        for k in ("y0", "x2_0"):
            if k in kw:
                kw[k] = tuple(kw[k])
        return cls(**kw)

    def to_json(self, **kw) -> str:
        return json.dumps(self.to_dict(), **kw)

    @classmethod
    def from_json(cls, text: str) -> "Scenario":
        return cls.from_dict(json.loads(text))
