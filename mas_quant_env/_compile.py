"""Compilation helpers shared by the batched kernels.

Every kernel module takes :func:`njit` from here, not from numba: importing this module first
puts the package's cache locators (:mod:`mas_quant_env._numba_cache`) in front of numba's, so
they are in place before any kernel is defined, whichever module a program imports first
(``import mas_quant_env`` itself loads no kernel).
"""

from __future__ import annotations

from numba import njit, typeof
from numba import types as nb_types
from numba.experimental import structref

from . import _numba_cache

_numba_cache.install()  # on the first import of any kernel module, before its decorators run


def entry_point(dispatcher, *args):
    """The compiled function of ``dispatcher`` for the numba types of ``args`` (compiled, or
    loaded from the disk cache, now): the same machine code, called without the dispatcher's
    typing of every argument at every call (a :class:`KernelArgs` is a large type).

    It checks nothing: call it only with arguments of exactly those types, which the caller
    makes sure of (same dtype, number of dimensions, layout and alignment; a read-only array may
    stand for a writable one that the kernel only reads). A wrong one is undefined behaviour,
    not an error.
    """
    return dispatcher.compile(tuple(typeof(a) for a in args))


@structref.register
class _KernelArgsType(nb_types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, nb_types.unliteral(typ)) for name, typ in fields)


class KernelArgs(structref.StructRefProxy):
    """The argument groups of a kernel call, held by reference in one compiled struct.

    numba's dispatcher types and unboxes every array of a tuple argument at every call (about
    3 us for the ~50 arrays of a step); a struct is one object, unboxed in well under a
    microsecond. Build it with :func:`kernel_args` once, and again whenever a group changes;
    the arrays are shared, not copied, so in-place updates on either side are seen by both.
    Each field is a plain tuple (a group such as ``tuple(PlantArrays)``, or ``()``).
    """


structref.define_proxy(KernelArgs, _KernelArgsType, ["episode", "plant", "observed", "lanes"])


@njit(cache=True)
def kernel_args(episode, plant, observed, lanes):
    """A :class:`KernelArgs` of the four groups (compiled and cached per type signature)."""
    return KernelArgs(episode, plant, observed, lanes)
