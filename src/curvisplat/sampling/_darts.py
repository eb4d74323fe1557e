"""Numba kernels of Poisson sphere/ellipsoid dart throwing (ALGORITHM.md section 4):
random darts cell by cell, then a gap-filling lattice of darts, each dart tested against
its cell's extent list (:mod:`._lists`) and, when no extent holds it, accepted with the
extent of the local rate (:mod:`._rate`).

A single block can be sampled in slabs of cells along one lattice direction, in two
phases (:func:`sample_phase`): the even slabs in parallel, then the odd ones, each
entering its extents in its own cells' lists and deferring those for a neighbouring
slab's cells (:func:`._lists.apply_pending`). Each slab draws from its own random stream
(SplitMix64, :func:`uniform`) and numbers its points from its own range, so a seed gives
one result whatever the number of threads.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import get_thread_id, prange

from .._borrowed import borrowed
from .._jit import inline, kernel, parallel_kernel
from .._sparse import sparse_zeros
from ..geometry._blocks import cell_of, finest
from ..geometry._trilinear import cell_lerp, corners, det3, map_point
from ._lists import (
    CHUNK,
    CONFLICT,
    OVERFLOWED,
    CellLists,
    Extents,
    add_near,
    gather_near,
    inside,
    list_find,
    near_find,
    register,
)
from ._rate import RateParams, interpolate_fields, local_extent, store_extent

#: :func:`dart_passes`' ``misses`` keep a cell's consecutive misses in their low MISS_BITS
#: bits (``max_misses`` is below 2^31), and the extent that held its last dart above them
MISS_BITS = 32
MISS_MASK = (1 << MISS_BITS) - 1

#: the entries of the ``state`` array the dart kernels update: the next point's id, the
#: darts thrown, the cells still active, the end of the ids the sampling may use
N_POINTS, N_DARTS, N_ACTIVE, LIMIT = 0, 1, 2, 3


class SamplingGrid(NamedTuple):
    """The grid (one block or several) as the dart kernels read it."""

    blocks: object  #: :class:`curvisplat.geometry.BlockSet` (flat nodes, global cell ids)
    fields: np.ndarray  #: (nodes, NODE_FIELDS) float32 flat like the nodes, see :mod:`._rate`
    #: (C,) int32 (int64 past 2^31 cells) global ids of the cells to sample (the valid ones)
    cells: np.ndarray
    #: (C,) int32 (int64 past 2^31 nodes) the node row of each such cell's corner (i, j, k)
    rows: np.ndarray
    strides: np.ndarray  #: (C, 2) like ``rows``: its block's node strides (si, sj)
    #: (cells, 6) float32 every cell's box (:func:`curvisplat.geometry.cells.boxes_float32`), by global id
    cell_boxes: np.ndarray
    block_boxes: np.ndarray  #: (B, 6) float64 every block's box


class Scratch(NamedTuple):
    """Work arrays of one dart."""

    p: np.ndarray  #: (3,) float64
    jp: np.ndarray  #: (3, 3) float64 the Jacobian there
    sp: np.ndarray  #: (3,) float64 the grid size there
    gp: np.ndarray  #: (3,) float64 the variance there
    axes: np.ndarray  #: (3, 3) float64 the local extent
    stamp: (
        np.ndarray
    )  #: (cells / 8 + 1,) uint8 the list walk's visited marks (:func:`._lists._visit`)
    queue: np.ndarray  #: (2 cells,) int64 the list walk's queue and marks
    q: np.ndarray  #: (3,) float64 Newton scratch of the ownership test
    jac: np.ndarray  #: (3, 3) float64 likewise
    uvw: np.ndarray  #: (3,) float64 likewise
    slab_of: np.ndarray  #: (cells,) uint8 each cell's slab (all 0: sampled serially)
    pending: np.ndarray  #: (P, 2) int32 entries deferred to neighbouring slabs
    links: np.ndarray  #: (8,) int64 see :data:`._lists.PENDING`
    rng: np.ndarray  #: (1,) uint64 the random stream's state (:func:`uniform`)
    #: (5, 3) float64 the list walk's view of the extent (:func:`._lists.register`)
    frame: np.ndarray


@kernel
def make_scratch(stamp, queue, slab_of, pending, links, rng) -> Scratch:
    """:class:`Scratch` for sampling the slab ``links[SLAB]`` of ``slab_of`` with the
    random stream ``rng``, the list walk's ``stamp`` and ``queue`` given (one per
    thread: their contents need not be kept)."""
    return Scratch(
        np.empty(3),
        np.empty((3, 3)),
        np.empty(3),
        np.empty(3),
        np.empty((3, 3)),
        stamp,
        queue,
        np.empty(3),
        np.empty((3, 3)),
        np.empty(3),
        slab_of,
        pending,
        links,
        rng,
        np.empty((5, 3)),
    )


#: a thread's row of :func:`scratch_in`'s work buffer (float64): its 57 numbers from
#: offset 8, the rows 640 bytes apart (no cache line holds two threads' numbers)
SCRATCH_ROW = 80


@inline
def scratch_in(buf, stamp, queue, slab_of, pending, links, rng) -> Scratch:
    """:func:`make_scratch`'s bundle with its own arrays in ``buf`` (:data:`SCRATCH_ROW`,)
    float64 (a thread's row of a buffer that outlives the bundle, so that the bundle can
    be :func:`.._borrowed.borrowed`)."""
    return Scratch(
        buf[8:11],
        buf[11:20].reshape((3, 3)),
        buf[20:23],
        buf[23:26],
        buf[26:35].reshape((3, 3)),
        stamp,
        queue,
        buf[35:38],
        buf[38:47].reshape((3, 3)),
        buf[47:50],
        slab_of,
        pending,
        links,
        rng,
        buf[50:65].reshape((5, 3)),
    )


def new_scratch(n_cells: int, seed: int = 0) -> Scratch:
    """Fresh :class:`Scratch` for sampling a grid of ``n_cells`` cells serially, its
    random stream seeded with ``seed``."""
    return make_scratch(
        np.zeros(n_cells // 8 + 1, dtype=np.uint8),
        sparse_zeros(2 * n_cells, np.int64),
        np.zeros(n_cells, dtype=np.uint8),
        np.empty((0, 2), dtype=np.int32),
        np.array([0, 0, 0, 0, 1, 1, 0, 0], dtype=np.int64),  # one slab: nothing deferred
        stream_states(seed, 1)[0],
    )


def stream_states(seed: int, n: int) -> np.ndarray:
    """(n, 1) uint64: the states of ``n`` independent random streams of ``seed``."""
    return np.random.SeedSequence([seed, 0x5EED]).generate_state(n, np.uint64).reshape(n, 1)


#: SplitMix64's step: its state advances by this for each number
GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@inline
def _mix(z) -> float:
    """SplitMix64's output for the state ``z``, in [0, 1) (53 random bits)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return np.float64(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@inline
