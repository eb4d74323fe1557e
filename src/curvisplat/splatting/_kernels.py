"""Numba kernels of the tiled splat rasteriser: project, sort, bin, the grid's hull,
rasterise.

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

The grid's hull (its boundary triangles rasterised with depth) gives each pixel the
depths where its ray enters and last leaves the grid; a pixel whose ray misses it stays
empty, and where a kernel's Gaussian along the ray reaches past those depths the block
keeps only the part between them (``0.5 (erf(b) - erf(a))``).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba.core import cgutils
from numba.extending import intrinsic

# SIGMA is frozen into the compiled kernels: after changing it, clear this package's
# numba cache (__pycache__), which only watches this file
from .footprint import SIGMA

TILE_W = 64
TILE_H = 16
LANES = 8  # pixels per block: one AVX2 float32 vector
ROW = TILE_W + LANES  # a tile buffer row, padded so a block may run past the tile
PLANE = TILE_H * ROW  # the buffer holds planes T, R, G, B, and the hull's near, far depth

# a projected splat is one 64-byte record (one cache line; see records()): float32 centre
# x, y (pixels); conic qa, qb, qc; amplitude; colour r, g, b; depth of the kernel's centre
# along the ray through the centre, its change per pixel in x and y, and 1 / (sqrt(2)
# sigma_z) for its spread along the ray (eye depth units); CUT_REACH over that; and its
# bounding box (inclusive pixels) as two int32 words, x0 | x1 << 16 and y0 | y1 << 16
# (x0 > x1 when the splat is not drawn; 16 bits suffice, as a camera has at most 32768
# pixels a side)
RECORD = 16
R_X, R_Y, R_QA, R_QB, R_QC, R_AMP, R_R, R_G, R_B, R_DEPTH, R_DGX, R_DGY, R_DSI = range(13)
R_REACH, R_BOX_X, R_BOX_Y = 13, 14, 15
_NOT_DRAWN = 1  # the box word x0 = 1, x1 = 0


def records(n: int) -> np.ndarray:
    """(n, RECORD) float32 work array for splat records, its rows on 64-byte (cache
    line) boundaries."""
    raw = np.empty(n * RECORD + 16, dtype=np.float32)
    skip = (-raw.ctypes.data % 64) // 4
    return raw[skip : skip + n * RECORD].reshape(n, RECORD)


@njit(cache=True, inline="always")
def _box(words, n):
    """Record ``n``'s box x0, x1, y0, y1 (``words`` its array viewed as int32)."""
    bx, by = words[n, R_BOX_X], words[n, R_BOX_Y]
    return bx & 0xFFFF, bx >> 16, by & 0xFFFF, by >> 16


FAR = np.float32(1e30)  # hull depth of a pixel whose ray misses the grid
GAUSS_K = 1.0 / (2.0 * SIGMA * SIGMA)  # exp(-q / (2 sigma^2))
GAUSS_PEAK = math.sqrt(2.0 * math.pi) * SIGMA
EXP_CLAMP = 40.0


F32 = np.float32
_INV64 = np.float32(1.0 / 64.0)
_CLAMP = np.float32(EXP_CLAMP)
_ONE = np.float32(1.0)
_ZERO = np.float32(0.0)
_HALF = np.float32(0.5)
_GP = np.float32(GAUSS_PEAK)


def _gauss_coefficients(degree: int = 8) -> tuple:
    """GAUSS_PEAK exp(-GAUSS_K q) for q in [0, 1] as a polynomial in t = q - 1/2:
    float32 power coefficients (constant first) of its Chebyshev interpolant, within
    3e-7 relative there (see the tests)."""
    cheb = np.polynomial.chebyshev.Chebyshev.interpolate(
        lambda t: GAUSS_PEAK * np.exp(-GAUSS_K * (t + 0.5)), degree, domain=[-0.5, 0.5]
    )
    poly = cheb.convert(kind=np.polynomial.Polynomial, domain=[-0.5, 0.5], window=[-0.5, 0.5])
    return tuple(np.float32(c) for c in poly.coef)


_G = _gauss_coefficients()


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


# 1 - exp(-x) = x (1 - x/2 + x^2/6 - ...): its Taylor coefficients after the first
_A = tuple(np.float32((-1.0) ** k / math.factorial(k + 1)) for k in range(1, 6))


@njit(cache=True, inline="always", fastmath=True)
def alpha_small(x):
    """1 - exp(-x) for float32 0 <= x <= SMALL_OD: its Taylor series to x^6 (truncated
    below 5e-8 relative; 1.2e-7 with float32 rounding) in Horner form, six
    multiply-adds."""
    a1, a2, a3, a4, a5 = _A
    return x * (_ONE + x * (a1 + x * (a2 + x * (a3 + x * (a4 + x * a5)))))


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


