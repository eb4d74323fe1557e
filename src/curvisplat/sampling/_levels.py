"""Numba kernels of the hierarchical order (:mod:`.levels`): one coarser Poisson level
picked from the one below it.

Kept extents enter a multi-level spatial hash (:mod:`curvisplat.geometry._extents`) by
their axis-aligned box, on the level whose cell is at least twice the box's middle half
width: a thin ellipsoid then sits on a fine level in a few more cells, instead of on the
coarse level of its longest axis, where every point near it would walk past it (the
spheres and ellipsoids of the blunt fin together: 0.33 s a level entered by the longest
axis, against 0.07 s and 0.04 s for the spheres and the ellipsoids alone).
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel
from ..geometry._extents import HashIndex, index_find, index_insert_box, level_of


@kernel
def _middle(half: np.ndarray, k: int) -> float:
    a, b, c = half[k, 0], half[k, 1], half[k, 2]
    return max(min(a, b), min(max(a, b), c))


@kernel
def box_entries(candidates: np.ndarray, centers: np.ndarray, half: np.ndarray, hbase: float) -> int:
    """How many hash entries :func:`insert_box` makes for all of ``candidates``."""
    total = 0
    for i in range(candidates.shape[0]):
        k = candidates[i]
        h = hbase * 2.0 ** level_of(_middle(half, k), hbase)
        cells = 1
        for a in range(3):
            lo = int(np.floor((centers[k, a] - half[k, a]) / h))
            hi = int(np.floor((centers[k, a] + half[k, a]) / h))
            cells *= hi - lo + 1
        total += cells
    return total


@kernel
def insert_box(k: int, centers: np.ndarray, half: np.ndarray, index: HashIndex) -> None:
    """Enter extent ``k`` (axis-aligned half widths ``half[k]``) in every cell that its
    box touches on the level of its middle half width."""
    lv = level_of(_middle(half, k), index.hbase)
    index_insert_box(k, centers, half[k, 0], half[k, 1], half[k, 2], lv, index)


@kernel
def select_level(
    candidates: np.ndarray,
    centers: np.ndarray,
    minv: np.ndarray,
    rb: np.ndarray,
    half_grown: np.ndarray,
    factor: float,
    index: HashIndex,
) -> np.ndarray:
    """(K,) bool: which of ``candidates`` (K,) int64 point indices, in their order, are
    kept by dart throwing with every extent grown by ``factor``: a candidate is kept
    unless its centre lies inside the grown extent of one kept before it.

    ``centers`` (N, 3), ``minv`` (N, 3, 3), ``rb`` (N,): the extents' centres, unit-ball
    maps and bounding radii; ``half_grown`` (N, 3) their axis-aligned half widths times
    ``factor``, with which kept extents enter ``index``, an empty hash index with room
    for :func:`box_entries` entries."""
    n = centers.shape[0]
    keep = np.zeros(candidates.shape[0], dtype=np.bool_)
    for i in range(candidates.shape[0]):
        p = candidates[i]
        # index_find grows each stored extent by ``factor`` (its ``slack``); only kept
        # extents are stored, so any it finds was kept before this one
        if index_find(centers[p], centers, minv, rb, index, n, factor) < 0:
            keep[i] = True
            insert_box(p, centers, half_grown, index)
    return keep
