"""Numba kernels of point location in a curvilinear grid: which cell holds a world point.

A walk from a nearby cell first (the previous sample along a ray, or the cell a
resampled point came from): a failed Newton inversion points, by its (u, v, w) outside
[0, 1]^3, to the neighbour to try next. Then the cells listed in the point's bin of a
uniform bin grid over the cells' bounding boxes (:class:`.locate.CellBins`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._jit import inline, kernel, parallel_kernel
from ._trilinear import invert

EPS = 1e-7  # (u, v, w) tolerance of "inside a cell"


@inline
def in_unit_cube(uvw) -> bool:
    """Is (u, v, w) in [0, 1]^3, within EPS?"""
    return (
        -EPS <= uvw[0] <= 1.0 + EPS and -EPS <= uvw[1] <= 1.0 + EPS and -EPS <= uvw[2] <= 1.0 + EPS
    )


@kernel
def locate(points, p, cell, uvw, bins, walk_steps, q, jac) -> bool:
    """Find the cell holding world point ``p``: first ``cell`` (3,) int64 (a nearby cell,
    or -1: none) and a walk of at most ``walk_steps`` cells from it, then the cells
    listed in p's bin whose (slightly widened) bounding box holds it. ``cell`` and
    ``uvw`` (3,) receive the cell and the offsets (``cell[0]`` -1 when none holds p);
    ``q`` (3,) and ``jac`` (3, 3) are scratch."""
    ni, nj, nk = points.shape[0] - 1, points.shape[1] - 1, points.shape[2] - 1
    if cell[0] >= 0:
        for _ in range(walk_steps):
            if invert(points, cell[0], cell[1], cell[2], p, uvw, q, jac) and in_unit_cube(uvw):
                return True
            moved = False
            for a, n in ((0, ni), (1, nj), (2, nk)):
                if uvw[a] < -EPS and cell[a] > 0:
                    cell[a] -= 1
                    uvw[a] += 1.0
                    moved = True
                elif uvw[a] > 1.0 + EPS and cell[a] < n - 1:
                    cell[a] += 1
                    uvw[a] -= 1.0
                    moved = True
            if not moved:
                break
            for a in range(3):
                uvw[a] = min(max(uvw[a], 0.0), 1.0)
    b = 0
    for a in range(3):
        ia = math.floor((p[a] - bins.lo[a]) * bins.inv[a])
        if ia < 0 or ia >= bins.dims[a]:
            cell[0] = -1
            return False
        b = b * bins.dims[a] + ia
    for e in range(bins.start[b], bins.start[b + 1]):
        box = bins.boxes[e]
        if not (box[0] <= p[0] <= box[3] and box[1] <= p[1] <= box[4] and box[2] <= p[2] <= box[5]):
            continue  # a cell lies in its nodes' box: no Newton solve needed to rule it out
        c = bins.cells[e]
        ci = c % ni
        cj = (c // ni) % nj
        ck = c // (ni * nj)
        uvw[0] = uvw[1] = uvw[2] = 0.5
        if invert(points, ci, cj, ck, p, uvw, q, jac) and in_unit_cube(uvw):
            cell[0], cell[1], cell[2] = ci, cj, ck
            return True
    cell[0] = -1
    return False


@parallel_kernel
def locate_all(points, blanked, queries, start, bins, ids, uvws) -> None:
    """Per query point (Q, 3): the lattice id (Q,) int64 of the unblanked cell holding
    it (-1 where none does) and its offsets there (Q, 3), into ``ids`` and ``uvws``. The
    search walks from cell ``start[q]`` (3,) (or -1: none) before using the bins."""
    nq = queries.shape[0]
    ni, nj = points.shape[0] - 1, points.shape[1] - 1
    chunks = 64  # the walk's scratch arrays are made once per chunk, not per point
    size = (nq + chunks - 1) // chunks
    for c in prange(chunks):
        cell = np.empty(3, dtype=np.int64)
        uvw = np.empty(3)
        q = np.empty(3)
        jac = np.empty((3, 3))
        for n in range(c * size, min(nq, (c + 1) * size)):
            for a in range(3):
                cell[a] = start[n, a]
                uvw[a] = 0.5
            ids[n] = -1
            if (
                locate(points, queries[n], cell, uvw, bins, 8, q, jac)
                and not blanked[cell[0], cell[1], cell[2]]
            ):
                ids[n] = cell[0] + ni * (cell[1] + nj * cell[2])
            for a in range(3):
                uvws[n, a] = uvw[a]
