"""Numba kernels of the grid's hull: per pixel, the eye depths where its ray enters and
last leaves the grid, from the grid's boundary triangles drawn with depth."""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._jit import fast_kernel, parallel_kernel
from ._camera import eye_clip, pixel
from ._layout import FAR

HULL_BANDS = 8  # the hull's image rows are drawn in this many bands, in parallel


@fast_kernel
def _hull_setup(points, quads, view, proj, width, height, perspective):
    """The boundary nodes in pixels (x, y and the depth quantity interpolated across a
    triangle: eye depth, or its inverse under perspective), (B, 3), and each triangle's
    first and last image row; ``ok`` False when a node is at or behind the eye."""
    nb = points.shape[0]
    px = np.empty((nb, 3))
    ok = True
    for b in range(nb):
        e0, e1, e2, w = eye_clip(view, proj, points[b, 0], points[b, 1], points[b, 2])
        if w <= 1e-12 or e2 >= 0.0:
            ok = False
            w = 1.0
        _, _, px[b, 0], px[b, 1] = pixel(proj, e0, e1, e2, w, width, height)
        px[b, 2] = -1.0 / e2 if perspective else -e2
    ntri = 2 * quads.shape[0]
    rows_lo = np.empty(ntri, dtype=np.int64)
    rows_hi = np.empty(ntri, dtype=np.int64)
    for tq in range(ntri):
        q, tri = tq // 2, tq % 2
        a, b, c = quads[q, 0], quads[q, 1 + tri], quads[q, 2 + tri]
        rows_lo[tq] = max(0, math.ceil(min(px[a, 1], px[b, 1], px[c, 1])))
        rows_hi[tq] = min(height - 1, math.floor(max(px[a, 1], px[b, 1], px[c, 1])))
    return px, rows_lo, rows_hi, ok


@fast_kernel
def _hull_band(band, px, quads, rows_lo, rows_hi, width, height, perspective, near, far):
    """Band ``band`` of HULL_BANDS of the hull's image rows: reset, then every boundary
    triangle that reaches it drawn with depth (see :func:`hull_depth`)."""
    rows = (height + HULL_BANDS - 1) // HULL_BANDS
    r0 = band * rows
    r1 = min(height, r0 + rows) - 1
    for y in range(r0, r1 + 1):
        for x in range(width):
            near[y, x] = FAR
            far[y, x] = -FAR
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
        tol = -1e-9  # edges inclusive, with a little slack for rounding
        bx0 = max(0, math.ceil(min(ax, bx, cx)))
        bx1 = min(width - 1, math.floor(max(ax, bx, cx)))
        # barycentric weights are linear: w0 = u0 x + v0 y + c0, w1 likewise
        u0, v0 = (by - cy) * inv, (cx - bx) * inv
        c0 = (bx * cy - by * cx) * inv
        u1, v1 = (cy - ay) * inv, (ax - cx) * inv
        c1 = (cx * ay - cy * ax) * inv
        for y in range(y0, y1 + 1):
            # the row's pixels with w0, w1, w2 = 1 - w0 - w1 all >= tol
            lo, hi = float(bx0), float(bx1)
            for uu, cc in (
                (u0, v0 * y + c0),
                (u1, v1 * y + c1),
                (-u0 - u1, 1.0 - (v0 + v1) * y - c0 - c1),
            ):
                if uu > 0.0:
                    lo = max(lo, (tol - cc) / uu)
                elif uu < 0.0:
                    hi = min(hi, (tol - cc) / uu)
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
) -> bool:
    """Per pixel, the eye depths at which its ray first enters and last leaves the grid:
    the least and greatest depth of the boundary triangles (quads split in two) whose
    projection holds the pixel centre (edges included; depth interpolated linearly in
    the image, in 1 / depth under perspective), written into ``near`` and ``far`` (H, W)
    float32; pixels whose ray misses the grid get FAR and -FAR. Returns False, with
    them untouched, when a boundary node is at or behind the eye (the camera is in or
    at the grid: no clipping then). The setup is serial, the bands of rows parallel
    (one parallel region: it compiles in a fraction of the time of four).

    Parameters
    ----------
    points : (B, 3) boundary nodes, world units
    quads : (Q, 4) int32 node indices
    """
    px, rows_lo, rows_hi, ok = _hull_setup(points, quads, view, proj, width, height, perspective)
    if not ok:
        return False
    for band in prange(HULL_BANDS):
        _hull_band(band, px, quads, rows_lo, rows_hi, width, height, perspective, near, far)
    return True
