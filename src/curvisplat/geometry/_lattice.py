"""Numba kernels of per-cell lattice quantities: every cell's volume and bounding box,
in parallel over the lattice's k layers, with the same floating-point operations in the
same order as their numpy definitions in :mod:`.cells` (so the same numbers, bit for
bit, without the numpy versions' full-lattice temporaries)."""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import prange, types
from numba.extending import intrinsic

from .._jit import inline, parallel_kernel


@parallel_kernel
def lattice_volumes(points: np.ndarray, weights: np.ndarray, out: np.ndarray) -> None:
    """``out`` ((I-1) (J-1) (K-1),) float64, lattice id order (i fastest): each cell's
    volume by 2 x 2 x 2 Gauss quadrature of the trilinear map's Jacobian determinant.

    ``points`` (I, J, K, 3) float64; ``weights`` (8, 3, 8) float64 the corners' weight
    derivatives along each axis at each Gauss point (u slowest, w fastest).

    A line of cells along k at a time (k is the nodes' contiguous axis): the four node
    lines that hold their corners copied apart by coordinate, then each sum over the 8
    corners taken for the whole line in one loop, which the compiler runs in vector
    lanes (cell by cell, the same operations in the same order as before, so the same
    volumes bit for bit, several times as fast)."""
    ni, nj, nk = points.shape[0] - 1, points.shape[1] - 1, points.shape[2] - 1
    for j in prange(nj):
        # line[d, r] coordinate r of node line (i + (d & 1), j + (d >> 1)) along k:
        # corner c of cell k is node k + (c >> 2) of line c & 3
        line = np.empty((4, 3, nk + 1))
        m = np.empty((9, nk))  # the Jacobian at a Gauss point, row r column a: 3 r + a
        vol = np.empty(nk)
        for i in range(ni):
            for d in range(4):
                for k in range(nk + 1):
                    for r in range(3):
                        line[d, r, k] = points[i + (d & 1), j + (d >> 1), k, r]
            vol[:] = 0.0
            for g in range(8):
                for a in range(3):
                    w0, w1, w2, w3 = (
                        weights[g, a, 0],
                        weights[g, a, 1],
                        weights[g, a, 2],
                        weights[g, a, 3],
                    )
                    w4, w5, w6, w7 = (
                        weights[g, a, 4],
                        weights[g, a, 5],
                        weights[g, a, 6],
                        weights[g, a, 7],
                    )
                    for r in range(3):
                        l0, l1, l2, l3 = line[0, r], line[1, r], line[2, r], line[3, r]
                        col = m[3 * r + a]
                        for k in range(nk):
                            col[k] = (
                                l0[k] * w0 + l1[k] * w1 + l2[k] * w2 + l3[k] * w3
                                + l0[k + 1] * w4 + l1[k + 1] * w5 + l2[k + 1] * w6
                                + l3[k + 1] * w7
                            )  # fmt: skip
                for k in range(nk):
                    det = (
                        m[0, k] * (m[4, k] * m[8, k] - m[5, k] * m[7, k])
                        - m[1, k] * (m[3, k] * m[8, k] - m[5, k] * m[6, k])
                        + m[2, k] * (m[3, k] * m[7, k] - m[4, k] * m[6, k])
                    )
                    vol[k] = vol[k] + det
            for k in range(nk):
                out[i + ni * (j + nj * k)] = abs(vol[k]) / 8.0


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


@intrinsic
def _bits32(typingctx, x):
    """The bits of float32 ``x`` as a (sign-extended) int64."""

    def codegen(context, builder, signature, args):
        return builder.sext(builder.bitcast(args[0], ir.IntType(32)), ir.IntType(64))

    return types.int64(types.float32), codegen


@intrinsic
def _float32(typingctx, bits):
    """The float32 whose bits are the low 32 of int64 ``bits``."""

    def codegen(context, builder, signature, args):
        return builder.bitcast(builder.trunc(args[0], ir.IntType(32)), ir.FloatType())

    return types.float32(types.int64), codegen


@inline
def float32_below(x):
    """The float32 next below float32 ``x`` (not NaN or -inf): ``np.nextafter(x, -inf)``
    from its bits (a step away from zero where negative, towards it where positive),
    without the library call that made the rounding four times as slow as the boxes."""
    b = _bits32(x)
    if b == 0:  # +0: the least negative subnormal
        return _float32(np.int64(-0x7FFFFFFF))
    return _float32(b + 1 if b < 0 else b - 1)


@inline
def float32_above(x):
    """The float32 next above float32 ``x`` (not NaN or +inf), as :func:`float32_below`."""
    b = _bits32(x)
    if b == -0x80000000:  # -0: the least positive subnormal
        return _float32(np.int64(1))
    return _float32(b - 1 if b < 0 else b + 1)


@inline
def float32_out(lo, hi):
    """``lo`` rounded down and ``hi`` rounded up to float32: the nearest float32 bounds
    that hold [lo, hi]. Both neighbours are made and one chosen, with no branch, so
    that a loop of these runs in vector lanes (twice as fast as a branch to make one)."""
    lo32, hi32 = np.float32(lo), np.float32(hi)
    below, above = float32_below(lo32), float32_above(hi32)
    return below if lo32 > lo else lo32, above if hi32 < hi else hi32


@parallel_kernel
def cell_boxes(points: np.ndarray, out: np.ndarray) -> None:
    """``out`` ((I-1) (J-1) (K-1), 6) float64, lattice id order: each cell's corners'
    box (xmin, ymin, zmin, xmax, ymax, zmax); ``points`` (I, J, K, 3) float64."""
    ni, nj, nk = points.shape[0] - 1, points.shape[1] - 1, points.shape[2] - 1
    for j in prange(nj):  # (k innermost: the nodes' contiguous axis)
        for i in range(ni):
            for k in range(nk):
                n = i + ni * (j + nj * k)
                for r in range(3):
                    out[n, r], out[n, 3 + r] = corner_range(points, i, j, k, r)


@parallel_kernel
def cell_boxes_float32(points: np.ndarray, out: np.ndarray) -> None:
    """:func:`cell_boxes` rounded outward to float32 as :func:`boxes_float32` rounds, in
    one pass (no float64 boxes on the way): ``out`` ((I-1) (J-1) (K-1), 6) float32."""
    ni, nj, nk = points.shape[0] - 1, points.shape[1] - 1, points.shape[2] - 1
    for j in prange(nj):  # (k innermost: the nodes' contiguous axis)
        for i in range(ni):
            for k in range(nk):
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
