"""Numba kernels of the tiled splat rasteriser: project, sort, bin, rasterise.

Plain arrays in and out; the orchestration is in :mod:`curvisplat.splatting.splat`.

Per splat, projection gives its pixel-space centre, the conic ``(qa, qb, qc)`` of its
projected ellipse (``q = qa dx^2 + 2 qb dx dy + qc dy^2``, inside for q < 1), its pixel
bounding box, its depth, and its optical-depth amplitude ``amp``; a pixel at ``q``
gains optical depth ``amp * f(q)`` with ``f`` the kernel's unit-ball footprint.

Rasterising composites each 64 x 16 tile front to back with every pixel stopped once its
transmittance drops below ``t_min``. A splat's row inside its ellipse is covered by
blocks of 8 pixels, each one fixed-length, branch-free loop (masks, polynomial exp and
alpha) over a flat tile buffer, so that each block is a handful of 8-lane vector
instructions; lanes past the ellipse's span add exactly nothing.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .footprint import SIGMA

TILE_W = 64
TILE_H = 16
LANES = 8  # pixels per block: one AVX2 float32 vector
ROW = TILE_W + LANES  # a tile buffer row, padded so a block may run past the tile
PLANE = TILE_H * ROW  # the buffer holds planes T, R, G, B

# a projected splat is one float32 record (one 64-byte cache line):
# centre x, y (pixels); conic qa, qb, qc; amplitude; colour r, g, b; depth; two unused;
# bounding box x0, x1, y0, y1 (inclusive pixels, x0 > x1 when the splat is not drawn)
RECORD = 16
R_X, R_Y, R_QA, R_QB, R_QC, R_AMP, R_R, R_G, R_B, R_DEPTH = range(10)
R_X0, R_X1, R_Y0, R_Y1 = 12, 13, 14, 15
GAUSS_K = 1.0 / (2.0 * SIGMA * SIGMA)  # exp(-q / (2 sigma^2))
GAUSS_PEAK = math.sqrt(2.0 * math.pi) * SIGMA
EXP_CLAMP = 40.0


F32 = np.float32
_C = tuple(np.float32(c) for c in (1.0, 0.5, 1 / 6, 1 / 24, 1 / 120, 1 / 720, 1 / 5040, 1 / 40320))
_INV64 = np.float32(1.0 / 64.0)
_CLAMP = np.float32(EXP_CLAMP)
_ONE = np.float32(1.0)
_ZERO = np.float32(0.0)
_GK = np.float32(GAUSS_K)
_GP = np.float32(GAUSS_PEAK)


@njit(cache=True, inline="always", fastmath=True)
def exp_neg(x):
    """exp(-x) for float32 x >= 0 to a few 1e-7 relative: a degree-8 Taylor polynomial at
    x/64, squared six times. Branch-free, so loops using it vectorise; x is clamped at
    40 (exp(-40) is 4e-18)."""
    y = min(x, _CLAMP) * _INV64
    c0, c1, c2, c3, c4, c5, c6, c7 = _C
    p = c0 - y * (c0 - y * (c1 - y * (c2 - y * (c3 - y * (c4 - y * (c5 - y * (c6 - y * c7)))))))
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    return p * p


_GK8 = np.float32(GAUSS_K / 8.0)


@njit(cache=True, inline="always", fastmath=True)
def gauss_unit(q):
    """exp(-GAUSS_K q) for float32 0 <= q <= 1 (the argument at most 2 for sigma 0.5;
    accurate to 2e-7 relative up to 3.1): a degree-7 Taylor polynomial at an eighth of
    it, raised to the 8th power by squaring."""
    y = q * _GK8
    c0, c1, c2, c3, c4, c5, c6, _ = _C
    p = c0 - y * (c0 - y * (c1 - y * (c2 - y * (c3 - y * (c4 - y * (c5 - y * c6))))))
    p = p * p
    p = p * p
    return p * p


SMALL_OD = 0.25  # below this optical depth a short series for alpha is accurate to 1e-7
_K = tuple(np.float32(1.0 / k) for k in range(2, 10))


@njit(cache=True, inline="always", fastmath=True)
def alpha_of(x):
    """1 - exp(-x) for float32 x >= 0, accurate to a few 1e-7 relative even when tiny.

    Kept as d = 1 - exp(-y): d = y (1 - y/2 (1 - y/3 (...))) at y = x / 64, then six
    doublings exp(-2y) = (1 - d)^2, i.e. d <- d (2 - d), which never cancel."""
    y = min(x, _CLAMP) * _INV64
    k2, k3, k4, k5, k6, _, _, _ = _K
    d = y * (_ONE - y * k2 * (_ONE - y * k3 * (_ONE - y * k4 * (_ONE - y * k5 * (_ONE - y * k6)))))
    two = F32(2.0)
    d = d * (two - d)
    d = d * (two - d)
    d = d * (two - d)
    d = d * (two - d)
    d = d * (two - d)
    return d * (two - d)


@njit(cache=True, inline="always", fastmath=True)
def alpha_small(x):
    """1 - exp(-x) for float32 0 <= x <= SMALL_OD: its Taylor series to x^6 (relative
    error below 5e-8)."""
    k2, k3, k4, k5, k6, _, _, _ = _K
    return x * (
        _ONE - x * k2 * (_ONE - x * k3 * (_ONE - x * k4 * (_ONE - x * k5 * (_ONE - x * k6))))
    )


# ------------------------------------------------------------------ projection


@njit(cache=True, inline="always")
def _eye_clip(view, proj, x, y, z):
    """A world point's eye coordinates and clip-space w."""
    e0 = view[0, 0] * x + view[0, 1] * y + view[0, 2] * z + view[0, 3]
    e1 = view[1, 0] * x + view[1, 1] * y + view[1, 2] * z + view[1, 3]
    e2 = view[2, 0] * x + view[2, 1] * y + view[2, 2] * z + view[2, 3]
    w = proj[3, 0] * e0 + proj[3, 1] * e1 + proj[3, 2] * e2 + proj[3, 3]
    return e0, e1, e2, w


