"""Input quantizers: the hysteresis quantizer of eq. (2) and static ones for ablations.

The hysteresis quantizer uses levels ``q_l = rho * eps**(1-l)`` and ``(1+delta) q_l``
(``l = 1, 2, ...``, unbounded), ``delta = (1-eps)/(1+eps)``, and remembers its previous output
Q^- per element. It follows errata E1's closed form: with ``v = |u|`` and
``m = max(sign(u) Q^-, 0)``, ``Q = sign(u) clip(m, lo(v), hi(v))``, where lo is the rising and
hi the falling branch of Fig. 1.

Remark 3 (errata E2): ``Q(u) = Psi1 u + Psi2`` with ``Psi1 >= 1 - delta = 2 eps/(1+eps)`` and
``|Psi2| <= rho``; see :func:`remark3_decomposition`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from ._checks import choice, mapping, real
from ._compile import njit

NONE = 0
HYSTERESIS = 1
UNIFORM = 2
LOGARITHMIC = 3

KINDS = {"none": NONE, "hysteresis": HYSTERESIS, "uniform": UNIFORM, "logarithmic": LOGARITHMIC}
#: allowed q_1 = rho (eq. 2), closed interval
RHO_RANGE = (1e-300, 1e12)
#: allowed uniform step, closed interval
STEP_RANGE = (1e-12, 1e12)
#: allowed level ratio epsilon (eq. 2), the interval (0, 1 - 1e-9]: the margin below 1 keeps the
#: level index of every float input, l ~ log(abs(u) / rho) / -log(epsilon) < 1.5e12, an int64
EPSILON_RANGE = (0.0, 1.0 - 1e-9)


@njit(cache=True, borrow=True)
def _q(l, rho, eps):
    p = eps ** float(1 - l)  # eq. (2): q_l = rho eps^(1-l); a float power overflows to inf
    if p <= 1.7e308:
        return rho * p
    return np.exp(np.log(rho) + (1 - l) * np.log(eps))  # eps^(1-l) alone overflows


@njit(cache=True, borrow=True)
def _level(v, rho, eps):
    """(l, q_l) with q_l <= v < q_{l+1}, for v >= rho."""
    l = 1 + int(np.floor((np.log(v) - np.log(rho)) / -np.log(eps)))  # no overflow near 1e308
    while l > 1 and _q(l, rho, eps) > v:
        l -= 1
    while _q(l + 1, rho, eps) <= v:
        l += 1
    return l, _q(l, rho, eps)


@njit(cache=True, inline="always")
def _level_pair(v, rho, eps, levels):
    """(q_l, q_{l+1}) with q_l <= v < q_{l+1}, for v >= rho: read from ``levels`` (a
    :func:`level_table`) where it holds both, else from eq. (2)'s formula (same values)."""
    nl = levels.size
    if nl > 1:
        est = np.floor((np.log(v) - np.log(rho)) / -np.log(eps))  # as in _level
        l = min(max(1 + int(min(est, nl)), 1), nl)
        while l > 1 and levels[l - 1] > v:
            l -= 1
        while l < nl and levels[l] <= v:  # levels[l] = q_{l+1}
            l += 1
        if l < nl:
            return levels[l - 1], levels[l]
    l, ql = _level(v, rho, eps)
    return ql, _q(l + 1, rho, eps)


@njit(cache=True, inline="always")
def _hysteresis(u, prev, rho, eps, levels):
    """eq. (2) in the closed form of errata E1: sign(u) clip(m, lo(v), hi(v))."""
    v = np.abs(u)
    delta = (1.0 - eps) / (1.0 + eps)
    lam = 2.0 * eps / (1.0 + eps)  # = 1 - delta without cancellation for small eps (Remark 3)
    if v <= rho / (1.0 + delta):
        return 0.0  # dead zone: lo = hi = 0
    su = np.sign(u)
    m = max(su * prev, 0.0)  # u < 0 mirrors the memory; a negative Q^- acts as 0 (E1)
    if v < rho:  # q1/(1+delta) < v < q1
        lo, hi = 0.0, rho
    else:
        ql, q_next = _level_pair(v, rho, eps, levels)
        top = ql / lam  # = q_l/(1-delta) = q_{l+1}/(1+delta): the two branches tile (0, inf)
        lo = ql if v < top else (1.0 + delta) * ql  # rising branch
        if v == ql:
            hi = ql  # falling branch: (q_l/(1+delta), q_l] -> q_l
        elif v <= top:
            hi = (1.0 + delta) * ql  # (q_l, q_l/(1-delta)] -> (1+delta) q_l
        else:
            hi = q_next  # (q_{l+1}/(1+delta), q_{l+1}) -> q_{l+1}
    return su * min(max(m, lo), hi)


