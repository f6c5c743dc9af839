"""What the three environment views (ParallelEnv, Gymnasium, SB3 VecEnv) share.

:class:`TrackingView` builds the :class:`~mas_quant_env.engine.TrackingBatch` from a view's
keywords, owns ``max_cycles``, the single-copy ``measurements()`` and ``state()``, and turns a
refused action into a message in the view's own names. :func:`as_actions` is the one check of
what counts as an action.
"""

from __future__ import annotations

import operator

import numpy as np
from gymnasium import spaces

from .engine import NonFiniteActionError, TrackingBatch
from .options import split_kwargs

_DTYPE = operator.attrgetter("dtype")
_BOOL = np.dtype(bool)
_FLOATS = frozenset({np.dtype(np.float32), np.dtype(np.float64)})


def _holds_bool(seq) -> bool:
    """Whether a list or tuple holds a bool (Python, numpy or a bool array), at any depth."""
    if set(map(type, seq)) == {np.ndarray}:  # the usual dict of action arrays: their dtypes only
        return _BOOL in set(map(_DTYPE, seq))
    for v in seq:
        t = type(v)
        if t is bool or t is np.bool_ or (isinstance(v, np.ndarray) and v.dtype.kind == "b"):
            return True
        if (t is list or t is tuple) and _holds_bool(v):
            return True
    return False


def as_actions(values, shape: tuple, what: str = "actions") -> np.ndarray:
    """``values`` as a float64 array of ``shape``; real numbers only.

    Raises TypeError for anything that is not an array of real numbers (strings, bytes, bools,
    complex numbers, None, integers beyond float64) and ValueError for a wrong shape, each
    naming ``what`` and what was expected. Non-finite values pass (the step refuses them,
    naming the agent).
    """
    if type(values) is list:
        try:  # the usual list of float arrays or numpy floats: one conversion, no bool possible
            floats = _FLOATS.issuperset(map(_DTYPE, values))
        except AttributeError:  # a Python number or another object among them
            floats = False
        if floats:
            try:
                a = np.asarray(values, dtype=np.float64)
            except ValueError:  # ragged nesting
                raise ValueError(f"{what} must have shape {shape}; got entries of different shapes") from None
            return _shaped(a, shape, what)
    try:
        a = np.asarray(values)
    except ValueError:  # ragged nesting
        raise ValueError(f"{what} must have shape {shape}; got entries of different shapes") from None
    if type(values) in (list, tuple) and a.dtype.kind in "fiu" and _holds_bool(values):
        # numpy coerces a bool among numbers to 0.0 / 1.0
        raise TypeError(
            f"{what} must be real numbers (a float or integer array of shape {shape}), got a bool among them"
        )
    if a.dtype.kind not in "fiu":
        raise TypeError(
            f"{what} must be real numbers (a float or integer array of shape {shape}), got {_describe(values, a)}"
        )
    return _shaped(a, shape, what).astype(np.float64, copy=False)


def _shaped(a: np.ndarray, shape: tuple, what: str) -> np.ndarray:
    """``a`` reshaped to ``shape`` if it has that many entries; ValueError naming ``what`` otherwise."""
    if a.shape == shape:
        return a
    try:
        return a.reshape(shape)
    except ValueError:  # another number of entries
        raise ValueError(f"{what} must have shape {shape}, got {a.shape}") from None


def _describe(values, a) -> str:
    if a.dtype.kind == "O":
        kinds = sorted({type(v).__name__ for v in np.ravel(a)}) if a.ndim else [type(values).__name__]
        if "int" in kinds:
            return "an integer too large for float64" if a.size == 1 else "integers too large for float64"
        return f"{', '.join(kinds)} values"
    return f"dtype {a.dtype}"


class TrackingView:
    """Base of the views: one :class:`TrackingBatch` of ``batch_size`` copies.

    Attributes
    ----------
    scenario : Scenario
    graph : Graph
    options : EnvOptions
    n_agents : int
    render_mode : str or None
    """

    #: option defaults of the task version (``consensus_tracking_v1`` sets its own)
    task_defaults: dict = {}

    def _build(self, kwargs: dict, batch_size: int = 1) -> None:
        scenario, options = split_kwargs({**self.task_defaults, **kwargs})
        self.scenario = scenario
        self.graph = scenario.graph
        self.options = options
        self.render_mode = options.render_mode
        self.n_agents = scenario.n_agents
        self._batch = TrackingBatch(scenario, batch_size, options)

    def _agent_action_space(self, n: int = 1) -> spaces.Box:
        lim = self.options.action_bound
        return spaces.Box(-lim, lim, (n,), dtype=np.float32)

    @property
    def max_cycles(self) -> int:
        """Episode length in control steps (may be changed between episodes)."""
        return self._batch.max_cycles

    @property
    def decision_period(self) -> float:
        """Simulated time of one env step (a decision): ``dt * action_repeat`` (s)."""
        return self._batch.decision_period

    @max_cycles.setter
    def max_cycles(self, value):
        self._batch.max_cycles = value  # validated there

    def _action_name(self, copy: int, agent: int) -> str:
        return f"agent_{agent}"

    def _advance(self, actions: np.ndarray, copy: bool = True):
        """Step the batch with (B, N) actions (:meth:`TrackingBatch.step`); a refused action is
        named in the view's terms."""
        try:
            return self._batch.step(actions, copy)
        except NonFiniteActionError as e:
            raise NonFiniteActionError(
                f"action of {self._action_name(e.copy, e.agent)} is {e.value}; actions must be finite",
                e.copy,
                e.agent,
                e.value,
            ) from None

    def measurements(self) -> dict:
        """What each agent measures locally and broadcasts to its out-neighbours (float64 copies).

        Returns
        -------
        dict
            ``t``: float, time; ``y``: (N,) outputs; ``q``: (N,) quantized input applied over
            the last period; ``reference``: (N, 3) = [y_r, y_r', y_r''] for pinned agents
            (h_i > 0), zeros for unpinned ones.
        """
        m = self._batch.measurements()
        return {"t": float(m["t"][0]), "y": m["y"][0], "q": m["q"][0], "reference": m["reference"][0]}

    def state(self) -> np.ndarray:
        """Global state (3N + 4,) float32: x_11, x_12, ..., x_N2, Q_1^-..Q_N^-, y_r, y_r', y_r'', t."""
        return self._batch.state()[0]