@njit(cache=True, inline="always")
def _pixel(proj, e0, e1, e2, w, width, height):
    """Normalised device x, y and pixel position (CONTRACT.md) of an eye point."""
    nx = (proj[0, 0] * e0 + proj[0, 1] * e1 + proj[0, 2] * e2 + proj[0, 3]) / w
    ny = (proj[1, 0] * e0 + proj[1, 1] * e1 + proj[1, 2] * e2 + proj[1, 3]) / w
    return nx, ny, (nx + 1.0) * 0.5 * width - 0.5, (1.0 - ny) * 0.5 * height - 0.5


@njit(cache=True, parallel=True)
def project(
    centers: np.ndarray,
    axes: np.ndarray,
    radius: np.ndarray,
    scale: np.ndarray,
    colour: np.ndarray,
    view: np.ndarray,
    proj: np.ndarray,
    width: int,
    height: int,
    lowpass: float,
    perspective: bool,
    out: np.ndarray,
    out_depth: np.ndarray,
) -> None:
    """Project ellipsoid splats to pixel space (affine approximation at each centre).

    Parameters
    ----------
    centers : (N, 3) world centres
    axes : (N, 3, 3) orthogonal semi-axis vectors (rows), world units
    radius : (N,) sphere radius, or 0 for an ellipsoid (then ``axes`` is used)
    scale : (N,) optical depth per unit of the footprint's chord (tau times weight)
    colour : (N, 3) RGB
    view, proj : (4, 4) camera matrices
    lowpass : float
        Screen-space low-pass filter variance added to every projected ellipse, pixels^2
        (0: none); the amplitude is scaled so the footprint's integral is kept.
    out : (N, RECORD) float32
        Written in place: each splat's record (see ``RECORD``), with x0 > x1 for a
        splat that misses the image or lies behind the eye.
    out_depth : (N,) float32
        Written in place: eye-space depth, larger further from the eye.
    """
    for n in prange(centers.shape[0]):
        e0, e1, e2, w = _eye_clip(view, proj, centers[n, 0], centers[n, 1], centers[n, 2])
        if w <= 1e-12:
            out[n, R_X0], out[n, R_X1] = 1, 0
            out_depth[n] = -e2
            continue
        nx, ny, sx, sy = _pixel(proj, e0, e1, e2, w, width, height)
        # Jacobian of pixel position by eye position, rows j0 and j1
        hw, hh = 0.5 * width / w, -0.5 * height / w
        j00 = hw * (proj[0, 0] - nx * proj[3, 0])
        j01 = hw * (proj[0, 1] - nx * proj[3, 1])
        j02 = hw * (proj[0, 2] - nx * proj[3, 2])
        j10 = hh * (proj[1, 0] - ny * proj[3, 0])
        j11 = hh * (proj[1, 1] - ny * proj[3, 1])
        j12 = hh * (proj[1, 2] - ny * proj[3, 2])
        if perspective:
            norm = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            d0, d1, d2 = e0 / norm, e1 / norm, e2 / norm
        else:
            d0, d1, d2 = 0.0, 0.0, 1.0
        # projected covariance-like S = sum over semi-axes (J a)(J a)^T; and d^T A d with
        # A = (sum a a^T)^-1, which for orthogonal semi-axes is sum (a . d)^2 / |a|^4
        s00 = 0.0
        s01 = 0.0
        s11 = 0.0
        dad = 0.0
        rad = radius[n]
        if rad > 0.0:  # a sphere: rotation-invariant, S = r^2 J J^T, chord 2 r
            r2 = rad * rad
            s00 = r2 * (j00 * j00 + j01 * j01 + j02 * j02)
            s01 = r2 * (j00 * j10 + j01 * j11 + j02 * j12)
            s11 = r2 * (j10 * j10 + j11 * j11 + j12 * j12)
            dad = 1.0 / r2
        for a in range(3 if rad <= 0.0 else 0):
            wx, wy, wz = axes[n, a, 0], axes[n, a, 1], axes[n, a, 2]
            a0 = view[0, 0] * wx + view[0, 1] * wy + view[0, 2] * wz
            a1 = view[1, 0] * wx + view[1, 1] * wy + view[1, 2] * wz
            a2 = view[2, 0] * wx + view[2, 1] * wy + view[2, 2] * wz
            p0 = j00 * a0 + j01 * a1 + j02 * a2
            p1 = j10 * a0 + j11 * a1 + j12 * a2
            s00 += p0 * p0
            s01 += p0 * p1
            s11 += p1 * p1
            l2 = a0 * a0 + a1 * a1 + a2 * a2
            proj_d = (a0 * d0 + a1 * d1 + a2 * d2) / l2
            dad += proj_d * proj_d
        det0 = s00 * s11 - s01 * s01
        s00 += lowpass
        s11 += lowpass
        det = s00 * s11 - s01 * s01
        if det <= 1e-30 or dad <= 0.0:
            out[n, R_X0], out[n, R_X1] = 1, 0
            out_depth[n] = -e2
            continue
        half_chord = 1.0 / math.sqrt(dad)
        out_depth[n] = -e2
        out[n, R_X] = sx
        out[n, R_Y] = sy
        out[n, R_QA] = s11 / det
        out[n, R_QB] = -s01 / det
        out[n, R_QC] = s00 / det
        out[n, R_AMP] = scale[n] * half_chord * math.sqrt(max(det0, 0.0) / det)
        out[n, R_R] = colour[n, 0]
        out[n, R_G] = colour[n, 1]
        out[n, R_B] = colour[n, 2]
        out[n, R_DEPTH] = -e2
        rx = math.sqrt(s00)
        ry = math.sqrt(s11)
        bx0 = max(0, math.ceil(sx - rx))
        bx1 = min(width - 1, math.floor(sx + rx))
        by0 = max(0, math.ceil(sy - ry))
        by1 = min(height - 1, math.floor(sy + ry))
        if bx0 > bx1 or by0 > by1:
            bx0, bx1 = 1, 0
        out[n, R_X0] = bx0
        out[n, R_X1] = bx1
        out[n, R_Y0] = by0
        out[n, R_Y1] = by1


