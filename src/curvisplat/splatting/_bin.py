"""Numba kernel of the binning stage: per screen tile, the splats touching it in drawing
order."""

from __future__ import annotations

import numpy as np
from numba import prange

from .._jit import inline, parallel_kernel
from ._layout import TILE_H, TILE_W, box
from ._simd import prefetch_row


@inline
def tile_range(words, n):
    """Tile columns and rows (inclusive) that splat record ``n`` touches (``words`` the
    records viewed as int32); tx0 > tx1 when it is not drawn."""
    x0, x1, y0, y1 = box(words, n)
    if x0 > x1:
        return 1, 0, 1, 0
    return x0 // TILE_W, x1 // TILE_W, y0 // TILE_H, y1 // TILE_H


PREFETCH = 32  # records ahead when binning reads their boxes in drawing order (a random
# read is ~100 ns, the rest of a record's binning a few)
RASTER_PREFETCH = 16  # splats ahead in a tile's list (its records lie far apart)


@parallel_kernel
def bin_tiles(order: np.ndarray, rec: np.ndarray, tiles_x: int, tiles_y: int,
              ranges: np.ndarray, room: np.ndarray):  # fmt: skip
    """List per screen tile the splat records touching it, in drawing order ``order``;
    ``ranges`` (at least N, 4) int16 (tile columns and rows: an image of at most
    32768 pixels has at most 2048) and ``room`` (any size) int32 are kept between
    frames (fresh arrays of tens of MB pay their page faults again every frame), the
    lists written into ``room`` when they fit.

    The order is cut into one chunk per thread; each chunk reads its records' boxes
    (through software prefetch: they lie far apart) and counts its tiles, a prefix sum
    over (tile, chunk) places every chunk's run, and the chunks fill in parallel, so
    each tile's list keeps the drawing order. (A tile's records lie far apart in any
    order of the array, so it is not gathered into drawing order.)

    Returns
    -------
    offsets : (tiles + 1,) int64
        Tile t's splats are ``items[offsets[t]:offsets[t + 1]]``.
    items : (pairs,) int32 rows of ``rec``: ``room[:pairs]``, or a new array when
        ``room`` is too small
    """
    ntiles = tiles_x * tiles_y
    nchunks = 8
    nsplats = order.size
    size = (nsplats + nchunks - 1) // nchunks
    count = np.zeros((nchunks, ntiles), dtype=np.int64)
    # (``ranges``: each splat's tiles, for the second pass)
    words = rec.view(np.int32)
    for c in prange(nchunks):
        end = min(nsplats, (c + 1) * size)
        for n in range(c * size, end):
            if n + PREFETCH < end:
                prefetch_row(rec, order[n + PREFETCH])
            tx0, tx1, ty0, ty1 = tile_range(words, order[n])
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
    items = room[:total] if total <= room.size else np.empty(total, dtype=np.int32)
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
