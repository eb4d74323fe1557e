"""Rows of a tall array gathered in parallel: ``a[idx]`` for ``a`` (N, ...) of two or
more dimensions.

numpy gathers the rows of a two-dimensional array through its general index iterator,
an element at a time: 5 M random rows of (N, 3) float32 took 330-420 ms on our 2-core
box, the same rows copied by a parallel loop 70-110 ms (``take`` below; ``np.take``
along axis 0 copies whole rows where they are 8 or 16 bytes, not where they are 12).
The sampler's and the weights' arrays of centres, cells, offsets and balls are such
gathers, a dozen at several million rows each. One-dimensional gathers stay numpy's
(44 ms against 22 ms: not worth a kernel's signatures).
"""

from __future__ import annotations

import numpy as np
from numba import prange

from ._jit import parallel_kernel


@parallel_kernel
def _take_rows(a, idx, out) -> None:
    """``out[r] = a[idx[r]]`` for each row r (``a`` (N, m), ``out`` (R, m), ``idx`` (R,))."""
    m = a.shape[1]
    for r in prange(idx.size):
        s = idx[r]
        for c in range(m):
            out[r, c] = a[s, c]


def take(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``a[idx]``: the rows ``idx`` (R,) integer, each in [-N, N), of ``a`` (N, ...), in
    that order, a new C-contiguous array of ``a``'s dtype (R, ...). Rows of two or more
    dimensions of a C-contiguous ``a`` are copied in parallel (module docstring); other
    arrays, and an ``idx`` that is not integer, go to numpy (its errors too)."""
    idx = np.asarray(idx)
    if (
        a.ndim < 2
        or idx.ndim != 1
        or idx.dtype.kind not in "iu"
        or not a.flags.c_contiguous
        or a.dtype.kind not in "biuf"
        or a.shape[0] == 0
    ):
        return np.ascontiguousarray(a[idx])
    n = a.shape[0]
    if idx.size and (int(idx.min()) < -n or int(idx.max()) >= n):
        return a[idx]  # (numpy's IndexError, naming the row)
    flat = a.reshape(n, -1)
    out = np.empty((idx.size, flat.shape[1]), dtype=a.dtype)
    if idx.size:
        _take_rows(flat, idx.astype(np.int64, copy=False), out)
    return out.reshape((idx.size, *a.shape[1:]))


__all__ = ["take"]