def uniform(rng) -> float:
    """The next number of the stream ``rng`` (1,) uint64 in [0, 1), 53 random bits
    (SplitMix64, Steele, Lea and Flood 2014)."""
    z = rng[0] + GOLDEN
    rng[0] = z
    return _mix(z)


@inline
def nth(z0, e) -> float:
    """Number ``e`` (from 0) of the stream whose state is ``z0``: what the ``e + 1``-th
    call of :func:`uniform` gives (SplitMix64's state is a counter, so a loop over many
    has no carried dependence and vectorises)."""
    return _mix(z0 + np.uint64(e + 1) * GOLDEN)


@inline
def stored(x) -> float:
    """``x`` rounded to float32, the set's precision: each dart is tested where its
    centre will be stored, so that the stored set holds no centre inside an earlier
    extent (the slack, :data:`.poisson.SLACK`, then covers only the extents' own
    rounding; a centre rounded after its test moved by up to 1e-7 of its distance from
    the origin, 2e-5 of a small extent's radius on a unit grid, past the slack)."""
    return np.float64(np.float32(x))


@inline
def _accept(c, u, v, w, n, p, grid: SamplingGrid, rate: RateParams, out: Extents,
            lists: CellLists, scratch: Scratch) -> None:  # fmt: skip
    """Store the dart at (u, v, w) of cell ``grid.cells[c]`` (world position ``p``,
    outside every extent) as point ``n`` with its extent, and enter it in the lists."""
    g = grid.cells[c]
    blocks = grid.blocks
    b, i, j, k = cell_of(blocks, g)
    s = scratch
    val = interpolate_fields(
        grid.fields, grid.rows[c], grid.strides[c, 0], grid.strides[c, 1], u, v, w, s.jp, s.sp,
        s.gp,
    )  # fmt: skip
    sphere = local_extent(s.jp, s.sp, s.gp, rate, s.axes)
    store_extent(n, p, s.axes, sphere, out)
    out.values[n] = val
    out.blocks[n] = b
    out.cells[n, 0] = i
    out.cells[n, 1] = j
    out.cells[n, 2] = k
    out.uvw[n, 0] = u
    out.uvw[n, 1] = v
    out.uvw[n, 2] = w
    register(
        n, g, out.centers, out.minv, out.half, out.rb, out.unit, grid.cell_boxes, blocks,
        grid.block_boxes, lists, s.stamp, s.queue, s.frame, s.slab_of, s.pending, s.links,
    )  # fmt: skip


