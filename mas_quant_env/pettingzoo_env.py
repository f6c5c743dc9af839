"""What the versions of the consensus-tracking PettingZoo env share.

:class:`TrackingParallelEnv` is the ParallelEnv of the task (spaces, ``reset``, ``step``,
``render``, the infos of :func:`make_infos`) and :class:`CheckedAEC` its AEC form; each
versioned module (``consensus_tracking_v0``, ``consensus_tracking_v1``) subclasses the env with
its name, decision rate and option defaults and offers ``env()``, ``parallel_env()`` and
``raw_env``, PettingZoo style.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from gymnasium import logger, spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from .engine import NonFiniteActionError
from .render import EpisodeView
from .views import TrackingView, as_actions

INFO_KEYS = ("tracking_error", "consensus_error", "quantized_input", "switches", "diverged")


def make_infos(agents, err, z1, q, switches, diverged: bool) -> dict:
    """``{agent: info}`` with one dict per agent (keys :data:`INFO_KEYS`) from (N,) arrays."""
    d = bool(diverged)
    infos = {}
    for a, e, z, u, k in zip(agents, err.tolist(), z1.tolist(), q.tolist(), switches.tolist()):
        infos[a] = {"tracking_error": e, "consensus_error": z, "quantized_input": u, "switches": k, "diverged": d}
    return infos  # a loop: faster than a comprehension in CPython 3.11


class TrackingParallelEnv(TrackingView, ParallelEnv):
    """The PettingZoo ParallelEnv of the consensus-tracking task, without a version.

    Each versioned module subclasses it with its ``metadata`` (name, decision rate) and
    ``task_defaults``; the task itself is described in ``consensus_tracking_v0``'s docstring.

    Attributes
    ----------
    scenario : Scenario
    graph : Graph
    options : EnvOptions
    max_cycles : int
        Episode length in control steps (may be changed between episodes).
    observation_names : tuple of str
    """

    #: how a model-based policy hands it actions (:mod:`mas_quant_env.policy_io`)
    ACTION_FORMAT = "agents"

    #: a version's ``metadata`` adds its ``name`` and ``render_fps`` (see :func:`version_metadata`)
    metadata = {"render_modes": ["human", "rgb_array"], "is_parallelizable": True}

    def __init__(self, **kwargs):
        self._build(kwargs)
        self.possible_agents = [f"agent_{i}" for i in range(self.n_agents)]
        self.agents = []
        layout = self._batch.layout
        self.observation_names = layout.names
        self._observation_spaces = {
            a: spaces.Box(layout.low, layout.high, dtype=np.float32) for a in self.possible_agents
        }
        self._action_spaces = {a: self._agent_action_space() for a in self.possible_agents}
        self.state_space = spaces.Box(*self._batch.state_bounds(), dtype=np.float32)
        self._view = EpisodeView(self._batch, self.render_mode, every=self.options.render_every)
        self.metadata = {**type(self).metadata, "render_fps": self._view.fps}  # frames in simulated time
        self._rows = None  # the (N,) rows of copy 0 that step() reads, built on first use
        self._not_ended = {}  # {agent: False} of the episode's agents

    def __getstate__(self):
        return {**self.__dict__, "_rows": None}  # views: a copy must take its own

    def _copy_rows(self) -> tuple:
        """Copy 0's (N, ...) rows of obs, reward, err, z1, Q and switches (views, in place)."""
        if self._rows is None:
            b = self._batch
            self._rows = (b.obs[0], b.reward[0], b.err[0], b.z1[0], b.system.q[0], b.system.switches[0])
        return self._rows

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent):
        return self._observation_spaces[agent]

    def action_space(self, agent):
        return self._action_spaces[agent]

    @TrackingView.max_cycles.setter
    def max_cycles(self, value):
        TrackingView.max_cycles.fset(self, value)
        self.state_space = spaces.Box(*self._batch.state_bounds(), dtype=np.float32)  # t <= max_cycles dt

    @property
    def np_random(self) -> np.random.Generator:
        """The Generator that drives every random draw of this env (set by ``reset(seed=)``)."""
        if self._batch.rngs[0] is None:
            self._batch.rngs[0] = np.random.default_rng()
        return self._batch.rngs[0]

    # ------------------------------------------------------------------ API
    def reset(self, seed=None, options=None):
        """Start an episode. ``seed`` re-seeds the env's Generator; ``options`` is unused."""
        if seed is not None:
            self._batch.rngs[0] = np.random.default_rng(seed)
        self.agents = self.possible_agents[:]
        self._not_ended = dict.fromkeys(self.agents, False)  # copied: faster than fromkeys
        b = self._batch
        b.reset()
        self._view.start()
        obs, _, err, z1, q, switches = self._copy_rows()
        return dict(zip(self.agents, obs.copy())), make_infos(self.agents, err, z1, q, switches, False)

    def check_action(self, agent, action) -> float:
        """Raise as :meth:`step` would for this one agent's action (used by the AEC form);
        returns the action as a float."""
        try:
            a = as_actions(action, (1,), f"the action of {agent}")
        except ValueError:
            raise ValueError(
                f"the action of {agent} must be a single number (shape (1,)), got shape {np.shape(action)}"
            ) from None
        if not np.isfinite(a[0]):
            raise NonFiniteActionError(
                f"action of {agent} is {a[0]}; actions must be finite",
                0,
                self.possible_agents.index(agent),
                float(a[0]),
            )
        return float(a[0])

    def step(self, actions):
        """Apply one action per live agent over one control period (ZOH, eq. 2 quantizer)."""
        if not self.agents:
            raise RuntimeError("the episode is over (env.agents is empty): call reset() first")
        term, trunc = self._advance(self._action_row(actions), copy=False)
        term0, trunc0 = bool(term[0]), bool(trunc[0])
        results = self._results(term0, trunc0)
        if self._view.record():
            self.render()
        if term0 or trunc0:
            self.agents = []
        return results

    def _action_row(self, actions) -> np.ndarray:
        """The (1, N) float64 array of a step's actions ``{agent: action}``, checked as
        :meth:`step` checks them (an error names the first agent whose action is refused)."""
        if type(actions) is not dict and not isinstance(actions, Mapping):
            raise TypeError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        try:
            values = list(map(actions.__getitem__, self.possible_agents))
        except KeyError:
            missing = sorted(set(self.possible_agents) - set(actions))
            raise ValueError(f"actions must give one action per agent; missing {missing}") from None
        if len(actions) != len(values):
            extra = sorted(set(actions) - set(self.possible_agents), key=str)
            raise ValueError(f"actions for unknown agents: {extra}")
        try:  # the column of one action per agent, as NumPy builds it, read as the batch's row
            return as_actions(values, (self.n_agents, 1), "actions").T
        except (TypeError, ValueError):  # one by one: the first bad one is named, or each is
            # valid on its own, in shapes NumPy cannot stack (such as 1.0 and [1.0])
            return np.array([[self.check_action(agent, value) for agent, value in zip(self.possible_agents, values)]])

    def _results(self, terminated: bool, truncated: bool) -> tuple:
        """The five dicts that :meth:`step` returns, of the live agents, from copy 0's rows."""
        agents = self.agents
        obs, reward, err, z1, q, switches = self._copy_rows()
        return (
            dict(zip(agents, obs.copy())),
            dict(zip(agents, reward.tolist())),
            dict.fromkeys(agents, True) if terminated else self._not_ended.copy(),
            dict.fromkeys(agents, True) if truncated else self._not_ended.copy(),
            make_infos(agents, err, z1, q, switches, terminated),
        )

    def render(self):
        """Outputs vs reference so far and the graph: uint8 HxWx3 (rgb_array) or a window (human)."""
        if self.render_mode is None:
            logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        return self._view.frame()

    def close(self):
        self._view.close()

    def __str__(self):
        return self.metadata["name"]


class CheckedAEC(parallel_to_aec_wrapper):
    """PettingZoo's parallel-to-AEC conversion, with each action checked at its own agent's
    ``step`` (the conversion only passes the actions on at the last agent's turn), so a
    refused action raises there and is not recorded."""

    def step(self, action):
        agent = self.agent_selection
        if not (self.terminations[agent] or self.truncations[agent]):
            self.env.check_action(agent, action)  # ty: ignore[missing-attribute]  # the wrapped env is a TrackingParallelEnv
        super().step(action)


def version_metadata(name: str, render_fps: float) -> dict:
    """The class ``metadata`` of a version: its ``name`` and the decision rate ``render_fps``
    (each instance replaces the rate with its own frame rate in simulated time)."""
    return {"name": name, **TrackingParallelEnv.metadata, "render_fps": render_fps}


def aec_env(cls, kwargs: dict):
    """The AEC form of ``cls(**kwargs)``: PettingZoo's parallel-to-AEC conversion
    (order-enforcing), each action checked at its own agent's ``step``."""
    return OrderEnforcingWrapper(CheckedAEC(cls(**kwargs)))
