"""Borrowed arrays (``curvisplat._borrowed.borrowed``): the same data, no reference count."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange
from numba.core import cgutils, types
from numba.extending import intrinsic

from curvisplat._borrowed import borrowed


class Pair(NamedTuple):
    a: np.ndarray
    b: np.ndarray
    scale: float


@intrinsic
def _has_meminfo(typingctx, x):
    """Whether array ``x`` carries a meminfo (a reference count)."""

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, value=args[0])
        null = cgutils.get_null_value(ary.meminfo.type)
        return builder.icmp_unsigned("!=", ary.meminfo, null)

    return types.boolean(x), codegen


@njit
def _write_through(a):
    b = borrowed(a)
    b[1] = 7.0
    return _has_meminfo(a), _has_meminfo(b), b.shape[0], b.sum()


@njit
def _bundle(pair, nested):
    p = borrowed(pair)
    (x, (y, n)) = borrowed(nested)
    p.a[0] += p.scale
    p.b[0, 2] = 9
    x[0] = -1.0
    y[1] = n
    return (_has_meminfo(p.a), _has_meminfo(p.b), _has_meminfo(x), _has_meminfo(y), p.scale)


@njit(parallel=True)
def _threads_write(out):
    for t in prange(out.shape[0]):
        row = borrowed(out)[t]
        for k in range(row.size):
            row[k] = t * 100 + k


def test_a_borrowed_array_is_the_same_memory_without_a_count():
    a = np.arange(5.0)
    counted, still, size, total = _write_through(a)
    assert counted and not still
    assert size == 5 and total == a.sum() and a[1] == 7.0


def test_bundles_are_borrowed_member_by_member():
    a, b = np.zeros(3), np.zeros((2, 3), dtype=np.int32)
    x, y = np.ones(2), np.zeros(4, dtype=np.int64)
    flags = _bundle(Pair(a, b, 2.5), (x, (y, 3)))
    assert flags == (False, False, False, False, 2.5)
    assert a[0] == 2.5 and b[0, 2] == 9 and x[0] == -1.0 and y[1] == 3


def test_threads_write_through_borrowed_rows():
    out = np.zeros((8, 5))
    _threads_write(out)
    assert np.array_equal(out, np.arange(8)[:, None] * 100 + np.arange(5)[None, :])
