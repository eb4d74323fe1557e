"""Numba kernels of the hierarchical order (:mod:`.levels`): one coarser Poisson level
picked from the one below it.

Kept extents enter a multi-level spatial hash by their axis-aligned box, on the level
whose cell is at least twice the box's middle half width: a thin ellipsoid then sits on a
fine level in a few more cells, instead of on the coarse level of its longest axis, where
every point near it would walk past it (the spheres and ellipsoids of the blunt fin
together: 0.33 s a level entered by the longest axis, against 0.07 s and 0.04 s for the
spheres and the ellipsoids alone).

A bucket holds chunks of :data:`CHUNK` entries, each entry the extent's id and its
padded bounding ball (float32) kept in the chunk itself, one row per coordinate: a query
tests a chunk's balls at once from contiguous memory and reads an extent only when its
ball holds the point (a chain of single entries, each pointing at its extent's arrays,
read about 21 extents from all over memory per query at 128^3: three times as slow). The
bucket of a hash cell keeps neighbouring cells together (:func:`bucket`), so that the
queries of a brick of points read the same lines.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import prange

from .._bits import lowest_bit
from .._jit import inline, kernel, parallel_kernel
from .._sparse import sparse_zeros
from ..geometry._extents import N_LEVELS, _bucket, inside_extent, level_of

#: entries per chunk of a bucket
CHUNK = 16
#: the rows of a chunk's balls: centre x, y, z and the padded grown bounding radius
BALL = 4
EMPTY = -1
#: the entries of :attr:`BallBuckets.state`: chunks used, overflowed (1: the pool ran out)
USED, OVERFLOWED = 0, 1
#: the low bits of each hash cell coordinate that :func:`bucket` keeps in order
LOCAL_BITS = 4


class BallBuckets(NamedTuple):
    """A multi-level spatial hash of kept extents (module docstring), one per slab of a
    level's candidates (:func:`select_level`): slab s's buckets are ``heads[s * size:
    (s + 1) * size]``, its chunks those from ``pool[s]`` to ``pool[s + 1]``."""

    hbase: float  #: the finest level's cell size, world units
    heads: np.ndarray  #: (slabs * size,) int32 each bucket's newest chunk (-1: none)
    ids: np.ndarray  #: (chunks, CHUNK) int32 the entries' extents
    #: (chunks, BALL, CHUNK) float32 the entries' balls, a row per coordinate
    balls: np.ndarray
    fill: np.ndarray  #: (chunks,) int32 entries used in each chunk
    nxt: np.ndarray  #: (chunks,) int32 the older chunk of the bucket (-1: none)
    level_count: np.ndarray  #: (slabs, N_LEVELS) int64 extents entered per level
    state: np.ndarray  #: (slabs, 2) int64 [USED (the next chunk), OVERFLOWED] per slab
    pool: np.ndarray  #: (slabs + 1,) int64 where each slab's chunks start


def new_buckets(sizes: np.ndarray, chunks: np.ndarray, hbase: float) -> BallBuckets:
    """Empty :class:`BallBuckets` for slabs of about ``sizes`` (S,) extents each, slab s
    with a pool of ``chunks[s]`` chunks (in memory maps: the chunks a run does not use
    cost nothing)."""
    sizes, chunks = np.asarray(sizes, dtype=np.int64), np.asarray(chunks, dtype=np.int64)
    bits = max(10, int(np.ceil(np.log2(max(2, int(sizes.max()))))) + 2)
    pool = np.concatenate([[0], np.cumsum(chunks)]).astype(np.int64)
    total = int(pool[-1])
    state = np.zeros((sizes.size, 2), dtype=np.int64)
    state[:, USED] = pool[:-1]
    return BallBuckets(
        float(hbase),
        np.full(sizes.size << bits, EMPTY, dtype=np.int32),
        sparse_zeros((total, CHUNK), np.int32),
        sparse_zeros((total, BALL, CHUNK), np.float32),
        sparse_zeros(total, np.int32),
        sparse_zeros(total, np.int32),
        np.zeros((sizes.size, N_LEVELS), dtype=np.int64),
        state,
        pool,
    )


@inline
def bucket(lv: int, ix: int, iy: int, iz: int, mask: int) -> int:
    """The bucket of hash cell (``ix``, ``iy``, ``iz``) of level ``lv``: the low
    :data:`LOCAL_BITS` bits of the coordinates interleaved (a Morton code: the cells of a
    block of 16^3 lie in 4096 neighbouring buckets) under a scrambled hash of the rest
    (:func:`curvisplat.geometry._extents._bucket`)."""
    x, y, z = np.int64(ix), np.int64(iy), np.int64(iz)
    low = np.int64(0)
    for b in range(LOCAL_BITS):
        low |= ((x >> b) & 1) << (3 * b)
        low |= ((y >> b) & 1) << (3 * b + 1)
        low |= ((z >> b) & 1) << (3 * b + 2)
    high = np.int64(_bucket(lv, x >> LOCAL_BITS, y >> LOCAL_BITS, z >> LOCAL_BITS, mask))
    return ((high << (3 * LOCAL_BITS)) | low) & mask


@inline
def _middle(half: np.ndarray, k: int) -> float:
    """The middle of extent ``k``'s three half widths."""
    a, b, c = half[k, 0], half[k, 1], half[k, 2]
    return max(min(a, b), min(max(a, b), c))