@kernel
def _owned(grid: SamplingGrid, g, p, scratch: Scratch) -> bool:
    """Does cell ``g`` own the point ``p`` it holds (no finer valid cell of another block
    holds it: :mod:`curvisplat.geometry.blocks`)?"""
    blocks = grid.blocks
    if not blocks.overlap[g]:
        return True
    b = blocks.cell_block[g]
    return finest(blocks, p, blocks.volume[g], b, b, scratch.uvw, scratch.q, scratch.jac) < 0


@inline
def _cell_within(c: int, k: int, nodes, rows, strides, centers, minv, rb, unit, q) -> bool:
    """Do all 8 corners of cell ``c`` (``rows`` and ``strides`` as in
    :class:`SamplingGrid`) lie well inside extent ``k`` (:class:`Extents`' arrays,
    shrunk by 3 % so a slightly curved cell between them is covered too)? (Arrays, not
    the bundles: an inlined helper given a bundle takes a reference, an atomic count, to
    each of its arrays at every call.)"""
    n, si, sj = rows[c], strides[c, 0], strides[c, 1]
    for corner in range(8):
        r = n + (corner & 1) * si + ((corner >> 1) & 1) * sj + ((corner >> 2) & 1)
        for a in range(3):
            q[a] = nodes[r, a]
        if not inside(q, k, centers, minv, rb, unit, 0.97):
            return False
    return True


#: the dart passes visit the active cells brick by brick, bricks of BRICK^3 cells in a
#: random order and the cells of each in a random order: the walks of neighbouring darts
#: then meet the same lists and nodes, in cache (a random order over a whole slab made
#: the passes half again as slow)
BRICK_SHIFT = 3


@inline
def brick_key(blocks, g) -> int:
    """The brick of global cell ``g``: its block and its lattice indices shifted by
    :data:`BRICK_SHIFT` (:func:`.slabs.brick_order` groups the cells likewise)."""
    b, i, j, k = cell_of(blocks, g)
    key = np.int64(b) << 14 | np.int64(k) >> BRICK_SHIFT
    key = key << 14 | np.int64(j) >> BRICK_SHIFT
    return key << 14 | np.int64(i) >> BRICK_SHIFT


@parallel_kernel
def brick_keys(blocks, cells, rows, groups) -> np.ndarray:
    """(R,) int64: for each of ``rows`` (rows of ``cells``) its group (``groups`` (R,)
    int, below 256, or empty for none) above its :func:`brick_key`, so that a stable
    sort by the keys groups the rows and, within a group, the bricks (in one array: the
    orchestration's numpy took seven of that size)."""
    out = np.empty(rows.size, dtype=np.int64)
    for r in prange(rows.size):
        top = np.int64(groups[r]) << 56 if groups.size else np.int64(0)
        out[r] = top | brick_key(blocks, cells[rows[r]])
    return out


