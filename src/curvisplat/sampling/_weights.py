"""Numba kernels of the per-point kernel weights: each point's Shepard share of the
volume its extent covers, and the part of its kernel inside the grid (see :mod:`.weights`)."""

from __future__ import annotations

import numpy as np
from numba import prange

from .._bits import lowest_bit
from .._jit import inline, parallel_kernel
from ..geometry._blocks import locate_elsewhere_in, walk_nodes
from ..geometry._bvh import STACK
from ..geometry._trilinear import det3, map_frame, node_base
from ._lists import BALL, CHUNK, EMPTY, box_hits, sphere_map

#: a pattern point's cell is all the weights need of its location: its Newton solve
#: stops once settled this far inside the cell (:func:`..geometry._trilinear.invert`)
LOCATE_MARGIN = 1e-3
#: points per chunk of :func:`point_weights`'s parallel loop (scratch made once a chunk)
POINT_CHUNK = 256
#: the cells whose lists :func:`point_weights` keeps gathered (2^CACHED_BITS, found by
#: a multiplicative hash of the cell's id: its low bits put a cell's neighbours across j
#: and k in the slots of those across i, 39 % of the pattern points gathered a list
#: again), the chunks they are kept in (a ring) and the most chunks a kept list may have
CACHED_BITS, KEPT_CHUNKS, LONGEST = 8, 1024, 64
CACHED_CELLS = 1 << CACHED_BITS
#: Fibonacci hashing's multiplier (2^64 over the golden ratio)
FIBONACCI = np.uint64(0x9E3779B97F4A7C15)


@inline
def _kept_hits(balls, f, x, y, z) -> int:
    """:func:`._lists.box_hits` of a chunk's balls kept gathered, ``balls`` (BALL,
    CHUNK) float32 one row per coordinate (contiguous loads, no gathers), ``f`` of them
    in use."""
    hits = 0
    for e in range(CHUNK):
        dx = x - np.float64(balls[0, e])
        dy = y - np.float64(balls[1, e])
        dz = z - np.float64(balls[2, e])
        r = np.float64(balls[3, e])
        inside = dx * dx + dy * dy + dz * dz < r * r
        hits |= np.int64(inside) << e
    return hits & ((np.int64(1) << f) - 1)


@inline
def _keep_list(g, slot, lists, kept, ring, kept_ids, kept_balls, kept_fill, owner) -> None:
    """Gather cell ``g``'s list into the next chunks of the ring ``kept_*`` (balls in
    rows per coordinate), each marked with ``g`` in ``owner``, and point cache ``slot``
    of ``kept`` (CACHED_CELLS, 3) [cell, first chunk, chunks] at them (``ring`` (1,)
    the ring's next chunk); first chunk -1
    for an empty list or one of more than LONGEST chunks (walked where it lies). The
    ring is written in order, so a kept list's first chunk is the first of its chunks
    written over: the list is still kept while that chunk's owner is ``g``."""
    heads, ids, balls, fill, nxt = lists.heads, lists.ids, lists.balls, lists.fill, lists.nxt
    kept[slot, 0] = g
    kept[slot, 1] = -1
    m = 0
    c = heads[g]
    while c != EMPTY and m <= LONGEST:
        m += 1
        c = nxt[c]
    if m == 0 or m > LONGEST:
        return
    first = ring[0]
    if first + m > KEPT_CHUNKS:
        first = 0
    ring[0] = first + m
    c = heads[g]
    for j in range(first, first + m):
        for e in range(CHUNK):
            k = ids[c, e]
            kept_ids[j, e] = k
            for a in range(BALL):
                kept_balls[j, a, e] = balls[k, a]
        kept_fill[j] = fill[c]
        owner[j] = g
        c = nxt[c]
    kept[slot, 1] = first
    kept[slot, 2] = m


@inline
def _share(x, y, z, k, centers, minv, radius, sphere, gaussian, sigma) -> float:
    """Extent ``k``'s kernel at (x, y, z), 0 outside the extent; a sphere's unit-ball
    map r / r^2 on the diagonal (:func:`._lists.sphere_map`), bit for bit the map's."""
    dx = x - np.float64(centers[k, 0])
    dy = y - np.float64(centers[k, 1])
    dz = z - np.float64(centers[k, 2])
    r2 = 0.0
    if sphere[k]:
        m = sphere_map(k, radius)
        r2 = (m * dx) * (m * dx) + (m * dy) * (m * dy) + (m * dz) * (m * dz)
    else:
        for a in range(3):
            u = minv[k, a, 0] * dx + minv[k, a, 1] * dy + minv[k, a, 2] * dz
            r2 += u * u
    return kernel_profile(r2, gaussian, sigma) if r2 < 1.0 else 0.0


