"""Compilation helpers shared by the batched kernels.

Every kernel module takes :func:`njit` from here, not from numba: importing this module first
puts the package's cache locators (:mod:`mas_quant_env._numba_cache`) in front of numba's, so
they are in place before any kernel is defined, whichever module a program imports first
(``import mas_quant_env`` itself loads no kernel).
"""

from __future__ import annotations

import itertools

import numpy as np
from llvmlite import ir
from numba import njit as _numba_njit
from numba import typeof
from numba import types as nb_types
from numba.core import cgutils
from numba.extending import NativeValue, intrinsic, models, register_model, unbox
from numba.np.arrayobj import get_itemsize, populate_array

from . import _numba_cache

_numba_cache.install()  # on the first import of any kernel module, before its decorators run


def njit(*args, borrow: bool = False, **options):
    """numba's ``njit``, without the C-callable wrapper that numba adds to every function for
    calls through its address (first-class functions, which the package does not use): less
    code to compile at the first call. With ``borrow=True``, compiled without numba's
    reference counting.

    numba's runtime counts the references to every array a compiled function handles: an
    atomic increment and decrement for each array passed on, viewed, or taken from a tuple. In
    a loop that does little arithmetic per array access, such as the closed loop's or a single
    copy's step, these pairs cost more than the arithmetic (docs/performance.md, "Borrowed
    arrays in the hot loops"). A borrowing function holds its arrays on loan from its caller,
    which keeps them alive for the call, so it counts nothing. The rules:

    * it allocates nothing (numba refuses to compile an allocation in the function itself);
    * it returns nothing that holds a reference: no array, view, or tuple holding one (its
      caller would release a reference that was never taken);
    * a function it calls that is not inlined is compiled with the caller's setting if this
      call compiles it first (numba passes the setting down), but is reused as it is if it was
      compiled or cached before, with either setting: so a borrowing function calls only
      functions that return no array (an array returned to it would never be released), and
      the package marks each such callee ``borrow=True`` itself, so that how it is compiled does
      not depend on which caller came first.

    ``tests/test_borrowing.py`` compiles the borrowing paths afresh and checks the second rule
    for every compiled overload of the package, that every overload of a borrowing function
    borrows, and that each path frees through numba's runtime what it allocates (which finds a
    leaked reference; a reference released twice is what the return-type check prevents).
    """
    if borrow:
        options["_nrt"] = False
    options.setdefault("no_cfunc_wrapper", True)
    return _numba_njit(*args, **options)


def entry_point(dispatcher, *args):
    """The compiled function of ``dispatcher`` for the numba types of ``args`` (compiled, or
    loaded from the disk cache, now): the same machine code, called without the dispatcher's
    typing of the arguments and its search for their overload at every call.

    It checks nothing: call it only with arguments of exactly those types, which the caller
    makes sure of (same dtype, number of dimensions, layout and alignment; a read-only array may
    stand for a writable one that the kernel only reads). A wrong one is undefined behaviour,
    not an error.
    """
    return dispatcher.compile(tuple(typeof(a) for a in args))


#: the argument groups of a :class:`KernelArgs`, in order
GROUPS = ("episode", "plant", "observed", "lanes")
_WORD = ir.IntType(64)  # a table entry: a pointer, a shape or stride (intp), or a scalar's bits
assert np.dtype(np.intp).itemsize == 8, "the kernels' argument table needs a 64-bit platform"
_MASK = (1 << 64) - 1


class KernelArgs:
    """The argument groups of a kernel call, passed as one object.

    numba's dispatcher types and unboxes every array of a tuple argument at every call (about
    3 us for the ~50 arrays of a step). A :class:`KernelArgs` is unboxed as one pointer: to a
    table, built here once, of each array's address, data pointer, shape and strides and of
    each scalar's value, from which :func:`borrowed_groups` makes the arrays again in compiled code.
    Its numba type (:class:`KernelArgsType`, with every entry's type) is its ``_numba_type_``,
    which numba's dispatcher reads without typing the object again. Building it compiles
    nothing. Build it again whenever a group changes; the arrays are shared, not copied, so
    in-place updates on either side are seen by both, and this object holds a reference to
    each of them, so they live as long as it does (its groups and table cannot be replaced or
    written). Each group is a plain tuple (a group such as ``tuple(PlantArrays)``, or ``()``)
    of arrays and int (int64), float or bool scalars.
    """

    __slots__ = ("_groups", "_table", "_address", "_numba_type_")

    def __init__(self, episode, plant, observed, lanes):
        self._groups = (tuple(episode), tuple(plant), tuple(observed), tuple(lanes))
        words: list[int] = [0]  # never an empty table, whose address could be NULL
        group_types = []
        for name, group in zip(GROUPS, self._groups):
            leaf_types = []
            for k, value in enumerate(group):
                try:
                    leaf = typeof(value)
                except ValueError:  # a type numba does not know
                    leaf = None
                if leaf is None or not _pack(leaf, value, words):
                    raise TypeError(
                        f"KernelArgs group {name!r} entry {k}: {type(value).__name__} (numba type {leaf}); "
                        "an array, an int within int64, a float or a bool is allowed"
                    )
                leaf_types.append(leaf)
            group_types.append(nb_types.Tuple(leaf_types))
        self._table = np.array(words, dtype=np.uint64)
        self._table.flags.writeable = False
        self._address = self._table.ctypes.data  # read by the compiled unboxing
        self._numba_type_ = KernelArgsType(nb_types.Tuple(group_types))

    @property
    def groups(self) -> tuple:
        """The four groups, as given (plain tuples)."""
        return self._groups

    def __reduce__(self):
        # made again from its groups: the table holds the addresses of this object's arrays
        return KernelArgs, self._groups


