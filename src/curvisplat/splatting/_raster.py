"""Numba kernels of the rasterising stage: every screen tile's splats composited front
to back.

Each TILE_W x TILE_H tile is composited in a flat buffer of planes (transmittance T, R,
G, B, the hull's near and far depth, and the kernel sum D: the optical depth the kernels
would give the ray at unit extinction) with every pixel stopped once its transmittance
drops below ``t_min``. With ray normalisation, each pixel's optical depths are then scaled
by s = L / D, L the length of its ray inside the grid, so that the kernels sum to one
along every ray: exactly (T becomes T^s) for the transmittance, and for the colour as if
it were one colour along the ray (premultiplied colour times (1 - T^s) / (1 - T)). A splat's row inside its ellipse is covered by
blocks of LANES pixels, each one fixed-length, branch-free loop (masks, polynomial exp
and alpha, :mod:`._simd`), so that each block is a handful of 8-lane vector
instructions; lanes past the ellipse's span add exactly nothing.

The block is specialised per footprint kernel, per cut at the grid's hull (none, near,
far, both: where a kernel's Gaussian along the ray reaches past the depths where the
ray enters or leaves the grid, keep only the part between them, ``0.5 (erf(b) -
erf(a))``) and per alpha series (short for small optical depths). The variant is chosen
by the functions passed to the inlined block, so each call site compiles only its own
helpers (compile time) and no lane computes a branch it does not take (frame time).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import prange

from .._jit import fast_inline, fast_parallel_kernel, inline
from ..kernels import KERNEL_CODES
from ._layout import (
    CUT_REACH,
    FAR,
    R_AMP,
    R_B,
    R_DEPTH,
    R_DGX,
    R_DGY,
    R_DSI,
    R_G,
    R_GEO,
    R_QA,
    R_QB,
    R_QC,
    R_R,
    R_X,
    R_Y,
    TILE_H,
    TILE_W,
    box,
)
from ._simd import (
    F32,
    GP32,
    ONE32,
    SMALL_OD,
    ZERO32,
    alpha_of,
    alpha_small,
    erf32,
    fp_gauss,
    fp_table,
    fp_tent,
    prefetch_row,
)

LANES = 8  # pixels per block: one AVX2 float32 vector
ROW = TILE_W + LANES  # a tile buffer row, padded so a block may run past the tile
PLANE = TILE_H * ROW  # the buffer holds planes T, R, G, B, the hull's near, far depth, D
PLANES = 7
#: the range of a pixel's ray-normalisation factor L / D (beyond it the kernels are too
#: few along the ray to say what they should sum to)
SCALE_MIN, SCALE_MAX = 0.25, 4.0
RASTER_PREFETCH = 16  # splats ahead in a tile's list (its records lie far apart)

TENT, TABLE, GAUSS = KERNEL_CODES["tent"], KERNEL_CODES["tent-table"], KERNEL_CODES["gaussian"]


class Hull(NamedTuple):
    """Per pixel, the eye depths where its ray first enters and last leaves the grid,
    and the eye depth it spends inside."""

    near: np.ndarray  #: (H, W) float32
    far: np.ndarray  #: (H, W) float32, below ``near`` where the ray misses the grid
    length: np.ndarray  #: (H, W) float32, ``far - near`` less the gaps between


class RayScale(NamedTuple):
    """How the pixels' rays are normalised: ``on``; under perspective, the projection's
    ``p00, p02, p11, p12`` (a pixel's ray then runs ``sqrt(1 + tx^2 + ty^2)`` world
    units per unit of eye depth, ``tx = (ndc_x + p02) / p00``, likewise y); the image
    size, pixels."""

    on: bool
    perspective: bool
    p00: float
    p02: float
    p11: float
    p12: float
    width: int
    height: int


@inline
def _ray_scale(ray: RayScale, px, py, depth_span, kernels) -> float:
    """Pixel (px, py)'s normalisation factor L / D in [SCALE_MIN, SCALE_MAX]: L the
    world length of its ray between the hull's near and far depth (``depth_span`` eye
    depth units), D its kernel sum."""
    length = float(depth_span)
    if ray.perspective:
        tx = ((2.0 * (px + 0.5) / ray.width - 1.0) + ray.p02) / ray.p00
        ty = ((1.0 - 2.0 * (py + 0.5) / ray.height) + ray.p12) / ray.p11
        length *= math.sqrt(1.0 + tx * tx + ty * ty)
    return min(max(length / kernels, SCALE_MIN), SCALE_MAX)


class Row(NamedTuple):
    """A splat's conic on one tile row: ``q = qa dx^2 + b dx + c`` at x offset ``dx``
    from its centre, and the kernel's peak depth at dx = 0."""

    b: np.float32
    c: np.float32
    z0: np.float32


