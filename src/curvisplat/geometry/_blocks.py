"""Numba kernels of point location in the union of a grid's blocks (:mod:`.blocks`).

Within a block, a point is tried first in a nearby cell and a walk from it: a failed
Newton inversion points, by its (u, v, w) outside [0, 1]^3, to the neighbour to try
next. Where that fails, or where the cell found may overlap another block's, the valid
cells listed in the point's bin (:class:`.locate.CellBins`, global ids) are tried, and
the finest holding the point wins (smallest volume; on a tie the lower block).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._jit import inline, kernel, parallel_kernel
from ._trilinear import invert, node_base

EPS = 1e-7  # (u, v, w) tolerance of "inside a cell"


@inline
def in_unit_cube(uvw) -> bool:
    """Is (u, v, w) in [0, 1]^3, within EPS?"""
    return (
        -EPS <= uvw[0] <= 1.0 + EPS and -EPS <= uvw[1] <= 1.0 + EPS and -EPS <= uvw[2] <= 1.0 + EPS
    )


@inline
def walk(blocks, b, p, cell, uvw, walk_steps, q, jac) -> bool:
    """Is world point ``p`` in cell ``cell`` (3,) int64 of block ``b``, or in one reached
    by a walk of at most ``walk_steps`` cells from it? ``cell`` and ``uvw`` (3,) receive
    the cell and the offsets; ``q`` (3,) and ``jac`` (3, 3) are scratch."""
    ni, nj, nk = blocks.lattice[b, 0], blocks.lattice[b, 1], blocks.lattice[b, 2]
    for _ in range(walk_steps):
        n, si, sj = node_base(blocks.node_offset, blocks.dims, b, cell[0], cell[1], cell[2])
        if invert(blocks.nodes, n, si, sj, p, uvw, q, jac) and in_unit_cube(uvw):
            return True
        moved = False
        for a, m in ((0, ni), (1, nj), (2, nk)):
            if uvw[a] < -EPS and cell[a] > 0:
                cell[a] -= 1
                uvw[a] += 1.0
                moved = True
            elif uvw[a] > 1.0 + EPS and cell[a] < m - 1:
                cell[a] += 1
                uvw[a] -= 1.0
                moved = True
        if not moved:
            break
        for a in range(3):
            uvw[a] = min(max(uvw[a], 0.0), 1.0)
    return False


@inline
def global_id(blocks, b, i, j, k) -> int:
    """The global id of cell (i, j, k) of block ``b``."""
    return blocks.offset[b] + i + blocks.lattice[b, 0] * (j + blocks.lattice[b, 1] * k)


@inline
def bin_of(blocks, p) -> int:
    """The bin of the blocks' bin grid holding ``p``, or -1 outside it."""
    b = 0
    for a in range(3):
        ia = math.floor((p[a] - blocks.bin_lo[a]) * blocks.bin_inv[a])
        if ia < 0 or ia >= blocks.bin_dims[a]:
            return -1
        b = b * blocks.bin_dims[a] + ia
    return b


