"""Numba kernels of Poisson sphere/ellipsoid sampling. Plain arrays in, plain arrays out.

Extents are stored as in :mod:`._hash` (centre, unit-ball map ``minv``, bounding radius)
plus the half widths of their axis-aligned bounding boxes.

Which extents can hold a dart? Darts fall in a known lattice cell, so every accepted
extent is entered in the list of each lattice cell whose bounding box meets its own
bounding box, found by a breadth-first walk over the 26 lattice neighbours from the
extent's own cell. A dart is tested against its cell's list only. Lists are chains of
16-slot chunks holding the extents' ids and, contiguous beside them, their centres and
padded half widths, so most extents are ruled out without leaving the chunk.

The walk finds every cell that meets the extent as long as the cells it overlaps are
connected in the lattice, which holds unless an extent reaches across a seam where the
grid touches itself (an O-grid's cut) or across a solid body thinner than the extent.
``SplatSet.poisson_violations`` checks the result independently with a spatial hash.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._hash import _inside

EMPTY = -1
CHUNK = 16


@njit(cache=True, inline="always")
def _cell_position(i, j, k, u, v, w, points, p) -> None:
    """Trilinear map of (u, v, w) in cell (i, j, k) to the world position ``p``."""
    u0, v0, w0 = 1.0 - u, 1.0 - v, 1.0 - w
    for a in range(3):
        p[a] = w0 * (
            v0 * (u0 * points[i, j, k, a] + u * points[i + 1, j, k, a])
            + v * (u0 * points[i, j + 1, k, a] + u * points[i + 1, j + 1, k, a])
        ) + w * (
            v0 * (u0 * points[i, j, k + 1, a] + u * points[i + 1, j, k + 1, a])
            + v * (u0 * points[i, j + 1, k + 1, a] + u * points[i + 1, j + 1, k + 1, a])
        )


@njit(cache=True)
def _cell_interp(
    i: int,
    j: int,
    k: int,
    u: float,
    v: float,
    w: float,
    points: np.ndarray,
    jac: np.ndarray,
    size: np.ndarray,
    sigma: np.ndarray,
    scalar: np.ndarray,
    p: np.ndarray,
    jp: np.ndarray,
    sp: np.ndarray,
    gp: np.ndarray,
) -> float:
    """Trilinear interpolation of position, Jacobian, grid size, variance and scalar."""
    p[:] = 0.0
    jp[:, :] = 0.0
    sp[:] = 0.0
    gp[:] = 0.0
    val = 0.0
    for c in range(8):
        di = c & 1
        dj = (c >> 1) & 1
        dk = (c >> 2) & 1
        wt = (u if di else 1.0 - u) * (v if dj else 1.0 - v) * (w if dk else 1.0 - w)
        ii, jj, kk = i + di, j + dj, k + dk
        for a in range(3):
            p[a] += wt * points[ii, jj, kk, a]
            sp[a] += wt * size[ii, jj, kk, a]
            gp[a] += wt * sigma[ii, jj, kk, a]
            for b in range(3):
                jp[a, b] += wt * jac[ii, jj, kk, a, b]
        val += wt * scalar[ii, jj, kk]
    return val


@njit(cache=True)
def _rate_factor(sig: float, nubar: float, linear: bool) -> float:
    """How much a fast-varying scalar raises the sampling rate (section 2)."""
    if nubar <= 0.0 or sig <= nubar:
        return 1.0
    x = sig / nubar
    return x if linear else np.sqrt(x)


@njit(cache=True)
def _unit(v: np.ndarray) -> float:
    n = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n > 0.0:
        v /= n
    return n


@njit(cache=True, inline="always")
def _cross(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def _any_perpendicular(a: np.ndarray, out: np.ndarray) -> None:
    """A unit vector perpendicular to the unit vector ``a``."""
    t = np.zeros(3)
    t[0 if abs(a[0]) < 0.9 else 1] = 1.0
    _cross(a, t, out)
    _unit(out)


@njit(cache=True)
def local_extent(
    jp: np.ndarray,
    sp: np.ndarray,
    gp: np.ndarray,
    lam: float,
    nubar: float,
    linear: bool,
    ratio_threshold: float,
    rmin: float,
    axes: np.ndarray,
) -> bool:
    """Sphere or ellipsoid at a point (sections 2-3). Writes ``axes`` (3, 3), row a the
    a-th semi-axis vector; returns True for a sphere (then all rows have the radius)."""
    big_r = np.empty(3)
    for d in range(3):
        rate = lam * _rate_factor(gp[d], nubar, linear) / max(sp[d], rmin)
        big_r[d] = max(1.0 / rate, rmin)
    rmax_, rmin_ = big_r.max(), big_r.min()
    if rmax_ <= ratio_threshold * rmin_:
        axes[:, :] = 0.0
        for d in range(3):
            axes[d, d] = rmin_
        return True
    # the dimensions by decreasing radius (three elements: sort by hand)
    o0, o1, o2 = 0, 1, 2
    if big_r[o1] > big_r[o0]:
        o0, o1 = o1, o0
    if big_r[o2] > big_r[o1]:
        o1, o2 = o2, o1
        if big_r[o1] > big_r[o0]:
            o0, o1 = o1, o0
    order = (o0, o1, o2)
    a1 = np.empty(3)
    a2 = np.empty(3)
    a3 = np.empty(3)
    for r in range(3):
        a1[r] = jp[r, o0]
        a2[r] = jp[r, o1]
    if _unit(a1) == 0.0:
        a1[:] = 0.0
        a1[o0] = 1.0
    dot = a2[0] * a1[0] + a2[1] * a1[1] + a2[2] * a1[2]
    for r in range(3):
        a2[r] -= dot * a1[r]
    if _unit(a2) == 0.0:
        _any_perpendicular(a1, a2)
    _cross(a1, a2, a3)
    _unit(a3)
    for c in range(3):  # loops, not array expressions: much quicker to compile
        axes[0, c] = big_r[order[0]] * a1[c]
        axes[1, c] = big_r[order[1]] * a2[c]
        axes[2, c] = big_r[order[2]] * a3[c]
    return False


@njit(cache=True)
def _store(
    n: int,
    p: np.ndarray,
    axes: np.ndarray,
    sphere: bool,
    centers: np.ndarray,
    minv: np.ndarray,
    rb: np.ndarray,
    all_axes: np.ndarray,
    is_sphere: np.ndarray,
    half: np.ndarray,
) -> None:
    """Store extent ``n``: centre, axes, unit-ball map, bounding radius, and the half
    widths of its axis-aligned bounding box."""
    for a in range(3):
        centers[n, a] = p[a]
        for b in range(3):
            all_axes[n, a, b] = axes[a, b]
    is_sphere[n] = sphere
    big = 0.0
    for a in range(3):
        l2 = axes[a, 0] ** 2 + axes[a, 1] ** 2 + axes[a, 2] ** 2
        big = max(big, l2)
        for b in range(3):
            minv[n, a, b] = axes[a, b] / l2
    rb[n] = np.sqrt(big)
    for b in range(3):
        half[n, b] = np.sqrt(axes[0, b] ** 2 + axes[1, b] ** 2 + axes[2, b] ** 2)


# ------------------------------------------------------------------ per-cell lists


def new_lists(n_lattice_cells: int, n_chunks: int) -> tuple:
    """Empty per-cell lists.

    Returns ``(heads, ids, boxes, fill, nxt, state)``: the newest chunk of each lattice
    cell (n_cells,), chunk slots (n_chunks, CHUNK) of extent ids and (n_chunks, CHUNK, 6)
    float32 boxes (centre, padded half widths), slots used per chunk, the older chunk
    each links to, and int64 [chunks used, overflowed, walk stamp base].
    """
    return (
        np.full(n_lattice_cells, EMPTY, dtype=np.int32),
        np.full((n_chunks, CHUNK), EMPTY, dtype=np.int32),
        np.zeros((n_chunks, CHUNK, 6), dtype=np.float32),
        np.zeros(n_chunks, dtype=np.int32),
        np.full(n_chunks, EMPTY, dtype=np.int32),
        np.zeros(3, dtype=np.int64),
    )


@njit(cache=True, inline="always")
def _list_add(lid: int, k: int, centers: np.ndarray, half: np.ndarray, lists: tuple) -> None:
    heads, ids, boxes, fill, nxt, state = lists
    h = heads[lid]
    if h == EMPTY or fill[h] == CHUNK:
        if state[0] >= ids.shape[0]:
            state[1] = 1  # out of chunks: the caller grows the pool and starts again
            return
        c = state[0]
        state[0] += 1
        nxt[c] = h
        heads[lid] = c
        h = c
    e = fill[h]
    fill[h] = e + 1
    ids[h, e] = k
    for a in range(3):
        boxes[h, e, a] = centers[k, a]
        # padded against the float32 rounding of the centre (half an ulp, 6e-8 of it)
        # and of the half width itself
        boxes[h, e, 3 + a] = half[k, a] * 1.001 + abs(centers[k, a]) * 2.5e-7 + 1e-30


@njit(cache=True, inline="always")
def _list_find(p, lid, centers, minv, rb, lists, slack) -> int:
    """An extent in cell ``lid``'s list that holds ``p`` (grown by ``slack``), or -1."""
    heads, ids, boxes, fill, nxt, _ = lists
    x, y, z = p[0], p[1], p[2]
    h = heads[lid]
    while h != EMPTY:
        for e in range(fill[h]):
            if (
                abs(x - boxes[h, e, 0]) < boxes[h, e, 3] * slack
                and abs(y - boxes[h, e, 1]) < boxes[h, e, 4] * slack
                and abs(z - boxes[h, e, 2]) < boxes[h, e, 5] * slack
            ):
                k = ids[h, e]
                if _inside(p, k, centers, minv, rb, slack):
                    return k
        h = nxt[h]
    return -1