# ------------------------------------------------------------------ sorting


def sort_buffers(n: int) -> tuple:
    """Work arrays for :func:`radix_argsort` of ``n`` keys (kept between frames)."""
    return (
        np.empty(n, dtype=np.uint32),
        np.empty(n, dtype=np.int32),
        np.empty(n, dtype=np.int32),
        np.empty((2, 65537), dtype=np.int32),
    )


@njit(cache=True)
def radix_argsort(keys: np.ndarray, buffers: tuple) -> np.ndarray:
    """Stable argsort of float32 keys (ascending), int32: LSD radix sort, 2 passes of 16
    bits, both histograms counted in one sweep. ``buffers`` from :func:`sort_buffers`;
    the returned order is one of them."""
    ukey, tmp, order, count = buffers
    n = keys.size
    bits = keys.view(np.uint32)
    count[:] = 0
    for i in range(n):
        b = bits[i]
        # flip so that the unsigned order is the float order
        u = (~b) if (b >> np.uint32(31)) else (b | np.uint32(0x80000000))
        ukey[i] = u
        count[0, (u & np.uint32(0xFFFF)) + 1] += 1
        count[1, (u >> np.uint32(16)) + 1] += 1
    for p in range(2):
        for d in range(65536):
            count[p, d + 1] += count[p, d]
    for i in range(n):
        d = ukey[i] & np.uint32(0xFFFF)
        tmp[count[0, d]] = i
        count[0, d] += 1
    for i in range(n):
        j = tmp[i]
        d = ukey[j] >> np.uint32(16)
        order[count[1, d]] = j
        count[1, d] += 1
    return order


