"""Reference trajectories y_r with analytic first and second derivatives (Assumption 2).

Built-in kinds are evaluated by one compiled function, :func:`reference_eval`, so compiled
closed loops and the Python API share the same formulas.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ._checks import ConfigTypeError, choice, mapping, num, real_array, show
from ._compile import njit

PAPER = 0
SINUSOID = 1
CONSTANT = 2
SMOOTH_STEP = 3
CUSTOM = 4

_KINDS = {"paper": PAPER, "sinusoid": SINUSOID, "constant": CONSTANT, "smooth_step": SMOOTH_STEP, "custom": CUSTOM}
_PARAMS = {
    "paper": (),
    "sinusoid": ("amplitude", "frequency", "phase", "offset"),
    "constant": ("value",),
    "smooth_step": ("start", "end", "t0", "duration"),
    "custom": (),
}
#: largest abs(parameter) of a built-in reference and largest bound on abs(y_r), abs(y_r'), abs(y_r'')
#: (:meth:`Reference.bounds`): times a pinning gain <= 1e6 it stays far inside float32
MAX_REFERENCE = 1e15


@njit(cache=True, borrow=True)
def reference_eval(kind, params, t):
    """(y_r, y_r', y_r'') at scalar time t for a built-in kind."""
    if kind == PAPER:
        # errata E23
        s, c = np.sin(t), np.cos(t)
        s2, c2 = np.sin(2.0 * t), np.cos(2.0 * t)
        return s * c2, c * c2 - 2.0 * s * s2, -5.0 * s * c2 - 4.0 * c * s2
    if kind == SINUSOID:
        a, w, p, o = params[0], params[1], params[2], params[3]
        arg = w * t + p
        return o + a * np.sin(arg), a * w * np.cos(arg), -a * w * w * np.sin(arg)
    if kind == CONSTANT:
        return params[0], 0.0, 0.0
    if kind == SMOOTH_STEP:
        # quintic smoothstep 10s^3 - 15s^4 + 6s^5: C2, so y_r'' is continuous
        y0, y1, t0, d = params[0], params[1], params[2], params[3]
        s = (t - t0) / d
        if s <= 0.0:
            return y0, 0.0, 0.0
        if s >= 1.0:
            return y1, 0.0, 0.0
        h = y1 - y0
        p = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
        dp = 30.0 * s * s * (1.0 - s) * (1.0 - s)
        ddp = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
        return y0 + h * p, h * dp / d, h * ddp / (d * d)
    return np.nan, np.nan, np.nan


@njit(cache=True)
def _reference_array(kind, params, t):
    r = np.empty_like(t)
    rd = np.empty_like(t)
    rdd = np.empty_like(t)
    for k in range(t.size):
        r[k], rd[k], rdd[k] = reference_eval(kind, params, t[k])
    return r, rd, rdd


@dataclass(frozen=True)
class Reference:
    """A desired trajectory. Build with :meth:`paper`, :meth:`sinusoid`, :meth:`constant`,
    :meth:`smooth_step` or :meth:`custom`.

    Parameters
    ----------
    kind : str
        One of ``"paper"``, ``"sinusoid"``, ``"constant"``, ``"smooth_step"``, ``"custom"``.
    params : sequence of float
        The kind's real parameters (names in the constructors), each with
        ``|p| <= MAX_REFERENCE``, such that every entry of :meth:`bounds` is at most
        ``MAX_REFERENCE`` too (e.g. ``|amplitude| frequency**2 <= 1e15`` for a sinusoid).
    fn : callable, optional
        ``fn(t) -> (y_r, y_r', y_r'')`` for ``kind="custom"`` only.
    """

    kind: str = "paper"
    params: tuple[float, ...] = ()
    fn: Callable | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        choice(self.kind, "Reference.kind", _KINDS)
        arr = real_array(self.params, "Reference.params", ndim=1)
        names = _PARAMS[self.kind]
        if arr.size != len(names):
            raise ValueError(f"Reference.params of {self.kind!r} must be {names}, got {arr.size} values")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"Reference.params must be finite, got {arr.tolist()}")
        if np.any(np.abs(arr) > MAX_REFERENCE):
            raise ValueError(
                f"Reference.params must lie in [-{num(MAX_REFERENCE)}, {num(MAX_REFERENCE)}] "
                f"(MAX_REFERENCE), got {arr.tolist()}"
            )
        params = tuple(float(p) for p in arr)
        object.__setattr__(self, "params", params)
        if self.kind == "smooth_step" and not params[3] > 0:
            raise ValueError(f"Reference.params: smooth_step duration must be > 0, got {params[3]}")
        if self.kind != "custom":
            if self.fn is not None:
                raise ValueError(f"Reference.fn is only used by kind 'custom', got kind {self.kind!r}")
            b = self.bounds()
            if not np.all(b <= MAX_REFERENCE):
                raise ValueError(
                    f"Reference.params {dict(zip(names, params))} give bounds (|y_r|, |y_r'|, |y_r''|) "
                    f"<= ({', '.join(f'{v:.3g}' for v in b)}): each must be <= {num(MAX_REFERENCE)} "
                    "(MAX_REFERENCE)"
                )
            return
        if not callable(self.fn):
            raise ConfigTypeError(
                f"Reference.fn of a custom reference must be a callable "
                f"fn(t) -> (y_r, y_r', y_r''), got {show(self.fn)}"
            )
        try:
            out = self.evaluate(np.zeros(2))
        except Exception as e:  # the user's function: report any failure as a bad fn
            raise ValueError(f"Reference.fn failed at t = [0, 0]: {type(e).__name__}: {e}") from e
        if not all(o.shape == (2,) and np.all(np.isfinite(o)) for o in out):
            raise ValueError("Reference.fn (custom reference) must return three finite arrays shaped like t")

    @property
    def code(self) -> int:
        return _KINDS[self.kind]

    def bounds(self) -> np.ndarray:
        """Upper bounds on (abs(y_r), abs(y_r'), abs(y_r'')) over all t (inf for a custom reference)."""
        p = self.params
        if self.kind == "paper":
            b = (1.0, 3.0, 9.0)  # |sin t cos 2t| <= 1, |y_r'| <= 1 + 2, |y_r''| <= 5 + 4 (E23)
        elif self.kind == "sinusoid":
            a, w, _, o = p
            b = (abs(o) + abs(a), abs(a * w), abs(a * w * w))
        elif self.kind == "constant":
            b = (abs(p[0]), 0.0, 0.0)
        elif self.kind == "smooth_step":
            y0, y1, _, d = np.asarray(p, dtype=np.float64)  # numpy floats: a tiny d gives inf, not an error
            h = abs(y1 - y0)
            with np.errstate(over="ignore", divide="ignore"):
                b = (max(abs(y0), abs(y1)), 1.875 * h / d, 5.7736 * h / (d * d) if h else 0.0)  # max of p', p''
        else:
            return np.full(3, np.inf)
        return np.array(b, dtype=np.float64)

    @classmethod
    def paper(cls) -> Reference:
        """y_r = sin(t) cos(2t) (Section 4)."""
        return cls("paper")

    @classmethod
    def sinusoid(cls, amplitude=1.0, frequency=1.0, phase=0.0, offset=0.0) -> Reference:
        return cls("sinusoid", (amplitude, frequency, phase, offset))

    @classmethod
    def constant(cls, value=0.0) -> Reference:
        return cls("constant", (value,))

    @classmethod
    def smooth_step(cls, start=0.0, end=1.0, t0=1.0, duration=1.0) -> Reference:
        return cls("smooth_step", (start, end, t0, duration))

    @classmethod
    def custom(cls, fn: Callable) -> Reference:
        """User trajectory: ``fn(t)`` takes an array of times and returns (y_r, y_r', y_r'').

        Custom references work everywhere the reference is sampled from Python (the
        environments). They are not JSON-serializable.
        """
        return cls("custom", (), fn)

    def evaluate(self, t):
        """Return (y_r, y_r', y_r'') with the shape of ``t``."""
        t = np.asarray(t, dtype=np.float64)
        if self.kind == "custom":
            assert self.fn is not None  # a custom Reference is built with its fn (checked)
            out = self.fn(t)
            try:
                r, rd, rdd = out
                return (
                    np.broadcast_to(np.asarray(r, float), t.shape).copy(),
                    np.broadcast_to(np.asarray(rd, float), t.shape).copy(),
                    np.broadcast_to(np.asarray(rdd, float), t.shape).copy(),
                )
            except (TypeError, ValueError) as e:
                raise ValueError(
                    f"Reference.fn(t) must return three real arrays (y_r, y_r', "
                    f"y_r'') broadcastable to t's shape {t.shape}, got {show(out)}"
                ) from e
        r, rd, rdd = _reference_array(self.code, np.asarray(self.params, dtype=np.float64), t.ravel())
        return r.reshape(t.shape), rd.reshape(t.shape), rdd.reshape(t.shape)

    def to_dict(self) -> dict:
        if self.kind == "custom":
            raise ValueError("a custom Reference (Python callable) cannot be serialized")
        return {"kind": self.kind, "params": list(self.params)}

    @classmethod
    def from_dict(cls, d: dict) -> Reference:
        """Inverse of :meth:`to_dict`: keys ``kind`` (default ``"paper"``) and ``params``."""
        d = mapping(d, "Reference", ("kind", "params"))
        return cls(d.get("kind", "paper"), d.get("params", ()))
