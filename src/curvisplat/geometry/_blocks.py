"""Numba kernels of point location in the union of a grid's blocks (:mod:`.blocks`).

Within a block, a point is tried first in a nearby cell and a walk from it: a failed
Newton inversion points, by its (u, v, w) outside [0, 1]^3, to the neighbour to try
next. Where that fails, or where a finer cell of another block may overlap the cell
found, the valid cells whose boxes hold the point (the bounding-volume hierarchy of
:mod:`._bvh`) are tried, and the finest holding it wins (smallest volume; on a tie the
lower block).
"""

from __future__ import annotations

import numpy as np
from numba import prange

from .._jit import inline, kernel, parallel_kernel
from ._bvh import LEAF, STACK, box_holds, boxes_meet
from ._lattice import float32_out
from ._trilinear import invert, invert_in, node_base

EPS = 1e-7  # (u, v, w) tolerance of "inside a cell"


@inline
def in_unit_cube(uvw) -> bool:
    """Is (u, v, w) in [0, 1]^3, within EPS?"""
    return (
        -EPS <= uvw[0] <= 1.0 + EPS and -EPS <= uvw[1] <= 1.0 + EPS and -EPS <= uvw[2] <= 1.0 + EPS
    )


@inline
def walk(blocks, b, p, cell, uvw, walk_steps, q, jac, margin) -> bool:
    """Is world point ``p`` in cell ``cell`` (3,) int64 of block ``b``, or in one reached
    by a walk of at most ``walk_steps`` cells from it? ``cell`` and ``uvw`` (3,) receive
    the cell and the offsets (with ``margin`` > 0, offsets that far inside the cell
    only settled, :func:`.invert`); ``q`` (3,) and ``jac`` (3, 3) are scratch."""
    nodes, node_offset, dims, lattice = (
        blocks.nodes,
        blocks.node_offset,
        blocks.dims,
        blocks.lattice,
    )
    for _ in range(walk_steps):
        n, si, sj = node_base(node_offset, dims, b, cell[0], cell[1], cell[2])
        if invert(nodes, n, si, sj, p, uvw, q, jac, margin) and in_unit_cube(uvw):
            return True
        if not _step(lattice, b, cell, uvw):
            break
    return False


@inline
def walk_nodes(nodes, node_offset, dims, lattice, b, p, cell, uvw, walk_steps, q, jac,
               margin) -> bool:  # fmt: skip
    """:func:`walk` given the block set's arrays, its Newton solve inlined (for a
    caller's loop whose threads share the arrays: each array taken out of the
    :class:`~curvisplat.geometry.BlockSet` there, or handed to a function, costs an
    atomic reference count)."""
    for _ in range(walk_steps):
        n, si, sj = node_base(node_offset, dims, b, cell[0], cell[1], cell[2])
        if invert_in(nodes, n, si, sj, p, uvw, q, jac, margin) and in_unit_cube(uvw):
            return True
        if not _step(lattice, b, cell, uvw):
            break
    return False


@inline
def _step(lattice, b, cell, uvw) -> bool:
    """A walk's step from ``cell`` (3,) toward the neighbour its offsets ``uvw`` (3,)
    outside [0, 1]^3 point to, the offsets carried over and clamped; False where there
    is none (the block ends there)."""
    moved = False
    for a in range(3):
        m = lattice[b, a]
        if uvw[a] < -EPS and cell[a] > 0:
            cell[a] -= 1
            uvw[a] += 1.0
            moved = True
        elif uvw[a] > 1.0 + EPS and cell[a] < m - 1:
            cell[a] += 1
            uvw[a] -= 1.0
            moved = True
    if moved:
        for a in range(3):
            uvw[a] = min(max(uvw[a], 0.0), 1.0)
    return moved


@inline
def global_id(blocks, b, i, j, k) -> int:
    """The global id of cell (i, j, k) of block ``b``."""
    return blocks.offset[b] + i + blocks.lattice[b, 0] * (j + blocks.lattice[b, 1] * k)


