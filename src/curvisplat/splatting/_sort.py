"""Numba kernel of the sorting stage: a stable radix argsort of the splats' depths."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import kernel

KEY_BITS = 12  # radix digit; two passes sort 24-bit keys
_DIGIT = np.uint32((1 << KEY_BITS) - 1)


class SortBuffers(NamedTuple):
    """Work arrays of :func:`radix_argsort` (kept between frames)."""

    keys: np.ndarray  #: (n,) uint32 the quantised keys
    tmp: np.ndarray  #: (n,) int32 the order after the first pass
    order: np.ndarray  #: (n,) int32 the result
    count: np.ndarray  #: (2, 2^KEY_BITS + 1) int32 each pass's digit histogram


def sort_buffers(n: int) -> SortBuffers:
    """Work arrays for :func:`radix_argsort` of ``n`` keys."""
    return SortBuffers(
        np.empty(n, dtype=np.uint32),
        np.empty(n, dtype=np.int32),
        np.empty(n, dtype=np.int32),
        np.empty((2, (1 << KEY_BITS) + 1), dtype=np.int32),
    )


@kernel
def radix_argsort(keys: np.ndarray, buffers: SortBuffers) -> np.ndarray:
    """Stable argsort of float keys (ascending), int32, by their place in the keys'
    range quantised to 24 bits (2^-24 of the range: the resolution of a float32 depth),
    two LSD radix passes of 12 bits whose histograms fit the L1 cache. ``buffers`` from
    :func:`sort_buffers`; the returned order is one of them."""
    ukey, tmp, order, count = buffers.keys, buffers.tmp, buffers.order, buffers.count
    n = keys.size
    lo, hi = np.inf, -np.inf
    for i in range(n):
        lo = min(lo, keys[i])
        hi = max(hi, keys[i])
    scale = (float(1 << (2 * KEY_BITS)) - 1.0) / (hi - lo) if hi > lo else 0.0
    count[:] = 0
    for i in range(n):
        u = np.uint32((keys[i] - lo) * scale)  # truncation keeps the order
        ukey[i] = u
        count[0, (u & _DIGIT) + 1] += 1
        count[1, (u >> np.uint32(KEY_BITS)) + 1] += 1
    for p in range(2):
        for d in range(1 << KEY_BITS):
            count[p, d + 1] += count[p, d]
    for i in range(n):
        d = ukey[i] & _DIGIT
        tmp[count[0, d]] = i
        count[0, d] += 1
    for i in range(n):
        j = tmp[i]
        d = ukey[j] >> np.uint32(KEY_BITS)
        order[count[1, d]] = j
        count[1, d] += 1
    return order