@kernel
def dart_passes(grid: SamplingGrid, rate: RateParams, out: Extents, lists: CellLists,
                scratch: Scratch, misses, active, covered, state, max_misses, stop_at,
                max_passes, abort) -> None:  # fmt: skip
    """Phase 1 of sampling (section 4): passes over the active cells in a random order,
    one uniform dart in (u, v, w) per cell. A cell retires after ``max_misses``
    consecutive misses, or at once when a dart's covering extent holds the whole cell
    (then ``covered[c]`` is set). ``misses`` (C,) int64 holds each cell's consecutive
    misses in its low :data:`MISS_BITS` bits and, above them, one more than the id of
    the extent that last held one of its darts: the next dart there is tested against
    that extent first (where it holds that dart, too, the cell's list is not read).

    The order is random brick by brick (:data:`BRICK_SHIFT`): ``active``'s cells come
    grouped by brick (:func:`.slabs.brick_order`), and each pass visits its bricks in a
    random order and each brick's cells in a random order, keeping them grouped.

    ``state`` (4,) int64 holds [N_POINTS, N_DARTS, N_ACTIVE, LIMIT], updated in place;
    runs at most ``max_passes`` passes and stops when the next id reaches ``stop_at`` or
    the lists overflow. ``abort`` (1,) int64, shared by the slabs of a phase: set when
    this slab's extent reaches past its neighbour (``links[CONFLICT]``), and then every
    slab stops throwing (the run starts again in thicker slabs: what it would make
    further is thrown away).
    """
    n, darts, n_active = state[N_POINTS], state[N_DARTS], state[N_ACTIVE]
    # the bundles' arrays taken out once: a namedtuple's field read in a loop costs a
    # reference count each time
    blocks = grid.blocks
    nodes, cells, rows, strides = blocks.nodes, grid.cells, grid.rows, grid.strides
    overlap = blocks.overlap
    centers, minv, rb, slack = out.centers, out.minv, out.rb, rate.slack
    unit = out.unit
    heads, ids, balls, fill, nxt = lists.heads, lists.ids, lists.balls, lists.fill, lists.nxt
    of = lists.of  # (each cell's list: its brick's)
    rng, links = scratch.rng, scratch.links
    q = np.empty(3)
    p = np.empty(3)
    first = np.empty(n_active + 1, dtype=np.int64)  # where each brick's cells start
    bricks = np.empty(n_active, dtype=np.int64)  # the bricks' visiting order
    kept = np.empty(n_active, dtype=np.int64)  # the cells still active, brick by brick
    for _ in range(max_passes):
        if n_active == 0 or n >= stop_at or lists.state[OVERFLOWED]:
            break
        m = 0
        last = -1
        for a in range(n_active):
            key = brick_key(blocks, cells[active[a]])
            if key != last:
                first[m] = a
                bricks[m] = m
                m += 1
                last = key
        first[m] = n_active
        for a in range(m - 1, 0, -1):  # Fisher-Yates shuffle of the bricks
            b = min(a, int(uniform(rng) * (a + 1)))
            bricks[a], bricks[b] = bricks[b], bricks[a]
        keep = 0
        for t in range(m):
            lo, hi = first[bricks[t]], first[bricks[t] + 1]
            for a in range(hi - 1, lo, -1):  # and of the brick's cells
                b = lo + min(a - lo, int(uniform(rng) * (a - lo + 1)))
                active[a], active[b] = active[b], active[a]
            for a in range(lo, hi):
                c = active[a]
                if n >= stop_at or links[CONFLICT] or abort[0]:  # (a run to start again)
                    kept[keep] = c
                    keep += 1
                    continue
                darts += 1
                u, v, w = uniform(rng), uniform(rng), uniform(rng)
                g = cells[c]
                map_point(nodes, rows[c], strides[c, 0], strides[c, 1], u, v, w, p)
                p[0], p[1], p[2] = stored(p[0]), stored(p[1]), stored(p[2])
                last = (misses[c] >> MISS_BITS) - 1  # the extent that held its last dart
                if last >= 0 and inside(p, last, centers, minv, rb, unit, slack):
                    hit = last
                else:
                    hit = list_find(p, of[g], centers, minv, rb, unit, heads, ids, balls, fill,
                                    nxt, slack)  # fmt: skip
                if hit < 0 and (not overlap[g] or _owned(grid, g, p, scratch)):
                    _accept(c, u, v, w, n, p, grid, rate, out, lists, scratch)
                    n += 1
                    misses[c] = 0
                    if links[CONFLICT]:
                        abort[0] = 1
                else:  # covered, or another block's finer cell owns the point
                    misses[c] = np.int64(hit + 1) << MISS_BITS | ((misses[c] & MISS_MASK) + 1)
                    # (the extent of its last dart was found not to hold the whole cell)
                    if hit >= 0 and hit != last and _cell_within(c, hit, nodes, rows, strides,
                                                                 centers, minv, rb, unit, q):  # fmt: skip
                        covered[c] = True
                        continue
                if (misses[c] & MISS_MASK) < max_misses:
                    kept[keep] = c
                    keep += 1
        active[:keep] = kept[:keep]
        n_active = keep
    state[N_POINTS], state[N_DARTS], state[N_ACTIVE] = n, darts, n_active


