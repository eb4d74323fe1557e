"""Numba kernels of sphere/ellipsoid extents: whether a point is inside one, and a
multi-level spatial hash over many of them (which extents hold a point), with which a
finished splat set is checked (coverage, Poisson violations) independently of the
sampler's own bookkeeping (:mod:`.extents`).

Every extent is given by its centre ``c`` (3,), a matrix ``minv`` (3, 3) that maps a world
offset to unit-ball coordinates (a point ``p`` is inside iff ``|minv @ (p - c)|^2 < 1``)
and a bounding radius ``rb`` (its longest semi-axis). An extent lives on the level whose
cell size ``h = hbase * 2**L`` is the smallest with ``h >= 2 rb`` and is entered in each
of the (at most 8) cells of that level its bounding box touches, so a query reads one
bucket per level; levels span a factor 2 each and empty levels are skipped.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import prange

from .._jit import inline, kernel, parallel_kernel

N_LEVELS = 48
EMPTY = -1


@inline
def _bucket(level: int, ix: int, iy: int, iz: int, mask: int) -> int:
    """Bucket of a hash cell: a linear combination of the cell's integer coordinates,
    scrambled by MurmurHash3's 64-bit finaliser so that neighbouring cells spread."""
    h = (
        np.uint64(ix) * np.uint64(0x9E3779B97F4A7C15)
        + np.uint64(iy) * np.uint64(0xC2B2AE3D27D4EB4F)
        + np.uint64(iz) * np.uint64(0x165667B19E3779F9)
        + np.uint64(level) * np.uint64(0x27D4EB2F165667C5)
    )
    h ^= h >> np.uint64(33)
    h *= np.uint64(0xFF51AFD7ED558CCD)
    h ^= h >> np.uint64(33)
    h *= np.uint64(0xC4CEB9FE1A85EC53)
    h ^= h >> np.uint64(33)
    return int(h & np.uint64(mask))


@kernel
def level_of(rb: float, hbase: float) -> int:
    """Hash level of an extent with bounding radius ``rb``."""
    lv = 0
    h = hbase
    while h < 2.0 * rb and lv < N_LEVELS - 1:
        h *= 2.0
        lv += 1
    return lv


class HashIndex(NamedTuple):
    """The hash index's arrays: an extent is entered in each of the (at most 8) cells of
    its level that its bounding box touches, so a query reads one bucket per level."""

    hbase: float  #: the finest level's cell size, world units
    heads: np.ndarray  #: (buckets,) int32 first entry of each bucket (-1: empty)
    entry_extent: np.ndarray  #: (entries,) int32 the extent of each entry
    entry_next: np.ndarray  #: (entries,) int32 the bucket's next entry (-1: last)
    level_count: np.ndarray  #: (N_LEVELS,) int64 extents per level
    used: np.ndarray  #: (1,) int64 entries used


def new_index(capacity: int, hbase: float) -> HashIndex:
    """An empty hash index for up to ``capacity`` extents."""
    bits = max(10, int(np.ceil(np.log2(max(2, capacity)))) + 2)
    return HashIndex(
        float(hbase),
        np.full(1 << bits, EMPTY, dtype=np.int32),
        np.full(8 * capacity, EMPTY, dtype=np.int32),
        np.full(8 * capacity, EMPTY, dtype=np.int32),
        np.zeros(N_LEVELS, dtype=np.int64),
        np.zeros(1, dtype=np.int64),
    )


@kernel
def index_insert(k: int, centers: np.ndarray, rb: np.ndarray, index: HashIndex) -> None:
    """Add extent ``k`` to the hash index."""
    index_insert_box(k, centers, rb[k], rb[k], rb[k], level_of(rb[k], index.hbase), index)