@njit(cache=True, inline="always", fastmath=True)
def _write_record(out, words, n, sx, sy, s00, s01, s11, half_chord, dgx, dgy, cz, depth, scale,
                  rgb, lowpass, width, height):  # fmt: skip
    """Record ``n`` (see ``RECORD``) of a splat centred at pixel (sx, sy) whose projected
    extent has second moments s00, s01, s11 (pixels^2) before the low-pass filter.
    Branch-free (a degenerate extent or an empty box is marked not drawn), so that the
    orthographic spheres' loop vectorises."""
    det0 = s00 * s11 - s01 * s01
    s00 += lowpass
    s11 += lowpass
    det = s00 * s11 - s01 * s01
    inv = 1.0 / det
    out[n, R_DGX] = dgx
    out[n, R_DGY] = dgy
    spread_z = math.sqrt(2.0) * SIGMA * half_chord * cz  # sqrt(2) sigma, eye depth
    out[n, R_DSI] = 1.0 / spread_z
    out[n, R_REACH] = CUT_REACH * spread_z
    out[n, R_X] = sx
    out[n, R_Y] = sy
    out[n, R_QA] = s11 * inv
    out[n, R_QB] = -s01 * inv
    out[n, R_QC] = s00 * inv
    out[n, R_AMP] = scale * half_chord * math.sqrt(max(det0, 0.0) * inv)
    out[n, R_R] = rgb[n, 0]
    out[n, R_G] = rgb[n, 1]
    out[n, R_B] = rgb[n, 2]
    out[n, R_DEPTH] = depth
    rx = math.sqrt(s00)
    ry = math.sqrt(s11)
    bx0 = max(0, math.ceil(sx - rx))
    bx1 = min(width - 1, math.floor(sx + rx))
    by0 = max(0, math.ceil(sy - ry))
    by1 = min(height - 1, math.floor(sy + ry))
    empty = bx0 > bx1 or by0 > by1 or not det > 1e-30
    words[n, R_BOX_X] = _NOT_DRAWN if empty else bx0 | (bx1 << 16)
    words[n, R_BOX_Y] = by0 | (by1 << 16)