@inline
def _fill_counts(c, fields, rows, strides, rate, beta, most, counts, jp, sp, gp, axes) -> None:
    """Darts per lattice direction for cell ``c``: the cell's length along direction d
    over the local extent's radius along it (the extent at the cell's middle, into
    ``jp``, ``sp``, ``gp``, ``axes``), times ``beta``, in [1, most]."""
    _middle_extent(fields, rows, strides, c, rate, jp, sp, gp, axes)
    _lattice_counts(jp, axes, beta, most, counts)


@inline
def _lattice_counts(jp, axes, beta, most, counts) -> None:
    """:func:`_fill_counts` from the Jacobian ``jp`` and the extent ``axes`` at the
    cell's middle."""
    for d in range(3):
        # |minv @ J_d|: the length of J_d in units of the extent's radius along it
        t = 0.0
        for a in range(3):
            l2 = axes[a, 0] ** 2 + axes[a, 1] ** 2 + axes[a, 2] ** 2
            proj = (axes[a, 0] * jp[0, d] + axes[a, 1] * jp[1, d] + axes[a, 2] * jp[2, d]) / l2
            t += proj * proj
        counts[d] = min(most, max(1, int(np.ceil(beta * np.sqrt(t)))))


@kernel
def gap_fill(grid: SamplingGrid, rate: RateParams, out: Extents, lists: CellLists,
             scratch: Scratch, covered, state, beta, most, order, first, last,
             stop_at) -> None:  # fmt: skip
    """Phase 2 of sampling: in each cell ``order[first .. last - 1]`` (rows of
    ``grid.cells``) not known to be covered, a
    jittered lattice of darts whose spacing is ``1 / beta`` of the local extent's radius
    along each grid direction (at most ``most`` darts a direction), so that no gap that
    wide stays uncovered. Neighbouring darts mostly fall in the same extent, so each is
    first tested against the extent that held the previous one, then against the ones
    that held its neighbours in the previous row and in the previous plane, before the
    extents of the cell's list that can reach the cell (:func:`._lists.gather_near`,
    once a cell, and each point accepted in it; which extent rejects a dart does not
    change the set)."""
    n, darts = state[N_POINTS], state[N_DARTS]
    nodes, cells, rows, strides = grid.blocks.nodes, grid.cells, grid.rows, grid.strides
    overlap = grid.blocks.overlap
    centers, minv, rb, slack = out.centers, out.minv, out.rb, rate.slack
    unit = out.unit
    heads, ids, balls, fill, nxt = lists.heads, lists.ids, lists.balls, lists.fill, lists.nxt
    of = lists.of  # (each cell's list: its brick's)
    pool = lists.state  # (read for each dart: taken out of the bundle once, as the others)
    rng = scratch.rng
    counts = np.empty(3, dtype=np.int64)
    prev = np.empty(most, dtype=np.int64)  # per w index: the extent of the previous row
    plane = np.empty((most, most), dtype=np.int64)  # per (v, w): that of the previous plane
    # a cell's darts at once, in lattice order (the loops over them vectorise): their
    # lattice offsets and their world positions
    lat = np.empty((3, most**3))
    cell_p = np.empty((3, most**3))
    p = np.empty(3)  # the dart's (a copy: a view of cell_p made per dart cost a reference count)
    links = scratch.links
    fields, jp, sp, gp, axes = grid.fields, scratch.jp, scratch.sp, scratch.gp, scratch.axes
    cell_boxes = grid.cell_boxes
    near_ids = np.empty(8 * CHUNK, dtype=np.int64)  # a cell's extents (gather_near)
    near_balls = np.empty((4, 8 * CHUNK))
    for idx in range(first, last):
        c = order[idx]
        if covered[c] or links[CONFLICT]:
            continue
        _fill_counts(c, fields, rows, strides, rate, beta, most, counts, jp, sp, gp, axes)
        g = cells[c]
        lid = of[g]
        spare = counts[0] * counts[1] * counts[2] + CHUNK  # (its points, and the padding)
        want = spare + 4 * CHUNK
        n_near = -1
        while n_near < 0:  # (room for the gathered extents, grown until they fit)
            if near_ids.size < want:
                near_ids = np.empty(2 * want, dtype=np.int64)
                near_balls = np.empty((4, 2 * want))
            n_near = gather_near(lid, cell_boxes[g], heads, ids, balls, fill, nxt, slack,
                                 near_ids, near_balls, near_ids.size - spare)  # fmt: skip
            want = 2 * near_ids.size
        row, si, sj = rows[c], strides[c, 0], strides[c, 1]
        x000, x100, x010, x110, x001, x101, x011, x111 = corners(nodes, row, si, sj, 0)
        y000, y100, y010, y110, y001, y101, y011, y111 = corners(nodes, row, si, sj, 1)
        z000, z100, z010, z110, z001, z101, z011, z111 = corners(nodes, row, si, sj, 2)
        n0, n1, m = counts[0], counts[1], counts[2]
        hint = -1
        prev[:] = -1
        plane[:, :] = -1
        total = n0 * n1 * m
        e = 0
        for a in range(n0):
            for b in range(n1):
                for d in range(m):
                    lat[0, e], lat[1, e], lat[2, e] = a, b, d
                    e += 1
        z0 = rng[0]  # the stream's next 3 total numbers, u v w a dart
        rng[0] = z0 + np.uint64(3 * total) * GOLDEN
        for e in range(total):  # as map_point maps them one by one
            u = (lat[0, e] + nth(z0, 3 * e)) / n0
            v = (lat[1, e] + nth(z0, 3 * e + 1)) / n1
            w = (lat[2, e] + nth(z0, 3 * e + 2)) / m
            x = cell_lerp(x000, x100, x010, x110, x001, x101, x011, x111, u, v, w)
            y = cell_lerp(y000, y100, y010, y110, y001, y101, y011, y111, u, v, w)
            z = cell_lerp(z000, z100, z010, z110, z001, z101, z011, z111, u, v, w)
            cell_p[0, e], cell_p[1, e], cell_p[2, e] = stored(x), stored(y), stored(z)
        e = 0
        for a in range(n0):
            for b in range(n1):
                for d in range(m):
                    if n >= stop_at or pool[OVERFLOWED]:
                        state[N_POINTS], state[N_DARTS] = n, darts
                        return
                    darts += 1
                    p[0], p[1], p[2] = cell_p[0, e], cell_p[1, e], cell_p[2, e]
                    e += 1
                    if hint >= 0 and inside(p, hint, centers, minv, rb, unit, slack):
                        hit = hint
                    elif prev[d] >= 0 and inside(p, prev[d], centers, minv, rb, unit, slack):
                        hit = prev[d]
                    elif plane[b, d] >= 0 and inside(p, plane[b, d], centers, minv, rb, unit,
                                                     slack):  # fmt: skip
                        hit = plane[b, d]
                    else:
                        hit = near_find(p, n_near, near_ids, near_balls, centers, minv, rb,
                                        unit, slack)  # fmt: skip
                    if hit < 0:
                        if overlap[g] and not _owned(grid, g, p, scratch):
                            continue  # another block's finer cell owns it
                        f = 3 * (e - 1)  # (e is the next dart's)
                        u = (a + nth(z0, f)) / n0
                        v = (b + nth(z0, f + 1)) / n1
                        w = (d + nth(z0, f + 2)) / m
                        _accept(c, u, v, w, n, p, grid, rate, out, lists, scratch)
                        add_near(n, balls, slack, n_near, near_ids, near_balls)
                        n_near += 1
                        hit = n
                        n += 1
                    hint = hit
                    prev[d] = hit
                    plane[b, d] = hit
    state[N_POINTS], state[N_DARTS] = n, darts


