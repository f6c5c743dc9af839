"""A KernelArgs carries its groups to compiled code as they are: every element of every array
(any shape and strides), every scalar, and the writes of a kernel land in the caller's arrays."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mas_quant_env._compile import KernelArgs, borrowed_groups, njit


@njit
def _read(args, out):
    """The 3-d array of the episode group into ``out`` in C order; its scalars as returned."""
    episode, _, _, _ = borrowed_groups(args)
    a, n, f, flag = episode
    k = 0
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            for m in range(a.shape[2]):
                out[k] = a[i, j, m]
                k += 1
    return n, f, flag


@njit
def _sums(args):
    """One number from each array of every group, and each array's shape."""
    (u,), (steps, mask), (obs,), () = borrowed_groups(args)
    return u.sum(), steps.sum(), mask.sum(), obs.sum(), u.shape, steps.shape, mask.shape, obs.shape


@njit
def _write(args):
    """Write through the arrays of two groups."""
    (u,), (steps, mask), _, _ = borrowed_groups(args)
    u[0] = 7.5
    steps[-1] += 1
    mask[0, 0] = not mask[0, 0]


ints = st.integers(-(2**63), 2**63 - 1)
floats = st.floats(allow_nan=True, allow_infinity=True)


@st.composite
def strided(draw):
    """A float64 view of 3 dimensions (some may be empty) with any steps, negative ones
    included, and any order of its axes: C-contiguous, Fortran-ordered or neither."""
    shape = draw(st.tuples(*[st.integers(0, 4)] * 3))
    steps = draw(st.tuples(*[st.sampled_from([-2, -1, 1, 2])] * 3))
    base = np.arange(float(np.prod([2 * s + 1 for s in shape]))).reshape([2 * s + 1 for s in shape])
    view = base[tuple(slice(None, None, s) for s in steps)][tuple(slice(0, n) for n in shape)]
    return view.transpose(draw(st.permutations([0, 1, 2])))


@settings(max_examples=60, deadline=None)
@given(strided(), ints, floats, st.booleans())
def test_every_element_and_scalar_arrives(a, n, f, flag):
    out = np.full(a.size, np.nan)
    got_n, got_f, got_flag = _read(KernelArgs((a, n, f, flag), (), (), ()), out)
    np.testing.assert_array_equal(out, a.ravel())
    assert got_n == n and got_flag is flag
    assert np.float64(got_f).view(np.int64) == np.float64(f).view(np.int64)  # NaN's bits too


def test_each_dtype_and_group_arrives():
    u = np.linspace(0.0, 1.0, 5)
    steps = np.arange(-3, 4, dtype=np.int64)
    mask = np.eye(3, dtype=np.bool_)
    obs = np.arange(24, dtype=np.float32).reshape(2, 3, 4)[:, ::-1]
    obs.flags.writeable = False  # read-only arrays pass as they are
    got = _sums(KernelArgs((u,), (steps, mask), (obs,), ()))
    assert got == (u.sum(), 0, 3, obs.sum(), (5,), (7,), (3, 3), (2, 3, 4))


@njit
def _scalars(args):
    (zero_d, n, f, flag), _, _, _ = borrowed_groups(args)
    return zero_d[()], n, f, flag


def test_numpy_scalars_and_a_0d_array_arrive():
    got = _scalars(KernelArgs((np.array(2.5), np.int64(-7), np.float64(0.25), np.bool_(True)), (), (), ()))
    assert got == (2.5, -7, 0.25, True)


class _NoAddress:
    """What numba's dispatcher takes for a KernelArgs (its type), without a readable table."""

    def __init__(self, like, address=None):
        self._numba_type_ = like._numba_type_
        if address is not None:
            self._address = address


def test_an_object_without_a_table_address_is_an_error_not_a_crash():
    like = KernelArgs((np.zeros(3),), (np.zeros(4, dtype=np.int64), np.zeros((2, 2), dtype=np.bool_)), (), ())
    _write(like)  # compiled for this type
    with pytest.raises(AttributeError, match="_address"):
        _write(_NoAddress(like))
    with pytest.raises(TypeError):
        _write(_NoAddress(like, address="not an address"))


def test_a_kernel_writes_into_the_callers_arrays():
    u, steps, mask = np.zeros(3), np.zeros(4, dtype=np.int64), np.zeros((2, 2), dtype=np.bool_)
    args = KernelArgs((u,), (steps, mask), (), ())
    _write(args)
    _write(args)
    assert u[0] == 7.5 and steps.tolist() == [0, 0, 0, 2] and not mask[0, 0]


def test_a_copy_holds_arrays_of_its_own():
    """Pickled and loaded, or deep-copied, a KernelArgs is made again from its copied groups,
    so that its table points at the copies."""
    u, steps, mask = np.zeros(3), np.zeros(4, dtype=np.int64), np.zeros((2, 2), dtype=np.bool_)
    args = KernelArgs((u,), (steps, mask), (), ())
    for twin in (pickle.loads(pickle.dumps(args)), copy.deepcopy(args)):
        _write(twin)
        assert twin.groups[0][0][0] == 7.5 and twin.groups[1][0][-1] == 1
    assert u[0] == 0.0 and steps[-1] == 0  # the original's arrays untouched
    _write(copy.copy(args))  # a shallow copy shares them
    assert u[0] == 7.5 and steps[-1] == 1


def test_its_groups_and_table_cannot_be_replaced():
    args = KernelArgs((np.zeros(3),), (), (), ())
    with pytest.raises(AttributeError):
        args.groups = ((np.ones(3),), (), (), ())  # ty: ignore[invalid-assignment]
    with pytest.raises(ValueError, match="read-only"):
        args._table[1] = 0


@pytest.mark.parametrize("entry", ["text", np.int32(3), (1.0, 2.0), None, 2**63, 2**70, object()])
def test_an_entry_of_another_kind_is_refused_by_name(entry):
    with pytest.raises(TypeError, match=r"KernelArgs group 'plant' entry 1: .*an array, an int within int64"):
        KernelArgs((), (np.zeros(2), entry), (), ())
