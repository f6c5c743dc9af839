"""Reference trajectories y_r with analytic first and second derivatives (Assumption 2).

Built-in kinds are evaluated by one compiled function, :func:`reference_eval`, so compiled
closed loops and the Python API share the same formulas.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numba import njit

PAPER = 0
SINUSOID = 1
CONSTANT = 2
SMOOTH_STEP = 3
CUSTOM = 4

_KINDS = {"paper": PAPER, "sinusoid": SINUSOID, "constant": CONSTANT, "smooth_step": SMOOTH_STEP,
          "custom": CUSTOM}
_PARAMS = {
    "paper": (),
    "sinusoid": ("amplitude", "frequency", "phase", "offset"),
    "constant": ("value",),
    "smooth_step": ("start", "end", "t0", "duration"),
    "custom": (),
}


@njit(cache=True)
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
    :meth:`smooth_step` or :meth:`custom`."""

    kind: str = "paper"
    params: tuple[float, ...] = ()
    fn: Callable | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"Reference.kind must be one of {sorted(_KINDS)}, got {self.kind!r}")
        params = tuple(float(p) for p in self.params)
        object.__setattr__(self, "params", params)
        names = _PARAMS[self.kind]
        if len(params) != len(names):
            raise ValueError(f"Reference {self.kind!r} takes params {names}, got {len(params)} values")
        if not all(np.isfinite(params)):
            raise ValueError(f"Reference.params must be finite, got {params}")
        if self.kind == "smooth_step" and not params[3] > 0:
            raise ValueError(f"smooth_step duration must be > 0, got {params[3]}")
        if self.kind == "custom":
            if not callable(self.fn):
                raise ValueError("Reference.custom needs a callable fn(t) -> (y_r, y_r', y_r'')")
            out = self.evaluate(np.zeros(2))
            if not all(o.shape == (2,) and np.all(np.isfinite(o)) for o in out):
                raise ValueError("custom reference fn(t) must return three finite arrays shaped like t")

    @property
    def code(self) -> int:
        return _KINDS[self.kind]

    @classmethod
    def paper(cls) -> "Reference":
        """y_r = sin(t) cos(2t) (Section 4)."""
        return cls("paper")

    @classmethod
    def sinusoid(cls, amplitude=1.0, frequency=1.0, phase=0.0, offset=0.0) -> "Reference":
        return cls("sinusoid", (amplitude, frequency, phase, offset))

    @classmethod
    def constant(cls, value=0.0) -> "Reference":
        return cls("constant", (value,))

    @classmethod
    def smooth_step(cls, start=0.0, end=1.0, t0=1.0, duration=1.0) -> "Reference":
        return cls("smooth_step", (start, end, t0, duration))

    @classmethod
    def custom(cls, fn: Callable) -> "Reference":
        """User trajectory: ``fn(t)`` takes an array of times and returns (y_r, y_r', y_r'').

        Custom references work everywhere the reference is sampled from Python (the
        environments). They are not JSON-serializable.
        """
        return cls("custom", (), fn)

    def evaluate(self, t):
        """Return (y_r, y_r', y_r'') with the shape of ``t``."""
        t = np.asarray(t, dtype=np.float64)
        if self.kind == "custom":
            r, rd, rdd = self.fn(t)
            return (np.broadcast_to(np.asarray(r, float), t.shape).copy(),
                    np.broadcast_to(np.asarray(rd, float), t.shape).copy(),
                    np.broadcast_to(np.asarray(rdd, float), t.shape).copy())
        r, rd, rdd = _reference_array(self.code, np.asarray(self.params, dtype=np.float64), t.ravel())
        return r.reshape(t.shape), rd.reshape(t.shape), rdd.reshape(t.shape)

    def to_dict(self) -> dict:
        if self.kind == "custom":
            raise ValueError("a custom Reference (Python callable) cannot be serialized")
        return {"kind": self.kind, "params": list(self.params)}

    @classmethod
    def from_dict(cls, d: dict) -> "Reference":
        unknown = set(d) - {"kind", "params"}
        if unknown:
            raise ValueError(f"unknown Reference keys {sorted(unknown)}; allowed: kind, params")
        return cls(d.get("kind", "paper"), tuple(d.get("params", ())))