@kernel
def hash_base(candidates: np.ndarray, centers: np.ndarray, half: np.ndarray) -> float:
    """The finest cell size of a level's hash: the smallest middle half width of
    ``candidates``' boxes, at most the widest span of their centres (as
    :func:`curvisplat.geometry.extents._hash_base` gives for the middle half widths)."""
    small = np.inf
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for i in range(candidates.shape[0]):
        k = candidates[i]
        small = min(small, _middle(half, k))
        for a in range(3):
            lo[a] = min(lo[a], centers[k, a])
            hi[a] = max(hi[a], centers[k, a])
    if candidates.shape[0] == 0:
        return 1.0
    span = 1.0
    if candidates.shape[0] > 1:
        span = max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2])
    return max(min(small, span if span > 0 else 1.0), 1e-300)


@kernel
def slab_order(candidates, centers, rb, factor, most):
    """The candidates in slabs (:func:`select_level`): (by_slab, starts), the positions of
    ``candidates`` by slab along the axis their centres span most, stably (each slab's in
    their own order), and where each slab starts; slabs at least as wide as the farthest a
    grown extent reaches (its bounding radius times ``factor``, padded as :func:`_enter`
    pads it, with room to spare), at most ``most``. Fewer than 4 slabs: one."""
    n = candidates.shape[0]
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    big, far = 0.0, 0.0
    for i in range(n):
        k = candidates[i]
        big = max(big, rb[k])
        for a in range(3):
            lo[a] = min(lo[a], centers[k, a])
            hi[a] = max(hi[a], centers[k, a])
            far = max(far, abs(centers[k, a]))
    axis = 0
    for a in range(1, 3):
        if hi[a] - lo[a] > hi[axis] - lo[axis]:
            axis = a
    span = hi[axis] - lo[axis] if n > 0 else 0.0
    reach = big * factor * 1.01 + far * 1e-6 + 1e-300
    n_slabs = int(min(float(most), span // reach))
    if n_slabs < 4:
        by_slab = np.arange(n, dtype=np.int64)
        starts = np.zeros(2, dtype=np.int64)
        starts[1] = n
        return by_slab, starts
    width = span / n_slabs
    slab = np.empty(n, dtype=np.int64)
    starts = np.zeros(n_slabs + 1, dtype=np.int64)
    for i in range(n):
        t = min(int((centers[candidates[i], axis] - lo[axis]) // width), n_slabs - 1)
        slab[i] = t
        starts[t + 1] += 1
    for t in range(n_slabs):
        starts[t + 1] += starts[t]
    by_slab = np.empty(n, dtype=np.int64)
    put = starts[:-1].copy()
    for i in range(n):  # a counting sort: stable
        by_slab[put[slab[i]]] = i
        put[slab[i]] += 1
    return by_slab, starts


@inline
def _enter(p, x, y, z, rb, half_grown, factor, hbase, heads, first, mask, ids, balls, fill,
           nxt, level_count, state, end) -> None:  # fmt: skip
    """Enter extent ``p`` (centre x, y, z) in every cell of a slab's index (:class:`BallBuckets`'
    fields: its buckets ``heads[first:first + mask + 1]``, its level counts and state rows,
    its chunks up to ``end``) its grown box touches on the level of the box's middle half
    width; its ball is its bounding radius grown by ``factor`` and padded against the
    float32 rounding of the centre (half an ulp of each coordinate) and of the radius."""
    lv = level_of(_middle(half_grown, p), hbase)
    h = hbase * 2.0**lv
    radius = rb[p] * factor * 1.001 + (abs(x) + abs(y) + abs(z)) * 2.5e-7 + 1e-30
    hx, hy, hz = half_grown[p, 0], half_grown[p, 1], half_grown[p, 2]
    for ix in range(int(np.floor((x - hx) / h)), int(np.floor((x + hx) / h)) + 1):
        for iy in range(int(np.floor((y - hy) / h)), int(np.floor((y + hy) / h)) + 1):
            for iz in range(int(np.floor((z - hz) / h)), int(np.floor((z + hz) / h)) + 1):
                b = first + bucket(lv, ix, iy, iz, mask)
                c = heads[b]
                if c == EMPTY or fill[c] == CHUNK:
                    if state[USED] >= end:
                        state[OVERFLOWED] = 1
                        return
                    n = state[USED]
                    state[USED] = n + 1
                    nxt[n] = c
                    heads[b] = n
                    c = n
                e = fill[c]
                fill[c] = e + 1
                ids[c, e] = p
                balls[c, 0, e] = x
                balls[c, 1, e] = y
                balls[c, 2, e] = z
                balls[c, 3, e] = radius
    level_count[lv] += 1


@parallel_kernel
def select_level(
    order: np.ndarray,
    starts: np.ndarray,
    centers: np.ndarray,
    minv: np.ndarray,
    rb: np.ndarray,
    half_grown: np.ndarray,
    factor: float,
    index: BallBuckets,
) -> np.ndarray:
    """(K,) bool: which candidates ``order`` (K,) int64 point indices are kept by dart
    throwing with every extent grown by ``factor``: a candidate is kept unless its centre
    lies inside the grown extent of one kept before it.

    The candidates come in slabs, ``order[starts[s]:starts[s + 1]]`` slab s, each in
    their order, the slabs so wide that no grown extent reaches past the next one (one
    slab: the plain dart throwing). The even slabs are thrown in parallel, each into an
    index of its own (:class:`BallBuckets`), then the odd ones, each also against its
    neighbours': the dart throwing of the candidates in that order (the even slabs', then
    the odd slabs'), the same whatever the threads.

    ``centers`` (N, 3), ``minv`` (N, 3, 3), ``rb`` (N,): the extents' centres, unit-ball
    maps and bounding radii; ``half_grown`` (N, 3) their axis-aligned half widths times
    ``factor``, with which kept extents enter ``index``, empty. When a slab's pool runs
    out, its ``index.state[s, OVERFLOWED]`` is set and the result is not to be used (the
    caller starts again with larger pools)."""
    keep = np.zeros(order.shape[0], dtype=np.bool_)
    # the index's arrays taken out once (a namedtuple's field read in the loop costs a
    # reference count each time)
    hbase, heads, ids, balls = index.hbase, index.heads, index.ids, index.balls
    fill, nxt, level_count, state, pool = (
        index.fill,
        index.nxt,
        index.level_count,
        index.state,
        index.pool,
    )
    n_slabs = starts.shape[0] - 1
    size = heads.shape[0] // n_slabs
    mask = size - 1
    for phase in range(2):
        for half in prange((n_slabs - phase + 1) // 2):
            s = 2 * half + phase
            q = np.empty(3)  # the candidate's centre (a copy: a view per hit cost a count)
            for i in range(starts[s], starts[s + 1]):
                p = order[i]
                x, y, z = centers[p, 0], centers[p, 1], centers[p, 2]
                q[0], q[1], q[2] = x, y, z
                # held by a kept extent of this slab or a neighbour's? (in this loop, not
                # a helper's: as a helper it ran a third slower)
                found = False
                for o in range(max(0, s - 1), min(n_slabs, s + 2)):
                    for lv in range(N_LEVELS):
                        if level_count[o, lv] == 0:
                            continue
                        h = hbase * 2.0**lv
                        c = heads[o * size + bucket(lv, int(np.floor(x / h)), int(np.floor(y / h)),
                                                    int(np.floor(z / h)), mask)]  # fmt: skip
                        while c != EMPTY and not found:
                            hits = 0  # the chunk's balls at once: no branch over its entries
                            for e in range(CHUNK):
                                dx = x - np.float64(balls[c, 0, e])
                                dy = y - np.float64(balls[c, 1, e])
                                dz = z - np.float64(balls[c, 2, e])
                                r = np.float64(balls[c, 3, e])
                                hits |= np.int64(dx * dx + dy * dy + dz * dz < r * r) << e
                            hits &= (np.int64(1) << fill[c]) - 1
                            while hits:  # the hits in slot order (_bits)
                                e = lowest_bit(hits)
                                hits &= hits - 1
                                if inside_extent(q, ids[c, e], centers, minv, rb, factor):
                                    found = True
                                    break
                            c = nxt[c]
                        if found:
                            break
                    if found:
                        break
                if found:
                    continue
                keep[i] = True
                _enter(p, x, y, z, rb, half_grown, factor, hbase, heads, s * size, mask, ids,
                       balls, fill, nxt, level_count[s], state[s], pool[s + 1])  # fmt: skip
                if state[s, OVERFLOWED]:
                    break
    return keep
