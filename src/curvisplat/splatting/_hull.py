"""Numba kernels of the grid's hull: per pixel, the eye depths where its ray enters and
last leaves the grid, and the length of the ray inside it, from the grid's boundary
triangles drawn with depth.

The length is the sum of the depths where the ray leaves the grid less those where it
enters: each boundary triangle adds its depth with the sign of its facing in the image
(the boundary quads are wound alike, outwards or all inwards). A pixel must then be
counted by exactly one of two triangles that share an edge through its centre: the
edge functions are evaluated with the edge's end points in one canonical order (so the
two triangles see exactly opposite values) and a centre on the edge belongs to the
triangle on its +x side (+y for a horizontal edge). A pixel whose crossings do not
balance (a surface that is not closed, or wound both ways) falls back to far - near.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._jit import inline, kernel, parallel_kernel
from ._camera import eye_clip, pixel
from ._layout import FAR

HULL_BANDS = 8  # the hull's image rows are drawn in this many bands, in parallel


@inline
def _hull_setup(points, quads, view, proj, width, height, perspective):
    """The boundary nodes in pixels (x, y and the depth quantity interpolated across a
    triangle: eye depth, or its inverse under perspective), (B, 3), and each triangle's
    first and last image row; ``ok`` False when a node is at or behind the eye (in
    parallel over the nodes, then the triangles)."""
    nb = points.shape[0]
    px = np.empty((nb, 3))
    behind = np.zeros(nb, dtype=np.bool_)
    for b in prange(nb):
        e0, e1, e2, w = eye_clip(view, proj, points[b, 0], points[b, 1], points[b, 2])
        if w <= 1e-12 or e2 >= 0.0:
            behind[b] = True
            w = 1.0
        _, _, px[b, 0], px[b, 1] = pixel(proj, e0, e1, e2, w, width, height)
        px[b, 2] = -1.0 / e2 if perspective else -e2
    ntri = 2 * quads.shape[0]
    rows_lo = np.empty(ntri, dtype=np.int64)
    rows_hi = np.empty(ntri, dtype=np.int64)
    for tq in prange(ntri):
        q, tri = tq // 2, tq % 2
        a, b, c = quads[q, 0], quads[q, 1 + tri], quads[q, 2 + tri]
        rows_lo[tq] = max(0, math.ceil(min(px[a, 1], px[b, 1], px[c, 1])))
        rows_hi[tq] = min(height - 1, math.floor(max(px[a, 1], px[b, 1], px[c, 1])))
    return px, rows_lo, rows_hi, not behind.any()


@inline
def _edge(sign, p0, p1, q0, q1):
    """The edge p -> q of a triangle of screen orientation ``sign`` (+1 or -1), its end
    points taken in canonical order, so that the triangle across the edge sees exactly
    the opposite edge function: (p0, p1, q0 - p0, q1 - p1, the sign, and whether a pixel
    centre on the edge is the triangle's: the inside normal points +x, or +y)."""
    if p0 > q0 or (p0 == q0 and p1 > q1):
        p0, p1, q0, q1 = q0, q1, p0, p1
        sign = -sign
    dx, dy = q0 - p0, q1 - p1
    nx, ny = -sign * dy, sign * dx
    return p0, p1, dx, dy, sign, nx > 0.0 or (nx == 0.0 and ny > 0.0)


@inline
def _owns(edge, x, y) -> bool:
    """Does the triangle hold pixel centre (x, y) on the inside of ``edge`` (an
    :func:`_edge`)?"""
    p0, p1, dx, dy, sign, tie = edge
    e = sign * (dx * (y - p1) - dy * (x - p0))
    return e > 0.0 or (e == 0.0 and tie)


@kernel  # not fastmath: the edge functions must come out exactly alike
def _hull_band(band, px, quads, rows_lo, rows_hi, width, height, perspective, near, far,
               length):  # fmt: skip
    """Band ``band`` of HULL_BANDS of the hull's image rows: reset, then every boundary
    triangle that reaches it drawn with depth, then each pixel's inside length (see
    :func:`hull_depth`). Per pixel of the band, its scratch counts the triangles that
    own it and sums their facings."""
    rows = (height + HULL_BANDS - 1) // HULL_BANDS
    r0 = band * rows
    r1 = min(height, r0 + rows) - 1
    crossings = np.zeros((max(0, r1 + 1 - r0), width, 2), dtype=np.int32)
    for y in range(r0, r1 + 1):
        for x in range(width):
            near[y, x] = FAR
            far[y, x] = -FAR
            length[y, x] = 0.0
    for tq in range(rows_lo.size):
        y0 = max(r0, rows_lo[tq])
        y1 = min(r1, rows_hi[tq])
        if y0 > y1:
            continue
        q, tri = tq // 2, tq % 2
        a, b, c = quads[q, 0], quads[q, 1 + tri], quads[q, 2 + tri]
        ax, ay, az = px[a, 0], px[a, 1], px[a, 2]
        bx, by, bz = px[b, 0], px[b, 1], px[b, 2]
        cx, cy, cz = px[c, 0], px[c, 1], px[c, 2]
        area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        if area == 0.0:
            continue
        inv = 1.0 / area
        sign = 1.0 if area > 0.0 else -1.0
        tol = -1e-9  # edges inclusive, with a little slack for rounding
        bx0 = max(0, math.ceil(min(ax, bx, cx)))
        bx1 = min(width - 1, math.floor(max(ax, bx, cx)))
        # barycentric weights are linear: w0 = u0 x + v0 y + c0, w1 likewise
        u0, v0 = (by - cy) * inv, (cx - bx) * inv
        c0 = (bx * cy - by * cx) * inv
        u1, v1 = (cy - ay) * inv, (ax - cx) * inv
        c1 = (cx * ay - cy * ax) * inv
        u2 = -u0 - u1
        # the reciprocals only bound each row's run: every pixel is tested below
        inv0 = 1.0 / u0 if u0 != 0.0 else 0.0
        inv1 = 1.0 / u1 if u1 != 0.0 else 0.0
        inv2 = 1.0 / u2 if u2 != 0.0 else 0.0
        edge_ab = _edge(sign, ax, ay, bx, by)
        edge_bc = _edge(sign, bx, by, cx, cy)
        edge_ca = _edge(sign, cx, cy, ax, ay)
        for y in range(y0, y1 + 1):
            # the row's pixels with w0, w1, w2 = 1 - w0 - w1 all >= tol
            lo, hi = float(bx0), float(bx1)
            for uu, rr, cc in (
                (u0, inv0, v0 * y + c0),
                (u1, inv1, v1 * y + c1),
                (u2, inv2, 1.0 - (v0 + v1) * y - c0 - c1),
            ):
                if uu > 0.0:
                    lo = max(lo, (tol - cc) * rr)
                elif uu < 0.0:
                    hi = min(hi, (tol - cc) * rr)
                elif cc < tol:
                    hi = -1.0
            for x in range(math.ceil(lo - 1e-9), math.floor(hi + 1e-9) + 1):
                w0 = u0 * x + v0 * y + c0
                w1 = u1 * x + v1 * y + c1
                w2 = 1.0 - w0 - w1
                if w0 >= tol and w1 >= tol and w2 >= tol:
                    z = w0 * az + w1 * bz + w2 * cz
                    if perspective:
                        z = 1.0 / z
                    near[y, x] = min(near[y, x], z)
                    far[y, x] = max(far[y, x], z)
                    if _owns(edge_ab, x, y) and _owns(edge_bc, x, y) and _owns(edge_ca, x, y):
                        length[y, x] += sign * z
                        crossings[y - r0, x, 0] += 1
                        crossings[y - r0, x, 1] += int(sign)
    for y in range(r0, r1 + 1):
        for x in range(width):
            if crossings[y - r0, x, 0] > 0 and crossings[y - r0, x, 1] == 0:
                length[y, x] = abs(length[y, x])
            else:
                length[y, x] = max(far[y, x] - near[y, x], 0.0)


@parallel_kernel
def hull_depth(
    points: np.ndarray,
    quads: np.ndarray,
    view: np.ndarray,
    proj: np.ndarray,
    width: int,
    height: int,
    perspective: bool,
    near: np.ndarray,
    far: np.ndarray,
    length: np.ndarray,
) -> bool:
    """Per pixel, the eye depths at which its ray first enters and last leaves the grid:
    the least and greatest depth of the boundary triangles (quads split in two) whose
    projection holds the pixel centre (edges included; depth interpolated linearly in
    the image, in 1 / depth under perspective), written into ``near`` and ``far`` (H, W)
    float32; pixels whose ray misses the grid get FAR and -FAR. ``length`` (H, W)
    float32 gets the eye depth the ray spends inside the grid (the module docstring).
    Returns False, with them untouched, when a boundary node is at or behind the eye (the camera is in or
    at the grid: no clipping then). The setup is parallel over the nodes and the triangles, then over the bands of rows.

    Parameters
    ----------
    points : (B, 3) boundary nodes, world units
    quads : (Q, 4) int32 node indices
    """
    px, rows_lo, rows_hi, ok = _hull_setup(points, quads, view, proj, width, height, perspective)
    if not ok:
        return False
    for band in prange(HULL_BANDS):
        _hull_band(band, px, quads, rows_lo, rows_hi, width, height, perspective, near, far,
                   length)  # fmt: skip
    return True
