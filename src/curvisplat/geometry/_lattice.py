"""Numba kernels of per-cell lattice quantities: every cell's volume and bounding box,
in parallel over the lattice's k layers, with the same floating-point operations in the
same order as their numpy definitions in :mod:`.cells` (so the same numbers, bit for
bit, without the numpy versions' full-lattice temporaries)."""

from __future__ import annotations

import numpy as np
from numba import prange

from .._jit import inline, parallel_kernel


@parallel_kernel
def lattice_volumes(points: np.ndarray, weights: np.ndarray, out: np.ndarray) -> None:
    """``out`` ((I-1) (J-1) (K-1),) float64, lattice id order (i fastest): each cell's
    volume by 2 x 2 x 2 Gauss quadrature of the trilinear map's Jacobian determinant.

    ``points`` (I, J, K, 3) float64; ``weights`` (8, 3, 8) float64 the corners' weight
    derivatives along each axis at each Gauss point (u slowest, w fastest)."""
    ni, nj, nk = points.shape[0] - 1, points.shape[1] - 1, points.shape[2] - 1
    for k in prange(nk):
        corner = np.empty((8, 3))
        m = np.empty((3, 3))
        for j in range(nj):
            for i in range(ni):
                for c in range(8):
                    for r in range(3):
                        corner[c, r] = points[
                            i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1), r
                        ]
                vol = 0.0
                for g in range(8):
                    for a in range(3):
                        for r in range(3):
                            col = corner[0, r] * weights[g, a, 0]
                            for c in range(1, 8):
                                col = col + corner[c, r] * weights[g, a, c]
                            m[r, a] = col
                    det = (
                        m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
                        - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
                        + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0])
                    )
                    vol = vol + det
                out[i + ni * (j + nj * k)] = abs(vol) / 8.0


@inline
def corner_range(points, i, j, k, r):
    """The least and the greatest coordinate ``r`` of lattice cell (i, j, k)'s 8 corners
    (``points`` (I, J, K, 3))."""
    lo = np.inf
    hi = -np.inf
    for c in range(8):
        x = points[i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1), r]
        lo = min(lo, x)
        hi = max(hi, x)
    return lo, hi


@inline
def float32_out(lo, hi):
    """``lo`` rounded down and ``hi`` rounded up to float32: the nearest float32 bounds
    that hold [lo, hi]."""
    lo32 = np.float32(lo)
    if lo32 > lo:
        lo32 = np.nextafter(lo32, np.float32(-np.inf))
    hi32 = np.float32(hi)
    if hi32 < hi:
        hi32 = np.nextafter(hi32, np.float32(np.inf))
    return lo32, hi32


@parallel_kernel
def cell_boxes(points: np.ndarray, out: np.ndarray) -> None:
    """``out`` ((I-1) (J-1) (K-1), 6) float64, lattice id order: each cell's corners'
    box (xmin, ymin, zmin, xmax, ymax, zmax); ``points`` (I, J, K, 3) float64."""
    ni, nj, nk = points.shape[0] - 1, points.shape[1] - 1, points.shape[2] - 1
    for k in prange(nk):
        for j in range(nj):
            for i in range(ni):
                n = i + ni * (j + nj * k)
                for r in range(3):
                    out[n, r], out[n, 3 + r] = corner_range(points, i, j, k, r)


@parallel_kernel
def cell_boxes_float32(points: np.ndarray, out: np.ndarray) -> None:
    """:func:`cell_boxes` rounded outward to float32 as :func:`boxes_float32` rounds, in
    one pass (no float64 boxes on the way): ``out`` ((I-1) (J-1) (K-1), 6) float32."""
    ni, nj, nk = points.shape[0] - 1, points.shape[1] - 1, points.shape[2] - 1
    for k in prange(nk):
        for j in range(nj):
            for i in range(ni):
                n = i + ni * (j + nj * k)
                for r in range(3):
                    lo, hi = corner_range(points, i, j, k, r)
                    out[n, r], out[n, 3 + r] = float32_out(lo, hi)


@parallel_kernel
def boxes_float32(boxes: np.ndarray, out: np.ndarray) -> None:
    """``out`` (C, 6) float32: the float64 ``boxes`` (C, 6) (lower corner, upper corner)
    each bound rounded to float32 outward (:func:`.cells.boxes_float32`)."""
    for e in prange(boxes.shape[0]):
        for a in range(3):
            out[e, a], out[e, 3 + a] = float32_out(boxes[e, a], boxes[e, 3 + a])