# ------------------------------------------------------------------ binning


@njit(cache=True, inline="always")
def _tile_range(rec, n):
    """Tile columns and rows (inclusive) that splat record ``n`` touches; tx0 > tx1 when
    it is not drawn."""
    x0, x1 = int(rec[n, R_X0]), int(rec[n, R_X1])
    if x0 > x1:
        return 1, 0, 1, 0
    return x0 // TILE_W, x1 // TILE_W, int(rec[n, R_Y0]) // TILE_H, int(rec[n, R_Y1]) // TILE_H


@njit(cache=True, parallel=True)
def bin_tiles(order: np.ndarray, rec: np.ndarray, out: np.ndarray, tiles_x: int, tiles_y: int):
    """Gather the splat records into drawing order (``out[i] = rec[order[i]]``, so that
    rasterising reads them almost sequentially) and list per screen tile the splats
    (rows of ``out``) touching it.

    The splats are cut into one chunk per thread; each chunk gathers its records and
    counts its tiles, a prefix sum over (tile, chunk) places every chunk's run, and the
    chunks fill in parallel, so each tile's list keeps the drawing order.

    Returns
    -------
    offsets : (tiles + 1,) int64
        Tile t's splats are ``items[offsets[t]:offsets[t + 1]]``.
    items : (pairs,) int32
    """
    ntiles = tiles_x * tiles_y
    nchunks = 8
    nsplats = order.size
    size = (nsplats + nchunks - 1) // nchunks
    count = np.zeros((nchunks, ntiles), dtype=np.int64)
    for c in prange(nchunks):
        for n in range(c * size, min(nsplats, (c + 1) * size)):
            src = order[n]
            for j in range(RECORD):
                out[n, j] = rec[src, j]
            tx0, tx1, ty0, ty1 = _tile_range(out, n)
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    count[c, ty * tiles_x + tx] += 1
    offsets = np.zeros(ntiles + 1, dtype=np.int64)
    start = np.empty((nchunks, ntiles), dtype=np.int64)
    total = 0
    for t in range(ntiles):
        offsets[t] = total
        for c in range(nchunks):
            start[c, t] = total
            total += count[c, t]
    offsets[ntiles] = total
    items = np.empty(total, dtype=np.int32)
    for c in prange(nchunks):
        cursor = start[c]
        for n in range(c * size, min(nsplats, (c + 1) * size)):
            tx0, tx1, ty0, ty1 = _tile_range(out, n)
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    t = ty * tiles_x + tx
                    items[cursor[t]] = n
                    cursor[t] += 1
    return offsets, items


