"""Environment options: what an env adds to a :class:`~mas_quant_env.scenario.Scenario`.

:class:`EnvOptions` is frozen and validated at construction, like ``Scenario``;
:func:`split_kwargs` turns the keywords of every view (``parallel_env(**kwargs)``,
``gymnasium.make(id, **kwargs)``, ``ConsensusVecEnv(B, **kwargs)``) into the pair.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ._checks import boolean, choice, did_you_mean, integer, real
from .catalog import TASK_DEFAULTS as TASK_DEFAULTS  # re-exported: the versions' defaults
from .observation import OBSERVATION_MODES
from .scenario import Scenario

RENDER_MODES = ("human", "rgb_array")
REWARDS = ("tracking", "consensus")
HISTORY_SIGNALS = ("y", "z1")
MAX_ACTION_REPEAT = 1000
SCENARIO_FIELDS = tuple(f.name for f in dataclasses.fields(Scenario))
MAX_CYCLES = 10**12  # steps are counted in int64; 10^12 periods of 1e-9 s is still 1000 s
MAX_HISTORY = 10_000
MAX_PREVIEW = 10_000
MAX_INTEGRAL_BOUND = 1e15  # as state_bound's limit: the entry stays far inside float32
MAX_U = 1e15  # as Scenario's state_bound limit: Q(u_max) stays far inside float32
MAX_WEIGHT = 1e12


def default_every(dt: float, fps: float = 30.0) -> int:
    """Control steps per frame closest to ``fps`` frames per simulated second (at least 1)."""
    return max(1, int(round(1.0 / (fps * dt))))


def check_max_cycles(value) -> int:
    """``value`` as an int if it is an integer in [1, MAX_CYCLES], else an error naming ``max_cycles``."""
    return integer(value, "max_cycles (control steps per episode)", 1, MAX_CYCLES)


@dataclass(frozen=True)
class EnvOptions:
    """Options of the environment views that are not part of the scenario.

    Parameters
    ----------
    max_cycles : int or None
        Episode length in control steps; None: the scenario's ``horizon / dt``.
    render_mode : {None, "human", "rgb_array"}
    render_every : int or None
        Decisions per frame: a "human" window is redrawn, and ``metadata["render_fps"]`` is
        ``1 / (render_every * dt * action_repeat)`` so that recorded frames play in simulated
        time. None: about 30 frames per simulated second for "human", every step for
        "rgb_array" (what Gymnasium's ``RecordVideo`` captures).
    u_max : float or None
        Actions in [-1, 1] are scaled to plant inputs u in [-u_max, u_max]; None: the action is
        the raw input u (unbounded; for model-based controllers).
    observation : {"output", "state"}
        Per-agent observation layout (see :mod:`mas_quant_env.observation`).
    history : int
        Number of past values appended to each observation (>= 0), one per decision.
    history_signal : {"y", "z1"}
        What the history holds: the agent's own past outputs y_i, or its past local consensus
        errors z_i1 (eq. 11), the signal a distributed output-feedback controller has.
    integral : bool
        Append the integral of the agent's local consensus error z_i1 over the episode,
        I_i = clip(I_i + T z_i1, -integral_bound, integral_bound) after each decision (T the
        decision period, I_i = 0 at reset): the integral action of a PID, saturated against
        wind-up.
    integral_bound : float
        Saturation and observation bound of the integral (> 0, in the unit of y times s).
    preview : int
        Number k of future reference values appended (>= 0): h_i y_r at the next k decision
        instants (0 for unpinned agents, as the other reference entries). Needs a built-in
        reference (a custom one is known only at the current time).
    tracking_weight, input_weight : float
        Reward weights (finite, >= 0): r_i = -(tracking_weight e_i^2 + input_weight Q_i^2).
    reward : {"tracking", "consensus"}
        The error e_i of the reward: y_i - y_r ("tracking"), or the local normalized consensus
        error z_i1 / (d_i + h_i) ("consensus"), which depends only on what agent i and its
        in-neighbours do. The infos' tracking errors are y_i - y_r either way.
    action_repeat : int
        Plant periods (``dt``) one decision holds its action for (1 to 1000); the quantizer,
        the zero-order hold and RK4 still run every period, the reward is the mean over the
        periods and everything else describes the last one. ``max_cycles`` counts decisions.
    """

    max_cycles: int | None = None
    render_mode: str | None = None
    render_every: int | None = None
    u_max: float | None = 10.0
    observation: str = "output"
    history: int = 0
    history_signal: str = "y"
    integral: bool = False
    integral_bound: float = 10.0
    preview: int = 0
    tracking_weight: float = 1.0
    input_weight: float = 0.01
    reward: str = "tracking"
    action_repeat: int = 1

    def __post_init__(self):
        set_ = object.__setattr__
        if self.max_cycles is not None:
            set_(self, "max_cycles", check_max_cycles(self.max_cycles))
        if self.render_mode is not None:
            choice(self.render_mode, "render_mode (or None)", RENDER_MODES)
        if self.render_every is not None:
            set_(
                self,
                "render_every",
                integer(self.render_every, "render_every (decisions per frame, or None)", 1, MAX_CYCLES),
            )
        if self.u_max is not None:
            set_(self, "u_max", real(self.u_max, "u_max (or None for unscaled actions)", 0.0, MAX_U, low_open=True))
        choice(self.observation, "observation", OBSERVATION_MODES)
        set_(self, "history", integer(self.history, "history (past values appended)", 0, MAX_HISTORY))
        choice(self.history_signal, "history_signal", HISTORY_SIGNALS)
        set_(self, "integral", boolean(self.integral, "integral (append the integral of z_i1)"))
        set_(
            self,
            "integral_bound",
            real(
                self.integral_bound,
                "integral_bound (saturation of the integral)",
                0.0,
                MAX_INTEGRAL_BOUND,
                low_open=True,
            ),
        )
        set_(self, "preview", integer(self.preview, "preview (future reference values appended)", 0, MAX_PREVIEW))
        choice(self.reward, "reward", REWARDS)
        set_(
            self,
            "action_repeat",
            integer(self.action_repeat, "action_repeat (plant periods per decision)", 1, MAX_ACTION_REPEAT),
        )
        for name in ("tracking_weight", "input_weight"):
            set_(self, name, real(getattr(self, name), name, 0.0, MAX_WEIGHT))

    @property
    def action_bound(self) -> float:
        """Bound of every action entry: 1.0, or inf when ``u_max`` is None (raw inputs)."""
        return np.inf if self.u_max is None else 1.0

    @property
    def input_scale(self) -> float:
        """Factor from a clipped action to the plant input u: ``u_max``, or 1.0 for raw inputs."""
        return 1.0 if self.u_max is None else self.u_max

    def episode_steps(self, scenario: Scenario) -> int:
        """``max_cycles``, or the scenario's horizon in decisions (at least 1) when it is None."""
        if self.max_cycles is not None:
            return self.max_cycles
        return max(scenario.max_steps // self.action_repeat, 1)


OPTION_FIELDS = tuple(f.name for f in dataclasses.fields(EnvOptions))


#: keywords a user may try for the number of agents (answered with where N comes from)
AGENT_COUNT_NAMES = ("n", "n_agents", "num_agents", "nagents", "agents_count", "number_of_agents")


def split_kwargs(kwargs: dict, allowed_extra=()) -> tuple[Scenario, EnvOptions]:
    """Split a view's keywords into a validated Scenario and :class:`EnvOptions`.

    Accepts ``scenario`` (a whole :class:`Scenario`) or ``task`` (the name of a task of the
    suite, :mod:`mas_quant_env.tasks`), any Scenario field (applied on top of either), the
    fields of :class:`EnvOptions`, and the names in ``allowed_extra`` (options the caller
    handles itself, ignored here). Unknown keys raise TypeError.
    """
    allowed = set(OPTION_FIELDS) | set(SCENARIO_FIELDS) | {"scenario", "task"} | set(allowed_extra)
    unknown = sorted(set(kwargs) - allowed, key=str)
    if unknown:
        count = [k for k in unknown if str(k).lower().lstrip("_") in AGENT_COUNT_NAMES]
        hint = did_you_mean([k for k in unknown if k not in count], allowed)
        if count:
            hint += (
                "; the number of agents N is not an option: it comes from the graph "
                "(graph=Graph.chain(8) gives 8 agents, ship models unless agents= says otherwise) "
                "or a task (task='large': 16 agents)"
            )
        raise TypeError(
            f"unknown keyword argument(s) {unknown}{hint}; allowed: scenario or task, any "
            f"Scenario field {list(SCENARIO_FIELDS)}, and the options {sorted(OPTION_FIELDS)}"
        )
    base = kwargs.get("scenario")
    if base is not None and not isinstance(base, Scenario):
        raise TypeError(f"scenario must be a mas_quant_env.Scenario, got {type(base).__name__}")
    if kwargs.get("task") is not None:
        from .tasks import get_task

        if base is not None:
            raise TypeError("give either task (a named Scenario) or scenario, not both")
        base = get_task(kwargs["task"]).scenario
    fields = {k: v for k, v in kwargs.items() if k in SCENARIO_FIELDS}
    if base is None:
        scenario = Scenario(**fields)
    else:
        scenario = base.replace(**fields) if fields else base
    options = EnvOptions(**{k: v for k, v in kwargs.items() if k in OPTION_FIELDS})
    return scenario, options
