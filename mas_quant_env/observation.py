"""Observation layout, bounds and the compiled kernel shared by every environment view.

Each agent i observes only what the distributed output-feedback setting of Section 2 gives it
(entries 0-6); ``observation="state"`` appends unmeasured states (7-8) and ``history=k`` appends
the last k outputs. One kernel, :func:`evaluate`, builds the observations (float32), the
tracking errors, the consensus errors z_i1 (eq. 11) and the rewards of B copies x N agents,
with no Python loop. It runs over the CSR in-neighbour lists of the graph, so its cost is
O(B (N + |E|)) for any N.

Values are clipped to the episode's ``state_bound`` before use: a copy whose state leaves the
bound (or becomes non-finite) is terminated by the environment on that very step, and its last
observation and reward are those of the clipped state, so no NaN or inf is ever emitted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .quantizer import quantize
from .reference import Reference
from .scenario import Scenario

OUTPUT_FIELDS = ("y", "z1", "h_yr", "h_yr_dot", "h_yr_ddot", "pinned", "q_prev")
STATE_FIELDS = ("x2", "neighbor_x2_error")
OBSERVATION_MODES = ("output", "state")
FLOAT32_MAX = float(np.finfo(np.float32).max)
COST_MAX = 1e300  # per-agent cost cap: sums over many agents stay finite
_Q_CAP = 1e150  # |Q| used in the cost is capped so that Q^2 cannot overflow


def reference_bounds(reference: Reference) -> np.ndarray:
    """Upper bounds on (|y_r|, |y_r'|, |y_r''|), at least 1 each (inf for a custom reference)."""
    p = reference.params
    if reference.kind == "paper":
        b = (1.0, 3.0, 9.0)  # |sin t cos 2t| <= 1, |y_r'| <= 1 + 2, |y_r''| <= 5 + 4 (E23)
    elif reference.kind == "sinusoid":
        a, w, _, o = p
        b = (abs(o) + abs(a), abs(a * w), abs(a * w * w))
    elif reference.kind == "constant":
        b = (abs(p[0]), 0.0, 0.0)
    elif reference.kind == "smooth_step":
        y0, y1, _, d = p
        h = abs(y1 - y0)
        b = (max(abs(y0), abs(y1)), 1.875 * h / d, 5.7736 * h / (d * d))  # max of p', p''
    else:
        return np.full(3, np.inf)
    return np.maximum(np.array(b, dtype=np.float64) * 1.001, 1.0)


def quantized_input_bound(scenario: Scenario, u_max: float | None) -> float:
    """Largest |Q(u)| for |u| <= u_max over any quantizer memory (inf if u_max is None)."""
    if u_max is None:
        return np.inf
    p0, p1 = scenario.quantizer.params
    # with the largest memory the hysteresis output is the falling branch hi(u_max), the
    # largest value Q can take for |u| <= u_max; static quantizers ignore the memory
    return float(abs(quantize(scenario.quantizer.code, float(u_max), 1e300, p0, p1)))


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
        Number of past outputs appended.
    """

    names: tuple
    low: np.ndarray
    high: np.ndarray
    mode: str
    history: int

    @property
    def dim(self) -> int:
        return len(self.names)

    @classmethod
    def build(cls, scenario: Scenario, mode: str, history: int, u_max: float | None):
        g = scenario.graph
        bound = scenario.state_bound
        ref = reference_bounds(scenario.reference)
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
        names += [f"y_prev_{k}" for k in range(1, history + 1)]
        hi += [bound] * history
        lo += [-bound] * history
        for arr in (lo, hi):  # entries that are identically 0 still get a nonempty interval
            for k, v in enumerate(arr):
                if v == 0.0 and k != 5:
                    arr[k] = -1.0 if arr is lo else 1.0
        return cls(tuple(names), np.array(lo, dtype=np.float32), np.array(hi, dtype=np.float32),
                   mode, int(history))


@njit(cache=True, inline="always")
def _clip(v, bound):
    if v != v:  # NaN (only on a diverging step)
        return bound
    return min(max(v, -bound), bound)


@njit(cache=True, inline="always")
def observe_copy(b, x, q, ref, hist, indptr, indices, weights, pinning, state_mode, bound,
                 w_track, w_input, obs, err, z1, reward):
    """Observations, errors and rewards of copy b, in place (see :func:`evaluate`)."""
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
        cost = w_track * e * e + w_input * qa * qa
        reward[b, i] = -min(cost, COST_MAX)
        o = obs[b, i]
        o[0] = yi
        o[1] = zi
        o[2] = hi * yr
        o[3] = hi * ref[b, 1]
        o[4] = hi * ref[b, 2]
        o[5] = 1.0 if hi > 0.0 else 0.0
        o[6] = qo
        if state_mode:
            o[7] = x2i
            o[8] = s2
        for kk in range(k):
            o[off + kk] = _clip(hist[b, kk, i], bound)


@njit(cache=True)
def evaluate(rows, x, q, ref, hist, indptr, indices, weights, pinning, state_mode, bound,
             w_track, w_input, obs, err, z1, reward):
    """Observations, errors and rewards of the copies in ``rows``, in place.

    x (B, N, 2), q (B, N), ref (B, 3) = (y_r, y_r', y_r'') at each copy's time, hist (B, k, N)
    past outputs (newest first). Outputs: obs (B, N, D) float32, err = y_i - y_r, z1 (eq. 11)
    and reward = -(w_track err^2 + w_input Q^2) (B, N) float64.
    """
    for b in rows:
        observe_copy(b, x, q, ref, hist, indptr, indices, weights, pinning, state_mode, bound,
                     w_track, w_input, obs, err, z1, reward)
