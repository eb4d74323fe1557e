"""Numba kernel of the sorting stage: a stable radix argsort of the splats' depths,
region-major when the frame is composited in regions (:mod:`.regions`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import prange

from .._jit import inline, parallel_kernel

KEY_BITS = 8  # radix digit; four passes sort the 32 bits of a float32 depth
_DIGIT = np.uint32((1 << KEY_BITS) - 1)
_PASSES = 4
_SIGN = np.uint32(0x80000000)
_ALL = np.uint32(0xFFFFFFFF)
LAYER_CHUNKS = 16  # chunks of the keys in the layer pass, and in the passes of one layer


class SortBuffers(NamedTuple):
    """Work arrays of :func:`radix_argsort` (kept between frames)."""

    keys: np.ndarray  #: (n,) uint32 the depths' bits, ordered as the depths
    keys2: np.ndarray  #: (n,) uint32 scratch of the passes
    order: np.ndarray  #: (n,) int32 the result
    tmp: np.ndarray  #: (n,) int32 scratch of the passes


def sort_buffers(n: int) -> SortBuffers:
    """Work arrays for :func:`radix_argsort` of ``n`` keys."""
    return SortBuffers(
        np.empty(n, dtype=np.uint32),
        np.empty(n, dtype=np.uint32),
        np.empty(n, dtype=np.int32),
        np.empty(n, dtype=np.int32),
    )


@parallel_kernel
def radix_argsort(keys: np.ndarray, buffers: SortBuffers, layer: np.ndarray) -> np.ndarray:
    """Stable argsort of float32 keys (ascending), int32: exact, so that the order of
    any subset of the keys is this order restricted to it (what compositing a set in
    regions on several machines relies on). ``layer``: (n,) int32 ranks, empty for
    none; when given, the order is layer-major, depth order within a layer.
    ``buffers`` from :func:`sort_buffers`; the returned order is one of them.

    The keys are first put in layer order (a stable counting pass in chunks of the
    keys, in parallel: each chunk counts its layers, then fills its runs of them), then each layer's keys are sorted on their own, the layers in
    parallel: LSD radix passes of 8 bits over the keys' bits mapped to unsigned
    integers in the floats' order. Each pass moves the keys with their indices, so
    that it reads both in sequence (gathering each key through its index missed the
    cache on every read), and a pass whose digit all of a layer's keys share is
    skipped."""
    key_a, key_b = buffers.keys, buffers.keys2
    idx_a, idx_b = buffers.order, buffers.tmp
    n = keys.size
    bits = keys.view(np.uint32)
    groups = 1
    for i in range(layer.size):
        groups = max(groups, layer[i] + 1)
    # the layer pass in fixed chunks (not the thread count: the same order whatever
    # it is), each counting its layers, then filling its runs of them
    chunks = min(LAYER_CHUNKS, max(1, n))
    size = (n + chunks - 1) // chunks
    count = np.zeros((chunks, groups), dtype=np.int64)
    if layer.size == 0:
        for c in range(chunks):
            count[c, 0] = max(0, min(n, (c + 1) * size) - c * size)
    else:
        for c in prange(chunks):
            for i in range(c * size, min(n, (c + 1) * size)):
                count[c, layer[i]] += 1
    start = np.zeros(groups + 1, dtype=np.int64)
    cursor = np.empty((chunks, groups), dtype=np.int64)
    total = 0
    for g in range(groups):
        start[g] = total
        for c in range(chunks):
            cursor[c, g] = total
            total += count[c, g]
    start[groups] = total
    for c in prange(chunks):
        for i in range(c * size, min(n, (c + 1) * size)):
            g = layer[i] if layer.size else 0
            at = cursor[c, g]
            cursor[c, g] = at + 1
            b = bits[i]
            if b == _SIGN:  # -0.0 is +0.0
                b = np.uint32(0)
            key_a[at] = (b ^ _ALL) if b & _SIGN else (b | _SIGN)
            idx_a[at] = i
    if groups == 1:  # one layer: each pass in parallel over chunks of the keys
        _sort_chunked(key_a, key_b, idx_a, idx_b, n, chunks, size)
        return idx_a
    for g in prange(groups):
        _sort_range(key_a, key_b, idx_a, idx_b, start[g], start[g + 1])
    return idx_a


@inline
def _sort_chunked(key_a, key_b, idx_a, idx_b, n, chunks, size) -> None:
    """Sort ``key_a[:n]`` stably, ``idx_a[:n]`` along, the result in place, each LSD
    pass in parallel over ``chunks`` fixed chunks of ``size`` keys (the same order
    whatever the thread count): each chunk counts its digits, a prefix sum over (digit,
    chunk) places every chunk's run of each digit, and the chunks move their keys (a
    pass whose digit every key shares is skipped)."""
    if n == 0:
        return
    digits = 1 << KEY_BITS
    src_k, dst_k, src_i, dst_i = key_a, key_b, idx_a, idx_b
    moves = 0
    count = np.zeros((chunks, digits), dtype=np.int64)
    cursor = np.empty((chunks, digits), dtype=np.int64)
    for p in range(_PASSES):
        shift = np.uint32(p * KEY_BITS)
        for c in prange(chunks):
            row = count[c]
            row[:] = 0
            for i in range(c * size, min(n, (c + 1) * size)):
                row[(src_k[i] >> shift) & _DIGIT] += 1
        first = np.int64((src_k[0] >> shift) & _DIGIT)
        shared = 0
        for c in range(chunks):
            shared += count[c, first]
        if shared == n:
            continue  # every key has this digit: the pass would change nothing
        total = 0
        for d in range(digits):
            for c in range(chunks):
                cursor[c, d] = total
                total += count[c, d]
        for c in prange(chunks):
            at = cursor[c]
            for i in range(c * size, min(n, (c + 1) * size)):
                u = src_k[i]
                d = (u >> shift) & _DIGIT
                dst_k[at[d]] = u
                dst_i[at[d]] = src_i[i]
                at[d] += 1
        src_k, dst_k = dst_k, src_k
        src_i, dst_i = dst_i, src_i
        moves += 1
    if moves % 2:  # an odd number of passes ran: the result is in the _b arrays
        for c in prange(chunks):
            for i in range(c * size, min(n, (c + 1) * size)):
                key_a[i] = src_k[i]
                idx_a[i] = src_i[i]


@inline
def _sort_range(key_a, key_b, idx_a, idx_b, lo, hi) -> None:
    """Sort ``key_a[lo:hi]`` stably, ``idx_a[lo:hi]`` along, the result in place (the
    ``_b`` arrays are scratch)."""
    count = np.zeros((_PASSES, (1 << KEY_BITS) + 1), dtype=np.int64)
    for i in range(lo, hi):
        u = key_a[i]
        for p in range(_PASSES):
            count[p, ((u >> np.uint32(p * KEY_BITS)) & _DIGIT) + 1] += 1
    src_k, dst_k, src_i, dst_i = key_a, key_b, idx_a, idx_b
    moves = 0
    for p in range(_PASSES):
        shift = np.uint32(p * KEY_BITS)
        if hi == lo or count[p, ((src_k[lo] >> shift) & _DIGIT) + 1] == hi - lo:
            continue  # every key has this digit: the pass would change nothing
        count[p, 0] = lo
        for d in range(1 << KEY_BITS):
            count[p, d + 1] += count[p, d]
        for i in range(lo, hi):
            u = src_k[i]
            d = (u >> shift) & _DIGIT
            at = count[p, d]
            count[p, d] = at + 1
            dst_k[at] = u
            dst_i[at] = src_i[i]
        src_k, dst_k = dst_k, src_k
        src_i, dst_i = dst_i, src_i
        moves += 1
    if moves % 2:  # an odd number of passes ran: the result is in the _b arrays
        for i in range(lo, hi):
            key_a[i] = src_k[i]
            idx_a[i] = src_i[i]
