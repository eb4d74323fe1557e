"""Numba kernel of the sorting stage: a stable radix argsort of the splats' depths,
region-major when the frame is composited in regions (:mod:`.regions`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import kernel

KEY_BITS = 11  # radix digit; three passes sort the 32 bits of a float32 depth
_DIGIT = np.uint32((1 << KEY_BITS) - 1)
_PASSES = 3
_SIGN = np.uint32(0x80000000)
_ALL = np.uint32(0xFFFFFFFF)


class SortBuffers(NamedTuple):
    """Work arrays of :func:`radix_argsort` (kept between frames)."""

    keys: np.ndarray  #: (n,) uint32 the depths' bits, ordered as the depths
    tmp: np.ndarray  #: (n,) int32 the order after odd passes
    order: np.ndarray  #: (n,) int32 the result
    count: np.ndarray  #: (3, 2^KEY_BITS + 1) int32 each pass's digit histogram


def sort_buffers(n: int) -> SortBuffers:
    """Work arrays for :func:`radix_argsort` of ``n`` keys."""
    return SortBuffers(
        np.empty(n, dtype=np.uint32),
        np.empty(n, dtype=np.int32),
        np.empty(n, dtype=np.int32),
        np.empty((_PASSES, (1 << KEY_BITS) + 1), dtype=np.int32),
    )


@kernel
def radix_argsort(keys: np.ndarray, buffers: SortBuffers, layer: np.ndarray) -> np.ndarray:
    """Stable argsort of float32 keys (ascending), int32: exact, so that the order of
    any subset of the keys is this order restricted to it (what compositing a set in
    regions on several machines relies on). Three LSD radix passes of 11 bits over the
    keys' bits mapped to unsigned integers in the floats' order (their histograms fit
    the L1 cache). ``layer``: (n,) int32 ranks, empty for none; when given, the order is
    layer-major (a stable counting pass by layer last), depth order within a layer.
    ``buffers`` from :func:`sort_buffers`; the returned order is one of them."""
    ukey, tmp, order, count = buffers.keys, buffers.tmp, buffers.order, buffers.count
    n = keys.size
    count[:] = 0
    bits = keys.view(np.uint32)
    for i in range(n):
        b = bits[i]
        if b == _SIGN:  # -0.0 is +0.0
            b = np.uint32(0)
        u = (b ^ _ALL) if b & _SIGN else (b | _SIGN)
        ukey[i] = u
        for p in range(_PASSES):
            count[p, ((u >> np.uint32(p * KEY_BITS)) & _DIGIT) + 1] += 1
    for p in range(_PASSES):
        for d in range(1 << KEY_BITS):
            count[p, d + 1] += count[p, d]
    # pass 0 reads the identity, pass 1 reads tmp into order, pass 2 order into tmp
    for i in range(n):
        d = ukey[i] & _DIGIT
        tmp[count[0, d]] = i
        count[0, d] += 1
    for i in range(n):
        j = tmp[i]
        d = (ukey[j] >> np.uint32(KEY_BITS)) & _DIGIT
        order[count[1, d]] = j
        count[1, d] += 1
    for i in range(n):
        j = order[i]
        d = ukey[j] >> np.uint32(2 * KEY_BITS)
        tmp[count[2, d]] = j
        count[2, d] += 1
    if layer.size == 0:
        order[:] = tmp
        return order
    top = 0
    for i in range(n):
        top = max(top, layer[i])
    start = np.zeros(top + 2, dtype=np.int64)
    for i in range(n):
        start[layer[i] + 1] += 1
    for r in range(top + 1):
        start[r + 1] += start[r]
    for i in range(n):
        j = tmp[i]
        order[start[layer[j]]] = j
        start[layer[j]] += 1
    return order