# ------------------------------------------------------------------ silhouette


@njit(cache=True, parallel=True)
def silhouette(
    points: np.ndarray,
    quads: np.ndarray,
    view: np.ndarray,
    proj: np.ndarray,
    width: int,
    height: int,
    mask: np.ndarray,
) -> bool:
    """Mark in ``mask`` (H, W) uint8 every pixel whose centre lies in the projection of
    a boundary quad (split into two triangles), i.e. whose ray meets the grid; pixels on
    an edge count as inside. The quads are consistently oriented and close the grid, so
    the triangles of one facing cover the same pixels as all of them: only those are
    drawn. Returns False, with ``mask`` untouched, when a boundary node is at or behind
    the eye (the camera is in or at the grid: no clipping then).

    Parameters
    ----------
    points : (B, 3) boundary nodes, world units
    quads : (Q, 4) int32 node indices
    """
    nb = points.shape[0]
    px = np.empty((nb, 2))
    behind = 0
    for b in prange(nb):
        e0, e1, e2, w = _eye_clip(view, proj, points[b, 0], points[b, 1], points[b, 2])
        if w <= 1e-12:
            behind += 1
            w = 1.0
        _, _, px[b, 0], px[b, 1] = _pixel(proj, e0, e1, e2, w, width, height)
    if behind:
        return False
    for q in prange(quads.shape[0]):  # racing writes all store 1: harmless
        for tri in range(2):
            a, b, c = quads[q, 0], quads[q, 1 + tri], quads[q, 2 + tri]
            ax, ay = px[a, 0], px[a, 1]
            bx, by = px[b, 0], px[b, 1]
            cx, cy = px[c, 0], px[c, 1]
            area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
            if area >= 0.0:  # facing away (or edge on)
                continue
            sign = -1.0
            tol = -1e-9 * abs(area)  # edges inclusive, with a little slack for rounding
            x0 = max(0, math.ceil(min(ax, bx, cx)))
            x1 = min(width - 1, math.floor(max(ax, bx, cx)))
            y0 = max(0, math.ceil(min(ay, by, cy)))
            y1 = min(height - 1, math.floor(max(ay, by, cy)))
            for y in range(y0, y1 + 1):
                for x in range(x0, x1 + 1):
                    w0 = sign * ((bx - x) * (cy - y) - (by - y) * (cx - x))
                    w1 = sign * ((cx - x) * (ay - y) - (cy - y) * (ax - x))
                    w2 = sign * ((ax - x) * (by - y) - (ay - y) * (bx - x))
                    if w0 >= tol and w1 >= tol and w2 >= tol:
                        mask[y, x] = 1
    return True


# ------------------------------------------------------------------ rasterising
# Footprints of the unit ball at q = b^2, clamped to [0, 1] by the caller.


@njit(cache=True, inline="always", fastmath=True)
def fp_gauss(q):
    return _GP * gauss_unit(q)


@njit(cache=True, inline="always", fastmath=True)
def fp_tent(q):
    qd = float(q)
    ell = math.sqrt(1.0 - qd)
    if qd <= 0.0:
        return _ONE
    return F32(ell - 0.5 * qd * math.log((1.0 + ell) / max(1.0 - ell, 1e-300)))


