"""The parallel row gather (``curvisplat._take.take``) against numpy's own ``a[idx]``."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from curvisplat._take import take

DTYPES = [np.float32, np.float64, np.int32, np.int64, np.uint8, np.bool_]


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 40),
    tail=st.sampled_from([(), (1,), (3,), (4,), (3, 3), (2, 5)]),
    dtype=st.sampled_from(DTYPES),
    data=st.data(),
)
def test_take_is_numpys_gather_bit_for_bit(n, tail, dtype, data):
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    a = (rng.normal(size=(n, *tail)) * 100).astype(dtype)
    idx = np.array(data.draw(st.lists(st.integers(-n, n - 1), max_size=60)), dtype=np.int64)
    idx = idx.astype(data.draw(st.sampled_from([np.int32, np.int64, np.intp])))
    got = take(a, idx)
    want = a[idx]
    assert got.dtype == want.dtype and got.shape == want.shape
    assert got.flags.c_contiguous
    assert np.array_equal(got.view(np.uint8), np.ascontiguousarray(want).view(np.uint8))


def test_take_of_a_permutation_moves_every_row():
    rng = np.random.default_rng(3)
    a = rng.random((100_000, 3)).astype(np.float32)
    perm = rng.permutation(a.shape[0])
    got = take(a, perm)
    assert np.array_equal(got[np.argsort(perm)], a)  # the inverse permutation restores it


def test_take_of_a_strided_array_and_bad_rows_are_numpys():
    a = np.arange(60.0).reshape(10, 6)[:, ::2]  # not C-contiguous: numpy's gather
    assert np.array_equal(take(a, np.array([9, 0, -1])), a[[9, 0, -1]])
    with pytest.raises(IndexError):
        take(np.zeros((5, 3)), np.array([0, 5]))
    with pytest.raises(IndexError):
        take(np.zeros((5, 3)), np.array([-6]))
