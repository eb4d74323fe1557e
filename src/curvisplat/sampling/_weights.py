"""Numba kernels of the per-point kernel weights: each point's Shepard share of the
volume its extent covers, and the part of its kernel inside the grid (see :mod:`.weights`):
over points of the grid's cells shared by every extent holding them
(:func:`cell_shares`), and over each extent's own pattern points where it meets the
grid's boundary (:func:`point_weights`)."""

from __future__ import annotations

import numpy as np
from numba import prange

from .._bits import lowest_bit
from .._jit import inline, parallel_kernel
from ..geometry._blocks import finest_in, locate_elsewhere_in, walk_nodes
from ..geometry._bvh import STACK
from ..geometry._trilinear import cell_gradient, cell_lerp, corners, det3, map_frame, node_base
from ._lists import BALL, CHUNK, EMPTY, ball_box_hits, box_hits, sphere_map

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
#: cells per chunk of :func:`cell_shares`'s parallel loop, and the most points a cell
#: gets there
CELL_CHUNK, MOST_PER_CELL = 256, 1024
#: :func:`cell_shares` sums in fixed point, 2^-FIXED_BITS of an extent's volume a unit:
#: integer sums do not depend on their order, so neither do the weights on the threads
FIXED_BITS = 40
#: the steps of the R3 sequence (powers of the inverse of the plastic number): a
#: cell's points, evenly spread over its unit cube in computational space
R3 = (0.8191725133961645, 0.6710436067037893, 0.5497004779019703)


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
    """Gather list ``g`` (a brick's, :attr:`._lists.CellLists.of`) into the next chunks of the ring ``kept_*`` (balls in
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


@inline
def _spread(x):
    """The low 21 bits of ``x`` (uint64) spread to every third bit
    (:func:`..geometry.cells.morton_codes`' steps)."""
    x = x & np.uint64(0x1FFFFF)
    x = (x | (x << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
    x = (x | (x << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
    x = (x | (x << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
    x = (x | (x << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
    return (x | (x << np.uint64(2))) & np.uint64(0x1249249249249249)


@parallel_kernel
def order_keys(cells, blocks, code_bits, index_bits) -> np.ndarray:
    """(N,) int64 the sort keys of :func:`.weights._cell_order`: each point's block above
    the Morton code of its cell ``cells`` (N, 3) (:func:`..geometry.cells.morton_codes`,
    ``code_bits`` wide) above its index (``index_bits`` wide), in one pass (numpy's
    took 0.8 s at 5 M points, one thread)."""
    n = cells.shape[0]
    out = np.empty(n, dtype=np.int64)
    for e in prange(n):
        code = (
            _spread(np.uint64(cells[e, 0]))
            | _spread(np.uint64(cells[e, 1])) << np.uint64(1)
            | _spread(np.uint64(cells[e, 2])) << np.uint64(2)
        )
        key = np.int64(blocks[e]) << code_bits | np.int64(code)
        out[e] = key << index_bits | e
    return out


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
    of = lists.of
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
                lg = np.int64(of[g])  # the cell's list (its brick's)
                slot = np.int64((np.uint64(lg) * FIBONACCI) >> np.uint64(64 - CACHED_BITS))
                held = kept[slot, 1]
                if kept[slot, 0] != lg or (held >= 0 and owner[held] != lg):
                    _keep_list(lg, slot, lists, kept, ring, kept_ids, kept_balls, kept_fill,
                               owner)  # fmt: skip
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
                c = heads[lg] if held < 0 else EMPTY  # a list too long to keep (or empty)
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


@inline
def _meets_face(k, nodes, row, du, dv, centers, minv, radius, sphere) -> bool:
    """Can extent ``k`` meet the cell face whose corners are node rows ``row``, ``row``
    + ``du``, ``row`` + ``dv`` and ``row`` + ``du`` + ``dv``? The face lies in the convex
    hull of its corners, so if the box around the corners mapped to the extent's
    unit-ball coordinates misses the unit ball, so does the face."""
    lo0, lo1, lo2 = np.inf, np.inf, np.inf
    hi0, hi1, hi2 = -np.inf, -np.inf, -np.inf
    ball = sphere[k]
    r = sphere_map(k, radius) if ball else 0.0
    for corner in range(4):
        n = row + (corner & 1) * du + (corner >> 1) * dv
        dx = nodes[n, 0] - np.float64(centers[k, 0])
        dy = nodes[n, 1] - np.float64(centers[k, 1])
        dz = nodes[n, 2] - np.float64(centers[k, 2])
        if ball:
            u0, u1, u2 = r * dx, r * dy, r * dz
        else:
            u0 = minv[k, 0, 0] * dx + minv[k, 0, 1] * dy + minv[k, 0, 2] * dz
            u1 = minv[k, 1, 0] * dx + minv[k, 1, 1] * dy + minv[k, 1, 2] * dz
            u2 = minv[k, 2, 0] * dx + minv[k, 2, 1] * dy + minv[k, 2, 2] * dz
        lo0, hi0 = min(lo0, u0), max(hi0, u0)
        lo1, hi1 = min(lo1, u1), max(hi1, u1)
        lo2, hi2 = min(lo2, u2), max(hi2, u2)
    d2 = 0.0
    for lo, hi in ((lo0, hi0), (lo1, hi1), (lo2, hi2)):
        if lo > 0.0:
            d2 += lo * lo
        elif hi < 0.0:
            d2 += hi * hi
    return d2 < 1.0001


@inline
def corner_box(nodes, row, si, sj, box) -> None:
    """The box (6,) [lo x, y, z, hi x, y, z] of the cell whose corner (i, j, k) is node
    row ``row`` (its block's node strides ``si``, ``sj``) around its 8 corners: the cell
    lies in their convex hull."""
    for a in range(3):
        box[a], box[3 + a] = np.inf, -np.inf
    for corner in range(8):
        r = row + (corner & 1) * si + ((corner >> 1) & 1) * sj + ((corner >> 2) & 1)
        for a in range(3):
            box[a] = min(box[a], nodes[r, a])
            box[3 + a] = max(box[3 + a], nodes[r, a])


@inline
def ball_meets_box(balls, k, box) -> bool:
    """Does extent ``k``'s padded bounding ball (:attr:`._lists.CellLists.balls`) meet
    ``box`` (6,)? A brick's list holds the extents that can meet one of its cells: this
    keeps those of one cell (all of those that meet it, and few others)."""
    d2 = 0.0
    for a in range(3):
        x = np.float64(balls[k, a])
        d = max(box[a] - x, 0.0, x - box[3 + a])
        d2 += d * d
    r = np.float64(balls[k, 3])
    return d2 <= r * r


@parallel_kernel
def boundary_extents(blocks, lists, centers, minv, radius, sphere, near) -> None:
    """Mark in ``near`` (extents,) bool every extent that can meet a face of its block's
    lattice (:func:`_meets_face`, of the extents in the face's cell's list) or a blanked
    cell (those in its list): an extent marked by neither lies wholly in its block's
    valid cells (the lists hold every cell it meets, connected to its own,
    :mod:`._lists`; a path inside it from its centre to a point outside the block or in
    a blanked cell crosses such a face or cell first), so all of its kernel is inside
    the grid. ``centers``, ``minv``, ``radius`` and ``sphere`` as :func:`point_weights`
    reads them."""
    heads, ids, balls, fill, nxt, of = (
        lists.heads, lists.ids, lists.balls, lists.fill, lists.nxt, lists.of
    )  # fmt: skip
    lattice, offset, blanked = blocks.lattice, blocks.offset, blocks.blanked
    nodes, node_offset, dims = blocks.nodes, blocks.node_offset, blocks.dims
    for b in range(lattice.shape[0]):
        ni, nj, nk = lattice[b, 0], lattice[b, 1], lattice[b, 2]
        for ck in prange(nk):
            box = np.empty(6)
            for cj in range(nj):
                for ci in range(ni):
                    g = offset[b] + ci + ni * (cj + nj * ck)
                    if blanked[g]:
                        row, si, sj = node_base(node_offset, dims, b, ci, cj, ck)
                        corner_box(nodes, row, si, sj, box)
                        c = heads[of[g]]
                        while c != EMPTY:
                            for e in range(fill[c]):
                                k = ids[c, e]
                                if ball_meets_box(balls, k, box):  # (of the brick's)
                                    near[k] = True  # (the same value from every thread)
                            c = nxt[c]
                        continue
                    for face in range(6):
                        a, side = face >> 1, face & 1
                        at = ci if a == 0 else (cj if a == 1 else ck)
                        if at != (lattice[b, a] - 1 if side else 0):
                            continue
                        row, si, sj = node_base(node_offset, dims, b, ci + side * (a == 0),
                                                cj + side * (a == 1), ck + side * (a == 2))  # fmt: skip
                        # the face's two other directions' node strides
                        du = sj if a == 0 else (np.int64(1) if a == 1 else si)
                        dv = np.int64(1) if a == 0 else (si if a == 1 else sj)
                        c = heads[of[g]]
                        while c != EMPTY:
                            for e in range(fill[c]):
                                k = ids[c, e]
                                if not near[k] and _meets_face(k, nodes, row, du, dv, centers,
                                                               minv, radius, sphere):  # fmt: skip
                                    near[k] = True
                            c = nxt[c]


@inline
def _mix(x):
    """splitmix64's finaliser of a uint64: a cell's seed."""
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@inline
def cell_key(bits, row, seed):
    """A cell's key for its points (:func:`cell_points`): a hash of the bits of its first
    node's coordinates (``bits`` (nodes, 3) uint64, the nodes' float64 bits; ``row`` the
    node) and ``seed``, so that a cell gets the same points however the blocks are
    numbered (a part of a grid weighed apart, on a cluster, as in the whole)."""
    x = _mix(bits[row, 0] ^ np.uint64(seed))
    x = _mix(x ^ bits[row, 1])
    return _mix(x ^ bits[row, 2])


@inline
def cell_points(key, count, out) -> None:
    """The offsets (count, 3) of the ``count`` points of the cell of ``key`` (:func:`cell_key`)
    in its unit cube, into ``out``: point m at the cell's start plus m + 1 steps of
    :data:`R3`, modulo 1."""
    for a in range(3):
        x = _mix(key + np.uint64(a) * FIBONACCI)
        start = np.float64(x >> np.uint64(11)) * (1.0 / 9007199254740992.0)  # [0, 1)
        for m in range(count):
            y = start + (m + 1) * R3[a]
            out[m, a] = y - np.floor(y)


@inline
def _gather_list(lg, box, heads, ids, balls, fill, nxt, centers, minv, radius, sphere, inverse,
                 cand, kid, maps, inv, spheres) -> int:  # fmt: skip
    """The extents of list ``lg`` (a cell's brick's) whose balls meet the cell's box
    ``box`` (6,) (:func:`corner_box`; their ids into ``cand`` first), gathered for
    :func:`cell_shares`, the spheres first, then the ellipsoids, each padded to a
    multiple of CHUNK with extents no point is in: the extents' ids into ``kid``, one
    over their volumes (``inverse``) into ``inv``, their centres into rows 0-2 of
    ``maps`` (12, cap), then a sphere's r / r^2 (:func:`._lists.sphere_map`) into row 3,
    an ellipsoid's unit-ball map row by row into rows 3-11. Returns the number of
    columns, and the spheres' (padded) in ``spheres[0]`` and the largest of ``inv`` in
    ``spheres[1]``."""
    n = 0
    c = heads[lg]
    while c != EMPTY:
        hits = ball_box_hits(ids, balls, fill, c, box[0], box[1], box[2], box[3], box[4],
                             box[5], 1.0)  # fmt: skip
        while hits:  # the hits in slot order (_bits)
            cand[n] = ids[c, lowest_bit(hits)]
            hits &= hits - 1
            n += 1
        c = nxt[c]
    m = 0
    most = 0.0
    for ellipsoids in range(2):
        for t in range(n):
            k = cand[t]
            if sphere[k] == (ellipsoids == 1):
                continue
            kid[m] = k
            for a in range(3):
                maps[a, m] = np.float64(centers[k, a])
            if ellipsoids:
                for a in range(3):
                    for b in range(3):
                        maps[3 + 3 * a + b, m] = minv[k, a, b]
            else:
                maps[3, m] = sphere_map(k, radius)
            inv[m] = inverse[k]
            most = max(most, inv[m])
            m += 1
        while m % CHUNK:
            for a in range(12):
                maps[a, m] = 1e30 if a < 3 else (1.0 if a % 4 == 3 else 0.0)
            kid[m] = -1
            inv[m] = 0.0
            m += 1
        if not ellipsoids:
            spheres[0] = m
    spheres[1] = most
    return m


@inline
def _held_by_sphere(maps, lo, x, y, z, r2) -> int:
    """:func:`_held_by` of columns of spheres (their maps' diagonal in row 3)."""
    hits = 0
    for e in range(CHUNK):
        j = lo + e
        m = maps[3, j]
        dx = m * (x - maps[0, j])
        dy = m * (y - maps[1, j])
        dz = m * (z - maps[2, j])
        d = dx * dx + dy * dy + dz * dz
        r2[j] = d
        hits |= np.int64(d < 1.0) << e
    return hits


@inline
def _held_by(maps, lo, x, y, z, r2) -> int:
    """The extents of columns lo, ..., lo + CHUNK - 1 of ``maps`` (:func:`_gather_list`)
    that hold (x, y, z): bit e set for column lo + e, their squared unit-ball radii into
    ``r2``. Free of branches, so that the compiler computes them in vector lanes."""
    hits = 0
    for e in range(CHUNK):
        j = lo + e
        dx = x - maps[0, j]
        dy = y - maps[1, j]
        dz = z - maps[2, j]
        u0 = maps[3, j] * dx + maps[4, j] * dy + maps[5, j] * dz
        u1 = maps[6, j] * dx + maps[7, j] * dy + maps[8, j] * dz
        u2 = maps[9, j] * dx + maps[10, j] * dy + maps[11, j] * dz
        d = u0 * u0 + u1 * u1 + u2 * u2
        r2[j] = d
        hits |= np.int64(d < 1.0) << e
    return hits


@parallel_kernel
def cell_shares(blocks, bits, centers, minv, radius, sphere, inverse, near, lists, samples, seed,
                gaussian, sigma, shares, owned, counts):  # fmt: skip
    """Each valid cell's points (:func:`cell_points`), shared among the extents that
    hold them (the cells brick by brick, :attr:`._lists.CellLists.of`): for each extent
    not ``near`` (:func:`boundary_extents`), the sums over the
    points it holds of the point's Shepard share h_k / sum_j h_j times the volume the
    point stands for, and of the kernel's value times that volume, both times
    ``inverse`` (N,), one over the extent's volume, in fixed point (:data:`FIXED_BITS`), and the points' count, into the calling thread's
    lane's row of ``shares``, ``owned`` (T, N) int64 and ``counts`` (T, N) int32: T
    lanes, each run by one thread, take every T-th chunk of cells, so no two threads add
    to one row.

    A cell of volume V whose list's smallest extent has volume v gets ``samples`` V / v
    points (at least 1, at most :data:`MOST_PER_CELL`), each standing for its part
    |det J| / count of the cell's volume (J the trilinear map's Jacobian there). A point
    in a cell another block's finer cell overlaps belongs to the finest cell holding it
    (as :func:`..geometry._blocks.locate` finds it), and is that cell's (``blocks`` needs
    its tree; ``bits`` its nodes' float64 bits as uint64, :func:`cell_key`). ``centers`` (N, 3) float32 or float64, ``minv`` (N, 3, 3), ``radius`` and
    ``sphere`` (N,) as :func:`point_weights` reads them."""
    heads, ids, balls, fill, nxt = lists.heads, lists.ids, lists.balls, lists.fill, lists.nxt
    nodes, node_offset, dims, lattice = (
        blocks.nodes,
        blocks.node_offset,
        blocks.dims,
        blocks.lattice,
    )
    offset, blanked, overlap, cell_volume = (
        blocks.offset,
        blocks.blanked,
        blocks.overlap,
        blocks.volume,
    )
    scale = np.float64(np.int64(1) << FIXED_BITS)
    # the cells brick by brick (a list's cells one after another: its extents in cache):
    # slot 8 l + w is cell w (i + 2 j + 4 k within the brick) of list l's brick, if any
    n_blocks = lattice.shape[0]
    bricks = np.empty((n_blocks, 3), dtype=np.int64)
    first_brick = np.zeros(n_blocks + 1, dtype=np.int64)
    for b in range(n_blocks):
        for a in range(3):
            bricks[b, a] = (lattice[b, a] + 1) >> 1
        first_brick[b + 1] = first_brick[b] + bricks[b, 0] * bricks[b, 1] * bricks[b, 2]
    slots = 8 * heads.size
    chunks = (slots + CELL_CHUNK - 1) // CELL_CHUNK
    lanes = shares.shape[0]
    longest = 0  # the most chunks in a list
    for lg in range(heads.size):
        m = 0
        c = heads[lg]
        while c != EMPTY:
            m += 1
            c = nxt[c]
        longest = max(longest, m)
    for t in prange(lanes):  # lane t: chunks t, t + T, ... (each lane one thread's)
        cap = 256
        kid = np.empty(cap, dtype=np.int64)
        cand = np.empty(cap, dtype=np.int64)
        maps = np.empty((12, cap))
        inv = np.empty(cap)
        r2 = np.empty(cap)
        v = np.empty(cap)
        masks = np.empty(cap // CHUNK, dtype=np.int64)
        offsets = np.empty((MOST_PER_CELL, 3))
        split = np.empty(2)
        p = np.empty(3)
        jac = np.empty((3, 3))
        uvw = np.empty(3)
        q = np.empty(3)
        stack = np.empty((3, STACK), dtype=np.int64)
        box = np.empty(6)
        for ch in range(t, chunks, lanes):
            for slot in range(ch * CELL_CHUNK, min(slots, (ch + 1) * CELL_CHUNK)):
                lg, w = slot >> 3, slot & 7
                if heads[lg] == EMPTY:
                    continue
                b = np.searchsorted(first_brick, lg, side="right") - 1
                at = lg - first_brick[b]
                ni, nj = lattice[b, 0], lattice[b, 1]
                ci = 2 * (at % bricks[b, 0]) + (w & 1)
                cj = 2 * ((at // bricks[b, 0]) % bricks[b, 1]) + ((w >> 1) & 1)
                ck = 2 * (at // (bricks[b, 0] * bricks[b, 1])) + (w >> 2)
                if ci >= ni or cj >= nj or ck >= lattice[b, 2]:
                    continue
                g = offset[b] + ci + ni * (cj + nj * ck)
                if blanked[g]:
                    continue
                m = 2 * CHUNK + CHUNK * longest  # (room for both paddings)
                if m > cap:
                    cap = 2 * m
                    kid = np.empty(cap, dtype=np.int64)
                    cand = np.empty(cap, dtype=np.int64)
                    maps = np.empty((12, cap))
                    inv = np.empty(cap)
                    r2 = np.empty(cap)
                    v = np.empty(cap)
                    masks = np.empty(cap // CHUNK, dtype=np.int64)
                row, si, sj = node_base(node_offset, dims, b, ci, cj, ck)
                corner_box(nodes, row, si, sj, box)
                m = _gather_list(lg, box, heads, ids, balls, fill, nxt, centers, minv, radius,
                                 sphere, inverse, cand, kid, maps, inv, split)  # fmt: skip
                if m == 0:
                    continue  # (no extent of the brick's list reaches the cell)
                first = np.int64(split[0]) // CHUNK  # the first group of ellipsoids
                count = int(np.ceil(samples * cell_volume[g] * split[1]))
                count = min(max(count, 1), MOST_PER_CELL)
                cell_points(cell_key(bits, row, seed), count, offsets)
                groups = m // CHUNK
                # the cell's corners once (:func:`map_frame`'s map, without a call and its
                # reference counts at each point)
                x0, x1, x2, x3, x4, x5, x6, x7 = corners(nodes, row, si, sj, 0)
                y0, y1, y2, y3, y4, y5, y6, y7 = corners(nodes, row, si, sj, 1)
                z0, z1, z2, z3, z4, z5, z6, z7 = corners(nodes, row, si, sj, 2)
                for s in range(count):
                    u0, u1, u2 = offsets[s, 0], offsets[s, 1], offsets[s, 2]
                    x = cell_lerp(x0, x1, x2, x3, x4, x5, x6, x7, u0, u1, u2)
                    y = cell_lerp(y0, y1, y2, y3, y4, y5, y6, y7, u0, u1, u2)
                    z = cell_lerp(z0, z1, z2, z3, z4, z5, z6, z7, u0, u1, u2)
                    if overlap[g]:
                        p[0], p[1], p[2] = x, y, z
                        if finest_in(blocks, p, cell_volume[g], b, b, uvw, q, jac, stack) >= 0:
                            continue  # a finer cell of another block holds it
                    a0, a1, a2 = cell_gradient(x0, x1, x2, x3, x4, x5, x6, x7, u0, u1, u2)
                    b0, b1, b2 = cell_gradient(y0, y1, y2, y3, y4, y5, y6, y7, u0, u1, u2)
                    c0, c1, c2 = cell_gradient(z0, z1, z2, z3, z4, z5, z6, z7, u0, u1, u2)
                    det = (
                        a0 * (b1 * c2 - b2 * c1)
                        - a1 * (b0 * c2 - b2 * c0)
                        + a2 * (b0 * c1 - b1 * c0)
                    )
                    dv = abs(det) / count
                    total = 0.0
                    for gr in range(groups):
                        if gr < first:
                            hits = _held_by_sphere(maps, gr * CHUNK, x, y, z, r2)
                        else:
                            hits = _held_by(maps, gr * CHUNK, x, y, z, r2)
                        masks[gr] = hits
                        while hits:
                            e = gr * CHUNK + lowest_bit(hits)
                            hits &= hits - 1
                            h = kernel_profile(r2[e], gaussian, sigma)
                            v[e] = h
                            total += h
                    if total <= 0.0:
                        continue
                    for gr in range(groups):
                        hits = masks[gr]
                        while hits:
                            e = gr * CHUNK + lowest_bit(hits)
                            hits &= hits - 1
                            k = kid[e]
                            if not near[k]:
                                part = dv * inv[e] * scale
                                shares[t, k] += np.int64(v[e] / total * part + 0.5)
                                owned[t, k] += np.int64(v[e] * part + 0.5)
                                counts[t, k] += 1
