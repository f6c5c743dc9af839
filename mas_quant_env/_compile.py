"""Compilation helpers shared by the batched kernels.

Every kernel module takes :func:`njit` from here, not from numba: importing this module first
puts the package's cache locators (:mod:`mas_quant_env._numba_cache`) in front of numba's, so
they are in place before any kernel is defined, whichever module a program imports first
(``import mas_quant_env`` itself loads no kernel).
"""

from __future__ import annotations

from numba import njit as _numba_njit
from numba import typeof
from numba import types as nb_types
from numba.core import cgutils
from numba.experimental import structref
from numba.extending import intrinsic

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


#: the argument groups of a :class:`KernelArgs`, in order
GROUPS = ("episode", "plant", "observed", "lanes")

structref.define_proxy(KernelArgs, _KernelArgsType, list(GROUPS))


@intrinsic
def borrowed_groups(typingctx, args):
    """The four groups of the :class:`KernelArgs` ``args`` (as ``args.episode``, ...), each
    array in them held on loan: for a kernel whose loops, or the borrowing functions it hands
    the groups to, must count no references.

    Reading a struct's field counts a reference to every array in it (an atomic increment),
    released later (an atomic decrement). numba's pass that removes such pairs leaves many in
    place, such as those released after a call, behind the call's error check: for the 46
    arrays of a step, 92 atomic operations, a quarter of a single copy's kernel call. Here
    every array comes out without its meminfo (the block numba counts references on), as
    numba makes arrays from raw pointers, so the counts on it fold away: the same data,
    shape and strides, with no reference counted or released. ``args`` holds a reference to
    each array, and the caller holds ``args`` for the call, so the arrays outlive it; an array
    made from one of them (``.copy()``, an operation's result) is counted as usual, but a view
    of one must not outlive the call.
    """
    fields = args.field_dict
    groups = nb_types.Tuple([fields[g] for g in GROUPS])

    def codegen(context, builder, signature, llargs):
        (struct_type,) = signature.args
        ref = cgutils.create_struct_proxy(struct_type)(context, builder, value=llargs[0])
        data_type = struct_type.get_data_type()
        data_ptr = builder.bitcast(
            context.nrt.meminfo_data(builder, ref.meminfo),
            context.data_model_manager[data_type].get_value_type().as_pointer(),
        )
        data = cgutils.create_struct_proxy(data_type)(context, builder, ref=data_ptr)
        values = [_on_loan(context, builder, fields[g], getattr(data, g)) for g in GROUPS]
        return context.make_tuple(builder, groups, values)

    return groups(args), codegen


def _on_loan(context, builder, typ, value):
    """``value`` of numba type ``typ`` with the meminfo of every array in it set to NULL."""
    if isinstance(typ, nb_types.Array):
        array = context.make_array(typ)(context, builder, value=value)
        array.meminfo = cgutils.get_null_value(array.meminfo.type)
        return array._getvalue()
    if isinstance(typ, nb_types.BaseTuple):
        items = [_on_loan(context, builder, t, builder.extract_value(value, i)) for i, t in enumerate(typ)]
        return context.make_tuple(builder, typ, items)
    return value


@njit(cache=True)
def kernel_args(episode, plant, observed, lanes):
    """A :class:`KernelArgs` of the four groups (compiled and cached per type signature)."""
    return KernelArgs(episode, plant, observed, lanes)