@inline
def kernel_profile(r2, gaussian, sigma):
    """The reconstruction kernel at squared unit-ball radius ``r2`` < 1 (its value at the
    centre 1): the Gaussian of ``sigma`` (unit-ball radii) or the tent 1 - r."""
    return np.exp(-r2 / (2.0 * sigma * sigma)) if gaussian else 1.0 - np.sqrt(r2)


@parallel_kernel
def point_weights(blocks, centers, axes, minv, radius, sphere, lists, pattern, h, hints, uvws,
                  rows, gaussian, sigma):  # fmt: skip
    """For each extent ``rows[i]``: the mean over its S pattern points of its Shepard share
    h_i / sum_j h_j (h the kernel of unit-ball radius), and the fraction of its kernel's
    mass inside the grid, the kernel's values ``h`` (S,) at the pattern points inside.

    A pattern point is ``centers[k] + pattern[s] @ axes[k]`` (``centers`` (N, 3) float32
    or float64, read as float64; ``pattern`` (S, 3) in the unit ball, ``axes`` (N, 3, 3) rows the semi-axes, ``minv`` (N, 3, 3) their unit-ball
    maps); a sphere (``sphere`` (N,) bool) has its radius in ``radius`` (N,) float64
    instead, its rows of ``axes`` and ``minv`` not read (they may be zeros that cost no
    memory), and gives bit for bit what they would give. It is located in the grid from
    the extent's own cell, ``hints`` (N, 4) int32 or int64 (block, i, j, k), and offsets in it,
    ``uvws`` (N, 3) float32 or float64: the walk starts in the cell, and the Newton solve at the offsets,
    that the trilinear map's Jacobian at the centre predicts; the extents holding
    it come from its cell's list (:class:`._lists.CellLists`), the lists of the last
    cells read kept gathered (neighbouring points read the same ones); a point outside
    the grid owns nothing. ``rows`` (n,) int32 or int64 are best in cell order, so that neighbouring rows
    read the same lists from cache.

    Returns
    -------
    frac, inside : (n,) float64
    """
    heads, ids, balls, fill, nxt = lists.heads, lists.ids, lists.balls, lists.fill, lists.nxt
    # the block set's arrays taken out once: each taken out in the loops below cost an
    # atomic reference count, which took a third of the time at 2 threads
    nodes, node_offset, dims, lattice = (
        blocks.nodes,
        blocks.node_offset,
        blocks.dims,
        blocks.lattice,
    )
    offset, blanked, overlap = blocks.offset, blocks.blanked, blocks.overlap
    n, ns = rows.shape[0], pattern.shape[0]
    frac = np.zeros(n)
    inside = np.zeros(n)
    h_total = 0.0
    for s in range(ns):
        h_total += h[s]
    chunks = (n + POINT_CHUNK - 1) // POINT_CHUNK
    for ch in prange(chunks):
        p = np.empty(3)
        where = np.empty(4, dtype=np.int64)
        cell = np.empty(3, dtype=np.int64)
        stack = np.empty((3, STACK), dtype=np.int64)  # (the tree walk's, off the grid)
        uvw = np.empty(3)
        q = np.empty(3)
        jac = np.empty((3, 3))
        scratch = np.empty(3)
        origin = np.empty(3)
        frame = np.empty((3, 3))  # d offset / d position at the centre
        kept = np.full((CACHED_CELLS, 3), -1, dtype=np.int64)  # the kept lists (_keep_list)
        ring = np.zeros(1, dtype=np.int64)
        kept_ids = np.empty((KEPT_CHUNKS, CHUNK), dtype=np.int32)
        kept_balls = np.empty((KEPT_CHUNKS, BALL, CHUNK), dtype=np.float32)
        kept_fill = np.empty(KEPT_CHUNKS, dtype=np.int64)
        owner = np.full(KEPT_CHUNKS, -1, dtype=np.int64)
        for i in range(ch * POINT_CHUNK, min(n, (ch + 1) * POINT_CHUNK)):
            me = np.int64(rows[i])
            b = np.int64(hints[me, 0])
            ci, cj, ck = np.int64(hints[me, 1]), np.int64(hints[me, 2]), np.int64(hints[me, 3])
            u0, u1, u2 = np.float64(uvws[me, 0]), np.float64(uvws[me, 1]), np.float64(uvws[me, 2])
            row, si, sj = node_base(node_offset, dims, b, ci, cj, ck)
            map_frame(nodes, row, si, sj, u0, u1, u2, origin, jac)
            det = det3(jac)
            if det != 0.0:
                for a in range(3):
                    a1, a2 = (a + 1) % 3, (a + 2) % 3
                    for c in range(3):
                        c1, c2 = (c + 1) % 3, (c + 2) % 3
                        frame[c, a] = (jac[a1, c1] * jac[a2, c2] - jac[a1, c2] * jac[a2, c1]) / det
            acc = 0.0
            mass = 0.0
            ball = sphere[me]
            for s in range(ns):
                for a in range(3):
                    if ball:  # (the map's other terms add exact zeros)
                        p[a] = np.float64(centers[me, a]) + pattern[s, a] * radius[me]
                    else:
                        p[a] = np.float64(centers[me, a]) + (
                            pattern[s, 0] * axes[me, 0, a]
                            + pattern[s, 1] * axes[me, 1, a]
                            + pattern[s, 2] * axes[me, 2, a]
                        )
                for a in range(3):  # where the centre's frame puts the point
                    x = np.float64(hints[me, 1 + a]) + np.float64(uvws[me, a])
                    if det != 0.0:
                        x += (
                            frame[a, 0] * (p[0] - origin[0])
                            + frame[a, 1] * (p[1] - origin[1])
                            + frame[a, 2] * (p[2] - origin[2])
                        )
                    x = min(max(x, 0.0), float(lattice[b, a]))
                    c = min(int(x), lattice[b, a] - 1)
                    cell[a] = c
                    uvw[a] = x - c
                # geometry._blocks.locate, the walk's common case here with the arrays
                # taken out above (and a cell of its own, not a view of ``where``: a view
                # made for each point cost a reference count)
                walked = walk_nodes(nodes, node_offset, dims, lattice, b, p, cell, uvw, 8, q,
                                    jac, LOCATE_MARGIN)  # fmt: skip
                g = -1
                if walked:
                    g = offset[b] + cell[0] + lattice[b, 0] * (cell[1] + lattice[b, 1] * cell[2])
                if g < 0 or blanked[g] or overlap[g]:
                    where[0], where[1], where[2], where[3] = b, cell[0], cell[1], cell[2]
                    g = locate_elsewhere_in(blocks, p, where, uvw, q, jac, scratch, walked,
                                            stack)  # fmt: skip
                if g < 0:
                    continue
                mass += h[s]
                x, y, z = p[0], p[1], p[2]
                total = 0.0
                own = 0.0
                slot = np.int64((np.uint64(g) * FIBONACCI) >> np.uint64(64 - CACHED_BITS))
                held = kept[slot, 1]
                if kept[slot, 0] != g or (held >= 0 and owner[held] != g):
                    _keep_list(g, slot, lists, kept, ring, kept_ids, kept_balls, kept_fill, owner)
                    held = kept[slot, 1]
                for m in range(held, held + kept[slot, 2] if held >= 0 else held):
                    # the list kept gathered: contiguous loads
                    hits = _kept_hits(kept_balls[m], kept_fill[m], x, y, z)
                    while hits:  # the hits in slot order (_bits)
                        k = kept_ids[m, lowest_bit(hits)]
                        hits &= hits - 1
                        v = _share(x, y, z, k, centers, minv, radius, sphere, gaussian, sigma)
                        total += v
                        if k == me and v > 0.0:
                            own = v
                c = heads[g] if held < 0 else EMPTY  # a list too long to keep (or empty)
                while c != EMPTY:
                    hits = box_hits(ids, balls, fill, c, x, y, z, 1.0)  # no gathers for misses
                    while hits:
                        k = ids[c, lowest_bit(hits)]
                        hits &= hits - 1
                        v = _share(x, y, z, k, centers, minv, radius, sphere, gaussian, sigma)
                        total += v
                        if k == me and v > 0.0:
                            own = v
                    c = nxt[c]
                if total > 0.0:
                    acc += own / total
            frac[i] = acc / ns
            inside[i] = mass / h_total
    return frac, inside