class Splat(NamedTuple):
    """What a block needs of a splat: the conic's ``qa``, the geometric amplitude and
    the extinction (optical over geometric amplitude), the colour, the stopping
    transmittance, the peak depth's change per pixel in x, and ``si = 1 / (sqrt(2)
    sigma)`` of its spread along the ray."""

    qa: np.float32
    geo: np.float32
    ext: np.float32
    r: np.float32
    g: np.float32
    b: np.float32
    t_min: np.float32
    gx: np.float32
    si: np.float32


# The footprints of the unit ball at q = b^2 in [0, 1], all with one signature


@fast_inline
def _fp_gauss(q, table):
    return fp_gauss(q)


@fast_inline
def _fp_tent(q, table):
    return fp_tent(q)


# A kernel keeps the share of its Gaussian along the ray (eye depth ``zc`` of its peak on
# pixel ``x``'s ray, ``si`` = 1 / (sqrt(2) sigma)) between the hull's near and far depth
# (planes 4 and 5 of the tile buffer), or only beyond the near one or before the far one
# where the other is further than CUT_REACH / si (its erf taken as 1).


@fast_inline
def _cut_none(od, buf, x, zc, si):
    return od


@fast_inline
def _cut_near(od, buf, x, zc, si):
    lo = (buf[x + np.uint64(4 * PLANE)] - zc) * si
    return od * (F32(0.5) - F32(0.5) * erf32(lo))


@fast_inline
def _cut_far(od, buf, x, zc, si):
    hi = (buf[x + np.uint64(5 * PLANE)] - zc) * si
    return od * (F32(0.5) + F32(0.5) * erf32(hi))


@fast_inline
def _cut_both(od, buf, x, zc, si):
    lo = (buf[x + np.uint64(4 * PLANE)] - zc) * si
    hi = (buf[x + np.uint64(5 * PLANE)] - zc) * si
    return od * max(F32(0.5) * (erf32(hi) - erf32(lo)), ZERO32)


@fast_inline
def _block(footprint, cut, alpha, buf, o, dx0, row: Row, splat: Splat, table) -> None:
    """Composite one splat over the LANES pixels of a tile row starting at buffer
    offset ``o`` (``dx0`` the first one's x offset from the centre), with the functions
    ``footprint`` (a ``_fp_*``), ``cut`` (a ``_cut_*``) and ``alpha`` (``alpha_small``
    when every optical depth of the splat is below SMALL_OD, else ``alpha_of``). Masked
    lanes (outside the ellipse, or stopped) add exactly zero, so a block may overhang
    the span."""
    dx = dx0
    for i in range(LANES):
        x = np.uint64(o) + np.uint64(i)  # unsigned: no wraparound test, it vectorises
        q = splat.qa * dx * dx + row.b * dx + row.c
        t = buf[x]
        geo = cut(
            splat.geo * footprint(min(max(q, ZERO32), ONE32), table),
            buf, x, row.z0 + splat.gx * dx, splat.si,
        )  # fmt: skip
        geo = geo * F32((q < ONE32) * (t > splat.t_min))  # branch-free mask
        d = t * alpha(geo * splat.ext)
        buf[x] = t - d
        buf[x + np.uint64(6 * PLANE)] += geo
        buf[x + np.uint64(PLANE)] += d * splat.r
        buf[x + np.uint64(2 * PLANE)] += d * splat.g
        buf[x + np.uint64(3 * PLANE)] += d * splat.b
        dx += ONE32  # a float induction: no int-to-float conversion per lane


