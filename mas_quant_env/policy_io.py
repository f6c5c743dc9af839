"""Model-based policies on every view: the environment behind its wrappers, what its agents
measure, and actions handed back in the view's own format.

A sampled controller (:class:`~mas_quant_env.controller.KFilterBackstepping`, a PD law) computes
plant inputs u (N,) or (B, N) from ``measurements()``. Each view takes them differently:

==========  ============================================  ========================================
view        constructor                                   actions it steps with
==========  ============================================  ========================================
agents      ``consensus_tracking_v1.parallel_env()``      ``{agent: array([a_i])}``
agent       ``consensus_tracking_v1.env()`` (AEC)         ``array([a_i])`` of the agent to act
joint       ``gymnasium.make(...)``                       (N,) float32
batch       ``gymnasium.make_vec(...)``                   (B, N) float32
slots       ``consensus_tracking_v1.vec_env(B)`` (SB3)    (B * N, 1) float32
==========  ============================================  ========================================

With ``u_max=None`` an action is the input itself. With a finite ``u_max`` the view scales its
actions by ``u_max`` after clipping them to [-1, 1], so an input becomes the action
``clip(u / u_max, -1, 1)``: the plant then receives u saturated at +-u_max, and
:class:`InputScaling` reports which entries were saturated (never a silent clip).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from gymnasium.vector import AsyncVectorEnv, SyncVectorEnv

from .observation import FLOAT32_MAX

#: the action formats of the views (``TrackingView.ACTION_FORMAT``), and ``agent`` for AEC
FORMATS = ("agents", "agent", "joint", "batch", "slots")
#: attributes through which wrappers of Gymnasium, PettingZoo, SuperSuit and SB3 reach their env
_INNER = ("env", "venv", "par_env", "aec_env", "unwrapped")


def find_view(env):
    """The project's environment view behind ``env``'s wrappers (Gymnasium's ``TimeLimit`` and
    checkers, PettingZoo's AEC wrappers, SB3's ``VecNormalize``...).

    Raises
    ------
    TypeError
        If no view of this package is behind ``env``, or ``env`` is a Gymnasium vector env of
        separate copies (``vectorization_mode="sync"`` or ``"async"``), whose copies a policy
        would have to act on one by one.
    """
    obj, seen = env, set()
    with warnings.catch_warnings():  # some wrappers warn when an attribute is forwarded
        warnings.simplefilter("ignore")
        while id(obj) not in seen:
            seen.add(id(obj))
            if getattr(type(obj), "ACTION_FORMAT", None) in FORMATS and hasattr(obj, "measurements"):
                return obj
            if isinstance(obj, (SyncVectorEnv, AsyncVectorEnv)):
                raise TypeError(
                    "a Gymnasium vector env of separate copies (vectorization_mode 'sync' or "
                    "'async') has no single batch to act on: make it with "
                    "vectorization_mode='vector_entry_point' (one compiled batch), or act on each copy"
                )
            inner = [o for o in (getattr(obj, name, None) for name in _INNER) if o is not None and id(o) not in seen]
            if not inner:
                break
            obj = inner[0]
    raise TypeError(
        f"expected an environment of mas_quant_env (a ParallelEnv, AEC env, Gymnasium env or "
        f"vector env, possibly wrapped) or a measurements dict, got {type(env).__name__}"
    )


def action_format(env, view) -> str:
    """The format ``env`` (the object the caller steps) takes its actions in.

    Raises
    ------
    TypeError
        If a wrapper between ``env`` and the view changed the action space (``RescaleAction``,
        SuperSuit's vectorization...): the policy's actions would not fit it.
    """
    if hasattr(env, "agent_selection") and hasattr(env, "last"):  # a PettingZoo AEC env
        return "agent"
    outer, inner = getattr(env, "action_space", None), getattr(view, "action_space", None)
    if env is not view and not callable(inner) and outer is not None and not callable(outer) and outer != inner:
        raise TypeError(
            f"a wrapper of {type(env).__name__} changes the action space ({inner} -> {outer}); "
            "a model-based policy acts in the environment's own space: apply it to the "
            "unwrapped env, or convert its actions for the wrapper"
        )
    return type(view).ACTION_FORMAT


@dataclass
class InputScaling:
    """How plant inputs became actions at the last call.

    Attributes
    ----------
    u_max : float or None
        The view's input scale (None: actions are the inputs).
    saturated : ndarray of bool
        (B, N): entries whose ``abs(u)`` exceeded ``u_max`` and were clipped.
    """

    u_max: float | None
    saturated: np.ndarray


def to_actions(env, view, u: np.ndarray, agents=None, fmt: str | None = None) -> tuple:
    """Inputs ``u`` (B, N) float64 as the actions ``env`` steps with (``fmt``: its
    :func:`action_format`), and their :class:`InputScaling`. Inputs beyond float32 (a diverging
    controller's) are clipped to its range, so the view sees a finite, huge action and ends the
    episode as a divergence."""
    u = np.asarray(u, dtype=np.float64)
    u_max = view.options.u_max
    if u_max is None:
        a, saturated = np.clip(u, -FLOAT32_MAX, FLOAT32_MAX), np.zeros(u.shape, dtype=bool)
    else:
        saturated = np.abs(u) > u_max
        a = np.clip(u / u_max, -1.0, 1.0)
    fmt = action_format(env, view) if fmt is None else fmt
    a32 = a.astype(np.float32)
    if fmt == "agents":
        names = list(agents) if agents is not None else list(view.possible_agents)
        out = {names[i]: a32[0, i : i + 1] for i in range(u.shape[1])}
    elif fmt == "agent":
        out = a32[0, view.possible_agents.index(env.agent_selection)][None]
    elif fmt == "joint":
        out = a32[0]
    elif fmt == "batch":
        out = a32
    else:  # "slots": SB3's (num_envs, 1), copy-major
        out = a32.reshape(-1, 1)
    return out, InputScaling(u_max, saturated)


class EnvActor:
    """Acts on any view with a function of the measurements.

    ``actor(env, inputs)`` reads ``measurements()`` of the view behind ``env``, calls
    ``inputs(measurements)`` for the plant inputs (B, N) and returns them as ``env``'s actions
    (:func:`to_actions`). On a PettingZoo AEC env every agent of a cycle acts on the same
    sample, so ``inputs`` runs once per sample and the agents share its result. The view and
    action format of the last environment are kept, so a loop over one env finds them once.
    The first saturated input warns (``UserWarning``, attributed to the caller ``stacklevel``
    frames above :meth:`__call__`); :attr:`scaling` records every call's.

    Attributes
    ----------
    scaling : InputScaling or None
        The scaling of the last call.
    env, view : object
        The environment of the last call and the view behind it.
    """

    def __init__(self, who: str, stacklevel: int = 2):
        self.who, self.stacklevel = who, stacklevel
        self.env = self.view = self._fmt = None
        self.scaling = None
        self._cache = None
        self._warned = False

    def __call__(self, env, inputs, agents=None):
        if env is not self.env:
            self.view = find_view(env)
            self._fmt, self._cache, self.env = action_format(env, self.view), None, env
        view = self.view
        assert view is not None  # set with env above
        meas = view.measurements()
        n = view.n_agents
        if self._fmt == "agent":
            key = (np.asarray(meas["t"], dtype=np.float64).tobytes(), np.asarray(meas["y"]).tobytes())
            if self._cache is None or self._cache[0] != key:
                self._cache = (key, np.asarray(inputs(meas), dtype=np.float64).reshape(-1, n))
            u = self._cache[1]
        else:
            u = np.asarray(inputs(meas), dtype=np.float64).reshape(-1, n)
        actions, self.scaling = to_actions(env, view, u, agents, self._fmt)
        if not self._warned and self.scaling.saturated.any():
            self._warned = True
            warnings.warn(
                f"{self.who}: an input exceeds the environment's u_max = {view.options.u_max:g} and is "
                "saturated there (its action is clipped to +-1; later saturations are recorded in "
                "the policy's saturation attribute, not warned); build the environment with "
                "u_max=None to apply the raw inputs",
                UserWarning,
                stacklevel=self.stacklevel + 1,
            )
        return actions

    def forget(self) -> None:
        """Drop the cached sample (a new episode), keeping the environment and the warning state."""
        self._cache = None
