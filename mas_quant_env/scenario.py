"""The Scenario: one frozen, validated description of a consensus-tracking problem."""

from __future__ import annotations

import dataclasses
import functools
import json
from dataclasses import dataclass, field

import numpy as np

from ._checks import ConfigTypeError, boolean, integer, mapping, nbytes, num, real, real_array, sequence, show
from .disturbance import Disturbance
from .models import FAMILIES, AgentModel
from .quantizer import QuantizerSpec
from .reference import Reference
from .topology import Graph

#: shortest control period (s)
MIN_DT = 1e-9
#: most control steps in one horizon (horizon / dt): step counters and t = k dt stay exact
MAX_STEPS = 10**12
#: most RK4 substeps per control period (the kernel's scratch is 16 (2 substeps + 1) bytes)
MAX_SUBSTEPS = 10_000
#: largest state_bound: see "Magnitude limits" in the Scenario docstring
MAX_STATE_BOUND = 1e15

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
        at 0.01 s below 6e-10 for abs(u) <= 10 (``examples/integration_error.py``).
    horizon : float
        Episode length in seconds (> 0).
    theta_spread : float
        Per-reset randomization: each theta entry is scaled by U(1 - s, 1 + s), 0 <= s < 1.
    y0_spread : float
        Per-reset randomization: y_i(0) += U(-s, s), s >= 0, with max abs(y_i(0)) + s < state_bound.
    state_bound : float
        A state with abs(x) above this (or non-finite) counts as diverged; in
        ``(0, MAX_STATE_BOUND]``.

    Notes
    -----
    Limits. ``MIN_DT <= dt <= horizon`` and ``horizon / dt <= MAX_STEPS`` (so ``max_steps``
    is an exact integer >= 1); ``1 <= substeps <= MAX_SUBSTEPS``. Numeric fields take real
    numbers only: bools, strings and None are refused; ``y0`` and ``x2_0`` are 1-D sequences of
    N numbers (a scalar is refused, not broadcast), each with ``|v| < state_bound``.

    Magnitude limits (every accepted Scenario gives observations that fit float32). The
    environments clip states to ``state_bound <= MAX_STATE_BOUND = 1e15`` before forming
    observations; graphs have ``N <= MAX_AGENTS = 4096`` and weights and pinning gains
    ``<= MAX_WEIGHT = 1e6``, so ``d_i + h_i <= 4.1e9``; built-in references have
    ``|y_r|, |y_r'|, |y_r''| <= MAX_REFERENCE = 1e15``. Hence the consensus error of eq. (11)
    obeys ``|z_i1| <= (2 d_i + h_i) state_bound + h_i |y_r| < 1e25`` and the other entries
    built from states and the reference are smaller, while float32 reaches 3.4e38; their
    squares (< 1e50) are far inside float64. The input entry q_prev is bounded through the
    environment's ``u_max``; custom references are checked when they are evaluated.
    """

    graph: Graph = field(default_factory=Graph.paper)
    agents: tuple[AgentModel, ...] = None  # ty: ignore[invalid-assignment]  # None: the default, set in __post_init__
    reference: Reference = field(default_factory=Reference.paper)
    disturbance: Disturbance = field(default_factory=Disturbance)
    quantizer: QuantizerSpec = field(default_factory=QuantizerSpec)
    y0: tuple[float, ...] = None  # ty: ignore[invalid-assignment]  # None: the default, set in __post_init__
    x2_0: tuple[float, ...] = None  # ty: ignore[invalid-assignment]
    dt: float = 0.01
    substeps: int = 2
    horizon: float = 30.0
    theta_spread: float = 0.0
    y0_spread: float = 0.0
    state_bound: float = 1e6

    def __post_init__(self):
        for name, cls in (
            ("graph", Graph),
            ("reference", Reference),
            ("disturbance", Disturbance),
            ("quantizer", QuantizerSpec),
        ):
            if not isinstance(getattr(self, name), cls):
                raise ConfigTypeError(
                    f"Scenario.{name} must be a {cls.__name__}, got "
                    f"{show(getattr(self, name))} ({type(getattr(self, name)).__name__})"
                )
        set_ = functools.partial(object.__setattr__, self)  # the dataclass is frozen
        # scalars first: the vectors below are checked against state_bound
        dt = real(self.dt, "Scenario.dt (seconds)", MIN_DT)
        horizon = real(self.horizon, "Scenario.horizon (seconds)", 0.0, low_open=True)
        if horizon < dt:
            raise ValueError(f"Scenario.horizon must be >= dt = {dt:g} s (at least one control step), got {horizon:g}")
        if horizon / dt > MAX_STEPS:
            raise ValueError(
                f"Scenario.horizon / dt must be <= {num(MAX_STEPS)} control steps "
                f"(MAX_STEPS), got horizon = {horizon:g}, dt = {dt:g}"
            )
        substeps = integer(
            self.substeps,
            "Scenario.substeps",
            1,
            MAX_SUBSTEPS,
            memory=lambda k: f"{nbytes(16 * (2 * k + 1))} of scratch per thread",
        )
        theta_spread = real(self.theta_spread, "Scenario.theta_spread", 0.0, 1.0, high_open=True)
        state_bound = real(self.state_bound, "Scenario.state_bound", 0.0, MAX_STATE_BOUND, low_open=True)
        y0_spread = real(self.y0_spread, "Scenario.y0_spread", 0.0)
        for name, v in (
            ("dt", dt),
            ("horizon", horizon),
            ("substeps", substeps),
            ("theta_spread", theta_spread),
            ("state_bound", state_bound),
            ("y0_spread", y0_spread),
        ):
            set_(name, v)
        n = self.graph.n_agents
        if self.agents is None:
            set_("agents", paper_ships(n))
        agents = sequence(self.agents, "Scenario.agents (one AgentModel per agent)")
        for i, a in enumerate(agents):
            if not isinstance(a, AgentModel):
                raise ConfigTypeError(
                    f"Scenario.agents must be a sequence of AgentModel, got "
                    f"agents[{i}] = {show(a)} ({type(a).__name__})"
                )
        if len(agents) != n:
            raise ValueError(f"Scenario.agents must have one model per agent ({n}), got {len(agents)}")
        set_("agents", agents)
        if self.y0 is None:
            set_("y0", tuple((i + 1) / 10 for i in range(n)))
        if self.x2_0 is None:
            set_("x2_0", (0.0,) * n)
        for name in ("y0", "x2_0"):
            v = real_array(getattr(self, name), f"Scenario.{name}")
            if v.shape != (n,):
                raise ValueError(
                    f"Scenario.{name} must be a 1-D sequence of N = {n} numbers (one per agent), got shape {v.shape}"
                )
            if not np.all(np.isfinite(v)):
                raise ValueError(f"Scenario.{name} must be finite, got {v.tolist()}")
            if np.any(np.abs(v) >= state_bound):
                raise ValueError(
                    f"Scenario.{name} must lie inside state_bound={state_bound:g} "
                    f"(|v| < state_bound), got max |v| = {np.abs(v).max():g}"
                )
            set_(name, tuple(float(x) for x in v))
        reach = max(abs(v) for v in self.y0) + y0_spread
        if reach >= state_bound:
            raise ValueError(
                f"Scenario.y0_spread must keep y_i(0) inside state_bound: "
                f"max |y0| + y0_spread = {reach:g} must be < state_bound = {state_bound:g}"
            )

    # ------------------------------------------------------------------ constructors
    @classmethod
    def paper(cls, ydot_zero: bool = False, **overrides) -> Scenario:
        """Section 4: four ship-course agents, graph of errata E20, y_r = sin t cos 2t,
        w_i = [0, 0.1 i sin(i t)], rho = 0.2, eps = 0.6, y_i(0) = 0.1 i.

        ``ydot_zero=True`` reads "all other initial conditions zero" as y_i'(0) = 0
        (x_i2(0) = Omega_i y_i(0)) instead of x_i2(0) = 0 (errata E21).
        """
        s = cls(**overrides)
        if boolean(ydot_zero, "Scenario.paper ydot_zero"):
            x2 = tuple(a.theta[0] * y for a, y in zip(s.agents, s.y0))  # x2 = y' - f1 theta
            s = s.replace(x2_0=x2)
        return s

    def replace(self, **changes) -> Scenario:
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
        if self.is_random and not isinstance(rng, np.random.Generator):
            err = ValueError if rng is None else ConfigTypeError
            raise err(f"this Scenario randomizes at reset: pass a numpy Generator as rng, got {show(rng)}")
        n = self.n_agents
        theta = self.nominal_theta()
        if self.theta_spread > 0:
            assert rng is not None  # a spread makes the Scenario random: checked above
            theta = theta * rng.uniform(1 - self.theta_spread, 1 + self.theta_spread, theta.shape)
        y0 = np.array(self.y0)
        if self.y0_spread > 0:
            assert rng is not None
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
    def from_dict(cls, d: dict) -> Scenario:
        """Inverse of :meth:`to_dict`; missing keys take their defaults.

        Nested parts are dicts in the form ``to_dict`` writes (or already built objects):
        ``graph`` needs ``adjacency`` and ``pinning`` (preset names such as ``"paper"`` are
        refused: build presets with :class:`Graph`), ``agents`` is a list of AgentModel dicts.
        """
        kw = mapping(d, "Scenario", [f.name for f in dataclasses.fields(cls)])
        for key, part in (
            ("graph", Graph),
            ("reference", Reference),
            ("disturbance", Disturbance),
            ("quantizer", QuantizerSpec),
        ):
            if key in kw and not isinstance(kw[key], part):
                kw[key] = _nested(key, part.from_dict, kw[key])
        if kw.get("agents") is not None:
            agents = sequence(kw["agents"], "Scenario.agents (a list of AgentModel dicts)")
            kw["agents"] = tuple(
                a if isinstance(a, AgentModel) else _nested(f"agents[{i}]", AgentModel.from_dict, a)
                for i, a in enumerate(agents)
            )
        return cls(**kw)

    def to_json(self, **kw) -> str:
        return json.dumps(self.to_dict(), **kw)

    @classmethod
    def from_json(cls, text: str) -> Scenario:
        """Inverse of :meth:`to_json`: ``text`` must hold one JSON object."""
        if not isinstance(text, (str, bytes, bytearray)):
            raise ConfigTypeError(f"Scenario.from_json needs a JSON text (str), got {type(text).__name__}")
        try:
            data = json.loads(text)
        except ValueError as e:  # JSONDecodeError, UnicodeDecodeError
            raise ValueError(f"Scenario JSON text is not valid JSON: {e}") from None
        if not isinstance(data, dict):
            raise ConfigTypeError(
                f"Scenario JSON must be an object {{...}} of Scenario fields, got a JSON {type(data).__name__}"
            )
        return cls.from_dict(data)


def _nested(key: str, build, value):
    """``build(value)`` with any configuration error prefixed by ``Scenario.<key>: ``."""
    try:
        return build(value)
    except (TypeError, ValueError) as e:
        err = ConfigTypeError if isinstance(e, TypeError) else ValueError
        raise err(f"Scenario.{key}: {e}") from e