@fast_inline
def _clear(block_near, block_far, y0, y1, x0, cx, cy, zc, gx, gy, step, spread) -> bool:
    """Whether no row ``y0..y1`` of a splat at most one block wide (the block from
    column ``x0`` on every row) reaches past the hull's near or far depth: the test of
    the general loop in :func:`_tile`, made for all the rows before drawing any."""
    b = x0 // LANES
    dx0 = F32(x0 - cx)
    lo = gx * dx0 + min(step, ZERO32) - spread
    hi = gx * dx0 + max(step, ZERO32) + spread
    for y in range(y0, y1 + 1):
        z0 = zc + gy * F32(y - cy)
        if z0 + lo < max(block_near[y, b], block_near[y, b + 1]):
            return False
        if z0 + hi > min(block_far[y, b], block_far[y, b + 1]):
            return False
    return True


@fast_inline
def _rows(footprint, cut, alpha, buf, y0, y1, x0, cx, cy, qb, qc, zc, gy, splat: Splat,
          table) -> None:  # fmt: skip
    """Rows ``y0..y1`` of a splat at most one block wide, the block from its box's left
    column ``x0`` on every row (tile coordinates; ``cx``, ``cy`` its centre; ``qb``,
    ``qc`` its conic's terms, ``zc`` and ``gy`` its peak depth and that depth's change
    per row), all with one variant of :func:`_block`: the per-row work of the general
    loop in :func:`_tile`, with nothing to decide per row."""
    dx0 = F32(x0 - cx)
    for y in range(y0, y1 + 1):
        dy = y - cy
        row = Row(F32(2.0 * qb * dy), F32(qc * dy * dy), zc + gy * F32(dy))
        _block(footprint, cut, alpha, buf, y * ROW + x0, dx0, row, splat, table)


@inline
def _fold(buf, acc, tw, th, t_min) -> None:
    """Composite the region just drawn in ``buf`` (its planes T, R, G, B, D) behind the
    regions before it in ``acc`` (the same planes): colour += T_acc * colour, T_acc *=
    T, D_acc += D. A pixel whose ``T_acc`` was at most ``t_min`` before the region is
    hidden: it keeps its ``acc`` as it was (it drew nothing), as
    :func:`._composite.composite` skips it."""
    for y in range(th):
        for x in range(tw):
            o = y * ROW + x
            t_acc = acc[o]
            if t_acc > t_min:
                for c in range(1, 4):
                    acc[o + c * PLANE] += t_acc * buf[o + c * PLANE]
                acc[o] = t_acc * buf[o]
                acc[o + 6 * PLANE] += buf[o + 6 * PLANE]


@inline
def _fold_restart(buf, acc, tw, th, t_min) -> bool:
    """:func:`_fold`, then start ``buf`` afresh for the next region (T one where the ray
    meets the grid and the regions before have not made the pixel opaque, which then
    starts stopped). Returns whether any pixel is still open."""
    _fold(buf, acc, tw, th, t_min)
    open_ = False
    for y in range(th):
        for x in range(tw):
            o = y * ROW + x
            for c in range(1, 4):
                buf[o + c * PLANE] = ZERO32
            buf[o + 6 * PLANE] = ZERO32
            live = buf[o + 4 * PLANE] <= buf[o + 5 * PLANE] and acc[o] > t_min
            buf[o] = ONE32 if live else ZERO32
            open_ = open_ or live
    return open_


@inline
def _opaque(buf, tw, th, t_min) -> bool:
    """Whether every pixel of the tile has stopped (returns at the first one that has
    not, so that a mostly transparent tile costs almost nothing to check)."""
    for y in range(th):
        for x in range(tw):
            if buf[y * ROW + x] > t_min:
                return False
    return True