@inline
def cell_of(blocks, g):
    """Block, i, j, k of global cell ``g``."""
    b = blocks.cell_block[g]
    lid = g - blocks.offset[b]
    ni, nj = blocks.lattice[b, 0], blocks.lattice[b, 1]
    return b, lid % ni, (lid // ni) % nj, lid // (ni * nj)


@inline
def finer(volume, block, than_volume, than_block) -> bool:
    """Is a cell of ``volume`` in ``block`` finer than one of ``than_volume`` in
    ``than_block`` (smaller, or as small in a lower block)?"""
    return volume < than_volume or (volume == than_volume and block < than_block)


@inline
def finest_in(blocks, p, below_volume, below_block, skip_block, uvw, q, jac, stack) -> int:
    """The global id of the finest valid cell holding ``p`` among those finer than
    (``below_volume``, ``below_block``), in blocks other than ``skip_block``; -1 if
    none. Cells of one block are not compared by volume (they do not overlap; a
    degenerate cell of zero volume must not win over its neighbour): the one of lowest
    id holding ``p`` stands for the block. ``uvw`` receives the offsets in it; ``stack``
    (3, :data:`._bvh.STACK`) int64 is the tree walk's scratch. Inlined into a caller's
    loop (a call costs an atomic reference count for each of the block set's arrays);
    :func:`finest` is its function."""
    m = blocks.tree_cells.size
    if m == 0 or not box_holds(blocks.box, p):
        return -1  # the cells lie inside their nodes' box, exactly
    best = -1
    best_volume, best_block = below_volume, below_block
    u0, u1, u2 = 0.0, 0.0, 0.0
    stack_t, stack_lo, stack_hi = stack[0], stack[1], stack[2]
    top = 0
    stack_t[0], stack_lo[0], stack_hi[0] = 0, 0, m
    while top >= 0:
        t, lo, hi = stack_t[top], stack_lo[top], stack_hi[top]
        top -= 1
        if not box_holds(blocks.tree_nodes[t], p):
            continue
        if hi - lo > LEAF:
            mid = (lo + hi) // 2
            top += 1
            stack_t[top], stack_lo[top], stack_hi[top] = 2 * t + 1, lo, mid
            top += 1
            stack_t[top], stack_lo[top], stack_hi[top] = 2 * t + 2, mid, hi
            continue
        for e in range(lo, hi):
            if not box_holds(blocks.tree_boxes[e], p):
                continue  # a cell lies in its nodes' box: no Newton solve to rule it out
            g = blocks.tree_cells[e]
            b = blocks.cell_block[g]
            vol = blocks.volume[g]
            if b == skip_block:
                continue
            if b == best_block:
                if g > best:  # within a block, the lowest id (cells do not overlap)
                    continue
            elif not finer(vol, b, best_volume, best_block):
                continue
            b, ci, cj, ck = cell_of(blocks, g)
            uvw[0] = uvw[1] = uvw[2] = 0.5
            n, si, sj = node_base(blocks.node_offset, blocks.dims, b, ci, cj, ck)
            if invert(blocks.nodes, n, si, sj, p, uvw, q, jac) and in_unit_cube(uvw):
                best, best_volume, best_block = g, vol, b
                u0, u1, u2 = uvw[0], uvw[1], uvw[2]
    uvw[0], uvw[1], uvw[2] = u0, u1, u2
    return best


@kernel
def finest(blocks, p, below_volume, below_block, skip_block, uvw, q, jac) -> int:
    """:func:`finest_in` with a stack of its own."""
    stack = np.empty((3, STACK), dtype=np.int64)
    return finest_in(blocks, p, below_volume, below_block, skip_block, uvw, q, jac, stack)


@inline
def locate(blocks, p, where, uvw, walk_steps, q, jac, scratch_uvw, margin) -> int:
    """Where world point ``p`` lies in the union: ``where`` (4,) int64 holds a nearby
    (block, i, j, k) (block -1: none) and receives the owner's; ``uvw`` (3,) the offsets
    (with ``margin`` > 0, for a caller that needs only the cell, offsets that far inside
    the walk's cell only settled: :func:`.walk`).
    Returns the global cell id, -1 outside the union (then ``where[0]`` is -1).

    Inlined: the common case (found by the walk in a cell no other block can overlap)
    costs no call; the rest is :func:`locate_elsewhere`'s."""
    b = where[0]
    found = False
    if b >= 0:
        cell = where[1:4]
        found = walk(blocks, b, p, cell, uvw, walk_steps, q, jac, margin)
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
    stack = np.empty((3, STACK), dtype=np.int64)
    return locate_elsewhere_in(blocks, p, where, uvw, q, jac, scratch_uvw, walked, stack)


@inline
def locate_elsewhere_in(blocks, p, where, uvw, q, jac, scratch_uvw, walked, stack) -> int:
    """:func:`locate_elsewhere` inlined, with the tree walk's ``stack`` given
    (:func:`finest_in`)."""
    b = where[0]
    for search in range(2):  # (one finest_in for both searches: half the code inlined)
        if search == 0:  # does a finer cell of another block outdo the walk's?
            if not walked:
                continue
            g = global_id(blocks, b, where[1], where[2], where[3])
            if blocks.blanked[g]:
                continue
            volume, block, skip, out = blocks.volume[g], b, b, scratch_uvw
        else:  # the finest of any block
            volume, block, skip, out = np.inf, np.iinfo(np.int64).max, -1, uvw
        found = finest_in(blocks, p, volume, block, skip, out, q, jac, stack)
        if search == 0:
            if found < 0:
                return g
            continue
        if found < 0:
            where[0] = -1
            return -1
        b, ci, cj, ck = cell_of(blocks, found)
        where[0], where[1], where[2], where[3] = b, ci, cj, ck
        return found
    return -1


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
            g = locate(blocks, queries[n], where[n], uvws[n], 8, q, jac, scratch, 0.0)
            lids[n] = -1 if g < 0 else g - blocks.offset[where[n, 0]]


@parallel_kernel
def mark_overlaps(blocks, boxes, overlap, apart) -> None:
    """``overlap[g]`` = valid cell ``g``'s box (``boxes`` (N, 6), by global id) meets the
    box of a finer valid cell of another block (:func:`finer`): only there can another
    block own a point of ``g``. ``apart`` (B,) bool: blocks whose box meets no other
    block's, whose cells are left False without a search. (A separate argument:
    numba's parallel loops do not write through arrays held in a namedtuple.)"""
    m = blocks.tree_cells.size
    for g in prange(boxes.shape[0]):
        if blocks.blanked[g]:
            continue
        b = blocks.cell_block[g]
        if apart[b]:
            continue
        vol = blocks.volume[g]
        lo0, lo1, lo2 = boxes[g, 0], boxes[g, 1], boxes[g, 2]
        hi0, hi1, hi2 = boxes[g, 3], boxes[g, 4], boxes[g, 5]
        stack_t = np.empty(STACK, dtype=np.int64)
        stack_lo = np.empty(STACK, dtype=np.int64)
        stack_hi = np.empty(STACK, dtype=np.int64)
        top = 0
        stack_t[0], stack_lo[0], stack_hi[0] = 0, 0, m
        found = False
        while top >= 0 and not found:
            t, lo, hi = stack_t[top], stack_lo[top], stack_hi[top]
            top -= 1
            if not boxes_meet(blocks.tree_nodes[t], lo0, lo1, lo2, hi0, hi1, hi2):
                continue
            if hi - lo > LEAF:
                mid = (lo + hi) // 2
                top += 1
                stack_t[top], stack_lo[top], stack_hi[top] = 2 * t + 1, lo, mid
                top += 1
                stack_t[top], stack_lo[top], stack_hi[top] = 2 * t + 2, mid, hi
                continue
            for e in range(lo, hi):
                other = blocks.tree_cells[e]
                ob = blocks.cell_block[other]
                if (
                    ob != b
                    and finer(blocks.volume[other], ob, vol, b)
                    and boxes_meet(blocks.tree_boxes[e], lo0, lo1, lo2, hi0, hi1, hi2)
                ):
                    found = True
        overlap[g] = found


#: cells per chunk of :func:`centre_rivals`' parallel loop (fixed: its result does not
#: depend on the number of threads either way)
RIVAL_CHUNK = 1024


@parallel_kernel
def centre_rivals(blocks) -> np.ndarray:
    """(N,) int64: for each cell that a finer cell of another block may overlap
    (``blocks.overlap``, of positive volume), the finest valid cell of another block
    holding its centre (the mean of its corners), by :func:`finest_in`; -1 where none
    does, and for every other cell."""
    n = blocks.overlap.size
    out = np.full(n, -1, dtype=np.int64)
    chunks = (n + RIVAL_CHUNK - 1) // RIVAL_CHUNK
    for ch in prange(chunks):
        p = np.empty(3)
        uvw = np.empty(3)
        q = np.empty(3)
        jac = np.empty((3, 3))
        stack = np.empty((3, STACK), dtype=np.int64)
        for g in range(ch * RIVAL_CHUNK, min(n, (ch + 1) * RIVAL_CHUNK)):
            if not blocks.overlap[g] or blocks.volume[g] <= 0.0:
                continue
            b, ci, cj, ck = cell_of(blocks, g)
            row, si, sj = node_base(blocks.node_offset, blocks.dims, b, ci, cj, ck)
            for a in range(3):
                p[a] = 0.0
                for corner in range(8):
                    r = row + (corner & 1) * si + ((corner >> 1) & 1) * sj + ((corner >> 2) & 1)
                    p[a] += 0.125 * blocks.nodes[r, a]
            out[g] = finest_in(blocks, p, np.inf, np.iinfo(np.int64).max, b, uvw, q, jac, stack)
    return out


#: cells per chunk of :func:`tree_entries`' parallel loops
ENTRY_CHUNK = 4096


@inline
def _widened_box(blocks, g, rel, box) -> None:
    """Global cell ``g``'s corners' box into ``box`` (6,) float64, grown on every side
    by ``rel`` times its longest side (plus 1e-300, so that a point box grows too),
    bit for bit what :func:`..cells.cell_boxes` gives, grown likewise."""
    b = blocks.cell_block[g]
    lid = g - blocks.offset[b]
    ni, nj = blocks.lattice[b, 0], blocks.lattice[b, 1]
    row, si, sj = node_base(blocks.node_offset, blocks.dims, b, lid % ni, (lid // ni) % nj,
                            lid // (ni * nj))  # fmt: skip
    nodes = blocks.nodes
    for a in range(3):
        lo, hi = np.inf, -np.inf
        for c in range(8):
            x = nodes[row + (c & 1) * si + ((c >> 1) & 1) * sj + ((c >> 2) & 1), a]
            lo = min(lo, x)
            hi = max(hi, x)
        box[a], box[3 + a] = lo, hi
    side = max(box[3] - box[0], box[4] - box[1], box[5] - box[2])
    pad = rel * side + 1e-300
    for a in range(3):
        box[a] -= pad
        box[3 + a] += pad


@parallel_kernel
def tree_entries(blocks, ids, rel, boxes) -> np.ndarray:
    """The hierarchy's entries for the valid cells ``ids`` (M,) int64, straight from the
    nodes: each cell's widened box (:func:`_widened_box`) rounded outward to float32
    into ``boxes`` (M, 6) (as :func:`..cells.boxes_float32` rounds), and the (M,) int64
    sort keys of the widened float64 boxes along a 30-bit Morton curve of their centres
    (the code above bit 33, the entry's index below: one sort gives the stable order),
    without the (M, 6) float64 boxes a pass over stored boxes takes (48 bytes a cell)."""
    m = ids.shape[0]
    chunks = (m + ENTRY_CHUNK - 1) // ENTRY_CHUNK
    bounds = np.empty((chunks, 6))  # each chunk's centres' box
    for ch in prange(chunks):
        box = np.empty(6)
        lo0, lo1, lo2 = np.inf, np.inf, np.inf
        hi0, hi1, hi2 = -np.inf, -np.inf, -np.inf
        for e in range(ch * ENTRY_CHUNK, min(m, (ch + 1) * ENTRY_CHUNK)):
            _widened_box(blocks, ids[e], rel, box)
            for a in range(3):
                boxes[e, a], boxes[e, 3 + a] = float32_out(box[a], box[3 + a])
            c0 = 0.5 * (box[0] + box[3])
            c1 = 0.5 * (box[1] + box[4])
            c2 = 0.5 * (box[2] + box[5])
            lo0, lo1, lo2 = min(lo0, c0), min(lo1, c1), min(lo2, c2)
            hi0, hi1, hi2 = max(hi0, c0), max(hi1, c1), max(hi2, c2)
        bounds[ch, 0], bounds[ch, 1], bounds[ch, 2] = lo0, lo1, lo2
        bounds[ch, 3], bounds[ch, 4], bounds[ch, 5] = hi0, hi1, hi2
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for ch in range(chunks):
        for a in range(3):
            lo[a] = min(lo[a], bounds[ch, a])
            hi[a] = max(hi[a], bounds[ch, 3 + a])
    keys = np.empty(m, dtype=np.int64)
    for ch in prange(chunks):
        box = np.empty(6)
        for e in range(ch * ENTRY_CHUNK, min(m, (ch + 1) * ENTRY_CHUNK)):
            _widened_box(blocks, ids[e], rel, box)
            code = 0
            for a in range(3):
                c = 0.5 * (box[a] + box[3 + a])
                span = hi[a] - lo[a]
                q = int(1023.0 * (c - lo[a]) / span) if span > 0 else 0
                for bit in range(10):
                    code |= ((q >> bit) & 1) << (3 * bit + a)
            keys[e] = (code << 33) | e
    return keys


@parallel_kernel
def lattice_keys(lattice, ids) -> np.ndarray:
    """The sort keys of one block's valid cells ``ids`` (M,) int64 (lattice ids, i
    fastest, of a block of ``lattice`` (3,) cells) for its tree: the 30-bit Morton code
    of their lattice indices (each shifted down to 10 bits alike) above bit 33, the
    entry's index below (one sort gives the stable order). Neighbours in the lattice are
    neighbours in space: no box and no node is read for them."""
    ni, nj = lattice[0], lattice[1]
    shift = 0
    while max(lattice[0], lattice[1], lattice[2]) - 1 >> shift >= 1024:
        shift += 1
    m = ids.shape[0]
    keys = np.empty(m, dtype=np.int64)
    chunks = (m + ENTRY_CHUNK - 1) // ENTRY_CHUNK
    for ch in prange(chunks):
        for e in range(ch * ENTRY_CHUNK, min(m, (ch + 1) * ENTRY_CHUNK)):
            lid = ids[e]
            index = (lid % ni, (lid // ni) % nj, lid // (ni * nj))
            code = 0
            for a in range(3):
                q = index[a] >> shift
                for bit in range(10):
                    code |= ((q >> bit) & 1) << (3 * bit + a)
            keys[e] = (code << 33) | e
    return keys


@parallel_kernel
def widened_boxes(blocks, cells, rel, boxes) -> None:
    """Each of the global cells ``cells`` (M,) int64's widened box
    (:func:`_widened_box`) rounded outward to float32 into ``boxes`` (M, 6), as
    :func:`tree_entries` gives it (cells already in the tree's order: no gather after)."""
    m = cells.shape[0]
    chunks = (m + ENTRY_CHUNK - 1) // ENTRY_CHUNK
    for ch in prange(chunks):
        box = np.empty(6)
        for e in range(ch * ENTRY_CHUNK, min(m, (ch + 1) * ENTRY_CHUNK)):
            _widened_box(blocks, cells[e], rel, box)
            for a in range(3):
                boxes[e, a], boxes[e, 3 + a] = float32_out(box[a], box[3 + a])