@njit(cache=True, borrow=True)
def quantize_tabled(code, u, prev, p0, p1, levels):
    """:func:`quantize` with the hysteresis levels read from ``levels`` (a :func:`level_table`;
    empty: computed), the same results bit for bit. The simulation core's hot path."""
    if code == NONE:
        return u
    if code == UNIFORM:
        return np.sign(u) * p0 * np.floor(np.abs(u) / p0 + 0.5)
    if not np.isfinite(u):
        return u
    if code == LOGARITHMIC:
        v = np.abs(u)
        su = np.sign(u)
        delta = (1.0 - p1) / (1.0 + p1)
        lam = 2.0 * p1 / (1.0 + p1)  # 1 - delta, computed without cancellation
        # static sector quantizer on the levels q_l: q_l/(1+delta) < v <= q_l/(1-delta) -> q_l
        if v <= p0 / (1.0 + delta):
            return 0.0
        l = 1 + int(np.floor((np.log(v) + np.log(lam) - np.log(p0)) / -np.log(p1)))
        while l > 1 and _q(l, p0, p1) / (1.0 + delta) >= v:
            l -= 1
        while _q(l, p0, p1) / lam < v:
            l += 1
        return su * min(_q(l, p0, p1), 1.7976931348623157e308)  # the top level may overflow
    return _hysteresis(u, prev, p0, p1, levels)


@intrinsic
def _float_bits(typingctx, x):
    """The IEEE 754 bits of a float64 as an int64 (a bit cast, no conversion)."""

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


class BracketTable(NamedTuple):
    """Tables that find the level bracket of eq. (2) without a logarithm or a search
    (:func:`bracket_table`, read by :func:`hysteresis_bracketed`).

    ``start[key]`` is the l of the bracket q_l <= v < q_{l+1} of the smallest v whose bits
    shifted right by ``shift`` give ``key + first``; each such bucket of v holds at most one
    level boundary, so one comparison finishes the search. ``top[l-1] = q_l / lambda`` and
    ``raised[l-1] = (1 + delta) q_l`` and ``dead = rho / (1 + delta)`` (the dead zone) are the
    values eq. (2) would compute, the same bits. Inputs beyond the last bucket take the search of :func:`quantize_tabled`, as do all inputs
    of an empty table (other quantizers, or no bucket size that fits).
    """

    start: np.ndarray
    top: np.ndarray
    raised: np.ndarray
    shift: int
    first: int
    dead: float


#: most buckets a :class:`BracketTable` holds
MAX_BUCKETS = 1 << 16


def bracket_table(code: int, rho: float, eps: float, levels: np.ndarray) -> BracketTable:
    """The :class:`BracketTable` of a hysteresis quantizer with level table ``levels``
    (:func:`level_table`): the coarsest buckets (fewest mantissa bits) with at most one level
    boundary each; empty if no bucket size of at most :data:`MAX_BUCKETS` buckets does (epsilon
    very close to 1) and for other quantizers."""
    empty = BracketTable(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0), 0, 0, 0.0)
    if code != HYSTERESIS or levels.size < 2:
        return empty
    delta = (1.0 - eps) / (1.0 + eps)
    lam = 2.0 * eps / (1.0 + eps)  # as in _hysteresis
    bits = levels.view(np.int64)
    for mantissa_bits in range(13):
        shift = 52 - mantissa_bits
        first, last = int(bits[0] >> shift), int(bits[-1] >> shift)
        if last - first > MAX_BUCKETS:
            break
        # buckets [first, last): every v below them is < rho, the last one reaches past q_nl
        edges = (np.arange(first, last + 1, dtype=np.int64) << shift).view(np.float64)
        start = np.maximum(np.searchsorted(levels, edges[:-1], side="right"), 1)
        inside = np.searchsorted(levels, edges[1:], side="left") - start  # boundaries in (lo, hi)
        if np.all(inside <= 1):
            with np.errstate(over="ignore"):  # the top levels overflow to inf, as they do in eq. (2)
                return BracketTable(
                    start.astype(np.int64), levels / lam, (1.0 + delta) * levels, shift, first, rho / (1.0 + delta)
                )
    return empty


