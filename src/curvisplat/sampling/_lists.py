"""Numba kernels of the sampler's per-cell extent lists: which extents can hold a point
of a given cell.

Darts fall in a known cell, so every accepted extent is entered in the list of each cell
whose bounding box meets its own bounding box: in its own block, found by a
breadth-first walk over the face neighbours from the extent's own cell; in the other
blocks of a multi-block grid, when its box reaches theirs, through the blocks' tree of
valid cell boxes. A dart is tested against its cell's list only. Cells are numbered
globally (:class:`curvisplat.geometry.BlockSet`).

A list serves a brick of 2 x 2 x 2 cells (fewer at a block's far ends,
:func:`list_bricks`), not one cell: an extent is entered once in the list of each brick
one of whose cells it can overlap. Where an extent overlaps a few cells along each
direction it meets about a third as many bricks, so the lists take a quarter of the
memory, for searches that read longer lists. The walk still tests cells, so a brick's list holds exactly the extents that can
overlap one of its cells. Lists are chains of CHUNK-slot chunks
of the extents' ids; each extent's centre and padded bounding radius are kept once, by
its id (not once per list it is in, which took four fifths of the lists' memory), and a
chunk's 16 are gathered and tested at once, so most extents are ruled out without
reading them (a sphere's ball is the sphere itself).

The walk finds every cell of a block that meets the extent as long as the cells it
overlaps are connected in the lattice, which holds unless an extent reaches across a
seam where the grid touches itself (an O-grid's cut) or across a solid body thinner
than the extent. ``SplatSet.poisson_violations`` checks the result independently with a
spatial hash.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import prange

from .._bits import lowest_bit
from .._jit import inline, kernel, parallel_kernel
from .._sparse import sparse_zeros
from ..geometry._bvh import boxes_meet, entries_meeting
from ..geometry._trilinear import node_base

EMPTY = -1
CHUNK = 16
#: :func:`register`'s queue packs a cell's lattice indices i, j, k in PACK bits each
PACK = 21
LOW = (1 << PACK) - 1
#: the columns of :attr:`CellLists.balls`: an extent's centre, then its radius
BALL = 4
#: the entries of :attr:`CellLists.state`
USED, OVERFLOWED, END = 0, 1, 2
#: the entries of a slab's ``links`` (:func:`register`): entries deferred to the
#: neighbouring slabs, an extent reaching past them (1), the slab's own number, the
#: farthest (in cells along the cut) such an entry lay from its extent's own cell, and
#: what gives a cell's index along the cut from its id: (id // DIVISOR) % LENGTH
PENDING, CONFLICT, SLAB, REACH, DIVISOR, LENGTH = 0, 1, 2, 3, 4, 5


class CellLists(NamedTuple):
    """Per brick of lattice cells, the extents that can overlap one of its cells: chains
    of chunks. A cell's list is ``of[cell]``'s."""

    heads: np.ndarray  #: (lists,) int32 each list's newest chunk (-1: none)
    ids: np.ndarray  #: (chunks, CHUNK) int32 extent ids
    #: (extents, 4) float32 each extent's centre and padded bounding radius, by id
    #: (:func:`set_ball`): :func:`box_hits` tests a whole chunk's at once
    balls: np.ndarray
    fill: np.ndarray  #: (chunks,) int32 slots used in each chunk
    nxt: np.ndarray  #: (chunks,) int32 the older chunk each links to (-1: none)
    #: (3,) int64 [next chunk, overflowed (1: the pool ran out), end of the pool]: a
    #: slab sampled in parallel has its own range of the pool, and its own state
    state: np.ndarray
    of: np.ndarray  #: (cells,) int32 by global cell id: its brick's list (:func:`list_bricks`)


class Extents(NamedTuple):
    """The accepted points and their extents, in acceptance order (capacity rows). A
    sphere's rows of ``minv``, ``axes`` and ``half`` are never written (zeros that cost
    no memory): its radius is ``rb`` and its map's diagonal ``unit``, from which
    :func:`inside` and :func:`_frame` take the rest."""

    centers: np.ndarray  #: (cap, 3) float64 world position
    minv: np.ndarray  #: (cap, 3, 3) float64 unit-ball map (see geometry.extents)
    rb: np.ndarray  #: (cap,) float64 bounding radius (longest semi-axis)
    axes: np.ndarray  #: (cap, 3, 3) float64 semi-axis vectors (rows)
    is_sphere: np.ndarray  #: (cap,) bool
    #: (cap,) float32 the scalar at the centre (the set's precision: nothing in the
    #: sampling reads it back)
    values: np.ndarray
    blocks: np.ndarray  #: (cap,) int32 the block of the centre
    cells: np.ndarray  #: (cap, 3) int32 the computational cell of the centre (in its block)
    uvw: np.ndarray  #: (cap, 3) float32 the centre's offsets in that cell (likewise)
    half: np.ndarray  #: (cap, 3) float64 half widths of the axis-aligned bounding box
    #: (cap,) float64 a sphere's unit-ball map r / r^2 (:func:`sphere_map`), 0 for an
    #: ellipsoid: what tells the kernels a sphere from an ellipsoid
    unit: np.ndarray


def new_extents(capacity: int) -> Extents:
    """Empty :class:`Extents` for up to ``capacity`` points (zeros in memory maps: the
    rows a run does not reach cost nothing, :mod:`curvisplat._sparse`)."""
    return Extents(
        sparse_zeros((capacity, 3)),
        sparse_zeros((capacity, 3, 3)),
        sparse_zeros(capacity),
        sparse_zeros((capacity, 3, 3)),
        sparse_zeros(capacity, np.bool_),
        sparse_zeros(capacity, np.float32),
        sparse_zeros(capacity, np.int32),
        sparse_zeros((capacity, 3), np.int32),
        sparse_zeros((capacity, 3), np.float32),
        sparse_zeros((capacity, 3)),
        sparse_zeros(capacity),
    )


#: a list's brick spans 2^BRICK_SHIFT cells along each lattice direction
BRICK_SHIFT = 1


def list_bricks(blocks) -> tuple[np.ndarray, int]:
    """Each cell's list: (cells,) int32 by global cell id, the brick of 2 x 2 x 2 cells
    (:data:`BRICK_SHIFT`; fewer at a block's far end along a direction of odd length)
    it lies in, bricks numbered block by block, i fastest; and the number of bricks."""
    lattice = blocks.lattice.astype(np.int64)
    bricks = (lattice + (1 << BRICK_SHIFT) - 1) >> BRICK_SHIFT
    first = np.concatenate([[0], np.cumsum(np.prod(bricks, axis=1))])
    of = np.empty(int(blocks.offset[-1]), dtype=np.int32)
    _fill_bricks(lattice, bricks, first, blocks.offset.astype(np.int64), of)
    return of, int(first[-1])


@parallel_kernel
def _fill_bricks(lattice, bricks, first, offset, of) -> None:
    """:func:`list_bricks`' numbering, a plane of cells of a block at a time."""
    for b in range(lattice.shape[0]):
        ni, nj, nk = lattice[b, 0], lattice[b, 1], lattice[b, 2]
        mi, mj = bricks[b, 0], bricks[b, 1]
        for k in prange(nk):
            for j in range(nj):
                row = first[b] + mi * ((j >> BRICK_SHIFT) + mj * (k >> BRICK_SHIFT))
                g = offset[b] + ni * (j + nj * k)
                for i in range(ni):
                    of[g + i] = row + (i >> BRICK_SHIFT)


def new_lists(blocks, n_chunks: int, n_extents: int, of=None) -> CellLists:
    """Empty lists for the cells of ``blocks`` (a list a brick, :func:`list_bricks`,
    or ``of`` (cells,) int32 and the number of lists where the caller has them) with a
    pool of ``n_chunks`` chunks, for extents numbered up to ``n_extents``.

    The pool lies in memory maps (:mod:`curvisplat._sparse`): the pages of the chunks a
    run does not use are never touched and cost no memory."""
    of, n_lists = list_bricks(blocks) if of is None else of
    return CellLists(
        np.full(n_lists, EMPTY, dtype=np.int32),
        sparse_zeros((n_chunks, CHUNK), np.int32),
        sparse_zeros((n_extents, BALL), np.float32),
        sparse_zeros(n_chunks, np.int32),
        sparse_zeros(n_chunks, np.int32),
        np.array([0, 0, n_chunks], dtype=np.int64),
        of,
    )


@inline
def set_ball(k, centers, rb, balls) -> None:
    """Keep extent ``k``'s centre and bounding radius in ``balls`` (float32), the
    radius padded against the float32 rounding of the centre (half an ulp, 6e-8 of each
    coordinate) and of the radius itself."""
    for a in range(3):
        balls[k, a] = centers[k, a]
    spread = abs(centers[k, 0]) + abs(centers[k, 1]) + abs(centers[k, 2])
    balls[k, 3] = rb[k] * 1.001 + spread * 2.5e-7 + 1e-30


@inline
def _list_add(cell, k, lists) -> None:
    """Enter extent ``k`` in global cell ``cell``'s list unless its newest entry is
    ``k`` already (sets OVERFLOWED when the pool of chunks is used up: the caller grows
    it and starts again). An extent's entries in one list come one after another (one
    walk enters them, or a neighbouring slab's deferred entries, entered in order), so
    that test enters it once in a brick however many of the brick's cells it meets."""
    heads, ids, fill, nxt, state = lists.heads, lists.ids, lists.fill, lists.nxt, lists.state
    lid = lists.of[cell]
    h = heads[lid]
    if h != EMPTY and ids[h, fill[h] - 1] == k:
        return
    if h == EMPTY or fill[h] == CHUNK:
        if state[USED] >= state[END]:
            state[OVERFLOWED] = 1
            return
        c = state[USED]
        state[USED] += 1
        nxt[c] = h
        heads[lid] = c
        h = c
    e = fill[h]
    fill[h] = e + 1
    ids[h, e] = k


@inline
def box_hits(ids, balls, fill, h, x, y, z, slack) -> int:
    """The entries of chunk ``h`` whose padded bounding balls (``balls``, by id),
    grown by ``slack``, hold the point (``x``, ``y``, ``z``): bit e set for entry e. A
    sphere's ball is the sphere itself, so that few of the hits are not inside their
    extents. Free of branches over the chunk's slots, so that the compiler gathers and
    tests them all at once in vector lanes (twice as fast as testing entry by entry);
    the slots past the chunk's fill, never written (:func:`_list_add` fills a chunk in
    order, :func:`renumber` maps only the filled slots), hold id 0, whose ball they read
    and are masked off."""
    hits = 0
    f = fill[h]
    for e in range(CHUNK):
        k = ids[h, e]
        dx = x - np.float64(balls[k, 0])
        dy = y - np.float64(balls[k, 1])
        dz = z - np.float64(balls[k, 2])
        r = np.float64(balls[k, 3]) * slack
        inside = dx * dx + dy * dy + dz * dz < r * r
        hits |= np.int64(inside) << e
    return hits & ((np.int64(1) << f) - 1)


@inline
def sphere_map(k, rb) -> float:
    """The diagonal of sphere ``k``'s unit-ball map, r / r^2, computed as
    :func:`._rate.store_extent` computes an extent's map (its radius ``rb[k]`` is r
    exactly): a sphere's unit-ball coordinates m dx, m dy, m dz are then bit for bit
    what the whole map gives, whose other terms add exact zeros."""
    return rb[k] / rb[k] ** 2


@inline
def inside(p, k, centers, minv, rb, unit, slack) -> bool:
    """:func:`curvisplat.geometry._extents.inside_extent` of the sampler's extents, a
    sphere's (``unit[k]`` > 0, read only past the bounding ball's test) from its map's
    diagonal ``unit[k]`` alone (:class:`Extents`)."""
    dx = p[0] - centers[k, 0]
    dy = p[1] - centers[k, 1]
    dz = p[2] - centers[k, 2]
    r = rb[k] * slack
    if dx * dx + dy * dy + dz * dz >= r * r:
        return False
    # both maps, one chosen without a branch (spheres and ellipsoids mix near walls: a
    # branch there was mispredicted, the sampling of the 4-block fin 40 % slower); a
    # sphere reads the ellipsoid map of row 0 instead of its own untouched row, whose
    # page the read would map (in cache row 0 stays)
    m = unit[k]
    ball = m > 0.0
    e = 0 if ball else k
    a = minv[e, 0, 0] * dx + minv[e, 0, 1] * dy + minv[e, 0, 2] * dz
    b = minv[e, 1, 0] * dx + minv[e, 1, 1] * dy + minv[e, 1, 2] * dz
    c = minv[e, 2, 0] * dx + minv[e, 2, 1] * dy + minv[e, 2, 2] * dz
    a = m * dx if ball else a
    b = m * dy if ball else b
    c = m * dz if ball else c
    return a * a + b * b + c * c < slack * slack


@inline
def list_find(p, lid, centers, minv, rb, unit, heads, ids, balls, fill, nxt, slack) -> int:
    """An extent in list ``lid`` (a cell's is ``CellLists.of[cell]``) (:class:`CellLists`' arrays) that holds ``p``
    (grown by ``slack``), or -1. (The arrays, not the lists: an inlined helper given a
    tuple of arrays takes a reference to each, an atomic count, at every call.)"""
    x, y, z = p[0], p[1], p[2]
    h = heads[lid]
    while h != EMPTY:
        hits = box_hits(ids, balls, fill, h, x, y, z, slack)
        while hits:  # the hits in slot order (_bits)
            k = ids[h, lowest_bit(hits)]
            hits &= hits - 1
            if inside(p, k, centers, minv, rb, unit, slack):
                return k
        h = nxt[h]
    return -1


@inline
def ball_box_hits(ids, balls, fill, h, lo0, lo1, lo2, hi0, hi1, hi2, slack) -> int:
    """The entries of chunk ``h`` whose padded bounding balls (``balls``, by id), grown
    by ``slack``, meet the box [lo, hi]: bit e set for entry e. Free of branches over
    the chunk's slots, so that the compiler tests them all at once in vector lanes (the
    slots past its fill masked off, as in :func:`box_hits`)."""
    hits = 0
    for e in range(CHUNK):
        k = ids[h, e]
        x = np.float64(balls[k, 0])
        y = np.float64(balls[k, 1])
        z = np.float64(balls[k, 2])
        dx = max(lo0 - x, 0.0, x - hi0)
        dy = max(lo1 - y, 0.0, y - hi1)
        dz = max(lo2 - z, 0.0, z - hi2)
        r = np.float64(balls[k, 3]) * slack
        hits |= np.int64(dx * dx + dy * dy + dz * dz <= r * r) << e
    return hits & ((np.int64(1) << fill[h]) - 1)


@inline
def gather_near(lid, box, heads, ids, balls, fill, nxt, slack, near_ids, near_balls,
                limit) -> int:  # fmt: skip
    """The extents of list ``lid`` whose padded bounding balls, grown by ``slack``, meet
    ``box`` (6,) (a cell's box, :attr:`._darts.SamplingGrid.cell_boxes`): their ids into
    ``near_ids`` and their balls by columns into ``near_balls`` (4, ...), the radius
    grown by ``slack``, in the list's order; returns their count, or -1 where they might
    come to more than ``limit``. Every extent that can hold a point of the cell is among them, so a
    cell's darts can be tested against them (:func:`near_find`) instead of against the
    whole brick's list."""
    lo0, lo1, lo2 = np.float64(box[0]), np.float64(box[1]), np.float64(box[2])
    hi0, hi1, hi2 = np.float64(box[3]), np.float64(box[4]), np.float64(box[5])
    count = 0
    h = heads[lid]
    while h != EMPTY:
        if count + CHUNK > limit:
            return -1
        hits = ball_box_hits(ids, balls, fill, h, lo0, lo1, lo2, hi0, hi1, hi2, slack)
        while hits:
            k = ids[h, lowest_bit(hits)]
            hits &= hits - 1
            add_near(k, balls, slack, count, near_ids, near_balls)
            count += 1
        h = nxt[h]
    return count


@inline
def add_near(k, balls, slack, at, near_ids, near_balls) -> None:
    """Extent ``k`` as entry ``at`` of :func:`gather_near`'s arrays."""
    near_ids[at] = k
    for a in range(3):
        near_balls[a, at] = np.float64(balls[k, a])
    near_balls[3, at] = np.float64(balls[k, 3]) * slack


@inline
def near_find(p, count, near_ids, near_balls, centers, minv, rb, unit, slack) -> int:
    """:func:`list_find` over the ``count`` extents :func:`gather_near` gathered (its
    arrays hold at least ``count`` rounded up to CHUNK columns: those past ``count`` are
    masked off)."""
    x, y, z = p[0], p[1], p[2]
    for lo in range(0, count, CHUNK):
        hits = 0
        for e in range(CHUNK):
            j = lo + e
            dx = x - near_balls[0, j]
            dy = y - near_balls[1, j]
            dz = z - near_balls[2, j]
            r = near_balls[3, j]
            hits |= np.int64(dx * dx + dy * dy + dz * dz < r * r) << e
        if count - lo < CHUNK:
            hits &= (np.int64(1) << (count - lo)) - 1
        while hits:
            k = near_ids[lo + lowest_bit(hits)]
            hits &= hits - 1
            if inside(p, k, centers, minv, rb, unit, slack):
                return k
    return -1


@inline
def _mapped(frame, x, y, z, sphere):
    """The vector (x, y, z) through the unit-ball map in rows 0-2 of ``frame``
    (:func:`_meets`' ``sphere``: a multiple of the identity)."""
    if sphere:
        m = frame[0, 0]
        return m * x, m * y, m * z
    return (
        frame[0, 0] * x + frame[0, 1] * y + frame[0, 2] * z,
        frame[1, 0] * x + frame[1, 1] * y + frame[1, 2] * z,
        frame[2, 0] * x + frame[2, 1] * y + frame[2, 2] * z,
    )


@inline
def _meets(g, n, si, sj, frame, cell_boxes, nodes, sphere) -> bool:
    """Can an extent overlap global cell ``g``, whose corner (i, j, k) is node row ``n``
    of ``nodes`` and whose block's node strides are ``si``, ``sj``? ``frame`` (5, 3):
    the extent's unit-ball map (rows 0-2), the half widths of its axis-aligned box (row
    3) and its centre (row 4), :func:`_frame`; ``sphere``: is the map a multiple of the
    identity (then only its first entry is read: the products with its zeros left out
    are exact zeros)? Pass it as a constant, so that each inlined copy keeps one of the
    two ways and no test in its loop (a test of a variable there made the walk 60 %
    slower). First the two bounding boxes (and a sphere's distance from the cell's box);
    then the cell's 8 corners mapped to the extent's unit-ball coordinates: the cell lies in the
    convex hull of its corners, so if the box around the mapped corners misses the unit
    ball, so does the cell, and likewise if every mapped corner lies beyond the plane at
    distance 1 across the direction of the cell box's middle (a separating axis: it
    turns down a sixth of the cells the boxes let through). No point of a cell turned
    down lies in the extent, so its list loses only entries no search could find there
    (though which of the others a search meets first may change, and with it the set,
    as with another seed)."""
    c = frame[4]
    for a in range(3):
        if c[a] + frame[3, a] < cell_boxes[g, a] or c[a] - frame[3, a] > cell_boxes[g, 3 + a]:
            return False
    if sphere:
        # the cell box's distance from the centre, no more than the corners' box's (which
        # lies in it): a box that far misses the ball, and the nodes are not read
        d2 = 0.0
        for a in range(3):
            lo, hi = np.float64(cell_boxes[g, a]), np.float64(cell_boxes[g, 3 + a])
            gap = max(lo - c[a], 0.0, c[a] - hi)
            d2 += gap * gap
        if d2 * (frame[0, 0] * frame[0, 0]) >= 1.001:
            return False
    # the cell box's middle in unit-ball coordinates: the separating axis's direction
    bx = 0.5 * (np.float64(cell_boxes[g, 0]) + np.float64(cell_boxes[g, 3])) - c[0]
    by = 0.5 * (np.float64(cell_boxes[g, 1]) + np.float64(cell_boxes[g, 4])) - c[1]
    bz = 0.5 * (np.float64(cell_boxes[g, 2]) + np.float64(cell_boxes[g, 5])) - c[2]
    e0, e1, e2 = _mapped(frame, bx, by, bz, sphere)
    en = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if en > 0.0:
        e0, e1, e2 = e0 / en, e1 / en, e2 / en
    near = np.inf
    lo0, lo1, lo2 = np.inf, np.inf, np.inf
    hi0, hi1, hi2 = -np.inf, -np.inf, -np.inf
    for corner in range(8):
        r = n + (corner & 1) * si + ((corner >> 1) & 1) * sj + ((corner >> 2) & 1)
        dx = nodes[r, 0] - c[0]
        dy = nodes[r, 1] - c[1]
        dz = nodes[r, 2] - c[2]
        u0, u1, u2 = _mapped(frame, dx, dy, dz, sphere)
        lo0, hi0 = min(lo0, u0), max(hi0, u0)
        lo1, hi1 = min(lo1, u1), max(hi1, u1)
        lo2, hi2 = min(lo2, u2), max(hi2, u2)
        near = min(near, u0 * e0 + u1 * e1 + u2 * e2)
    if en > 0.0 and near > 1.00005:
        return False
    d2 = 0.0
    for lo, hi in ((lo0, hi0), (lo1, hi1), (lo2, hi2)):
        if lo > 0.0:
            d2 += lo * lo
        elif hi < 0.0:
            d2 += hi * hi
    return d2 < 1.0001


@inline
def _frame(k, centers, minv, half, rb, unit, frame) -> None:
    """Extent ``k``'s unit-ball map, half widths and centre into ``frame`` (5, 3) for
    :func:`_meets`; a sphere's (:class:`Extents`) from its radius:
    the map ``unit[k]`` on the diagonal, whose zeros add exact zeros, bit for bit what
    its stored map would give, and half widths the radius."""
    for a in range(3):
        frame[4, a] = centers[k, a]
    m = unit[k]
    if m > 0.0:
        for a in range(3):
            for b in range(3):
                frame[a, b] = m if a == b else 0.0
            frame[3, a] = rb[k]
    else:
        for a in range(3):
            for b in range(3):
                frame[a, b] = minv[k, a, b]
            frame[3, a] = half[k, a]


@inline
def _enter(cur, g, k, lists, slab_of, pending, links) -> None:
    """Enter extent ``k`` (of cell ``g``) in cell ``cur``'s list if the cell is in the
    slab being sampled (``links[SLAB]``), or in a neighbouring slab but its brick is
    partly in this one; in a neighbouring slab, defer it to ``pending``
    (P, 2) int32 (cell, extent), counting in ``links[PENDING]`` even past P so that the
    caller learns the room it needs; further away, flag ``links[CONFLICT]``. Entries
    outside the slab also record how far they reach (``links[REACH]``).

    A brick that a cut between two slabs runs through is written by those two slabs
    only (each its own cells' and its neighbour's, directly), and they never sample at
    once (the phases' slabs never meet); deferred entries go only to bricks wholly in
    the receiving slab, so that :func:`apply_pending`'s slabs write apart."""
    t = slab_of[cur]
    me = links[SLAB]
    if t == me:
        _list_add(cur, k, lists)
        return
    div, length = links[DIVISOR], links[LENGTH]
    at = (cur // div) % length  # the cell's index along the cut
    if t == me - 1 or t == me + 1:
        # the other cell of its brick along the cut (:func:`list_bricks`: pairs from 0)
        other = at ^ 1
        if other < length and slab_of[cur + (other - at) * div] == me:
            _list_add(cur, k, lists)
        else:
            m = links[PENDING]
            if m < pending.shape[0]:
                pending[m, 0] = cur
                pending[m, 1] = k
            links[PENDING] = m + 1
    else:
        links[CONFLICT] = 1
    far = abs(at - (g // div) % length)
    if far > links[REACH]:
        links[REACH] = far


@inline
def _visit(stamp, queue, marks, cell) -> bool:
    """Mark ``cell`` visited by the walk in ``stamp`` (cells / 8 + 1,) uint8, a bit a
    cell (:func:`_forget` clears the walk's marks after it), the ``marks``-th mark kept
    at the end of ``queue``; False where it was already."""
    at = cell >> 3
    bit = np.uint8(1 << (cell & 7))
    byte = stamp[at]
    if byte & bit:
        return False
    stamp[at] = byte | bit
    queue[queue.size - 1 - marks] = cell
    return True


@inline
def _forget(stamp, queue, marks) -> None:
    """Clear the ``marks`` marks of a walk (:func:`_visit`)."""
    for m in range(marks):
        stamp[queue[queue.size - 1 - m] >> 3] = 0


@inline
def register(k, g, centers, minv, half, rb, unit, cell_boxes, blocks, block_boxes, lists,
             stamp, queue, frame, slab_of, pending, links):  # fmt: skip
    """Keep extent ``k``'s ball (:func:`set_ball`) and enter the extent in global cell
    ``g`` and every cell connected to it in its
    block that the extent can overlap (breadth-first over the 6 face neighbours,
    :func:`_meets`), then in every valid cell of another block it can overlap;
    ``block_boxes`` (B, 6) are the blocks' boxes, ``stamp`` (cells / 8 + 1,) uint8
    (zeros, and left so: :func:`_visit`) and ``queue`` (2 cells,) int64 scratch (the
    walk's queue from its start, its marks from its end). ``slab_of`` (cells,) uint8, ``pending`` and ``links``: the
    slabs of a block sampled in parallel (:func:`_enter`; one slab, 0, for every cell
    when sampled serially).

    Face neighbours suffice within a block: the cells a convex extent overlaps are
    joined by paths inside it, and a path can always cross from cell to cell through a
    face rather than an edge or a corner (those are of measure zero); the cells only
    the edge and corner neighbours would add are ones :func:`_meets` admits without any
    overlap, which no coverage test can hit.
    """
    b = blocks.cell_block[g]
    first = blocks.offset[b]
    ni, nj, nk = blocks.lattice[b, 0], blocks.lattice[b, 1], blocks.lattice[b, 2]
    # the arrays taken out of the block set once, outside the walk (a field read in the
    # loop costs a reference count each time)
    nodes, node0 = blocks.nodes, blocks.node_offset[b]
    sj = blocks.dims[b, 2]
    si = blocks.dims[b, 1] * sj
    set_ball(k, centers, rb, lists.balls)
    _frame(k, centers, minv, half, rb, unit, frame)
    sphere = unit[k] > 0.0
    # the lists' arrays taken out once, and each entry made here, not by _enter: an
    # inlined helper given the lists (or their arrays) took a reference to each of
    # them, an atomic count, for every cell entered (about 25 a point: the walk's
    # largest cost)
    heads, ids, fill, nxt, state = lists.heads, lists.ids, lists.fill, lists.nxt, lists.state
    of = lists.of
    me = links[SLAB]
    nij = ni * nj
    # the queue holds the cells' lattice indices packed (PACK bits each), so that the
    # walk never divides (three integer divisions a cell entered took a tenth of it)
    lid = g - first
    queue[0] = (lid % ni) | ((lid // ni) % nj) << PACK | (lid // nij) << (2 * PACK)
    _visit(stamp, queue, 0, g)
    marks = 1
    head, tail = 0, 1
    while head < tail:
        packed = queue[head]
        head += 1
        ci = packed & LOW
        cj = (packed >> PACK) & LOW
        ck = packed >> (2 * PACK)
        cur = first + ci + ni * cj + nij * ck
        if slab_of[cur] == me:  # _list_add's entry
            lid = of[cur]
            h = heads[lid]
            if h != EMPTY and ids[h, fill[h] - 1] == k:
                pass  # (in the brick's list already)
            elif h == EMPTY or fill[h] == CHUNK:
                if state[USED] >= state[END]:
                    state[OVERFLOWED] = 1
                else:
                    c = state[USED]
                    state[USED] += 1
                    nxt[c] = h
                    heads[lid] = c
                    h = c
                    fill[h] = 1
                    ids[h, 0] = k
            else:
                e = fill[h]
                fill[h] = e + 1
                ids[h, e] = k
        else:
            _enter(cur, g, k, lists, slab_of, pending, links)  # (deferred or too far)
        row = node0 + ci * si + cj * sj + ck
        for face in range(6):
            a, step = face >> 1, 2 * (face & 1) - 1
            if a == 0:
                if not 0 <= ci + step < ni:
                    continue
                nb, nrow, moved = cur + step, row + step * si, packed + step
            elif a == 1:
                if not 0 <= cj + step < nj:
                    continue
                nb, nrow, moved = cur + step * ni, row + step * sj, packed + (step << PACK)
            else:
                if not 0 <= ck + step < nk:
                    continue
                nb, nrow, moved = cur + step * nij, row + step, packed + (step << (2 * PACK))
            if not _visit(stamp, queue, marks, nb):
                continue
            marks += 1
            if sphere:  # (a constant in each _meets: no test in its loop)
                met = _meets(nb, nrow, si, sj, frame, cell_boxes, nodes, True)
            else:
                met = _meets(nb, nrow, si, sj, frame, cell_boxes, nodes, False)
            if met:
                queue[tail] = moved
                tail += 1
    if block_boxes.shape[0] > 1:
        marks = _register_elsewhere(k, b, frame, cell_boxes, blocks, block_boxes, lists, stamp,
                                    queue, marks)  # fmt: skip
    _forget(stamp, queue, marks)


@kernel
def _register_elsewhere(k, b, frame, cell_boxes, blocks, block_boxes, lists, stamp, queue,
                        marks) -> int:  # fmt: skip
    """Enter extent ``k`` of block ``b`` (``frame`` of :func:`_frame`) in the valid cells
    of other blocks it can overlap, found through the blocks' tree of cell boxes over its
    bounding box."""
    c = frame[4]
    lo0, lo1, lo2 = c[0] - frame[3, 0], c[1] - frame[3, 1], c[2] - frame[3, 2]
    hi0, hi1, hi2 = c[0] + frame[3, 0], c[1] + frame[3, 1], c[2] + frame[3, 2]
    reaches = False
    for o in range(block_boxes.shape[0]):
        if o != b and boxes_meet(block_boxes[o], lo0, lo1, lo2, hi0, hi1, hi2):
            reaches = True
    if not reaches:
        return marks
    found = np.empty(256, dtype=np.int64)
    m = blocks.tree_cells.size
    count = entries_meeting(blocks.tree_nodes, blocks.tree_boxes, m, lo0, lo1, lo2, hi0, hi1,
                            hi2, found)  # fmt: skip
    if count > found.size:
        found = np.empty(count, dtype=np.int64)
        entries_meeting(blocks.tree_nodes, blocks.tree_boxes, m, lo0, lo1, lo2, hi0, hi1, hi2,
                        found)  # fmt: skip
    for t in range(count):
        g2 = blocks.tree_cells[found[t]]
        b2 = blocks.cell_block[g2]
        if b2 == b:
            continue
        lid = g2 - blocks.offset[b2]
        ni, nj = blocks.lattice[b2, 0], blocks.lattice[b2, 1]
        i2, j2, k2 = lid % ni, (lid // ni) % nj, lid // (ni * nj)
        if not _visit(stamp, queue, marks, g2):
            continue
        marks += 1
        n, si, sj = node_base(blocks.node_offset, blocks.dims, b2, i2, j2, k2)
        if _meets(g2, n, si, sj, frame, cell_boxes, blocks.nodes, False):
            _list_add(g2, k, lists)
    return marks


@kernel
def build_lists(centers, minv, half, rb, unit, start, cell_boxes, blocks, block_boxes,
                lists) -> None:  # fmt: skip
    """Enter every extent of a finished set in the per-cell lists, as sampling does;
    ``start[k]`` is the global id of the cell holding extent k's centre, ``unit[k]``
    a sphere's map r / r^2 (:func:`sphere_map`), 0 for an ellipsoid."""
    n_cells = cell_boxes.shape[0]
    stamp = np.zeros(n_cells // 8 + 1, dtype=np.uint8)
    queue = np.empty(2 * n_cells, dtype=np.int64)
    one_slab = np.zeros(n_cells, dtype=np.uint8)
    pending = np.empty((0, 2), dtype=np.int32)
    links = np.zeros(8, dtype=np.int64)
    links[DIVISOR] = links[LENGTH] = 1
    frame = np.empty((5, 3))
    for k in range(centers.shape[0]):
        register(k, start[k], centers, minv, half, rb, unit, cell_boxes, blocks, block_boxes,
                 lists, stamp, queue, frame, one_slab, pending, links)  # fmt: skip


@parallel_kernel
def apply_pending(heads, ids, balls, fill, nxt, states, of, slab_of, pending, links) -> None:
    """Enter the entries the slabs deferred (:func:`_enter`) in their cells' lists, each
    slab's cells from its own part of the pool (``states`` (S, 3), a
    :attr:`CellLists.state` per slab): the lower neighbour's entries first, then the
    upper's, each in the order they came; in parallel over the receiving slabs for the
    bricks wholly in one slab, then one slab after another for the bricks a cut runs
    through (two receiving slabs may share one)."""
    for t in prange(states.shape[0]):
        _apply_slab(t, CellLists(heads, ids, balls, fill, nxt, states[t], of), slab_of, pending,
                    links, False)  # fmt: skip
    for t in range(states.shape[0]):
        _apply_slab(t, CellLists(heads, ids, balls, fill, nxt, states[t], of), slab_of, pending,
                    links, True)  # fmt: skip


@inline
def _straddles(cur, slab_of, div, length) -> bool:
    """Does a cut between slabs run through the brick of cell ``cur`` (``div`` and
    ``length``: :data:`DIVISOR`, :data:`LENGTH`)?"""
    at = (cur // div) % length
    other = at ^ 1
    return other < length and slab_of[cur + (other - at) * div] != slab_of[cur]


@kernel
def _apply_slab(t, lists, slab_of, pending, links, cut) -> None:
    """Slab ``t``'s part of :func:`apply_pending`: the entries for its bricks a cut runs
    through (``cut``) or for the others (a kernel of its own: inlined into the parallel
    loop, the radius row of each entry came out unwritten)."""
    n_slabs = links.shape[0]
    div, length = links[t, DIVISOR], links[t, LENGTH]
    for s in (t - 1, t + 1):
        if s < 0 or s >= n_slabs:
            continue
        for m in range(min(links[s, PENDING], pending.shape[1])):
            cur = pending[s, m, 0]
            if slab_of[cur] == t and _straddles(cur, slab_of, div, length) == cut:
                _list_add(cur, pending[s, m, 1], lists)


@parallel_kernel
def renumber(ids, fill, ranges, new_id) -> None:
    """Replace every extent id in the chunks ``ranges`` (S, 2) [first, end) by
    ``new_id[id]``."""
    for s in prange(ranges.shape[0]):
        for c in range(ranges[s, 0], ranges[s, 1]):
            for e in range(fill[c]):
                ids[c, e] = new_id[ids[c, e]]