@parallel_kernel
def sample_phase(blocks, fields, cells, rows, strides, cell_boxes, block_boxes,
                 rate: RateParams, out: Extents, heads, ids, balls, fill, nxt, list_states,
                 of, slab_of, members, slab_rows, slab_first, active, pending, links, rngs, states,
                 stamps, queues, misses, covered, max_misses, passes, beta, most) -> None:  # fmt: skip
    """One phase of a parallel sampling: the slabs ``members`` side by side, each
    ``passes`` random passes over its active cells (``active[slab_first[s]:]``, the
    first ``states[s, N_ACTIVE]`` of them), or with ``passes`` 0 the gap filling of all
    its cells ``slab_rows[slab_first[s] : slab_first[s + 1]]`` (rows of ``cells``). The
    grid comes as the fields of a :class:`SamplingGrid` (numba's parallel loops take no
    nested tuple).

    Slab ``s`` takes its chunks from its part of the pool (``list_states[s]``, a
    :attr:`._lists.CellLists.state`), its random numbers from ``rngs[s]``, numbers its
    points from ``states[s, N_POINTS]`` up to ``states[s, LIMIT]``, and defers the list
    entries for its neighbours' cells to ``pending[s]`` (``links[s]``,
    :func:`._lists.register`); it stops early when it runs out of ids or chunks.
    ``stamps`` (threads, cells / 8 + 1) and ``queues`` (threads, 2 cells): each thread's
    list walk scratch (:func:`._lists.register`). Best
    called with numba's parallel chunk size 1, so that slabs go to threads one at a
    time as they come free.
    """
    abort = np.zeros(1, dtype=np.int64)  # (dart_passes: a slab that must start again)
    work = np.empty((stamps.shape[0], SCRATCH_ROW))  # each thread's scratch numbers
    for t in prange(members.shape[0]):
        s = members[t]
        me = get_thread_id()
        # every array the threads share, borrowed (no reference counts: their atomic
        # adds on one cache line from both threads; the arrays outlive the loop)
        grid = borrowed(SamplingGrid(blocks, fields, cells, rows, strides, cell_boxes,
                                     block_boxes))  # fmt: skip
        lists = borrowed(CellLists(heads, ids, balls, fill, nxt, list_states[s], of))
        scratch = borrowed(scratch_in(work[me], stamps[me], queues[me], slab_of, pending[s],
                                      links[s], rngs[s]))  # fmt: skip
        shared = borrowed(out)
        state = borrowed(states[s])
        limit = state[LIMIT]
        if state[N_POINTS] >= limit or lists.state[OVERFLOWED]:
            continue
        lo, hi = slab_first[s], slab_first[s + 1]
        if passes > 0:
            dart_passes(grid, rate, shared, lists, scratch, borrowed(misses),
                        borrowed(active[lo:hi]), borrowed(covered), state, max_misses, limit,
                        passes, borrowed(abort))  # fmt: skip
        else:
            gap_fill(grid, rate, shared, lists, scratch, borrowed(covered), state, beta, most,
                     borrowed(slab_rows[lo:hi]), 0, hi - lo, limit)  # fmt: skip