@njit(cache=True, borrow=True)
def hysteresis_bracketed(u, prev, rho, levels, start, top, raised, shift, first, dead):
    """(Q, exact): eq. (2) in the closed form of errata E1 (:func:`_hysteresis`), with the level
    bracket read from a :class:`BracketTable` (``start`` ... ``dead``) and the branches as
    selects, so that a loop over elements has no branch to mispredict. Where ``exact`` is False (u not finite, or beyond the table) the value
    is meaningless: take :func:`quantize_tabled` there. Elsewhere Q is its result, bit for bit.
    """
    v = np.abs(u)
    key = (_float_bits(max(v, rho)) >> shift) - first  # ty: ignore[missing-argument]  # v < rho reads bucket 0, then discards it
    exact = key < start.size and np.isfinite(v)
    l = start[min(key, start.size - 1)]
    l += levels[l] <= v  # l: q_l <= v < q_{l+1} (eq. 2)
    ql, q_next, ql_top, ql_raised = levels[l - 1], levels[l], top[l - 1], raised[l - 1]
    lo = ql if v < ql_top else ql_raised  # rising branch
    hi = ql if v == ql else (ql_raised if v <= ql_top else q_next)  # falling branch
    lo = 0.0 if v < rho else lo  # q1/(1+delta) < v < q1
    hi = rho if v < rho else hi
    su = np.sign(u)
    q = su * min(max(max(su * prev, 0.0), lo), hi)  # a negative Q^- acts as 0 (E1)
    return (0.0 if v <= dead else q), exact


_NO_LEVELS = np.zeros(0)


@njit(cache=True, borrow=True)
def quantize(code, u, prev, p0, p1):
    """Quantize scalar u given the previous output ``prev``.

    ``code`` selects the quantizer; ``(p0, p1)`` is ``(rho, eps)`` for the hysteresis and
    logarithmic quantizers and ``(step, -)`` for the uniform one.
    """
    return quantize_tabled(code, u, prev, p0, p1, _NO_LEVELS)


#: most levels a :func:`level_table` holds (inputs beyond its last level use the formula)
MAX_TABLE_LEVELS = 4096


def level_table(code: int, rho: float, eps: float) -> np.ndarray:
    """q_1, q_2, ... (eq. 2) as computed by :func:`quantize`, up to the first level that
    overflows or ``MAX_TABLE_LEVELS``; empty for quantizers other than the hysteresis one.

    :func:`quantize_tabled` looks levels up here instead of evaluating powers, with the same
    results bit for bit.
    """
    if code != HYSTERESIS:
        return np.zeros(0)
    out = []
    for l in range(1, MAX_TABLE_LEVELS + 1):
        q = _q(l, rho, eps)
        if not np.isfinite(q):
            break
        out.append(q)
    return np.array(out, dtype=np.float64)


@njit(cache=True)
def quantize_array(code, p0, p1, u, prev, out):
    """Element-wise :func:`quantize` over flat arrays; ``out`` may alias ``prev``."""
    for k in range(u.size):
        out[k] = quantize(code, u[k], prev[k], p0, p1)


def remark3_decomposition(u, q, rho):
    """Psi1, Psi2 with Q = Psi1 u + Psi2 (Remark 3)."""
    u = np.asarray(u, dtype=float)
    q = np.asarray(q, dtype=float)
    big = np.abs(u) >= rho
    safe_u = np.where(big, u, 1.0)
    psi1 = np.where(big, q / safe_u, 1.0)
    psi2 = np.where(big, 0.0, q - u)
    return psi1, psi2