@inline
def cell_of(blocks, g):
    """Block, i, j, k of global cell ``g``."""
    b = blocks.cell_block[g]
    lid = g - blocks.offset[b]
    ni, nj = blocks.lattice[b, 0], blocks.lattice[b, 1]
    return b, lid % ni, (lid // ni) % nj, lid // (ni * nj)


@kernel
def finest(blocks, p, below_volume, below_block, skip_block, uvw, q, jac) -> int:
    """The global id of the finest valid cell holding ``p`` among those finer than
    (``below_volume``, ``below_block``) (smaller volume, or equal volume and a lower
    block), in blocks other than ``skip_block``; -1 if none. ``uvw`` receives the
    offsets in it."""
    bn = bin_of(blocks, p)
    if bn < 0:
        return -1
    best = -1
    best_volume, best_block = below_volume, below_block
    u0, u1, u2 = 0.0, 0.0, 0.0
    for e in range(blocks.bin_start[bn], blocks.bin_start[bn + 1]):
        box = blocks.bin_boxes[e]
        if not (box[0] <= p[0] <= box[3] and box[1] <= p[1] <= box[4] and box[2] <= p[2] <= box[5]):
            continue  # a cell lies in its nodes' box: no Newton solve needed to rule it out
        g = blocks.bin_cells[e]
        vol = blocks.volume[g]
        b, ci, cj, ck = cell_of(blocks, g)
        if b == skip_block or vol > best_volume or (vol == best_volume and b >= best_block):
            continue
        uvw[0] = uvw[1] = uvw[2] = 0.5
        n, si, sj = node_base(blocks.node_offset, blocks.dims, b, ci, cj, ck)
        if invert(blocks.nodes, n, si, sj, p, uvw, q, jac) and in_unit_cube(uvw):
            best, best_volume, best_block = g, vol, b
            u0, u1, u2 = uvw[0], uvw[1], uvw[2]
    uvw[0], uvw[1], uvw[2] = u0, u1, u2
    return best


@inline
def locate(blocks, p, where, uvw, walk_steps, q, jac, scratch_uvw) -> int:
    """Where world point ``p`` lies in the union: ``where`` (4,) int64 holds a nearby
    (block, i, j, k) (block -1: none) and receives the owner's; ``uvw`` (3,) the offsets.
    Returns the global cell id, -1 outside the union (then ``where[0]`` is -1).

    Inlined: the common case (found by the walk in a cell no other block can overlap)
    costs no call; the rest is :func:`locate_elsewhere`'s."""
    b = where[0]
    found = False
    if b >= 0:
        cell = where[1:4]
        found = walk(blocks, b, p, cell, uvw, walk_steps, q, jac)
        if found:
            g = global_id(blocks, b, cell[0], cell[1], cell[2])
            if not blocks.blanked[g] and not blocks.overlap[g]:
                return g
    return locate_elsewhere(blocks, p, where, uvw, q, jac, scratch_uvw, found)


@kernel
def locate_elsewhere(blocks, p, where, uvw, q, jac, scratch_uvw, walked) -> int:
    """:func:`locate` after the walk: the cell ``where`` holds if the walk found it
    (``walked``), it is valid and no finer cell of another block outdoes it; else the
    finest valid cell of any block holding ``p``."""
    b = where[0]
    if walked:
        g = global_id(blocks, b, where[1], where[2], where[3])
        if (
            not blocks.blanked[g]
            and finest(blocks, p, blocks.volume[g], b, b, scratch_uvw, q, jac) < 0
        ):
            return g
    g = finest(blocks, p, np.inf, np.iinfo(np.int64).max, -1, uvw, q, jac)
    if g < 0:
        where[0] = -1
        return -1
    b, ci, cj, ck = cell_of(blocks, g)
    where[0], where[1], where[2], where[3] = b, ci, cj, ck
    return g


@parallel_kernel
def locate_all(blocks, queries, where, uvws, lids) -> None:
    """:func:`locate` for every query point (Q, 3): ``where`` (Q, 4) hints in, owners out;
    ``uvws`` (Q, 3) and ``lids`` (Q,) lattice ids out."""
    nq = queries.shape[0]
    chunks = 64  # the scratch arrays are made once per chunk, not per point
    size = (nq + chunks - 1) // chunks
    for c in prange(chunks):
        q = np.empty(3)
        jac = np.empty((3, 3))
        scratch = np.empty(3)
        for n in range(c * size, min(nq, (c + 1) * size)):
            g = locate(blocks, queries[n], where[n], uvws[n], 8, q, jac, scratch)
            lids[n] = -1 if g < 0 else g - blocks.offset[where[n, 0]]


@parallel_kernel
def mark_overlaps(boxes, cell_block, valid, bins, overlap) -> None:
    """``overlap[g]`` = valid cell ``g``'s box (``boxes`` (N, 6)) meets the box of a
    valid cell of another block (``bins`` lists the valid cells)."""
    n = boxes.shape[0]
    for g in prange(n):
        if not valid[g]:
            continue
        lo = np.empty(3, dtype=np.int64)
        hi = np.empty(3, dtype=np.int64)
        for a in range(3):
            lo[a] = min(max(math.floor((boxes[g, a] - bins.lo[a]) * bins.inv[a]), 0), bins.dims[a] - 1)
            hi[a] = min(
                max(math.floor((boxes[g, 3 + a] - bins.lo[a]) * bins.inv[a]), 0), bins.dims[a] - 1
            )
        found = False
        for bx in range(lo[0], hi[0] + 1):
            for by in range(lo[1], hi[1] + 1):
                for bz in range(lo[2], hi[2] + 1):
                    bn = (bx * bins.dims[1] + by) * bins.dims[2] + bz
                    for e in range(bins.start[bn], bins.start[bn + 1]):
                        other = bins.cells[e]
                        if cell_block[other] == cell_block[g]:
                            continue
                        box = bins.boxes[e]
                        if (
                            box[0] <= boxes[g, 3] and boxes[g, 0] <= box[3]
                            and box[1] <= boxes[g, 4] and boxes[g, 1] <= box[4]
                            and box[2] <= boxes[g, 5] and boxes[g, 2] <= box[5]
                        ):  # fmt: skip
                            found = True
                            break
                    if found:
                        break
                if found:
                    break
            if found:
                break
        overlap[g] = found
