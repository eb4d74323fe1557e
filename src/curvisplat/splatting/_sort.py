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
LAYER_CHUNKS = 16  # chunks of the keys in the layer pass
MSD_MIN = 1 << 20  # a layer of this many keys is first split on its top digit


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
    for g in prange(groups):
        _sort_range(key_a, key_b, idx_a, idx_b, start[g], start[g + 1])
    return idx_a


@inline
def _histograms(keys, lo, hi, passes):
    """(_PASSES, 257) int64: per digit position below ``passes``, the count of each
    digit value over ``keys[lo:hi]`` (at index value + 1)."""
    count = np.zeros((_PASSES, (1 << KEY_BITS) + 1), dtype=np.int64)
    for i in range(lo, hi):
        u = keys[i]
        for p in range(passes):
            count[p, ((u >> np.uint32(p * KEY_BITS)) & _DIGIT) + 1] += 1
    return count


@inline
def _lsd(src_k, dst_k, src_i, dst_i, lo, hi, count, passes) -> None:
    """Stable LSD passes over the digits below ``passes`` of ``src_k[lo:hi]`` (``count``
    its :func:`_histograms`; a pass whose digit all keys share is skipped), ``src_i``
    along; the result in the ``src`` arrays (the ``dst`` ones are scratch)."""
    key_a, idx_a = src_k, src_i
    moves = 0
    for p in range(passes):
        shift = np.uint32(p * KEY_BITS)
        if count[p, ((src_k[lo] >> shift) & _DIGIT) + 1] == hi - lo:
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
    if moves % 2:  # an odd number of passes ran: the result is in the scratch arrays
        for i in range(lo, hi):
            key_a[i] = src_k[i]
            idx_a[i] = src_i[i]


@inline
def _sort_range(key_a, key_b, idx_a, idx_b, lo, hi) -> None:
    """Sort ``key_a[lo:hi]`` stably, ``idx_a[lo:hi]`` along, the result in place (the
    ``_b`` arrays are scratch).

    A range of MSD_MIN keys or more is first split stably on the most significant digit
    its keys do not all share, into the ``_b`` arrays; then each part, small enough to
    stay in cache, is sorted on the digits below with LSD passes and put back. (LSD
    passes over the whole range scatter each key across arrays far larger than the
    caches, pass after pass.)"""
    if hi - lo < 2:
        return
    count = _histograms(key_a, lo, hi, _PASSES)
    top = -1  # the most significant digit the keys do not all share
    for p in range(_PASSES - 1, -1, -1):
        if count[p, ((key_a[lo] >> np.uint32(p * KEY_BITS)) & _DIGIT) + 1] != hi - lo:
            top = p
            break
    if top < 0:
        return  # all keys equal: already in order
    if hi - lo < MSD_MIN or top == 0:
        _lsd(key_a, key_b, idx_a, idx_b, lo, hi, count, top + 1)
        return
    shift = np.uint32(top * KEY_BITS)
    edge = np.empty((1 << KEY_BITS) + 1, dtype=np.int64)  # where each part starts
    edge[0] = lo
    for d in range(1 << KEY_BITS):
        edge[d + 1] = edge[d] + count[top, d + 1]
    cursor = edge[:-1].copy()
    for i in range(lo, hi):
        u = key_a[i]
        d = (u >> shift) & _DIGIT
        at = cursor[d]
        cursor[d] = at + 1
        key_b[at] = u
        idx_b[at] = idx_a[i]
    for d in range(1 << KEY_BITS):
        s, e = edge[d], edge[d + 1]
        if e - s > 1:
            _lsd(key_b, key_a, idx_b, idx_a, s, e, _histograms(key_b, s, e, top), top)
        for i in range(s, e):
            key_a[i] = key_b[i]
            idx_a[i] = idx_b[i]