@njit(cache=True, parallel=True, fastmath=True)
def project(
    centers: np.ndarray,
    axes: np.ndarray,
    radius: np.ndarray,
    scale: np.ndarray,
    colour: np.ndarray,
    n_spheres: int,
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
    n_spheres : int
        The splats before this one are all spheres.
    view, proj : (4, 4) camera matrices
    lowpass : float
        Pixels^2 added to the projected extent's squared semi-axes (a screen-space
        low-pass filter; 0: none); the amplitude is scaled so the footprint's integral
        is kept.
    out : (N, RECORD) float32
        Written in place: each splat's record (see ``RECORD``), with x0 > x1 for a
        splat that misses the image or lies behind the eye.
    out_depth : (N,) float32
        Written in place: eye-space depth, larger further from the eye.
    """
    # an orthographic camera (no perspective row) has one Jacobian for every splat:
    # spheres then need only their radius (most splats are spheres), in a loop of
    # their own without branches
    ortho = proj[3, 0] == 0.0 and proj[3, 1] == 0.0 and proj[3, 2] == 0.0
    w_o = proj[3, 3] if ortho else 1.0
    o00, o01, o02 = _jacobian_row(proj, 0, 0.0, 0.5 * width / w_o)
    o10, o11, o12 = _jacobian_row(proj, 1, 0.0, -0.5 * height / w_o)
    jj00 = o00 * o00 + o01 * o01 + o02 * o02
    jj01 = o00 * o10 + o01 * o11 + o02 * o12
    jj11 = o10 * o10 + o11 * o11 + o12 * o12
    words = out.view(np.int32)
    first = n_spheres if ortho and w_o > 1e-12 else 0  # the splats left to the general loop
    for n in prange(first):
        e0, e1, e2, _ = _eye_clip(view, proj, centers[n, 0], centers[n, 1], centers[n, 2])
        _, _, sx, sy = _pixel(proj, e0, e1, e2, w_o, width, height)
        out_depth[n] = -e2
        # a sphere: S = r^2 J J^T, chord 2 r, its peak depth the same on every ray
        rad = radius[n]
        r2 = rad * rad
        _write_record(
            out, words, n, sx, sy, r2 * jj00, r2 * jj01, r2 * jj11, rad, 0.0, 0.0, 1.0, -e2,
            scale[n], colour, lowpass, width, height,
        )  # fmt: skip
    for n in prange(first, centers.shape[0]):
        e0, e1, e2, w = _eye_clip(view, proj, centers[n, 0], centers[n, 1], centers[n, 2])
        out_depth[n] = -e2
        words[n, R_BOX_X] = _NOT_DRAWN  # unless its record is written below
        if w <= 1e-12:
            continue
        nx, ny, sx, sy = _pixel(proj, e0, e1, e2, w, width, height)
        s00, s01, s11, half_chord, dgx, dgy, cz = _project_general(
            axes, n, radius[n], view, proj, width, height, perspective, e0, e1, e2, w, nx, ny
        )
        if half_chord > 0.0:
            _write_record(
                out, words, n, sx, sy, s00, s01, s11, half_chord, dgx, dgy, cz, -e2,
                scale[n], colour, lowpass, width, height,
            )  # fmt: skip


@njit(cache=True, inline="always")
def _jacobian_row(proj, i, ndc, scale):
    """Row ``i`` of the Jacobian of pixel position by eye position at normalised device
    coordinate ``ndc`` along that axis, times ``scale`` (half the image size over w)."""
    return (
        scale * (proj[i, 0] - ndc * proj[3, 0]),
        scale * (proj[i, 1] - ndc * proj[3, 1]),
        scale * (proj[i, 2] - ndc * proj[3, 2]),
    )


@njit(cache=True, inline="always", fastmath=True)
def _project_general(axes, n, rad, view, proj, width, height, perspective, e0, e1, e2, w, nx, ny):
    """Projection of splat ``n`` by the Jacobian at its centre (any camera, sphere or
    ellipsoid): the projected extent's second moments s00, s01, s11 (pixels^2), half the
    chord through the centre along the ray, the change of the kernel's peak depth per
    pixel in x and y, and the eye depth per unit along the ray; half_chord 0 when the
    extent is degenerate."""
    j00, j01, j02 = _jacobian_row(proj, 0, nx, 0.5 * width / w)
    j10, j11, j12 = _jacobian_row(proj, 1, ny, -0.5 * height / w)
    if perspective:
        norm = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        d0, d1, d2 = e0 / norm, e1 / norm, e2 / norm
    else:
        d0, d1, d2 = 0.0, 0.0, -1.0
    # projected covariance-like S = sum over semi-axes (J a)(J a)^T; and d^T A d with
    # A = (sum a a^T)^-1, which for orthogonal semi-axes is sum (a . d)^2 / |a|^4
    s00 = 0.0
    s01 = 0.0
    s11 = 0.0
    dad = 0.0
    ad0 = 0.0  # A d, A the unit-ball metric (zero for a sphere once d is removed)
    ad1 = 0.0
    ad2 = 0.0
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
        ad0 += proj_d * a0 / l2
        ad1 += proj_d * a1 / l2
        ad2 += proj_d * a2 / l2
    if dad <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0
    half_chord = 1.0 / math.sqrt(dad)
    # along a ray near the centre (parallel to d) the kernel peaks where
    # s = -(A d . delta) / (d A d), delta the ray's offset across d; delta from a pixel
    # offset through the 2 x 2 map of the plane across d (basis b, c) to pixels
    if perspective:
        bn = math.sqrt(d0 * d0 + d2 * d2)
        b0, b1, b2 = d2 / bn, 0.0, -d0 / bn  # across d, in the eye's x-z plane
        c0, c1, c2 = d1 * b2 - d2 * b1, d2 * b0 - d0 * b2, d0 * b1 - d1 * b0
    else:
        b0, b1, b2, c0, c1, c2 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0
    m00 = j00 * b0 + j01 * b1 + j02 * b2
    m01 = j00 * c0 + j01 * c1 + j02 * c2
    m10 = j10 * b0 + j11 * b1 + j12 * b2
    m11 = j10 * c0 + j11 * c1 + j12 * c2
    mdet = m00 * m11 - m01 * m10
    adb = -(ad0 * b0 + ad1 * b1 + ad2 * b2) / dad
    adc = -(ad0 * c0 + ad1 * c1 + ad2 * c2) / dad
    cz = -d2  # eye depth per unit along d
    dgx, dgy = 0.0, 0.0
    if mdet != 0.0:
        dgx = cz * (adb * m11 - adc * m10) / mdet
        dgy = cz * (adc * m00 - adb * m01) / mdet
    return s00, s01, s11, half_chord, dgx, dgy, cz


# ------------------------------------------------------------------ sorting


KEY_BITS = 12  # radix digit; two passes sort 24-bit keys
_DIGIT = np.uint32((1 << KEY_BITS) - 1)


def sort_buffers(n: int) -> tuple:
    """Work arrays for :func:`radix_argsort` of ``n`` keys (kept between frames)."""
    return (
        np.empty(n, dtype=np.uint32),
        np.empty(n, dtype=np.int32),
        np.empty(n, dtype=np.int32),
        np.empty((2, (1 << KEY_BITS) + 1), dtype=np.int32),
    )


@njit(cache=True)
def radix_argsort(keys: np.ndarray, buffers: tuple) -> np.ndarray:
    """Stable argsort of float keys (ascending), int32, by their place in the keys'
    range quantised to 24 bits (2^-24 of the range: the resolution of a float32 depth),
    two LSD radix passes of 12 bits whose histograms fit the L1 cache. ``buffers`` from
    :func:`sort_buffers`; the returned order is one of them."""
    ukey, tmp, order, count = buffers
    n = keys.size
    lo, hi = np.inf, -np.inf
    for i in range(n):
        lo = min(lo, keys[i])
        hi = max(hi, keys[i])
    scale = (float(1 << (2 * KEY_BITS)) - 1.0) / (hi - lo) if hi > lo else 0.0
    count[:] = 0
    for i in range(n):
        u = np.uint32((keys[i] - lo) * scale)  # truncation keeps the order
        ukey[i] = u
        count[0, (u & _DIGIT) + 1] += 1
        count[1, (u >> np.uint32(KEY_BITS)) + 1] += 1
    for p in range(2):
        for d in range(1 << KEY_BITS):
            count[p, d + 1] += count[p, d]
    for i in range(n):
        d = ukey[i] & _DIGIT
        tmp[count[0, d]] = i
        count[0, d] += 1
    for i in range(n):
        j = tmp[i]
        d = ukey[j] >> np.uint32(KEY_BITS)
        order[count[1, d]] = j
        count[1, d] += 1
    return order


# ------------------------------------------------------------------ binning


@njit(cache=True, inline="always")
def _tile_range(words, n):
    """Tile columns and rows (inclusive) that splat record ``n`` touches (``words`` the
    records viewed as int32); tx0 > tx1 when it is not drawn."""
    x0, x1, y0, y1 = _box(words, n)
    if x0 > x1:
        return 1, 0, 1, 0
    return x0 // TILE_W, x1 // TILE_W, y0 // TILE_H, y1 // TILE_H


@intrinsic
def _prefetch_row(typingctx, array, row):
    """Ask the CPU to fetch the cache line holding the start of ``array[row]`` (a 2-D
    C-contiguous array; a splat record is one line) into its caches (``llvm.prefetch``:
    read, keep): issued some iterations ahead of a random gather, so that many cache
    misses are in flight at once."""

    def codegen(context, builder, signature, args):
        aryty, rowty = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        index = [
            context.cast(builder, args[1], rowty, types.intp),
            context.get_constant(types.intp, 0),
        ]
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, index)
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [cgutils.voidptr_t, i32, i32, i32])
        fn = builder.module.declare_intrinsic("llvm.prefetch", [cgutils.voidptr_t], fnty)
        builder.call(fn, [builder.bitcast(ptr, cgutils.voidptr_t), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return types.void(array, row), codegen


PREFETCH = 32  # records ahead when binning reads their boxes in drawing order (a random
# read is ~100 ns, the rest of a record's binning a few)
RASTER_PREFETCH = 16  # splats ahead in a tile's list (its records lie far apart)


@njit(cache=True, parallel=True)
def bin_tiles(order: np.ndarray, rec: np.ndarray, tiles_x: int, tiles_y: int):
    """List per screen tile the splat records touching it, in drawing order ``order``.

    The order is cut into one chunk per thread; each chunk reads its records' boxes
    (through software prefetch: they lie far apart) and counts its tiles, a prefix sum
    over (tile, chunk) places every chunk's run, and the chunks fill in parallel, so
    each tile's list keeps the drawing order. (A tile's records lie far apart in any
    order of the array, so it is not gathered into drawing order.)

    Returns
    -------
    offsets : (tiles + 1,) int64
        Tile t's splats are ``items[offsets[t]:offsets[t + 1]]``.
    items : (pairs,) int32 rows of ``rec``
    """
    ntiles = tiles_x * tiles_y
    nchunks = 8
    nsplats = order.size
    size = (nsplats + nchunks - 1) // nchunks
    count = np.zeros((nchunks, ntiles), dtype=np.int64)
    ranges = np.empty((nsplats, 4), dtype=np.int32)  # each splat's tiles, for the 2nd pass
    words = rec.view(np.int32)
    for c in prange(nchunks):
        end = min(nsplats, (c + 1) * size)
        for n in range(c * size, end):
            if n + PREFETCH < end:
                _prefetch_row(rec, order[n + PREFETCH])
            tx0, tx1, ty0, ty1 = _tile_range(words, order[n])
            ranges[n, 0], ranges[n, 1], ranges[n, 2], ranges[n, 3] = tx0, tx1, ty0, ty1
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
            tx0, tx1, ty0, ty1 = ranges[n, 0], ranges[n, 1], ranges[n, 2], ranges[n, 3]
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    t = ty * tiles_x + tx
                    items[cursor[t]] = order[n]
                    cursor[t] += 1
    return offsets, items


# ------------------------------------------------------------------ the grid's hull


HULL_BANDS = 8  # the hull's image rows are drawn in this many bands, in parallel


@njit(cache=True, fastmath=True)
def _hull_setup(points, quads, view, proj, width, height, perspective):
    """The boundary nodes in pixels (x, y and the depth quantity interpolated across a
    triangle: eye depth, or its inverse under perspective), (B, 3), and each triangle's
    first and last image row; ``ok`` False when a node is at or behind the eye."""
    nb = points.shape[0]
    px = np.empty((nb, 3))
    ok = True
    for b in range(nb):
        e0, e1, e2, w = _eye_clip(view, proj, points[b, 0], points[b, 1], points[b, 2])
        if w <= 1e-12 or e2 >= 0.0:
            ok = False
            w = 1.0
        _, _, px[b, 0], px[b, 1] = _pixel(proj, e0, e1, e2, w, width, height)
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


@njit(cache=True, fastmath=True)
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


@njit(cache=True, parallel=True)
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


# ------------------------------------------------------------------ rasterising
# Footprints of the unit ball at q = b^2, clamped to [0, 1] by the caller.


@njit(cache=True, inline="always", fastmath=True)
def fp_gauss(q):
    """GAUSS_PEAK exp(-GAUSS_K q), 0 <= q <= 1: eight multiply-adds, within 3e-7
    relative (see ``_gauss_coefficients``; a Taylor series squared to the 8th power,
    as before, had 7e-7)."""
    g0, g1, g2, g3, g4, g5, g6, g7, g8 = _G
    t = q - _HALF
    return g0 + t * (g1 + t * (g2 + t * (g3 + t * (g4 + t * (g5 + t * (g6 + t * (g7 + t * g8)))))))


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


_ERF = tuple(
    np.float32(c)
    for c in (0.0705230784, 0.0422820123, 0.0092705272, 0.0001520143, 0.0002765672, 0.0000430638)
)
_ERF_CLAMP = np.float32(6.0)


@njit(cache=True, inline="always", fastmath=True)
def erf32(x):
    """erf(x) for float32 to 2e-6 (Abramowitz and Stegun 7.1.28, 1 - p(|x|)^-16 with p a
    degree-6 polynomial; |x| clamped at 6, where erf is 1 to float32), branch-free and
    without an exp."""
    a1, a2, a3, a4, a5, a6 = _ERF
    ax = min(abs(x), _ERF_CLAMP)
    p = _ONE + ax * (a1 + ax * (a2 + ax * (a3 + ax * (a4 + ax * (a5 + ax * a6)))))
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    y = _ONE - _ONE / p
    return y if x >= _ZERO else -y


CUT_NEAR, CUT_FAR, CUT_BOTH = 1, 2, 3  # which of the hull's depths a block cuts at
# a kernel is cut at a hull depth only where that depth is within CUT_REACH / si (about
# 5 sigma) of its centre along the ray: beyond, erf is 1 - 7e-7, and the 4e-7 of the
# kernel past the depth that is kept is below float32 precision of the result
CUT_REACH = 3.5


# The pixel loop is specialised, in Python, per footprint kernel, per cut at the hull
# (none, near, far, both) and per alpha series (short for small optical depths): each
# variant inlines only its own helpers, so that numba's inlining copies no dead code
# (compile time) and no lane computes a branch it does not take (frame time).


@njit(inline="always", fastmath=True)
def _fp_gauss_t(q, table):
    return fp_gauss(q)


@njit(inline="always", fastmath=True)
def _fp_tent_t(q, table):
    return fp_tent(q)


# A kernel keeps the share of its Gaussian along the ray (eye depth ``zc`` of its peak,
# ``si`` = 1 / (sqrt(2) sigma)) between the hull's near and far depth (planes 4 and 5 of
# the tile buffer), or only beyond the near one or before the far one where the other
# is further than CUT_REACH / si (its erf taken as 1).


@njit(inline="always", fastmath=True)
def _cut_none(od, buf, x, zc, si):
    return od


@njit(inline="always", fastmath=True)
def _cut_near(od, buf, x, zc, si):
    lo = (buf[x + np.uint64(4 * PLANE)] - zc) * si
    return od * (F32(0.5) - F32(0.5) * erf32(lo))


@njit(inline="always", fastmath=True)
def _cut_far(od, buf, x, zc, si):
    hi = (buf[x + np.uint64(5 * PLANE)] - zc) * si
    return od * (F32(0.5) + F32(0.5) * erf32(hi))


@njit(inline="always", fastmath=True)
def _cut_both(od, buf, x, zc, si):
    lo = (buf[x + np.uint64(4 * PLANE)] - zc) * si
    hi = (buf[x + np.uint64(5 * PLANE)] - zc) * si
    return od * max(F32(0.5) * (erf32(hi) - erf32(lo)), _ZERO)


_FOOTPRINTS = (_fp_tent_t, fp_table, _fp_gauss_t)  # by kernel code
_CUTS = {0: _cut_none, CUT_NEAR: _cut_near, CUT_FAR: _cut_far, CUT_BOTH: _cut_both}


def _make_block(kernel: int, clip: int, small: bool):
    """The block function for footprint ``kernel``, cut ``clip`` (0 or CUT_NEAR,
    CUT_FAR, CUT_BOTH) and, with ``small``, the short alpha series (every optical depth
    of the splat below SMALL_OD).

    ``block(buf, o, dx0, row, splat, table)`` composites one splat over the 8 pixels of
    a tile row starting at buffer offset ``o`` (``dx0`` the first one's x offset from
    the centre). Masked lanes (outside the ellipse, or stopped) add exactly zero, so a
    block may overhang the span. ``row`` = (row_b, row_c, z0): the conic's terms on this
    row, ``q = qa dx^2 + row_b dx + row_c``, and the kernel's depth at dx = 0; ``splat``
    = (qa, a_n, r, g, b, t_min, gx, si): the kernel's depth on the ray is ``z0 + gx
    dx``, its spread ``1 / (sqrt(2) si)``.
    """
    footprint = _FOOTPRINTS[kernel]
    cut = _CUTS[clip]
    alpha = alpha_small if small else alpha_of

    @njit(inline="always", fastmath=True)
    def block(buf, o, dx0, row, splat, table):
        row_b, row_c, z0 = row
        qa, a_n, r_, g_, b_, t_min, gx, si = splat
        dx = dx0
        for i in range(LANES):
            x = np.uint64(o) + np.uint64(i)  # unsigned: no wraparound test, it vectorises
            q = qa * dx * dx + row_b * dx + row_c
            t = buf[x]
            od = cut(a_n * footprint(min(max(q, _ZERO), _ONE), table), buf, x, z0 + gx * dx, si)
            od = od * F32((q < _ONE) * (t > t_min))  # branch-free mask
            d = t * alpha(od)
            buf[x] = t - d
            buf[x + np.uint64(PLANE)] += d * r_
            buf[x + np.uint64(2 * PLANE)] += d * g_
            buf[x + np.uint64(3 * PLANE)] += d * b_
            dx += _ONE  # a float induction: no int-to-float conversion per lane

    return block


@njit(cache=True, inline="always")
def _opaque(buf, tw, th, t_min) -> bool:
    """Whether every pixel of the tile has stopped (returns at the first one that has
    not, so that a mostly transparent tile costs almost nothing to check)."""
    for y in range(th):
        for x in range(tw):
            if buf[y * ROW + x] > t_min:
                return False
    return True


def _make_tile(kernel: int):
    """The tile function for footprint ``kernel`` (see :func:`_make_block`)."""
    small_both, small_near, small_far, small_none = (
        _make_block(kernel, clip, True) for clip in (CUT_BOTH, CUT_NEAR, CUT_FAR, 0)
    )
    # optical depths of SMALL_OD or more are rare but with very opaque transfer
    # functions: their blocks cut at both depths wherever they cut at one (one erf more
    # than a one-sided cut, which takes the other erf as 1, and no less exact)
    big_cut, big_none = _make_block(kernel, CUT_BOTH, False), _make_block(kernel, 0, False)

    @njit(inline="always", fastmath=True)
    def tile(t, offsets, items, rec, hull, width, height, tiles_x, t_min, image, peak, table):
        """Rasterise tile ``t`` (footprint peak ``peak``) into ``image``; ``rec`` holds
        the splat records (the tile's list in ``items`` is in drawing order), ``hull``
        the (near, far) depth images of :func:`hull_depth`."""
        near, far = hull
        words = rec.view(np.int32)
        px0 = (t % tiles_x) * TILE_W
        py0 = (t // tiles_x) * TILE_H
        tw = min(TILE_W, width - px0)
        th = min(TILE_H, height - py0)
        buf = np.zeros(6 * PLANE, dtype=np.float32)  # planes T, R, G, B, near, far
        # per row and aligned 8-pixel block: the deepest entry and the shallowest exit of
        # the pixels whose ray meets the grid (a kernel between them needs no cutting)
        nblocks = ROW // LANES
        block_near = np.full((TILE_H, nblocks), -FAR, dtype=np.float32)
        block_far = np.full((TILE_H, nblocks), FAR, dtype=np.float32)
        tile_near, tile_far = -FAR, FAR  # the same over the whole tile
        any_live = False
        for y in range(th):
            for x in range(tw):
                o = y * ROW + x
                zn, zf = near[py0 + y, px0 + x], far[py0 + y, px0 + x]
                live = zn <= zf  # a pixel whose ray misses the grid starts (and stays) stopped
                buf[o] = _ONE if live else _ZERO
                buf[o + 4 * PLANE] = zn
                buf[o + 5 * PLANE] = zf
                if live:
                    any_live = True
                    b = x // LANES
                    block_near[y, b] = max(block_near[y, b], zn)
                    block_far[y, b] = min(block_far[y, b], zf)
                    tile_near = max(tile_near, zn)
                    tile_far = min(tile_far, zf)
        tmin = F32(t_min)
        last = offsets[t + 1]
        first = offsets[t] if any_live else last  # a tile off the grid draws nothing
        for k in range(first, last):
            if k + RASTER_PREFETCH < last:  # a tile's splats lie far apart in ``rec``
                _prefetch_row(rec, items[k + RASTER_PREFETCH])
            n = items[k]
            box_x0, box_x1, box_y0, box_y1 = _box(words, n)
            y0 = max(box_y0, py0) - py0
            y1 = min(box_y1, py0 + th - 1) - py0
            bx0 = max(box_x0, px0) - px0
            bx1 = min(box_x1, px0 + tw - 1) - px0
            cx = float(rec[n, R_X]) - px0
            cy = float(rec[n, R_Y]) - py0
            qa, qb, qc = float(rec[n, R_QA]), float(rec[n, R_QB]), float(rec[n, R_QC])
            a_n = rec[n, R_AMP]
            small = a_n * peak < F32(SMALL_OD)
            zc, gx, gy, si = rec[n, R_DEPTH], rec[n, R_DGX], rec[n, R_DGY], rec[n, R_DSI]
            spread = rec[n, R_REACH]  # see CUT_REACH
            step = F32(LANES - 1) * gx
            # most kernels lie between the hull's depths all over the tile: no block checks
            dx_far = max(abs(bx0 - cx), abs(bx1 + LANES - 1 - cx))  # the farthest lane
            dy_far = max(abs(y0 - cy), abs(y1 - cy))
            reach = abs(gx) * F32(dx_far) + abs(gy) * F32(dy_far) + spread
            inner = zc - reach >= tile_near and zc + reach <= tile_far
            qa32 = F32(qa)
            splat = (qa32, a_n, rec[n, R_R], rec[n, R_G], rec[n, R_B], tmin, gx, si)
            # a box at most one block wide: each row is one block from the box's left (the
            # mask leaves out what is outside the ellipse), no span to compute
            narrow = bx1 - bx0 < LANES
            inv_qa, shear, curv = 0.0, 0.0, 0.0
            if not narrow:  # the span's terms: qa dx^2 + 2 qb dy dx + qc dy^2 < 1
                inv_qa = 1.0 / qa
                shear = qb * inv_qa
                curv = (qc - qb * shear) * inv_qa
            for y in range(y0, y1 + 1):
                dy = y - cy
                if narrow:
                    x0, x1 = bx0, bx0
                else:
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
                z0 = zc + gy * F32(dy)
                row = (row_b, row_c, z0)
                for xs in range(x0, x1 + 1, LANES):
                    dx0 = F32(xs - cx)
                    # does the kernel reach past the hull's near or far depth in this block?
                    b = xs // LANES
                    z_lo = z0 + gx * dx0 + min(step, _ZERO) - spread
                    z_hi = z0 + gx * dx0 + max(step, _ZERO) + spread
                    near_cut = not inner and z_lo < max(block_near[y, b], block_near[y, b + 1])
                    far_cut = not inner and z_hi > min(block_far[y, b], block_far[y, b + 1])
                    o = y * ROW + xs
                    if small:
                        if near_cut and far_cut:
                            small_both(buf, o, dx0, row, splat, table)
                        elif near_cut:
                            small_near(buf, o, dx0, row, splat, table)
                        elif far_cut:
                            small_far(buf, o, dx0, row, splat, table)
                        else:
                            small_none(buf, o, dx0, row, splat, table)
                    elif near_cut or far_cut:
                        big_cut(buf, o, dx0, row, splat, table)
                    else:
                        big_none(buf, o, dx0, row, splat, table)
            if (k - first) % 32 == 31 and _opaque(buf, tw, th, tmin):
                break  # every pixel of the tile is opaque
        for y in range(th):
            for x in range(tw):
                o = y * ROW + x
                live = near[py0 + y, px0 + x] <= far[py0 + y, px0 + x]
                image[py0 + y, px0 + x, 0] = buf[o + PLANE]
                image[py0 + y, px0 + x, 1] = buf[o + 2 * PLANE]
                image[py0 + y, px0 + x, 2] = buf[o + 3 * PLANE]
                image[py0 + y, px0 + x, 3] = (_ONE - buf[o]) if live else _ZERO

    return tile


_tile_tent, _tile_table, _tile_gauss = (_make_tile(kernel) for kernel in range(3))


# One compiled rasteriser per kernel, each inlining that kernel's tile function (see
# _make_tile), so that only the kernels a session uses are compiled.


@njit(cache=True, parallel=True, fastmath=True)
def _rasterise_tent(offsets, items, rec, hull, width, height, tiles_x, table, t_min, image):
    for t in prange(offsets.size - 1):
        _tile_tent(t, offsets, items, rec, hull, width, height, tiles_x, t_min, image, _ONE, table)


@njit(cache=True, parallel=True, fastmath=True)
def _rasterise_table(offsets, items, rec, hull, width, height, tiles_x, table, t_min, image):
    for t in prange(offsets.size - 1):
        _tile_table(
            t, offsets, items, rec, hull, width, height, tiles_x, t_min, image, table[0], table
        )


@njit(cache=True, parallel=True, fastmath=True)
def _rasterise_gauss(offsets, items, rec, hull, width, height, tiles_x, table, t_min, image):
    for t in prange(offsets.size - 1):
        _tile_gauss(t, offsets, items, rec, hull, width, height, tiles_x, t_min, image, _GP, table)


_RASTERISERS = (_rasterise_tent, _rasterise_table, _rasterise_gauss)


def rasterise(
    offsets: np.ndarray,
    items: np.ndarray,
    rec: np.ndarray,
    hull: tuple,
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
    rec : (N, RECORD) float32 splat records (see ``RECORD``)
    hull : (near, far), (H, W) float32 eye depths where each pixel's ray enters and
        leaves the grid (near > far where it misses it: left empty), see
        :func:`hull_depth`
    width, height : image size, pixels
    tiles_x : tiles per image row
    kernel : 0 tent (closed form), 1 tent table, 2 Gaussian
    table : (K,) float32 footprint at evenly spaced impact parameters b in [0, 1]
    t_min : a pixel stops compositing once its transmittance is below this
    image : (H, W, 4) float32, written in place
    """
    _RASTERISERS[kernel](offsets, items, rec, hull, width, height, tiles_x, table, t_min, image)


# ------------------------------------------------------------------ the image filter


def filter_weights(sigma: float) -> np.ndarray:
    """(2 R + 1,) float32 taps of a Gaussian of ``sigma`` pixels, R = ceil(3 sigma)."""
    radius = max(1, math.ceil(3.0 * sigma))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    return np.exp(-0.5 * (x / sigma) ** 2).astype(np.float32)


@njit(cache=True, parallel=True)
def live_pixels(near, far) -> int:
    """How many pixels' rays meet the grid (``near <= far``)."""
    count = 0
    for y in prange(near.shape[0]):
        for x in range(near.shape[1]):
            count += near[y, x] <= far[y, x]
    return count


@njit(cache=True, fastmath=True)  # called, not inlined: compiles once
def _filter_row(image, near, far, y, taps, x0, x1, line, dst, o):
    """The horizontal pass of :func:`post_filter` on image row ``y``, columns x0 .. x1 - 1
    (those outside are empty and stay zero in ``line``): planes R, G, B, A of the masked
    row and the mask itself, written to ``dst[o:o + 5 W]``; ``line`` (5 (W + 2 r),) is
    scratch. Flat arrays, unsigned offsets: the loops vectorise."""
    width = near.shape[1]
    r = (taps.size - 1) // 2
    lw = width + 2 * r
    for x in range(x0, x1):
        m = _ONE if near[y, x] <= far[y, x] else _ZERO
        p = np.uint64((y * width + x) * 4)
        for c in range(4):
            line[np.uint64(c * lw + r + x)] = m * image[p + np.uint64(c)]
        line[np.uint64(4 * lw + r + x)] = m
    for c in range(5):
        od = np.uint64(o + c * width)
        for x in range(x0, x1):
            dst[od + np.uint64(x)] = _ZERO
        for k in range(2 * r + 1):
            wk = taps[k]
            ol = np.uint64(c * lw + k)
            for x in range(x0, x1):
                ux = np.uint64(x)
                dst[od + ux] += wk * line[ol + ux]


@njit(cache=True, parallel=True, fastmath=True)
def post_filter(image, near, far, taps, out):
    """Gaussian filter of a premultiplied RGBA image (H, W, 4), given as its flat
    (H W 4,) view, over the pixels whose ray meets the grid (``near <= far``),
    normalised by the weight of those pixels (normalised convolution): an image constant
    on those pixels stays so, the others are left empty and lend nothing. Separable: both
    passes filter the masked image and the mask itself (five planes), whose ratio is the
    2-D result. ``taps`` from :func:`filter_weights`; written into ``out`` (flat, like
    ``image``, not the same array).

    Bands of rows are filtered in parallel, each from the horizontal pass of its own
    rows and of the r rows either side, over the columns where those rows have pixels
    that meet the grid (the others are empty)."""
    height, width = near.shape
    r = (taps.size - 1) // 2
    plane = 5 * width  # one row's horizontal pass
    rows = 32
    for b in prange((height + rows - 1) // rows):
        y0 = b * rows
        n = min(height, y0 + rows) - y0
        x0, x1 = width, 0  # the columns holding a live pixel in rows y0 - r .. y0 + n + r - 1
        for y in range(max(0, y0 - r), min(height, y0 + n + r)):
            for x in range(width):
                if near[y, x] <= far[y, x]:
                    x0 = min(x0, x)
                    x1 = max(x1, x + 1)
        for i in range(y0 * width * 4, (y0 + n) * width * 4):
            out[np.uint64(i)] = _ZERO
        if x0 >= x1:
            continue
        buf = np.zeros((n + 2 * r) * plane, dtype=np.float32)  # rows y0 - r .. y0 + n + r - 1
        line = np.zeros(5 * (width + 2 * r), dtype=np.float32)
        for j in range(n + 2 * r):
            y = y0 - r + j
            if 0 <= y < height:  # rows outside the image lend nothing
                _filter_row(image, near, far, y, taps, x0, x1, line, buf, j * plane)
        acc = np.empty(plane, dtype=np.float32)
        for j in range(n):
            for c in range(5):
                for x in range(x0, x1):
                    acc[np.uint64(c * width + x)] = _ZERO
            for k in range(2 * r + 1):
                wk = taps[k]
                for c in range(5):
                    ob = np.uint64((j + k) * plane + c * width)
                    oa = np.uint64(c * width)
                    for x in range(x0, x1):
                        ux = np.uint64(x)
                        acc[oa + ux] += wk * buf[ob + ux]
            y = y0 + j
            for x in range(x0, x1):
                live = near[y, x] <= far[y, x]
                inv = _ONE / acc[np.uint64(4 * width + x)] if live else _ZERO  # own tap > 0
                p = np.uint64((y * width + x) * 4)
                for c in range(4):
                    out[p + np.uint64(c)] = acc[np.uint64(c * width + x)] * inv