@parallel_kernel
def cell_stats(fields, rows, strides, rate: RateParams, cell_volume, beta, most) -> np.ndarray:
    """(C, 5) float64: per cell to sample, how many cells the local extent at its centre
    reaches along each lattice direction d (the range of the lattice coordinate d over
    the extent, to first order: the extent's semi-axes projected on the coordinate's
    world gradient, a row of the inverse Jacobian; where the grid's layers lie askew to
    the world axes this counts the layers the extent crosses), and the cell's volume
    over the extent's (its share of the predicted count, before the packing factor), and
    the darts the gap filling throws in it (:func:`gap_fill` with ``beta`` and
    ``most``, unless the cell is found covered), to plan the slabs of a parallel
    sampling (the grid's fields as in :class:`SamplingGrid`)."""
    n = rows.shape[0]
    out = np.empty((n, 5))
    chunks = (n + CELL_CHUNK - 1) // CELL_CHUNK
    for ch in prange(chunks):
        jp, sp, gp, axes = np.empty((3, 3)), np.empty(3), np.empty(3), np.empty((3, 3))
        counts = np.empty(3, dtype=np.int64)
        for c in range(ch * CELL_CHUNK, min(n, (ch + 1) * CELL_CHUNK)):
            _middle_extent(fields, rows, strides, c, rate, jp, sp, gp, axes)
            det = det3(jp)
            for d in range(3):
                if det == 0.0:
                    out[c, d] = np.inf
                    continue
                d1, d2 = (d + 1) % 3, (d + 2) % 3
                t = 0.0
                for a in range(3):
                    proj = 0.0  # axes[a] . grad(coordinate d)
                    for w in range(3):
                        w1, w2 = (w + 1) % 3, (w + 2) % 3
                        proj += axes[a, w] * (jp[w1, d1] * jp[w2, d2] - jp[w1, d2] * jp[w2, d1])
                    t += (proj / det) ** 2
                out[c, d] = np.sqrt(t)
            vol = 4.0 / 3.0 * np.pi
            for a in range(3):
                vol *= np.sqrt(axes[a, 0] ** 2 + axes[a, 1] ** 2 + axes[a, 2] ** 2)
            out[c, 3] = cell_volume[c] / vol
            _lattice_counts(jp, axes, beta, most, counts)
            out[c, 4] = counts[0] * counts[1] * counts[2]
    return out


