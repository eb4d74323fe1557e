"""Numba kernels of the image filter: a Gaussian over the pixels whose ray meets the
grid, normalised there (see :func:`post_filter`)."""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._jit import fast_kernel, fast_parallel_kernel, parallel_kernel
from ._simd import ONE32, ZERO32


def filter_weights(sigma: float) -> np.ndarray:
    """(2 R + 1,) float32 taps of a Gaussian of ``sigma`` pixels, R = ceil(3 sigma)."""
    radius = max(1, math.ceil(3.0 * sigma))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    return np.exp(-0.5 * (x / sigma) ** 2).astype(np.float32)


@parallel_kernel
def live_pixels(near, far) -> int:
    """How many pixels' rays meet the grid (``near <= far``)."""
    count = 0
    for y in prange(near.shape[0]):
        for x in range(near.shape[1]):
            count += near[y, x] <= far[y, x]
    return count


@fast_kernel  # called, not inlined: compiles once
def _filter_row(image, near, far, y, taps, x0, x1, line, dst, o):
    """The horizontal pass of :func:`post_filter` on image row ``y``, columns x0 .. x1 - 1
    (those outside are empty and stay zero in ``line``): planes R, G, B, A of the masked
    row and the mask itself, written to ``dst[o:o + 5 W]``; ``line`` (5 (W + 2 r),) is
    scratch. Flat arrays, unsigned offsets: the loops vectorise."""
    width = near.shape[1]
    r = (taps.size - 1) // 2
    lw = width + 2 * r
    for x in range(x0, x1):
        m = ONE32 if near[y, x] <= far[y, x] else ZERO32
        p = np.uint64((y * width + x) * 4)
        for c in range(4):
            line[np.uint64(c * lw + r + x)] = m * image[p + np.uint64(c)]
        line[np.uint64(4 * lw + r + x)] = m
    for c in range(5):
        od = np.uint64(o + c * width)
        for x in range(x0, x1):
            dst[od + np.uint64(x)] = ZERO32
        for k in range(2 * r + 1):
            wk = taps[k]
            ol = np.uint64(c * lw + k)
            for x in range(x0, x1):
                ux = np.uint64(x)
                dst[od + ux] += wk * line[ol + ux]


@fast_parallel_kernel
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
            out[np.uint64(i)] = ZERO32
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
                    acc[np.uint64(c * width + x)] = ZERO32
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
                inv = ONE32 / acc[np.uint64(4 * width + x)] if live else ZERO32  # own tap > 0
                p = np.uint64((y * width + x) * 4)
                for c in range(4):
                    out[p + np.uint64(c)] = acc[np.uint64(c * width + x)] * inv


@fast_parallel_kernel
def upsample(src: np.ndarray, dst: np.ndarray) -> None:
    """``src`` (h, w, C) float32 scaled to ``dst`` (H, W, C) float32, bilinear between
    pixel centres (clamped at the borders)."""
    h, w, nc = src.shape
    big_h, big_w = dst.shape[0], dst.shape[1]
    # each column's two source columns and weight, once
    x0s = np.empty(big_w, dtype=np.int64)
    x1s = np.empty(big_w, dtype=np.int64)
    txs = np.empty(big_w, dtype=np.float32)
    for x in range(big_w):
        sx = min(max((x + 0.5) * (w / big_w) - 0.5, 0.0), w - 1.0)
        x0 = min(int(sx), w - 1)
        x0s[x], x1s[x], txs[x] = x0, min(x0 + 1, w - 1), sx - x0
    for y in prange(big_h):
        sy = min(max((y + 0.5) * (h / big_h) - 0.5, 0.0), h - 1.0)
        y0 = min(int(sy), h - 1)
        y1 = min(y0 + 1, h - 1)
        ty = np.float32(sy - y0)
        for x in range(big_w):
            x0, x1, tx = x0s[x], x1s[x], txs[x]
            for c in range(nc):
                top = src[y0, x0, c] + tx * (src[y0, x1, c] - src[y0, x0, c])
                bottom = src[y1, x0, c] + tx * (src[y1, x1, c] - src[y1, x0, c])
                dst[y, x, c] = top + ty * (bottom - top)