@njit(cache=True, inline="always", fastmath=True)
def fp_table(q, table):
    nt = table.size - 1
    pos = math.sqrt(q) * F32(nt)
    i0 = min(int(pos), nt - 1)
    fr = pos - F32(i0)
    return table[i0] * (_ONE - fr) + table[i0 + 1] * fr


@njit(cache=True, inline="always", fastmath=True)
def _block(buf, o, dx0, qa, row_b, row_c, a_n, rgb, t_min, small, kernel, table):
    """Composite one splat over the 8 pixels of a tile row starting at buffer offset
    ``o`` (``dx0`` the first one's x offset from the centre). Masked lanes (outside the
    ellipse, or stopped) add exactly zero, so a block may overhang the span."""
    r_, g_, b_ = rgb
    dx = dx0
    for i in range(LANES):
        x = np.uint64(o) + np.uint64(i)  # unsigned: no wraparound test, the loop vectorises
        q = qa * dx * dx + row_b * dx + row_c
        dx += _ONE  # a float induction: no int-to-float conversion per lane
        t = buf[x]
        qq = min(max(q, _ZERO), _ONE)
        if kernel == 2:  # a constant at every call site (see rasterise)
            f = fp_gauss(qq)
        elif kernel == 1:
            f = fp_table(qq, table)
        else:
            f = fp_tent(qq)
        od = a_n * f
        od = od * F32((q < _ONE) * (t > t_min))  # branch-free mask
        d = t * (alpha_small(od) if small else alpha_of(od))
        buf[x] = t - d
        buf[x + np.uint64(PLANE)] += d * r_
        buf[x + np.uint64(2 * PLANE)] += d * g_
        buf[x + np.uint64(3 * PLANE)] += d * b_


@njit(cache=True, inline="always")
def _opaque(buf, tw, th, t_min) -> bool:
    """Whether every pixel of the tile has stopped (returns at the first one that has
    not, so that a mostly transparent tile costs almost nothing to check)."""
    for y in range(th):
        for x in range(tw):
            if buf[y * ROW + x] > t_min:
                return False
    return True


