"""Numba kernels of the per-point kernel weights: each point's Shepard share of the
volume its extent covers (see :mod:`.weights`)."""

from __future__ import annotations

import numpy as np
from numba import prange

from .._jit import inline, parallel_kernel
from ._lists import EMPTY


@inline
def kernel_profile(r2, gaussian, sigma):
    """The reconstruction kernel at squared unit-ball radius ``r2`` < 1 (its value at the
    centre 1): the Gaussian of ``sigma`` (unit-ball radii) or the tent 1 - r."""
    return np.exp(-r2 / (2.0 * sigma * sigma)) if gaussian else 1.0 - np.sqrt(r2)


@parallel_kernel
def owned_fractions(centers, minv, lists, pattern_lid, pattern_pts, gaussian, sigma, own_ids):
    """For each of n extents, the mean over its pattern points (n, S, 3) of its Shepard
    share h_i / sum_j h_j (h the kernel of unit-ball radius), the extents holding a
    point taken from its cell's list (:class:`._lists.CellLists`); points with
    ``pattern_lid`` -1 (outside) own nothing. ``own_ids`` (n,): each row's extent (an
    index into ``centers`` (N, 3) and ``minv`` (N, 3, 3)); rows are best in cell order,
    so that neighbouring rows read the same lists from cache.

    Returns
    -------
    (n,) float64
    """
    heads, ids, boxes, fill, nxt = lists.heads, lists.ids, lists.boxes, lists.fill, lists.nxt
    n, ns = pattern_lid.shape[0], pattern_lid.shape[1]
    out = np.zeros(n)
    for i in prange(n):
        me = own_ids[i]
        acc = 0.0
        for s in range(ns):
            lid = pattern_lid[i, s]
            if lid < 0:
                continue
            x, y, z = pattern_pts[i, s, 0], pattern_pts[i, s, 1], pattern_pts[i, s, 2]
            total = 0.0
            own = 0.0
            h = heads[lid]
            while h != EMPTY:
                for e in range(fill[h]):
                    if not (  # the list's own (padded) boxes first: no gathers for those
                        abs(x - boxes[h, e, 0]) < boxes[h, e, 3]
                        and abs(y - boxes[h, e, 1]) < boxes[h, e, 4]
                        and abs(z - boxes[h, e, 2]) < boxes[h, e, 5]
                    ):
                        continue
                    k = ids[h, e]
                    dx = x - centers[k, 0]
                    dy = y - centers[k, 1]
                    dz = z - centers[k, 2]
                    r2 = 0.0
                    for a in range(3):
                        u = minv[k, a, 0] * dx + minv[k, a, 1] * dy + minv[k, a, 2] * dz
                        r2 += u * u
                    if r2 < 1.0:
                        v = kernel_profile(r2, gaussian, sigma)
                        total += v
                        if k == me:
                            own = v
                h = nxt[h]
            if total > 0.0:
                acc += own / total
        out[i] = acc / ns
    return out