@njit(cache=True, inline="always")
def _meets(k, nb, centers, minv, half, cell_boxes, points, lattice) -> bool:
    """Can extent ``k`` overlap lattice cell ``nb``? First the two bounding boxes; then
    the cell's 8 corners mapped to the extent's unit-ball coordinates: the cell lies in
    the convex hull of its corners, so if the box around the mapped corners misses the
    unit ball, so does the cell."""
    for a in range(3):
        if (
            centers[k, a] + half[k, a] < cell_boxes[nb, a]
            or centers[k, a] - half[k, a] > cell_boxes[nb, 3 + a]
        ):
            return False
    ni, nj = lattice[0], lattice[1]
    i = nb % ni
    j = (nb // ni) % nj
    kk = nb // (ni * nj)
    lo0, lo1, lo2 = np.inf, np.inf, np.inf
    hi0, hi1, hi2 = -np.inf, -np.inf, -np.inf
    for corner in range(8):
        ii = i + (corner & 1)
        jj = j + ((corner >> 1) & 1)
        kc = kk + ((corner >> 2) & 1)
        dx = points[ii, jj, kc, 0] - centers[k, 0]
        dy = points[ii, jj, kc, 1] - centers[k, 1]
        dz = points[ii, jj, kc, 2] - centers[k, 2]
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


@njit(cache=True)
def _register(
    k, lid, centers, minv, half, cell_boxes, points, lattice, lists, stamp, queue
) -> None:
    """Enter extent ``k`` in lattice cell ``lid`` and every cell connected to it that the
    extent can overlap (breadth-first over the 6 face neighbours, :func:`_meets`).

    Face neighbours suffice: the cells a convex extent overlaps are joined by paths
    inside it, and a path can always cross from cell to cell through a face rather than
    an edge or a corner (those are of measure zero); the cells only the edge and corner
    neighbours would add are ones :func:`_meets` admits without any overlap, which no
    coverage test can hit.
    """
    ni, nj, nk = lattice[0], lattice[1], lattice[2]
    queue[0] = lid
    stamp[lid] = k
    head, tail = 0, 1
    while head < tail:
        cur = queue[head]
        head += 1
        _list_add(cur, k, centers, half, lists)
        ci = cur % ni
        cj = (cur // ni) % nj
        ck = cur // (ni * nj)
        for face in range(6):
            a, step = face >> 1, 2 * (face & 1) - 1
            if a == 0:
                if not 0 <= ci + step < ni:
                    continue
                nb = cur + step
            elif a == 1:
                if not 0 <= cj + step < nj:
                    continue
                nb = cur + step * ni
            else:
                if not 0 <= ck + step < nk:
                    continue
                nb = cur + step * ni * nj
            if stamp[nb] == k:
                continue
            stamp[nb] = k
            if _meets(k, nb, centers, minv, half, cell_boxes, points, lattice):
                queue[tail] = nb
                tail += 1


@njit(cache=True)
def build_lists(centers, minv, half, start, cell_boxes, points, lattice, lists) -> None:
    """Enter every extent of a finished set in the per-cell lists, as sampling does;
    ``start[k]`` is the lattice id of the cell holding extent k's centre."""
    n_cells = cell_boxes.shape[0]
    stamp = np.full(n_cells, EMPTY, dtype=np.int32)
    queue = np.empty(n_cells, dtype=np.int64)
    for k in range(centers.shape[0]):
        _register(
            k, start[k], centers, minv, half, cell_boxes, points, lattice, lists, stamp, queue
        )


@njit(cache=True, inline="always")
def kernel_profile(r2, gaussian, sigma):
    """The reconstruction kernel at squared unit-ball radius ``r2`` < 1 (its value at the
    centre 1): the Gaussian of ``sigma`` (unit-ball radii) or the tent 1 - r."""
    return np.exp(-r2 / (2.0 * sigma * sigma)) if gaussian else 1.0 - np.sqrt(r2)


@njit(cache=True, parallel=True)
def owned_fractions(
    centers, minv, lists, pattern_lid, pattern_pts, gaussian, sigma, visit
) -> np.ndarray:
    """Per extent, the mean over its pattern points (N, S, 3) of its Shepard share
    h_i / sum_j h_j (h the kernel of unit-ball radius), the extents holding a point
    taken from its cell's list; points with ``pattern_lid`` -1 (outside) own nothing.
    ``visit`` (N,): the order to take the extents in (by cell, so that neighbours in
    it read the same lists from cache)."""
    heads, ids, boxes, fill, nxt, _ = lists
    n, ns = pattern_lid.shape[0], pattern_lid.shape[1]
    out = np.zeros(n)
    for t in prange(n):
        i = visit[t]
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
                        if k == i:
                            own = v
                h = nxt[h]
            if total > 0.0:
                acc += own / total
        out[i] = acc / ns
    return out


# ------------------------------------------------------------------ dart throwing


@njit(cache=True)
def seed_rng(seed: int) -> None:
    """Seed numba's generator (one state per thread; the dart kernels run serially)."""
    np.random.seed(seed)


@njit(cache=True)
def _accept(c, u, v, w, n, p, grid, params, out, lists, scratch) -> None:
    """Store the dart at (u, v, w) of cell ``cells[c]`` (world position ``p``, outside
    every extent) as point ``n`` with its extent, and enter it in the cell lists."""
    points, jac, size, sigma, scalar, cells, cell_boxes, lattice = grid
    lam, nubar, linear, ratio_threshold, rmin, _ = params
    centers, minv, rb, all_axes, is_sphere, values, comp_cell, comp_uvw, half = out
    q, jp, sp, gp, axes, stamp, queue = scratch
    i, j, k = cells[c, 0], cells[c, 1], cells[c, 2]
    val = _cell_interp(i, j, k, u, v, w, points, jac, size, sigma, scalar, q, jp, sp, gp)
    sphere = local_extent(jp, sp, gp, lam, nubar, linear, ratio_threshold, rmin, axes)
    _store(n, p, axes, sphere, centers, minv, rb, all_axes, is_sphere, half)
    values[n] = val
    comp_cell[n, 0] = i
    comp_cell[n, 1] = j
    comp_cell[n, 2] = k
    comp_uvw[n, 0] = u
    comp_uvw[n, 1] = v
    comp_uvw[n, 2] = w
    lid = i + lattice[0] * (j + lattice[1] * k)
    _register(n, lid, centers, minv, half, cell_boxes, points, lattice, lists, stamp, queue)


@njit(cache=True, inline="always")
def _covering(p, lid, hint, centers, minv, rb, lists, slack) -> int:
    """An extent holding ``p`` (the hint first, then cell ``lid``'s list), or -1."""
    if hint >= 0 and _inside(p, hint, centers, minv, rb, slack):
        return hint
    return _list_find(p, lid, centers, minv, rb, lists, slack)


@njit(cache=True, inline="always")
def _cell_within(c: int, k: int, grid, out, q) -> bool:
    """Do all 8 corners of cell ``c`` lie well inside extent ``k`` (shrunk by 3 % so a
    slightly curved cell between them is covered too)?"""
    points, cells = grid[0], grid[5]
    centers, minv, rb = out[0], out[1], out[2]
    for corner in range(8):
        for a in range(3):
            q[a] = points[
                cells[c, 0] + (corner & 1),
                cells[c, 1] + ((corner >> 1) & 1),
                cells[c, 2] + ((corner >> 2) & 1),
                a,
            ]
        if not _inside(q, k, centers, minv, rb, 0.97):
            return False
    return True


def new_scratch(n_lattice_cells: int) -> tuple:
    """Work arrays of one dart: position, Jacobian, size, variance, axes, walk stamps
    and queue."""
    return (
        np.empty(3),
        np.empty((3, 3)),
        np.empty(3),
        np.empty(3),
        np.empty((3, 3)),
        np.full(n_lattice_cells, EMPTY, dtype=np.int32),
        np.empty(n_lattice_cells, dtype=np.int64),
    )


@njit(cache=True)
def dart_passes(
    grid,
    params,
    out,
    lists,
    scratch,
    misses,
    active,
    covered,
    state,
    max_misses,
    stop_at,
    max_passes,
) -> None:
    """Phase 1 of sampling (section 4): passes over the active cells in a random order,
    one uniform dart in (u, v, w) per cell. A cell retires after ``max_misses``
    consecutive misses, or at once when a dart's covering extent holds the whole cell
    (then ``covered[c]`` is set).

    ``state`` is int64 [points, darts, active cells], updated in place; runs at most
    ``max_passes`` passes and stops when ``stop_at`` points are held or the lists
    overflow.
    """
    n, darts, n_active = state[0], state[1], state[2]
    points, cells, lattice = grid[0], grid[5], grid[7]
    centers, minv, rb = out[0], out[1], out[2]
    slack = params[5]
    q = np.empty(3)
    p = np.empty(3)
    for _ in range(max_passes):
        if n_active == 0 or n >= stop_at or lists[5][1]:
            break
        for a in range(n_active - 1, 0, -1):  # Fisher-Yates shuffle
            b = np.random.randint(0, a + 1)
            active[a], active[b] = active[b], active[a]
        keep = 0
        for a in range(n_active):
            c = active[a]
            if n >= stop_at:
                active[keep] = c
                keep += 1
                continue
            darts += 1
            u, v, w = np.random.random(), np.random.random(), np.random.random()
            i, j, k = cells[c, 0], cells[c, 1], cells[c, 2]
            _cell_position(i, j, k, u, v, w, points, p)
            hit = _covering(
                p, i + lattice[0] * (j + lattice[1] * k), -1, centers, minv, rb, lists, slack
            )
            if hit < 0:
                _accept(c, u, v, w, n, p, grid, params, out, lists, scratch)
                n += 1
                misses[c] = 0
            else:
                misses[c] += 1
                if _cell_within(c, hit, grid, out, q):
                    covered[c] = True
                    continue
            if misses[c] < max_misses:
                active[keep] = c
                keep += 1
        n_active = keep
    state[0], state[1], state[2] = n, darts, n_active


@njit(cache=True)
def _centre_extent(c, grid, params, scratch) -> None:
    """The Jacobian (``scratch[1]``) and the local extent's axes (``scratch[4]``) at the
    centre of cell ``c``."""
    points, jac, size, sigma, scalar, cells = grid[0], grid[1], grid[2], grid[3], grid[4], grid[5]
    lam, nubar, linear, ratio_threshold, rmin = (
        params[0],
        params[1],
        params[2],
        params[3],
        params[4],
    )
    p, jp, sp, gp, axes = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4]
    _cell_interp(
        cells[c, 0], cells[c, 1], cells[c, 2], 0.5, 0.5, 0.5,
        points, jac, size, sigma, scalar, p, jp, sp, gp,
    )  # fmt: skip
    local_extent(jp, sp, gp, lam, nubar, linear, ratio_threshold, rmin, axes)


@njit(cache=True)
def _fill_counts(c, grid, params, beta, most, counts, scratch) -> None:
    """Darts per lattice direction for cell ``c``: the cell's length along direction d
    over the local extent's radius along it, times ``beta``, in [1, most]."""
    _centre_extent(c, grid, params, scratch)
    jp, axes = scratch[1], scratch[4]
    for d in range(3):
        # |minv @ J_d|: the length of J_d in units of the extent's radius along it
        t = 0.0
        for a in range(3):
            l2 = axes[a, 0] ** 2 + axes[a, 1] ** 2 + axes[a, 2] ** 2
            proj = (axes[a, 0] * jp[0, d] + axes[a, 1] * jp[1, d] + axes[a, 2] * jp[2, d]) / l2
            t += proj * proj
        counts[d] = min(most, max(1, int(np.ceil(beta * np.sqrt(t)))))


@njit(cache=True)
def gap_fill(
    grid, params, out, lists, scratch, covered, state, beta, most, first, last, stop_at
) -> None:
    """Phase 2 of sampling: in each cell ``first .. last - 1`` not known to be covered, a
    jittered lattice of darts whose spacing is ``1 / beta`` of the local extent's radius
    along each grid direction (at most ``most`` darts a direction), so that no gap that
    wide stays uncovered. Neighbouring darts mostly fall in the same extent, so each is
    first tested against the extent that held the previous one, then against the one
    that held its neighbour in the previous row, before the cell's list."""
    n, darts = state[0], state[1]
    points, cells, lattice = grid[0], grid[5], grid[7]
    centers, minv, rb = out[0], out[1], out[2]
    slack = params[5]
    status = lists[5]
    counts = np.empty(3, dtype=np.int64)
    p = np.empty(3)
    row = np.empty(most, dtype=np.int64)  # per w index: the extent of the previous row
    for c in range(first, last):
        if covered[c]:
            continue
        _fill_counts(c, grid, params, beta, most, counts, scratch)
        i, j, k = cells[c, 0], cells[c, 1], cells[c, 2]
        lid = i + lattice[0] * (j + lattice[1] * k)
        hint = -1
        row[:] = -1
        for a in range(counts[0]):
            for b in range(counts[1]):
                for d in range(counts[2]):
                    if n >= stop_at or status[1]:
                        state[0], state[1] = n, darts
                        return
                    darts += 1
                    u = (a + np.random.random()) / counts[0]
                    v = (b + np.random.random()) / counts[1]
                    w = (d + np.random.random()) / counts[2]
                    _cell_position(i, j, k, u, v, w, points, p)
                    if hint >= 0 and _inside(p, hint, centers, minv, rb, slack):
                        hit = hint
                    elif row[d] >= 0 and _inside(p, row[d], centers, minv, rb, slack):
                        hit = row[d]
                    else:
                        hit = _list_find(p, lid, centers, minv, rb, lists, slack)
                    if hit < 0:
                        _accept(c, u, v, w, n, p, grid, params, out, lists, scratch)
                        hit = n
                        n += 1
                    hint = hit
                    row[d] = hit
    state[0], state[1] = n, darts


@njit(cache=True)
def extent_volume_integral(grid, params, cell_volume, scratch) -> float:
    """Sum over cells of (cell volume / extent volume at the cell centre): the number of
    extents that would tile the grid, to predict a point count for a given lambda."""
    axes = scratch[4]
    total = 0.0
    for c in range(grid[5].shape[0]):
        _centre_extent(c, grid, params, scratch)
        vol = 4.0 / 3.0 * np.pi
        for a in range(3):
            vol *= np.sqrt(axes[a, 0] ** 2 + axes[a, 1] ** 2 + axes[a, 2] ** 2)
        total += cell_volume[c] / vol
    return total