@njit(cache=True, inline="always", fastmath=True)
def _tile(t, offsets, items, rec, mask, width, height, tiles_x, t_min, image, kernel, peak, table):
    """Rasterise tile ``t`` with kernel code ``kernel`` (footprint peak ``peak``) into ``image``;
    ``rec`` holds the splat records in drawing order."""
    px0 = (t % tiles_x) * TILE_W
    py0 = (t // tiles_x) * TILE_H
    tw = min(TILE_W, width - px0)
    th = min(TILE_H, height - py0)
    buf = np.zeros(4 * PLANE, dtype=np.float32)  # planes T, R, G, B
    for y in range(th):  # a pixel whose ray misses the grid starts (and stays) stopped
        for x in range(tw):
            buf[y * ROW + x] = _ONE if mask[py0 + y, px0 + x] else _ZERO
    tmin = F32(t_min)
    for k in range(offsets[t], offsets[t + 1]):
        n = items[k]
        y0 = max(int(rec[n, R_Y0]), py0) - py0
        y1 = min(int(rec[n, R_Y1]), py0 + th - 1) - py0
        bx0 = max(int(rec[n, R_X0]), px0) - px0
        bx1 = min(int(rec[n, R_X1]), px0 + tw - 1) - px0
        cx = float(rec[n, R_X]) - px0
        cy = float(rec[n, R_Y]) - py0
        qa, qb, qc = float(rec[n, R_QA]), float(rec[n, R_QB]), float(rec[n, R_QC])
        a_n = rec[n, R_AMP]
        rgb = (rec[n, R_R], rec[n, R_G], rec[n, R_B])
        small = a_n * peak < F32(SMALL_OD)
        inv_qa = 1.0 / qa
        shear = qb * inv_qa
        curv = (qc - qb * shear) * inv_qa
        qa32 = F32(qa)
        for y in range(y0, y1 + 1):
            dy = y - cy
            # the ellipse's span on this row: qa dx^2 + 2 qb dy dx + qc dy^2 < 1
            disc = inv_qa - curv * dy * dy
            if disc <= 0.0:
                continue
            half = math.sqrt(disc)
            mid = cx - shear * dy
            x0 = max(bx0, math.ceil(mid - half))
            x1 = min(bx1, math.floor(mid + half))
            row_b = F32(2.0 * qb * dy)
            row_c = F32(qc * dy * dy)
            for xs in range(x0, x1 + 1, LANES):
                _block(
                    buf,
                    y * ROW + xs,
                    F32(xs - cx),
                    qa32,
                    row_b,
                    row_c,
                    a_n,
                    rgb,
                    tmin,
                    small,
                    kernel,
                    table,
                )
        if (k - offsets[t]) % 32 == 31 and _opaque(buf, tw, th, tmin):
            break  # every pixel of the tile is opaque
    for y in range(th):
        for x in range(tw):
            o = y * ROW + x
            image[py0 + y, px0 + x, 0] = buf[o + PLANE]
            image[py0 + y, px0 + x, 1] = buf[o + 2 * PLANE]
            image[py0 + y, px0 + x, 2] = buf[o + 3 * PLANE]
            image[py0 + y, px0 + x, 3] = (_ONE - buf[o]) if mask[py0 + y, px0 + x] else _ZERO


# One compiled rasteriser per kernel, each with its kernel code a constant: once _tile is
# inlined the footprint choice in the pixel loop folds away (the loop vectorises), and
# only the kernels a session uses are compiled.


@njit(cache=True, parallel=True, fastmath=True)
def _rasterise_tent(offsets, items, rec, mask, width, height, tiles_x, table, t_min, image):
    for t in prange(offsets.size - 1):
        _tile(t, offsets, items, rec, mask, width, height, tiles_x, t_min, image, 0, _ONE, table)


@njit(cache=True, parallel=True, fastmath=True)
def _rasterise_table(offsets, items, rec, mask, width, height, tiles_x, table, t_min, image):
    for t in prange(offsets.size - 1):
        _tile(
            t, offsets, items, rec, mask, width, height, tiles_x, t_min, image, 1, table[0], table
        )


@njit(cache=True, parallel=True, fastmath=True)
def _rasterise_gauss(offsets, items, rec, mask, width, height, tiles_x, table, t_min, image):
    for t in prange(offsets.size - 1):
        _tile(t, offsets, items, rec, mask, width, height, tiles_x, t_min, image, 2, _GP, table)


_RASTERISERS = (_rasterise_tent, _rasterise_table, _rasterise_gauss)


def rasterise(
    offsets: np.ndarray,
    items: np.ndarray,
    rec: np.ndarray,
    mask: np.ndarray,
    width: int,
    height: int,
    tiles_x: int,
    kernel: int,
    table: np.ndarray,
    t_min: float,
    image: np.ndarray,
) -> None:
    """Composite every tile's splats front to back into ``image`` (H, W, 4) premultiplied
    RGBA, in parallel over tiles.

    Parameters
    ----------
    offsets, items : the tile lists of :func:`bin_tiles`
    rec : (N, RECORD) float32 splat records in drawing order
    mask : (H, W) uint8, 0 where the pixel's ray misses the grid (left empty)
    width, height : image size, pixels
    tiles_x : tiles per image row
    kernel : 0 tent (closed form), 1 tent table, 2 Gaussian
    table : (K,) float32 footprint at evenly spaced impact parameters b in [0, 1]
    t_min : a pixel stops compositing once its transmittance is below this
    image : (H, W, 4) float32, written in place
    """
    _RASTERISERS[kernel](offsets, items, rec, mask, width, height, tiles_x, table, t_min, image)
