"""Numba kernel of the hierarchical order (:mod:`.levels`): one coarser Poisson level
picked from the one below it."""

from __future__ import annotations

import numpy as np

from .._jit import kernel
from ..geometry._extents import HashIndex, index_find, index_insert


@kernel
def select_level(
    candidates: np.ndarray,
    centers: np.ndarray,
    minv: np.ndarray,
    rb: np.ndarray,
    rb_grown: np.ndarray,
    factor: float,
    index: HashIndex,
) -> np.ndarray:
    """(K,) bool: which of ``candidates`` (K,) int64 point indices, in their order, are
    kept by dart throwing with every extent grown by ``factor``: a candidate is kept
    unless its centre lies inside the grown extent of one kept before it.

    ``centers`` (N, 3), ``minv`` (N, 3, 3), ``rb`` (N,): the extents' centres, unit-ball
    maps and bounding radii; ``rb_grown`` the radii times ``factor``, with which kept
    extents enter ``index``, an empty hash index whose finest cell is below the
    smallest of them."""
    n = centers.shape[0]
    keep = np.zeros(candidates.shape[0], dtype=np.bool_)
    for i in range(candidates.shape[0]):
        p = candidates[i]
        # index_find grows each stored extent by ``factor`` (its ``slack``); only kept
        # extents are stored, so any it finds was kept before this one
        if index_find(centers[p], centers, minv, rb, index, n, factor) < 0:
            keep[i] = True
            index_insert(p, centers, rb_grown, index)
    return keep
