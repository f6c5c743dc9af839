"""Consensus tracking under hysteresis-quantized input (PettingZoo, version 0).

## Description

N heterogeneous second-order agents (eq. 1; by default the four ship-course models of
Section 4, eq. 40) must all track a reference y_r(t) (default y_r = sin t cos 2t). Only the
pinned agents (h_i > 0) see the reference; the others see the outputs their in-neighbours
send over the communication digraph (a_ij > 0: i receives from j). Every agent's input u_i
passes through the hysteresis quantizer of eq. (2) (rho = 0.2, epsilon = 0.6) and is held
constant over each control period (zero-order hold). Unknown bounded disturbances w_i(t)
act on each agent (Section 4: w_i = [0, 0.1 i sin(i t)]).

The plant is integrated with fixed-step RK4 by the compiled core
(:class:`mas_quant_env.core.BatchedSystem`): the default control period is dt = 0.01 s with
``substeps = 2`` RK4 steps inside it. Against a 256-substep reference run over the 30 s
horizon with random held inputs (``examples/integration_error.py``), the maximum state error
is 5.9e-10 for |u| <= 10 (the default ``u_max``) and 3.5e-8 for |u| <= 50 (9.4e-9 and 5.6e-7
with 1 substep, 3.7e-11 and 2.2e-9 with 4), below the float32 resolution of the observations.

| Property | Value |
|---|---|
| Import | `from mas_quant_env import consensus_tracking_v0` |
| Actions | Continuous |
| Parallel API | Yes (native); AEC via `env()` |
| Manual control | No |
| Agents | `agents = ["agent_0", ..., "agent_{N-1}"]` (N = 4 by default) |
| Action shape | (1,) |
| Action values | Box(-1, 1, (1,), float32), scaled to [-u_max, u_max]; `u_max=None`: Box(-inf, inf), the raw input u_i |
| Observation shape | (7,) by default; (9,) with `observation="state"`; + k with `history=k`, + 1 with `integral=True`, + k with `preview=k` |
| Observation values | float32 Box, bounds below |
| State shape | (3N + 4,) |
| State values | float32 Box: x_i1, x_i2 in [-state_bound, state_bound], Q_i^-, y_r, y_r', y_r'', t in [0, max_cycles dt] |

## Observation (agent i; identical layout for every agent, so one policy can serve all)

| Index | Name | Meaning | Bound |
|---|---|---|---|
| 0 | `y` | own output y_i = x_i1 | +-state_bound |
| 1 | `z1` | local consensus error z_i1 = sum_j a_ij (y_i - y_j) + h_i (y_i - y_r) (eq. 11), from the outputs the in-neighbours send | +-max_i (2 d_i + h_i) state_bound + h_i max abs(y_r) |
| 2 | `h_yr` | h_i y_r (0 for unpinned agents) | h_max max abs(y_r) |
| 3 | `h_yr_dot` | h_i y_r' | h_max max abs(y_r') |
| 4 | `h_yr_ddot` | h_i y_r'' | h_max max abs(y_r'') |
| 5 | `pinned` | 1.0 if h_i > 0 else 0.0 | [0, 1] |
| 6 | `q_prev` | own quantized input Q_i applied over the last period (the quantizer memory Q^-) | max abs(Q(u)) for abs(u) <= u_max; inf if `u_max=None` |
| 7 | `x2` | (`observation="state"` only) own unmeasured state x_i2 | +-state_bound |
| 8 | `neighbor_x2_error` | (`observation="state"` only) sum_j a_ij (x_i2 - x_j2) | +-2 d_max state_bound |
| 7+ or 9+ | `y_prev_1 ... y_prev_k` | (`history=k`) own outputs y_i(t - dt), ..., y_i(t - k dt); y_i(0) before t = 0 | +-state_bound |
| next | `z1_integral` | (`integral=True`) I_i, the integral of z_i1 over the episode at the decision instants, saturated: I_i = clip(I_i + T z_i1, +-integral_bound) after each decision (T = dt action_repeat), I_i = 0 at reset | +-integral_bound |
| last k | `h_yr_next_1 ... h_yr_next_k` | (`preview=k`) h_i y_r(t + T), ..., h_i y_r(t + k T): the reference at the next k decision instants (0 for unpinned agents) | h_max max abs(y_r) |

Bounds of the reference entries use the analytic bounds of the built-in references (paper:
1, 3, 9; at least 1); a custom reference is bounded by ``state_bound``, and a value of it
that is not finite or beyond that bound raises ValueError at the step (or reset) that meets
it, before any state changes. Every bound fits float32: a configuration whose bounds would not
(``state_bound``, graph weights or reference amplitudes too large) is refused at construction. ``env.observation_names`` lists the
names in order.

## Rewards

Agent i receives r_i = -(tracking_weight (y_i - y_r)^2 + input_weight Q_i^2) after each step,
with Q_i the quantized input applied over that step. Range: [-(tracking_weight
(state_bound + max abs(y_r))^2 + input_weight Q_max^2), 0] (Q_max as in entry 6); each cost is
capped at 1e300, so rewards are always finite, also with ``u_max=None``.

## Starting state

x_i1(0) = y_i(0) = 0.1 i (1-based i), x_i2(0) = 0 (errata E21), Q^- = 0, t = 0, unless the
scenario says otherwise. Randomization (Scenario ``theta_spread``, ``y0_spread``, random
disturbances) is drawn at each reset from the env's own numpy Generator.

## Episode end

* Truncation after ``max_cycles`` decisions (default: horizon / (dt action_repeat) = 3000
  steps = 30 s): every
  agent gets ``truncations[agent] = True`` and ``env.agents`` becomes ``[]``.
* Termination when any state leaves ``[-state_bound, state_bound]`` (default 1e6) or becomes
  non-finite: every agent gets ``terminations[agent] = True`` and ``infos[agent]["diverged"] =
  True``; the last observation and reward are computed from the state clipped to the bound,
  so no NaN or inf is returned.

## Infos

``infos[agent]``: ``tracking_error`` (y_i - y_r), ``consensus_error`` (z_i1, eq. 11),
``quantized_input`` (Q_i applied over the last period), ``switches`` (quantizer output changes
since reset), ``diverged`` (bool). Deterministic: no timings.

## Arguments

``parallel_env(**kwargs)``, ``env(**kwargs)`` (AEC) and ``raw_env(**kwargs)`` accept:

* ``scenario``: a whole :class:`mas_quant_env.Scenario` (default ``Scenario()``, Section 4);
* any Scenario field (``graph``, ``agents``, ``reference``, ``disturbance``, ``quantizer``,
  ``y0``, ``x2_0``, ``dt`` = 0.01, ``substeps`` = 2, ``horizon`` = 30.0, ``theta_spread``,
  ``y0_spread``, ``state_bound`` = 1e6), applied on top of ``scenario``;
* ``max_cycles=None``: episode length in decisions (None: horizon / (dt action_repeat));
* ``render_mode=None``: "human" or "rgb_array" (needs matplotlib);
* ``u_max=10.0``: input scale; the actions in [-1, 1] map to u in [-u_max, u_max] and
  out-of-range actions are clipped. 10 leaves a 2x margin over the largest feedforward input
  the default task needs (max abs(u) = 4.85 to follow y_r exactly, disturbance included)
  and covers the paper's steady inputs (abs(Q_i) <= 7.2 after 1 s, errata E27). ``None``
  gives an unscaled, unbounded action: the action is u_i itself (for model-based controllers;
  huge finite inputs, up to the float64 limit, are accepted and, if the state then leaves
  the bound, end the episode);
* ``observation="output"``: "output" (entries 0-6) or "state" (adds 7-8);
* ``history=0``: number k of past values appended, one per decision;
* ``history_signal="y"``: what the history holds: own past outputs ``"y"``, or own past local
  consensus errors ``"z1"`` (entries named ``z1_prev_1 ...``, bounded like entry 1);
* ``integral=False``: append ``z1_integral``, the saturated integral of z_i1 (integral action,
  as a PI or PID controller has it); ``integral_bound=10.0`` (> 0) is its saturation and bound;
* ``preview=0``: number k of future reference values appended, h_i y_r at the next k decision
  instants (a preview of the reference, as tracking controllers with a known reference use);
  needs a built-in reference (a custom one raises ValueError at construction);
* ``tracking_weight=1.0``, ``input_weight=0.01``: reward weights (with u_max = 10 a
  saturated input costs about as much as a unit tracking error);
* ``reward="tracking"``: the reward's error is y_i - y_r; ``"consensus"`` uses the local
  normalized consensus error z_i1 / (d_i + h_i) instead (infos still report y_i - y_r);
* ``action_repeat=1``: control periods each action is held for (one decision); the quantizer,
  zero-order hold and RK4 still run every period, the reward is the mean over the periods,
  the observation and infos describe the last one, and ``max_cycles`` counts decisions.

The options are fields of :class:`mas_quant_env.EnvOptions` (validated at construction).
Actions must be real numbers: NaN or inf raise ``NonFiniteActionError`` (a ValueError) naming
the agent, other types (strings, bools, complex, None) TypeError, wrong shapes ValueError; a
refused action changes nothing. Unknown keywords raise TypeError.

## Version history

* v0: initial release. Kept unchanged (its defaults, reward and observation are frozen; a test
  replays recorded v0 rollouts bit for bit) so that published v0 numbers stay reproducible.
* v1 (``consensus_tracking_v1``): the same dynamics with the learnable defaults listed in its
  module docstring.
"""

from __future__ import annotations

from .pettingzoo_env import INFO_KEYS, TrackingParallelEnv, aec_env, make_infos, version_metadata

__all__ = ["INFO_KEYS", "ConsensusTrackingParallelEnv", "env", "make_infos", "parallel_env", "raw_env"]


class ConsensusTrackingParallelEnv(TrackingParallelEnv):
    """PettingZoo ParallelEnv of the consensus-tracking task, version 0; see the module docstring
    (attributes: :class:`~mas_quant_env.pettingzoo_env.TrackingParallelEnv`)."""

    metadata = version_metadata("consensus_tracking_v0", 100)


raw_env = ConsensusTrackingParallelEnv


def parallel_env(**kwargs) -> ConsensusTrackingParallelEnv:
    """The native ParallelEnv (same keywords as :class:`ConsensusTrackingParallelEnv`)."""
    return ConsensusTrackingParallelEnv(**kwargs)


def env(**kwargs):
    """The AEC form: PettingZoo's parallel-to-AEC conversion (order-enforcing), each action
    checked at its own agent's ``step``."""
    return aec_env(ConsensusTrackingParallelEnv, kwargs)