class Pass(NamedTuple):
    """Which part of a frame a rasterising pass draws. A frame composited in regions
    (:mod:`.regions`) is drawn one region a pass, front to back; each pass composites
    its region's splats from full transmittance and stopping by its own, then behind
    the regions before it, which the passes keep in a state image (H, W, 4: colour R,
    G, B and transmittance T) and a kernel sum image (H, W: D), as the raw frame's
    planes. The state image may be the frame's image itself: the final pass reads each
    tile's state before it writes the tile. A pixel the regions before have made opaque
    (T at most ``t_min``) is left out, and a tile all of whose pixels are is skipped. That is exactly what compositing the regions' raw
    images front to back (:func:`._composite.composite`) gives.

    ``fresh``: the frame's first pass (no state to read); ``final``: its last, which
    writes the image (else the state); ``raw``: the image is the state's planes
    unnormalised, for compositing elsewhere; ``skip_clear``: a tile whose list holds
    only transparent kernels draws nothing (right only when one pass draws the whole
    frame: with ray normalisation, transparent kernels are drawn for their share of
    the kernel sum, which other passes may need)."""

    fresh: bool
    final: bool
    raw: bool
    skip_clear: bool


@fast_inline
def _tile(footprint, t, offsets, items, rec, layer, hull: Hull, width, height, tiles_x, t_min,
          image, state, kernel_sum, peak, table, ray: RayScale, mode: Pass) -> None:  # fmt: skip
    """Rasterise tile ``t`` with the function ``footprint`` (``peak`` its value at the
    centre) into ``image`` or ``state`` and ``kernel_sum`` (see :class:`Pass`);
    ``rec`` holds the splat
    records (the tile's list in ``items`` is in drawing order); ``ray`` says whether and
    how to normalise each pixel's ray.

    A pass of several regions has ``layer`` (N,) int32 each record's rank among them
    (empty for one region), the tile lists region-major: each region's run is
    composited alone and folded behind the runs before it, as the passes are."""
    near, far = hull.near, hull.far
    words = rec.view(np.int32)
    px0 = (t % tiles_x) * TILE_W
    py0 = (t // tiles_x) * TILE_H
    tw = min(TILE_W, width - px0)
    th = min(TILE_H, height - py0)
    last = offsets[t + 1]
    first = offsets[t]
    buf = np.zeros(PLANES * PLANE, dtype=np.float32)  # planes T, R, G, B, near, far, D
    # per row and aligned 8-pixel block: the deepest entry and the shallowest exit of
    # the pixels whose ray meets the grid (a kernel between them needs no cutting)
    nblocks = ROW // LANES
    block_near = np.full((TILE_H, nblocks), -FAR, dtype=np.float32)
    block_far = np.full((TILE_H, nblocks), FAR, dtype=np.float32)
    tile_near, tile_far = -FAR, FAR  # the same over the whole tile
    tmin = F32(t_min)
    layered = layer.size > 0
    layer2 = layer.reshape((layer.size, 1))
    folds = layered or not mode.fresh
    # the regions composited so far (planes T, R, G, B, -, -, D), where a region is
    # composited behind others (fresh: nothing yet, T one where the ray meets the grid)
    acc = np.zeros(PLANES * PLANE if folds else 0, dtype=np.float32)
    any_live = False
    for y in range(th):
        for x in range(tw):
            o = y * ROW + x
            zn, zf = near[py0 + y, px0 + x], far[py0 + y, px0 + x]
            live = zn <= zf  # a pixel whose ray misses the grid starts (and stays) stopped
            if not mode.fresh:
                for c in range(3):
                    acc[o + (c + 1) * PLANE] = state[py0 + y, px0 + x, c]
                acc[o] = state[py0 + y, px0 + x, 3]
                acc[o + 6 * PLANE] = kernel_sum[py0 + y, px0 + x]
                live = live and acc[o] > tmin  # else hidden by the regions before
            buf[o] = ONE32 if live else ZERO32
            if folds and mode.fresh:
                acc[o] = buf[o]
            buf[o + 4 * PLANE] = zn
            buf[o + 5 * PLANE] = zf
            if live:
                any_live = True
                b = x // LANES
                block_near[y, b] = max(block_near[y, b], zn)
                block_far[y, b] = min(block_far[y, b], zf)
                tile_near = max(tile_near, zn)
                tile_far = min(tile_far, zf)
    if not any_live:
        first = last  # a tile off the grid, or hidden, draws nothing
    if ray.on and mode.skip_clear:  # transparent kernels are drawn for their share of
        visible = False  # D, but a tile that holds nothing else stays empty
        for k in range(first, last):
            if rec[items[k], R_AMP] > ZERO32:
                visible = True
                break
        if not visible:
            first = last
    current = layer[items[first]] if layered and first < last else 0
    start = first  # where the current region's run began
    k = first
    while k < last:
        if k + RASTER_PREFETCH < last:  # a tile's splats lie far apart in ``rec``
            prefetch_row(rec, items[k + RASTER_PREFETCH])
            if layered:
                prefetch_row(layer2, items[k + RASTER_PREFETCH])
        n = items[k]
        if layered and layer[n] != current:
            current = layer[n]
            start = k
            if not _fold_restart(buf, acc, tw, th, tmin):
                break  # every pixel is hidden behind the regions before
        box_x0, box_x1, box_y0, box_y1 = box(words, n)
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
        spread = F32(CUT_REACH) / si  # see CUT_REACH
        g_n = rec[n, R_GEO]
        ext = a_n / g_n if g_n > ZERO32 else ZERO32
        step = F32(LANES - 1) * gx
        # most kernels lie between the hull's depths all over the tile: no block checks
        dx_far = max(abs(bx0 - cx), abs(bx1 + LANES - 1 - cx))  # the farthest lane
        dy_far = max(abs(y0 - cy), abs(y1 - cy))
        reach = abs(gx) * F32(dx_far) + abs(gy) * F32(dy_far) + spread
        inner = zc - reach >= tile_near and zc + reach <= tile_far
        qa32 = F32(qa)
        splat = Splat(qa32, g_n, ext, rec[n, R_R], rec[n, R_G], rec[n, R_B], tmin, gx, si)
        # a box at most one block wide: each row is one block from the box's left (the
        # mask leaves out what is outside the ellipse), no span to compute
        narrow = bx1 - bx0 < LANES
        if narrow and (inner or _clear(block_near, block_far, y0, y1, bx0, cx, cy, zc, gx, gy,
                                       step, spread)):  # fmt: skip
            # most splats: one block a row, one variant for them all
            if small:
                _rows(footprint, _cut_none, alpha_small, buf, y0, y1, bx0, cx, cy, qb, qc, zc,
                      gy, splat, table)  # fmt: skip
            else:
                _rows(footprint, _cut_none, alpha_of, buf, y0, y1, bx0, cx, cy, qb, qc, zc, gy,
                      splat, table)  # fmt: skip
            y1 = y0 - 1  # drawn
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
            row = Row(row_b, row_c, z0)
            for xs in range(x0, x1 + 1, LANES):
                dx0 = F32(xs - cx)
                # does the kernel reach past the hull's near or far depth in this block?
                b = xs // LANES
                z_lo = z0 + gx * dx0 + min(step, ZERO32) - spread
                z_hi = z0 + gx * dx0 + max(step, ZERO32) + spread
                near_cut = not inner and z_lo < max(block_near[y, b], block_near[y, b + 1])
                far_cut = not inner and z_hi > min(block_far[y, b], block_far[y, b + 1])
                o = y * ROW + xs
                # each call inlines its own variant of the block
                if small:
                    if near_cut and far_cut:
                        _block(footprint, _cut_both, alpha_small, buf, o, dx0, row, splat, table)
                    elif near_cut:
                        _block(footprint, _cut_near, alpha_small, buf, o, dx0, row, splat, table)
                    elif far_cut:
                        _block(footprint, _cut_far, alpha_small, buf, o, dx0, row, splat, table)
                    else:
                        _block(footprint, _cut_none, alpha_small, buf, o, dx0, row, splat, table)
                elif near_cut or far_cut:
                    # optical depths of SMALL_OD or more are rare but with very opaque
                    # transfer functions: cut at both depths wherever at one (one erf
                    # more than a one-sided cut, which takes the other erf as 1)
                    _block(footprint, _cut_both, alpha_of, buf, o, dx0, row, splat, table)
                else:
                    _block(footprint, _cut_none, alpha_of, buf, o, dx0, row, splat, table)
        k += 1
        if (k - 1 - start) % 32 == 31 and _opaque(buf, tw, th, tmin):
            if not layered:
                break  # every pixel of the tile is opaque
            while k < last and layer[items[k]] == current:
                k += 1  # every pixel is opaque in this region: on to the next one
    if folds:
        _fold(buf, acc, tw, th, tmin)
        buf = acc
    for y in range(th):
        for x in range(tw):
            o = y * ROW + x
            trans, colour = buf[o], ONE32
            kernels = buf[o + 6 * PLANE]
            if mode.raw:
                for c in range(3):
                    image[py0 + y, px0 + x, c] = buf[o + (c + 1) * PLANE]
                image[py0 + y, px0 + x, 3] = trans
                image[py0 + y, px0 + x, 4] = kernels
                continue
            if not mode.final:
                for c in range(3):
                    state[py0 + y, px0 + x, c] = buf[o + (c + 1) * PLANE]
                state[py0 + y, px0 + x, 3] = trans
                kernel_sum[py0 + y, px0 + x] = kernels
                continue
            live = near[py0 + y, px0 + x] <= far[py0 + y, px0 + x]
            if ray.on and live and kernels > ZERO32 and trans < ONE32:
                s = _ray_scale(ray, px0 + x, py0 + y, hull.length[py0 + y, px0 + x], kernels)
                scaled = math.exp(s * math.log(trans)) if trans > ZERO32 else 0.0
                colour = F32((1.0 - scaled) / (1.0 - trans))
                trans = F32(scaled)
            image[py0 + y, px0 + x, 0] = buf[o + PLANE] * colour
            image[py0 + y, px0 + x, 1] = buf[o + 2 * PLANE] * colour
            image[py0 + y, px0 + x, 2] = buf[o + 3 * PLANE] * colour
            image[py0 + y, px0 + x, 3] = (ONE32 - trans) if live else ZERO32


def tile_order(offsets: np.ndarray, mode: Pass, threads: int) -> np.ndarray:
    """(T,) int32 the tiles a pass draws (those with splats in its lists, every tile in
    a frame's first or last pass), in an order that shares their work among
    ``threads`` threads each taking an equal run of it: by descending list length,
    dealt round the runs. (A region covers part of the screen: in screen order one
    thread's run would hold most of its tiles.) The order of the tiles does not change
    the image."""
    counts = np.diff(offsets)
    tiles = np.arange(counts.size) if mode.fresh or mode.final else np.nonzero(counts)[0]
    tiles = tiles[np.argsort(-counts[tiles], kind="stable")]
    threads = max(1, min(threads, tiles.size))
    return np.concatenate([tiles[k::threads] for k in range(threads)]).astype(np.int32)


# One compiled rasteriser per kernel, each inlining the tile function with that kernel's
# constant, so that only the kernels a session uses are compiled.


@fast_parallel_kernel
def _rasterise_tent(offsets, items, rec, layer, hull, width, height, tiles_x, table, t_min, image,
                    state, kernel_sum, ray, mode, tiles):  # fmt: skip
    for i in prange(tiles.size):
        _tile(_fp_tent, tiles[i], offsets, items, rec, layer, hull, width, height, tiles_x, t_min,
              image, state, kernel_sum, ONE32, table, ray, mode)  # fmt: skip


@fast_parallel_kernel
def _rasterise_table(offsets, items, rec, layer, hull, width, height, tiles_x, table, t_min, image,
                     state, kernel_sum, ray, mode, tiles):  # fmt: skip
    for i in prange(tiles.size):
        _tile(fp_table, tiles[i], offsets, items, rec, layer, hull, width, height, tiles_x, t_min,
              image, state, kernel_sum, table[0], table, ray, mode)  # fmt: skip


@fast_parallel_kernel
def _rasterise_gauss(offsets, items, rec, layer, hull, width, height, tiles_x, table, t_min, image,
                     state, kernel_sum, ray, mode, tiles):  # fmt: skip
    for i in prange(tiles.size):
        _tile(_fp_gauss, tiles[i], offsets, items, rec, layer, hull, width, height, tiles_x, t_min,
              image, state, kernel_sum, GP32, table, ray, mode)  # fmt: skip


_RASTERISERS = {TENT: _rasterise_tent, TABLE: _rasterise_table, GAUSS: _rasterise_gauss}


def rasterise(
    offsets: np.ndarray,
    items: np.ndarray,
    rec: np.ndarray,
    hull: Hull,
    width: int,
    height: int,
    tiles_x: int,
    kernel: int,
    table: np.ndarray,
    t_min: float,
    image: np.ndarray,
    ray: RayScale | None = None,
    mode: Pass | None = None,
    state: np.ndarray | None = None,
    layer: np.ndarray | None = None,
    kernel_sum: np.ndarray | None = None,
) -> None:
    """Composite every tile's splats front to back into ``image`` (H, W, 4) premultiplied
    RGBA (or (H, W, 5) raw planes), in parallel over tiles: the whole frame, or one
    region's pass of it (``mode``).

    Parameters
    ----------
    offsets, items : the tile lists of :func:`._bin.bin_tiles`
    rec : (N, RECORD) float32 splat records (:mod:`._layout`)
    hull : Hull
        (H, W) float32 eye depths where each pixel's ray enters and leaves the grid
        (near > far where it misses it: left empty), see :func:`._hull.hull_depth`.
    width, height : image size, pixels
    tiles_x : tiles per image row
    kernel : int
        :data:`curvisplat.kernels.KERNEL_CODES` of the footprint.
    table : (K,) float32 footprint at evenly spaced impact parameters b in [0, 1]
    t_min : a pixel stops compositing once its transmittance is below this
    image : (H, W, 4) float32, or (H, W, 5) for a raw frame: written in place by the
        final pass
    ray : RayScale, optional
        Whether and how to normalise each pixel's ray (default: not).
    mode : Pass, optional
        Default: one pass draws the whole frame, in RGBA.
    state : (H, W, 4) float32, optional
        The regions composited so far (R, G, B, T), read by every pass but the first
        and written by every pass but the last (see :class:`Pass`); it may be
        ``image`` itself.
    kernel_sum : (H, W) float32, optional
        Their kernel sum D, with ``state``.
    layer : (N,) int32, optional
        Each record's region rank within a pass of several regions, the tile lists
        region-major (see :func:`_tile`); default: one region.
    """
    if ray is None:
        ray = RayScale(False, False, 1.0, 0.0, 1.0, 0.0, width, height)
    if mode is None:
        mode = Pass(True, True, False, True)
    if state is None:
        state = np.empty((1, 1, 4), dtype=np.float32)
    if kernel_sum is None:
        kernel_sum = np.empty((1, 1), dtype=np.float32)
    import numba

    tiles = tile_order(offsets, mode, numba.get_num_threads())
    if layer is None:
        layer = np.empty(0, dtype=np.int32)
    _RASTERISERS[kernel](
        offsets, items, rec, layer, hull, width, height, tiles_x, table, t_min, image, state, kernel_sum,
        ray, mode, tiles,
    )  # fmt: skip
