"""The data layout the splatting kernels share: screen tiles, splat records, hull
depths.

A projected splat is one 64-byte record (one cache line; see :func:`records`): float32
centre x, y (pixels); conic qa, qb, qc (``q = qa dx^2 + 2 qb dx dy + qc dy^2``, inside
for q < 1); optical-depth amplitude; colour r, g, b; depth of the kernel's centre along
the ray through the centre, its change per pixel in x and y, and 1 / (sqrt(2) sigma_z)
for its spread along the ray (eye depth units); the geometric amplitude (the optical
one with unit extinction: what the kernel adds to its ray's kernel sum); and its bounding
box (inclusive pixels) as two int32 words, x0 | x1 << 16 and y0 | y1 << 16 (x0 > x1 when
the splat is not drawn; 16 bits suffice, as a camera has at most 32768 pixels a side).
"""

from __future__ import annotations

import numpy as np

from .._jit import inline

TILE_W = 64  #: tile width, pixels
TILE_H = 16  #: tile height, pixels

RECORD = 16
R_X, R_Y, R_QA, R_QB, R_QC, R_AMP, R_R, R_G, R_B, R_DEPTH, R_DGX, R_DGY, R_DSI = range(13)
R_GEO, R_BOX_X, R_BOX_Y = 13, 14, 15
NOT_DRAWN = 1  # the box word x0 = 1, x1 = 0

FAR = np.float32(1e30)  #: hull depth of a pixel whose ray misses the grid
# a kernel is cut at a hull depth only where that depth is within CUT_REACH / si (about
# 5 sigma) of its centre along the ray: beyond, erf is 1 - 7e-7, and the 4e-7 of the
# kernel past the depth that is kept is below float32 precision of the result
CUT_REACH = 3.5


def records(n: int) -> np.ndarray:
    """(n, RECORD) float32 work array for splat records, its rows on 64-byte (cache
    line) boundaries."""
    raw = np.empty(n * RECORD + 16, dtype=np.float32)
    skip = (-raw.ctypes.data % 64) // 4
    return raw[skip : skip + n * RECORD].reshape(n, RECORD)


@inline
def box(words, n):
    """Record ``n``'s box x0, x1, y0, y1 (``words`` its array viewed as int32)."""
    bx, by = words[n, R_BOX_X], words[n, R_BOX_Y]
    return bx & 0xFFFF, bx >> 16, by & 0xFFFF, by >> 16
