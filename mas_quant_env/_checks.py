"""Argument checks shared by the configuration classes (Graph, AgentModel, Reference, ...).

Each helper converts one value to its canonical type or raises an error that names the field
and the allowed values: :class:`ConfigTypeError` for a value of the wrong type, ValueError for
a value of the right type out of range. Bools are never numbers here (``dt=True`` is refused),
strings and None are never numbers, and arrays are never ragged, complex or of objects.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Mapping

import numpy as np


class ConfigTypeError(TypeError, ValueError):
    """A configuration value of the wrong type.

    A TypeError, and also a ValueError so that ``except ValueError`` keeps catching every bad
    configuration value (wrong types were reported as ValueError before).
    """


def show(value) -> str:
    """Short repr of a value for an error message (long ones are cut)."""
    text = " ".join(repr(value).split())  # one line, also for arrays
    return text if len(text) <= 80 else text[:77] + "..."


def nbytes(n: float) -> str:
    """A byte count in binary units: ``nbytes(3e9) == '2.79 GiB'``."""
    units = ("B", "KiB", "MiB", "GiB", "TiB", "PiB")
    k = 0
    while n >= 1024 and k < len(units) - 1:
        n /= 1024
        k += 1
    return f"{int(n)} B" if k == 0 else f"{n:.3g} {units[k]}"


def num(x) -> str:
    """``x`` short (``1e+06`` as ``1e6``) where that is exact, else its repr."""
    text = f"{x:g}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")
    return text if float(text) == x else repr(x)


def interval(low=None, high=None, low_open=False, high_open=False) -> str:
    """``'in (0, 1]'``-style text of a range; ``None`` ends are unbounded."""
    if low is None and high is None:
        return ""
    if high is None:
        return f"{'>' if low_open else '>='} {num(low)}"
    if low is None:
        return f"{'<' if high_open else '<='} {num(high)}"
    return f"in {'(' if low_open else '['}{num(low)}, {num(high)}{')' if high_open else ']'}"


def is_bool(value) -> bool:
    return isinstance(value, (bool, np.bool_))


def real(value, name: str, low=None, high=None, *, low_open=False, high_open=False) -> float:
    """``value`` as a finite float in the given range (bools, strings, None, complex refused)."""
    rng = interval(low, high, low_open, high_open)
    what = f"a finite real number{' ' + rng if rng else ''}"
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        value = value.item()  # a 0-d numeric array is a number
    if is_bool(value) or not isinstance(value, numbers.Real):
        raise ConfigTypeError(f"{name} must be {what}, got {show(value)} ({type(value).__name__})")
    try:
        v = float(value)
    except (OverflowError, ValueError, TypeError):
        raise ValueError(f"{name} must be {what}, got {show(value)}") from None
    bad = (
        not math.isfinite(v)
        or (low is not None and (v <= low if low_open else v < low))
        or (high is not None and (v >= high if high_open else v > high))
    )
    if bad:
        raise ValueError(f"{name} must be {what}, got {show(value)}")
    return v


def integer(value, name: str, low=None, high=None, *, memory=None) -> int:
    """``value`` as an int in ``[low, high]``; floats and bools are refused.

    ``memory(v)`` (optional) gives the bytes (a number, or a text such as "2 GiB per agent") a
    value v would allocate, quoted when v > high.
    """
    rng = interval(low, high)
    what = f"an integer{' ' + rng if rng else ''}"
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iu":
        value = value.item()
    if is_bool(value) or not isinstance(value, numbers.Integral):
        raise ConfigTypeError(f"{name} must be {what}, got {show(value)} ({type(value).__name__})")
    v = int(value)
    if low is not None and v < low:
        raise ValueError(f"{name} must be {what}, got {v}")
    if high is not None and v > high:
        extra = ""
        if memory is not None:
            need = memory(v)
            extra = f" (it would allocate {need if isinstance(need, str) else nbytes(need)})"
        raise ValueError(f"{name} must be {what}, got {show(v)}{extra}")
    return v


def boolean(value, name: str) -> bool:
    """``value`` if it is a real bool (``True``/``False``, numpy bools); strings and 0/1 refused."""
    if not is_bool(value):
        raise ConfigTypeError(f"{name} must be True or False, got {show(value)} ({type(value).__name__})")
    return bool(value)


def choice(value, name: str, choices) -> str:
    """``value`` if it is one of the strings ``choices``."""
    if not isinstance(value, str) or value not in choices:
        err = ValueError if isinstance(value, str) else ConfigTypeError
        raise err(f"{name} must be one of {sorted(choices)}, got {show(value)}")
    return value


def did_you_mean(unknown, allowed) -> str:
    """`` (did you mean 'x'?)`` for the unknown names that are close to an allowed one, else ''."""
    pairs = []
    for u in unknown:
        close = difflib.get_close_matches(str(u), [str(a) for a in allowed], n=1, cutoff=0.75)
        if close:
            pairs.append(f"{close[0]!r} for {str(u)!r}" if len(unknown) > 1 else repr(close[0]))
    return f" (did you mean {', '.join(pairs)}?)" if pairs else ""


def mapping(value, name: str, allowed, required=()) -> dict:
    """``value`` as a dict with string keys from ``allowed``, holding every key of ``required``."""
    if not isinstance(value, Mapping):
        raise ConfigTypeError(
            f"{name} must be a dict (JSON object) with keys {sorted(allowed)}, got {type(value).__name__}"
        )
    unknown = sorted(map(str, set(value) - set(allowed)))
    if unknown:
        raise ValueError(f"unknown {name} keys {unknown}{did_you_mean(unknown, allowed)}; allowed: {sorted(allowed)}")
    missing = sorted(set(required) - set(value))
    if missing:
        raise ValueError(f"{name} is missing key(s) {missing}")
    return dict(value)


def real_array(value, name: str, ndim: int | None = None) -> np.ndarray:
    """``value`` as a new float64 array of real numbers (any finiteness); refuses ragged
    nesting, strings, None, bools (also inside lists), complex and object entries, and a
    different ``ndim``."""
    if isinstance(value, (str, bytes, Mapping)) or value is None:
        raise ConfigTypeError(f"{name} must be an array of real numbers, got {show(value)}")
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as e:  # ragged nesting
        raise ValueError(f"{name} must be a regular (non-ragged) array of real numbers: {e}") from None
    if arr.dtype.kind not in "iufO":
        kind = {"b": "bools", "c": "complex numbers", "U": "strings", "S": "bytes"}.get(
            arr.dtype.kind, f"{arr.dtype} values"
        )
        raise ConfigTypeError(f"{name} must hold real numbers, got {kind}: {show(value)}")
    if arr.dtype == object or not isinstance(value, np.ndarray):
        # Python containers: numpy turns [True, 0.5] into floats and [None, 1] into objects
        entries = np.asarray(value, dtype=object).ravel().tolist()
        bad = [v for v in entries if is_bool(v) or not isinstance(v, numbers.Real)][:1]
        if bad:
            bad = bad[0]
            raise ConfigTypeError(
                f"{name} must hold only real numbers, got an entry {show(bad)} ({type(bad).__name__})"
            )
    try:
        arr = np.array(arr, dtype=np.float64)
    except (OverflowError, TypeError, ValueError):
        raise ValueError(f"{name} holds a number too large for a float: {show(value)}") from None
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be a {ndim}-D array, got {arr.ndim}-D shape {arr.shape}")
    return arr


def sequence(value, name: str) -> tuple:
    """``value`` as a tuple if it is a list, tuple or other non-string sequence/iterable."""
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
        raise ConfigTypeError(f"{name} must be a sequence, got {show(value)} ({type(value).__name__})")
    return tuple(value)