def _pack(leaf, value, words: list[int]) -> bool:
    """Append the table words of one group entry of numba type ``leaf``; False if no rule."""
    if isinstance(leaf, nb_types.Array):
        words.append(id(value))  # its parent: numba gives back this ndarray if it boxes the array
        words.append(value.__array_interface__["data"][0])
        words.extend(value.shape)
        words.extend(s & _MASK for s in value.strides)  # a negative stride as its two's complement
    elif leaf == nb_types.boolean:
        words.append(int(bool(value)))
    elif leaf == nb_types.int64:
        words.append(int(value) & _MASK)
    elif leaf == nb_types.float64:
        words.append(int(np.float64(value).view(np.uint64)))
    else:
        return False
    return True


class KernelArgsType(nb_types.Type):
    """numba type of a :class:`KernelArgs`: the types of its four groups (``groups``, a Tuple
    of Tuples); the value is the pointer to its table."""

    def __init__(self, groups):
        self.groups = groups
        super().__init__(name=f"KernelArgs{groups}")

    @property
    def key(self):
        return self.groups


@register_model(KernelArgsType)
class _KernelArgsModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _WORD.as_pointer())


@unbox(KernelArgsType)
def _unbox_kernel_args(typ, obj, c):
    """The table's address, without a reference taken: the caller holds the object (and so
    its table and arrays) for the call."""
    address = c.pyapi.object_getattr_string(obj, "_address")
    out = cgutils.alloca_once_value(c.builder, _WORD.as_pointer()(None))
    with c.builder.if_then(c.builder.not_(cgutils.is_null(c.builder, address)), likely=True):
        pointer = c.pyapi.long_as_voidptr(address)  # NULL, with the error set, if not an address
        c.pyapi.decref(address)
        c.builder.store(c.builder.bitcast(pointer, _WORD.as_pointer()), out)
    table = c.builder.load(out)
    return NativeValue(table, is_error=cgutils.is_null(c.builder, table))


@intrinsic
def borrowed_groups(typingctx, args):
    """The four groups of the :class:`KernelArgs` ``args``, as a tuple of tuples, each array
    in them held on loan.

    Every array is made from the table's data pointer, shape and strides, without a meminfo
    (the block numba counts references on), as numba makes arrays from raw pointers, and with
    the ndarray as its parent (numba gives that ndarray back where it boxes the whole array):
    the same data, with no reference counted or released, so that a kernel's loops, or the borrowing
    functions it hands the groups to, count none. ``args`` holds a reference to each array,
    and the caller holds ``args`` for the call, so the arrays outlive it; an array made from
    one of them (``.copy()``, an operation's result) is counted as usual, but a view of one
    must not outlive the call.
    """
    if not isinstance(args, KernelArgsType):
        return None
    groups = args.groups

    def codegen(context, builder, signature, llargs):
        table = llargs[0]
        at = itertools.count(1)  # after the table's first word, which is padding

        def word():
            return builder.load(builder.gep(table, [_WORD(next(at))]))

        values = [context.make_tuple(builder, g, [_unpack(context, builder, t, word) for t in g]) for g in groups]
        return context.make_tuple(builder, groups, values)

    return groups(args), codegen


def _unpack(context, builder, leaf, word):
    """The value of numba type ``leaf`` from the next table words (read by ``word()``), in the
    order :func:`_pack` wrote them."""
    if isinstance(leaf, nb_types.Array):
        array = context.make_array(leaf)(context, builder)
        parent = builder.inttoptr(word(), array.parent.type)
        data = builder.inttoptr(word(), array.data.type)
        shape = [word() for _ in range(leaf.ndim)]
        strides = [word() for _ in range(leaf.ndim)]
        itemsize = context.get_constant(nb_types.intp, get_itemsize(context, leaf))
        populate_array(array, data=data, shape=shape, strides=strides, itemsize=itemsize, meminfo=None, parent=parent)
        return array._getvalue()
    if leaf == nb_types.boolean:
        return builder.icmp_unsigned("!=", word(), _WORD(0))
    if leaf == nb_types.float64:
        return builder.bitcast(word(), ir.DoubleType())
    if leaf == nb_types.int64:
        return word()
    raise TypeError(f"no table rule for {leaf}")
