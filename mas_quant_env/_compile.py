"""Compilation helper shared by the batched kernels."""

from __future__ import annotations

import types

from numba import njit


def serial_and_parallel(fn):
    """``fn`` compiled twice with numba's disk cache: serially and with ``parallel=True``.

    numba keys its cache on the Python function's module, qualified name and line, so two
    variants of one function would overwrite and load each other's machine code (a serial
    caller would get the threaded kernel, or a threaded one the serial code). The parallel
    variant therefore compiles a copy of ``fn`` named ``<name>_parallel``.
    """
    twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_parallel",
                              fn.__defaults__, fn.__closure__)
    twin.__qualname__ = fn.__qualname__ + "_parallel"
    twin.__module__, twin.__doc__ = fn.__module__, fn.__doc__
    return njit(cache=True)(fn), njit(cache=True, parallel=True)(twin)