@inline
def _middle_extent(fields, rows, strides, c, rate: RateParams, jp, sp, gp, axes) -> None:
    """The Jacobian (``jp``) and the local extent's axes (``axes``) at the middle of the
    cell at row ``c`` of ``rows`` (the per-cell loops' common start)."""
    interpolate_fields(fields, rows[c], strides[c, 0], strides[c, 1], 0.5, 0.5, 0.5, jp, sp, gp)
    local_extent(jp, sp, gp, rate, axes)


#: cells per chunk of the parallel per-cell loops below (fixed, so that their sums do
#: not depend on the number of threads)
CELL_CHUNK = 4096


@kernel
def extent_volume_integral(grid: SamplingGrid, rate: RateParams, cell_volume, scratch) -> float:
    """Sum over cells of (cell volume / extent volume at the cell centre): the number of
    extents that would tile the grid, to predict a point count for a given lambda (in
    parallel over fixed chunks of cells, their sums added in order)."""
    partial = _chunk_integrals(grid.fields, grid.rows, grid.strides, rate, cell_volume)
    total = 0.0
    for ch in range(partial.size):
        total += partial[ch]
    return total


@parallel_kernel
def _chunk_integrals(fields, rows, strides, rate: RateParams, cell_volume) -> np.ndarray:
    """Each chunk of cells' share of :func:`extent_volume_integral`."""
    n = rows.shape[0]
    chunks = (n + CELL_CHUNK - 1) // CELL_CHUNK
    partial = np.zeros(chunks)
    for ch in prange(chunks):
        jp, sp, gp, axes = np.empty((3, 3)), np.empty(3), np.empty(3), np.empty((3, 3))
        total = 0.0
        for c in range(ch * CELL_CHUNK, min(n, (ch + 1) * CELL_CHUNK)):
            _middle_extent(fields, rows, strides, c, rate, jp, sp, gp, axes)
            vol = 4.0 / 3.0 * np.pi
            for a in range(3):
                vol *= np.sqrt(axes[a, 0] ** 2 + axes[a, 1] ** 2 + axes[a, 2] ** 2)
            total += cell_volume[c] / vol
        partial[ch] = total
    return partial


@kernel
def cell_extent_radii(grid: SamplingGrid, rate: RateParams, scratch) -> np.ndarray:
    """(C,) float64: the bounding radius (longest semi-axis) of the local extent at the
    centre of each cell to sample, world units (in parallel over chunks of cells)."""
    return _extent_radii(grid.fields, grid.rows, grid.strides, rate)


@parallel_kernel
def _extent_radii(fields, rows, strides, rate: RateParams) -> np.ndarray:
    n = rows.shape[0]
    out = np.empty(n)
    chunks = (n + CELL_CHUNK - 1) // CELL_CHUNK
    for ch in prange(chunks):
        jp, sp, gp, axes = np.empty((3, 3)), np.empty(3), np.empty(3), np.empty((3, 3))
        for c in range(ch * CELL_CHUNK, min(n, (ch + 1) * CELL_CHUNK)):
            _middle_extent(fields, rows, strides, c, rate, jp, sp, gp, axes)
            big = 0.0
            for a in range(3):
                big = max(big, axes[a, 0] ** 2 + axes[a, 1] ** 2 + axes[a, 2] ** 2)
            out[c] = np.sqrt(big)
    return out