@kernel
def index_insert_box(
    k: int, centers: np.ndarray, hx: float, hy: float, hz: float, lv: int, index: HashIndex
) -> None:
    """Enter extent ``k`` on level ``lv`` in every cell its axis-aligned box (half widths
    ``hx``, ``hy``, ``hz`` about its centre) touches."""
    heads, ent_ext, ent_next, level_count, used = (
        index.heads, index.entry_extent, index.entry_next, index.level_count, index.used
    )  # fmt: skip
    h = index.hbase * 2.0**lv
    mask = heads.size - 1
    x0, x1 = int(np.floor((centers[k, 0] - hx) / h)), int(np.floor((centers[k, 0] + hx) / h))
    y0, y1 = int(np.floor((centers[k, 1] - hy) / h)), int(np.floor((centers[k, 1] + hy) / h))
    z0, z1 = int(np.floor((centers[k, 2] - hz) / h)), int(np.floor((centers[k, 2] + hz) / h))
    for ix in range(x0, x1 + 1):
        for iy in range(y0, y1 + 1):
            for iz in range(z0, z1 + 1):
                b = _bucket(lv, ix, iy, iz, mask)
                e = used[0]
                used[0] += 1
                ent_ext[e] = k
                ent_next[e] = heads[b]
                heads[b] = e
    level_count[lv] += 1


@inline
def inside_extent(
    p: np.ndarray, k: int, centers: np.ndarray, minv: np.ndarray, rb: np.ndarray, slack: float
) -> bool:
    """Is ``p`` inside extent ``k`` grown by the factor ``slack`` (1 for the extent)?"""
    dx = p[0] - centers[k, 0]
    dy = p[1] - centers[k, 1]
    dz = p[2] - centers[k, 2]
    r = rb[k] * slack
    if dx * dx + dy * dy + dz * dz >= r * r:
        return False
    a = minv[k, 0, 0] * dx + minv[k, 0, 1] * dy + minv[k, 0, 2] * dz
    b = minv[k, 1, 0] * dx + minv[k, 1, 1] * dy + minv[k, 1, 2] * dz
    c = minv[k, 2, 0] * dx + minv[k, 2, 1] * dy + minv[k, 2, 2] * dz
    return a * a + b * b + c * c < slack * slack


@inline
def _probe(
    p: np.ndarray,
    lv: int,
    centers: np.ndarray,
    minv: np.ndarray,
    rb: np.ndarray,
    index: HashIndex,
    before: int,
    slack: float,
) -> int:
    """Look for a containing extent in level ``lv``'s bucket of ``p``; -1 if none."""
    hbase, heads, ent_ext, ent_next = index.hbase, index.heads, index.entry_extent, index.entry_next
    h = hbase * 2.0**lv
    e = heads[
        _bucket(
            lv,
            int(np.floor(p[0] / h)),
            int(np.floor(p[1] / h)),
            int(np.floor(p[2] / h)),
            heads.size - 1,
        )
    ]
    while e != EMPTY:
        k = ent_ext[e]
        if k < before and inside_extent(p, k, centers, minv, rb, slack):
            return k
        e = ent_next[e]
    return -1


@kernel
def index_find(
    p: np.ndarray,
    centers: np.ndarray,
    minv: np.ndarray,
    rb: np.ndarray,
    index: HashIndex,
    before: int,
    slack: float,
) -> int:
    """Index of an extent with index < ``before`` that contains ``p`` (grown by the factor
    ``slack``), or -1."""
    level_count = index.level_count
    for lv in range(N_LEVELS):
        if level_count[lv] > 0:
            k = _probe(p, lv, centers, minv, rb, index, before, slack)
            if k >= 0:
                return k
    return -1


@parallel_kernel
def count_covered(
    queries: np.ndarray, centers: np.ndarray, minv: np.ndarray, rb: np.ndarray, index: HashIndex
) -> np.ndarray:
    """Per query point (Q, 3): True when some extent contains it."""
    out = np.zeros(queries.shape[0], dtype=np.bool_)
    n = centers.shape[0]
    for q in prange(queries.shape[0]):
        out[q] = index_find(queries[q], centers, minv, rb, index, n, 1.0) >= 0
    return out


@parallel_kernel
def count_violations(
    centers: np.ndarray, minv: np.ndarray, rb: np.ndarray, index: HashIndex
) -> int:
    """Number of extents whose centre lies inside an extent of lower index."""
    bad = np.zeros(centers.shape[0], dtype=np.int64)
    for k in prange(centers.shape[0]):
        if index_find(centers[k], centers, minv, rb, index, k, 1.0) >= 0:
            bad[k] = 1
    return int(bad.sum())


@kernel
def fill_index(centers: np.ndarray, rb: np.ndarray, index: HashIndex) -> None:
    """Enter every extent into an empty index."""
    for k in range(centers.shape[0]):
        index_insert(k, centers, rb, index)
