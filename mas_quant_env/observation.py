"""Observation layout, bounds and the compiled kernel shared by every environment view.

Each agent i observes only what the distributed output-feedback setting of Section 2 gives it
(entries 0-6); ``observation="state"`` appends unmeasured states (7-8), ``history=k`` the last
k outputs (or z_i1 values), ``integral=True`` the saturated integral of z_i1 and ``preview=k``
h_i y_r at the next k decision instants. One kernel, :func:`evaluate`, builds the observations (float32), the
tracking errors, the consensus errors z_i1 (eq. 11) and the rewards of B copies x N agents,
with no Python loop. It runs over the CSR in-neighbour lists of the graph, so its cost is
O(B (N + |E|)) for any N.

Values are clipped to the episode's ``state_bound`` before use: a copy whose state leaves the
bound (or becomes non-finite) is terminated by the environment on that very step, and its last
observation and reward are those of the clipped state, so no NaN or inf is ever emitted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ._compile import njit
from .quantizer import level_table, quantize_tabled
from .reference import Reference
from .scenario import Scenario

OUTPUT_FIELDS = ("y", "z1", "h_yr", "h_yr_dot", "h_yr_ddot", "pinned", "q_prev")
STATE_FIELDS = ("x2", "neighbor_x2_error")
INTEGRAL_FIELD = "z1_integral"
OBSERVATION_MODES = ("output", "state")
FLOAT32_MAX = float(np.finfo(np.float32).max)
COST_MAX = 1e300  # per-agent cost cap: sums over many agents stay finite
_Q_CAP = 1e150  # |Q| used in the cost is capped so that Q^2 cannot overflow


def reference_bounds(reference: Reference) -> np.ndarray:
    """Upper bounds on (|y_r|, |y_r'|, |y_r''|), at least 1 each, with a 0.1 % margin (inf for a
    custom reference; :func:`reference_limits` gives the bounds the environments enforce)."""
    return np.maximum(reference.bounds() * 1.001, 1.0)


def reference_limits(scenario: Scenario) -> np.ndarray:
    """Bounds on (|y_r|, |y_r'|, |y_r''|) that the environments guarantee: the analytic
    bounds of a built-in reference, ``state_bound`` for a custom one (checked at every step)."""
    if scenario.reference.kind == "custom":
        return np.full(3, float(scenario.state_bound))
    return reference_bounds(scenario.reference)


def quantized_input_bound(scenario: Scenario, u_max: float | None) -> float:
    """Largest |Q(u)| for |u| <= u_max over any quantizer memory (inf if u_max is None)."""
    if u_max is None:
        return np.inf
    p0, p1 = scenario.quantizer.params
    # with the largest memory the hysteresis output is the falling branch hi(u_max), the
    # largest value Q can take for |u| <= u_max; static quantizers ignore the memory
    code, p0, p1 = scenario.quantizer.code, float(p0), float(p1)
    # the step kernel's own quantizer call (compiled once for both), the same bits as quantize()
    return float(abs(quantize_tabled(code, float(u_max), 1e300, p0, p1, level_table(code, p0, p1))))


@dataclass(frozen=True)
class ObservationLayout:
    """Names and bounds of the per-agent observation vector.

    Attributes
    ----------
    names : tuple of str
        Entry names, in order (see the index table of ``consensus_tracking_v0``).
    low, high : ndarray (D,)
        Bounds of each entry (float32, as in the spaces).
    mode : {"output", "state"}
    history : int
        Number of past values appended.
    history_signal : {"y", "z1"}
        What they are: the agent's own past outputs y_i, or its past local consensus errors
        z_i1 (eq. 11), one per decision.
    integral : bool
        Whether ``z1_integral`` follows the history.
    preview : int
        Number of future reference values ``h_yr_next_1 ...`` at the end.
    """

    names: tuple
    low: np.ndarray
    high: np.ndarray
    mode: str
    history: int
    history_signal: str = "y"
    integral: bool = False
    preview: int = 0

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def integral_index(self) -> int:
        """Index of ``z1_integral`` (meaningful only with ``integral``)."""
        return self.dim - self.preview - 1

    @property
    def preview_index(self) -> int:
        """Index of ``h_yr_next_1``, the first preview entry (the others follow)."""
        return self.dim - self.preview

    @property
    def history_bound(self) -> float:
        """Bound of each history entry (float64): state_bound for y, the z1 bound for z1."""
        return float(self.high[1]) if self.history_signal == "z1" else float(self.high[0])

    @classmethod
    def build(
        cls,
        scenario: Scenario,
        mode: str,
        history: int,
        u_max: float | None,
        history_signal: str = "y",
        integral_bound: float | None = None,
        preview: int = 0,
    ):
        """The layout of the options given (``integral_bound`` None: no integral entry)."""
        g = scenario.graph
        bound = scenario.state_bound
        ref = reference_limits(scenario)
        hmax = float(g.pinning.max())
        # |z_i1| <= sum_j a_ij (|y_i| + |y_j|) + h_i (|y_i| + |y_r|), eq. (11)
        pinned = g.pinning > 0
        pinned_term = np.zeros(g.n_agents)
        pinned_term[pinned] = g.pinning[pinned] * (bound + ref[0])  # unpinned: 0, also if inf
        z = float(np.max(2.0 * g.in_degree * bound + pinned_term)) * 1.001
        qb = quantized_input_bound(scenario, u_max)
        hi = [bound, z, hmax * ref[0], hmax * ref[1], hmax * ref[2], 1.0, qb]
        lo = [-v for v in hi]
        lo[5] = 0.0
        names = list(OUTPUT_FIELDS)
        if mode == "state":
            nb = max(float(np.max(2.0 * g.in_degree * bound)) * 1.001, 1.0)
            names += STATE_FIELDS
            hi += [bound, nb]
            lo += [-bound, -nb]
        past = z if history_signal == "z1" else bound
        names += [f"{history_signal}_prev_{k}" for k in range(1, history + 1)]
        hi += [past] * history
        lo += [-past] * history
        if integral_bound is not None:  # saturated there (EnvOptions.integral)
            names.append(INTEGRAL_FIELD)
            hi.append(float(integral_bound))
            lo.append(-float(integral_bound))
        names += [f"h_yr_next_{k}" for k in range(1, preview + 1)]  # bounded as h_yr
        hi += [hmax * ref[0]] * preview
        lo += [-hmax * ref[0]] * preview
        _check_float32(names, hi, scenario, u_max)
        for arr in (lo, hi):  # entries that are identically 0 still get a nonempty interval
            for k, v in enumerate(arr):
                if v == 0.0 and k != 5:
                    arr[k] = -1.0 if arr is lo else 1.0
        return cls(
            tuple(names),
            np.array(lo, dtype=np.float32),
            np.array(hi, dtype=np.float32),
            mode,
            int(history),
            history_signal,
            integral_bound is not None,
            int(preview),
        )


def _check_float32(names, high, scenario: Scenario, u_max) -> None:
    """Every observation entry must fit float32: ValueError naming the entry and its causes.

    ``q_prev`` with ``u_max=None`` is exempt: its bound is infinite by design and the kernel
    clips the value to the float32 range.
    """
    for name, v in zip(names, high):
        if not (name == "q_prev" and u_max is None) and not v <= FLOAT32_MAX:
            cause = {"q_prev": "u_max or the quantizer's rho"}.get(
                name, "state_bound, the graph's weights and pinning gains, or the reference's amplitude"
            )
            raise ValueError(
                f"observation entry {name!r} could reach {v:.3g}, beyond the float32 range "
                f"({FLOAT32_MAX:.3g}) of the observations: lower {cause} "
                f"(state_bound is {scenario.state_bound:g})"
            )


@njit(cache=True, inline="always")
def _clip(v, bound):
    if v != v:  # NaN (only on a diverging step)
        return bound
    return min(max(v, -bound), bound)


class ObservationArrays(NamedTuple):
    """Inputs and outputs of :func:`observe_unpacked`, as one kernel argument (see :func:`evaluate`).

    ``indptr, indices, weights`` are the graph's CSR in-neighbour lists and ``pinning`` its h_i.
    ``hist`` (B, k, N) holds past y_i or z_i1 (``history_z1``), clipped to ``hist_bound`` when
    observed. ``consensus_reward``: the reward's error is z_i1 * ``z1_scale[i]``, with
    ``z1_scale[i] = 1 / (d_i + h_i)`` (the local normalized consensus error), instead of y_i - y_r.
    """

    ref: np.ndarray
    hist: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    weights: np.ndarray
    pinning: np.ndarray
    state_mode: bool
    bound: float
    w_track: float
    w_input: float
    history_z1: bool
    hist_bound: float
    consensus_reward: bool
    z1_scale: np.ndarray
    obs: np.ndarray
    err: np.ndarray
    z1: np.ndarray
    reward: np.ndarray


@njit(cache=True, inline="always")
def observe_unpacked(
    b,
    x,
    q,
    ref,
    hist,
    indptr,
    indices,
    weights,
    pinning,
    state_mode,
    bound,
    w_track,
    w_input,
    history_z1,
    hist_bound,
    consensus,
    z1_scale,
    obs,
    err,
    z1,
    reward,
):
    """Observations, errors and rewards of copy b, in place (see :func:`evaluate`), with the
    fields of :class:`ObservationArrays` as arguments, for loops over copies that read them
    once (where references are counted, each field read costs a count)."""
    n = x.shape[1]
    k = hist.shape[1]
    off = 9 if state_mode else 7
    yr = ref[b, 0]
    for i in range(n):
        yi = _clip(x[b, i, 0], bound)
        x2i = _clip(x[b, i, 1], bound)
        s = 0.0
        s2 = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            s += weights[p] * (yi - _clip(x[b, j, 0], bound))
            s2 += weights[p] * (x2i - _clip(x[b, j, 1], bound))
        hi = pinning[i]
        zi = s + hi * (yi - yr)  # eq. (11)
        qi = q[b, i]
        qo = qi if qi == qi else 0.0
        qo = min(max(qo, -3.4e38), 3.4e38)  # float32 range
        e = yi - yr
        z1[b, i] = zi
        err[b, i] = e
        qa = min(abs(qo), _Q_CAP)
        er = zi * z1_scale[i] if consensus else e
        cost = w_track * er * er + w_input * qa * qa
        reward[b, i] = -min(cost, COST_MAX)
        obs[b, i, 0] = yi
        obs[b, i, 1] = zi
        obs[b, i, 2] = hi * yr
        obs[b, i, 3] = hi * ref[b, 1]
        obs[b, i, 4] = hi * ref[b, 2]
        obs[b, i, 5] = 1.0 if hi > 0.0 else 0.0
        obs[b, i, 6] = qo
        if state_mode:
            obs[b, i, 7] = x2i
            obs[b, i, 8] = s2
        for kk in range(k):
            obs[b, i, off + kk] = _clip(hist[b, kk, i], hist_bound)


@njit(cache=True, borrow=True)
def evaluate(rows, x, q, observed_args):
    """Observations, errors and rewards of the copies in ``rows``, in place.

    x (B, N, 2), q (B, N); ``o`` (:class:`ObservationArrays`): ref (B, 3) = (y_r, y_r', y_r'')
    at each copy's time, hist (B, k, N) past values (newest first); outputs obs (B, N, D)
    float32, err = y_i - y_r, z1 (eq. 11) and reward = -(w_track err^2 + w_input Q^2)
    (B, N) float64, err replaced by z1 / (d_i + h_i) for the consensus reward. ``o`` arrives as
    a plain tuple (see :class:`~mas_quant_env.core.PlantArrays`).
    """
    o = ObservationArrays(*observed_args)
    ref, hist, indptr, indices, weights, pinning = o.ref, o.hist, o.indptr, o.indices, o.weights, o.pinning
    state_mode, bound, w_track, w_input, history_z1 = o.state_mode, o.bound, o.w_track, o.w_input, o.history_z1
    hist_bound, consensus, z1_scale, obs, err, z1, reward = (
        o.hist_bound,
        o.consensus_reward,
        o.z1_scale,
        o.obs,
        o.err,
        o.z1,
        o.reward,
    )
    for b in rows:
        observe_unpacked(
            b,
            x,
            q,
            ref,
            hist,
            indptr,
            indices,
            weights,
            pinning,
            state_mode,
            bound,
            w_track,
            w_input,
            history_z1,
            hist_bound,
            consensus,
            z1_scale,
            obs,
            err,
            z1,
            reward,
        )