@dataclass(frozen=True)
class QuantizerSpec:
    """Which quantizer sits between each controller and its plant (a Scenario field).

    Parameters
    ----------
    kind : {"hysteresis", "uniform", "logarithmic", "none"}
    rho : float
        Smallest level q_1, in ``RHO_RANGE``; hysteresis and logarithmic.
    epsilon : float
        Level ratio ``0 < epsilon <= 1 - 1e-9`` (``EPSILON_RANGE``); hysteresis and logarithmic.
    step : float
        Level spacing, in ``STEP_RANGE``; uniform.

    Every field is checked whatever the kind.
    """

    kind: str = "hysteresis"
    rho: float = 0.2
    epsilon: float = 0.6
    step: float = 0.1

    def __post_init__(self):
        choice(self.kind, "quantizer kind", KINDS)
        for name, (lo, hi), low_open in (
            ("rho", RHO_RANGE, False),
            ("epsilon", EPSILON_RANGE, True),
            ("step", STEP_RANGE, False),
        ):
            v = real(getattr(self, name), f"quantizer {name}", lo, hi, low_open=low_open)
            object.__setattr__(self, name, v)

    @property
    def code(self) -> int:
        return KINDS[self.kind]

    @property
    def params(self) -> tuple[float, float]:
        if self.kind == "uniform":
            return float(self.step), 0.0
        return float(self.rho), float(self.epsilon)

    def build(self) -> Quantizer:
        """A stateful quantizer object of this kind."""
        if self.kind == "hysteresis":
            return HysteresisQuantizer(self.rho, self.epsilon)
        if self.kind == "logarithmic":
            return LogarithmicQuantizer(self.rho, self.epsilon)
        if self.kind == "uniform":
            return UniformQuantizer(self.step)
        return IdentityQuantizer()

    def to_dict(self) -> dict:
        return {"kind": self.kind, "rho": self.rho, "epsilon": self.epsilon, "step": self.step}

    @classmethod
    def from_dict(cls, d: dict) -> QuantizerSpec:
        """Inverse of :meth:`to_dict` (missing keys take their defaults)."""
        return cls(**mapping(d, "quantizer", ("kind", "rho", "epsilon", "step")))


class Quantizer:
    """Common interface: ``q(u)`` quantizes an array element-wise and remembers the output."""

    spec: QuantizerSpec

    def __init__(self, spec: QuantizerSpec):
        self.spec = spec
        self._memory: np.ndarray | None = None

    def __call__(self, u):
        u = np.asarray(u, dtype=np.float64)
        if self._memory is None:
            self._memory = np.zeros(u.shape)
        elif self._memory.shape != u.shape:
            raise ValueError(
                f"input shape {u.shape} differs from the quantizer memory shape "
                f"{self._memory.shape}; call reset() first"
            )
        p0, p1 = self.spec.params
        out = np.empty(u.size)
        quantize_array(self.spec.code, p0, p1, np.ascontiguousarray(u).ravel(), self._memory.ravel(), out)
        self._memory = out.reshape(u.shape)
        return self._memory.copy()

    @property
    def memory(self) -> np.ndarray | None:
        """The previous output Q^- (None before the first call or after reset: all zeros)."""
        return None if self._memory is None else self._memory.copy()

    def reset(self, memory=None):
        """Set the previous output Q^- back to 0 (or to ``memory``, an array of levels)."""
        self._memory = None if memory is None else np.array(memory, dtype=np.float64)

    def __repr__(self):
        return f"{type(self).__name__}({self.spec})"


class HysteresisQuantizer(Quantizer):
    """Hysteresis quantizer of eq. (2).

    Parameters
    ----------
    rho : float
        q_1, the smallest nonzero level (> 0).
    epsilon : float
        0 < epsilon < 1; levels grow by 1/epsilon. ``delta = (1-epsilon)/(1+epsilon)``.
    """

    def __init__(self, rho: float = 0.2, epsilon: float = 0.6):
        super().__init__(QuantizerSpec("hysteresis", rho=rho, epsilon=epsilon))

    @property
    def rho(self) -> float:
        return self.spec.rho

    @property
    def epsilon(self) -> float:
        return self.spec.epsilon

    @property
    def delta(self) -> float:
        return (1.0 - self.epsilon) / (1.0 + self.epsilon)

    @property
    def lambda_(self) -> float:
        """Remark 3's lower bound on Psi1: 2 eps / (1 + eps)."""
        return 2.0 * self.epsilon / (1.0 + self.epsilon)

    def levels(self, n: int) -> np.ndarray:
        """The first n positive levels q_l and (1+delta) q_l, sorted."""
        ql = self.rho * self.epsilon ** (1.0 - np.arange(1, n + 1))
        return np.sort(np.concatenate([ql, (1.0 + self.delta) * ql]))


class LogarithmicQuantizer(Quantizer):
    """Static logarithmic quantizer on the same levels q_l (no memory effect, no hysteresis)."""

    def __init__(self, rho: float = 0.2, epsilon: float = 0.6):
        super().__init__(QuantizerSpec("logarithmic", rho=rho, epsilon=epsilon))


class UniformQuantizer(Quantizer):
    """Static uniform quantizer: Q(u) = step * round(u / step), rounding half away from 0."""

    def __init__(self, step: float = 0.1):
        super().__init__(QuantizerSpec("uniform", step=step))


class IdentityQuantizer(Quantizer):
    """No quantization: Q(u) = u."""

    def __init__(self):
        super().__init__(QuantizerSpec("none"))
