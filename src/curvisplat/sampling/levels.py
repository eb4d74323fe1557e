"""The hierarchical order of a splat set, after the paper's "hierarchical sampling ...
by increasing lambda successively": its points ordered so that every prefix is a
coarser Poisson set whose enlarged kernels cover the volume.

Level 0 is the set. Level l + 1 is dart throwing over level l's points in their
acceptance order with every extent grown by :data:`LEVEL_FACTOR` (2^(1/3), so each
level keeps about half the points below it): a point is kept unless it lies inside the
grown extent of a point kept before it. Level l is then a Poisson set of extents grown
by LEVEL_FACTOR^l, and maximal among the points of level l - 1. The order puts the
coarsest level first and, within a level, the points in a seeded random order, so that
any prefix is a whole coarse level plus a uniform thinning of the next.
"""

from __future__ import annotations

import numpy as np

from .._sparse import with_small_pages
from .._take import take
from ..geometry.extents import bounding_radii, unit_ball_maps

#: how much each level grows the extents: about half the points of the level below
LEVEL_FACTOR = 2.0 ** (1.0 / 3.0)
#: no coarser level once a level holds fewer points than this
SMALLEST_LEVEL = 256
#: a level of this many candidates or more is picked in slabs, the even ones in parallel,
#: then the odd ones (:func:`._levels.select_level`), of at most MOST_SLABS
SLABS_FROM, MOST_SLABS = 200_000, 64


def point_levels(centers: np.ndarray, axes: np.ndarray, order: np.ndarray) -> np.ndarray:
    """(N,) int8: each point's level, the coarsest level that holds it.

    Parameters
    ----------
    centers : (N, 3) float
    axes : (N, 3, 3) float
        Semi-axis vectors (rows) of the extents.
    order : (N,) int
        The set's acceptance order (indices).
    """
    ax = np.asarray(axes, dtype=np.float64)
    return _levels_of(centers, unit_ball_maps(ax), bounding_radii(ax), _half_widths(ax), order)


def _half_widths(axes: np.ndarray) -> np.ndarray:
    """(N, 3) float64 axis-aligned half widths of extents of semi-axes ``axes`` (N, 3, 3)."""
    return np.sqrt(np.einsum("nab,nab->nb", axes, axes))


def _set_extents(splats, step: int = 1 << 18) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unit-ball maps (N, 3, 3), bounding radii (N,) and axis-aligned half widths
    (N, 3), float64, of a set's extents (spheres first, as :meth:`SplatSet.axes`), a
    few at a time: the same rows as from the whole (N, 3, 3) axes, without them."""
    n, ns = splats.n_points, splats.n_spheres
    minv, rb, half = np.zeros((n, 3, 3)), np.empty(n), np.empty((n, 3))
    # a sphere's rows from its radius r alone, bit for bit what its axes r I give: every
    # sum of squares there is r * r plus exact zeros
    r = splats.sphere_radii.astype(np.float64)
    r2 = r * r
    for d in range(3):
        minv[:ns, d, d] = r / r2
    rb[:ns] = np.sqrt(r2)
    half[:ns] = rb[:ns, None]
    del r, r2
    for lo in range(0, splats.n_ellipsoids, step):  # a piece of the axes alive at a time
        ax = splats.ellipsoid_axes[lo : lo + step].astype(np.float64)
        rows = slice(ns + lo, ns + lo + ax.shape[0])
        minv[rows], rb[rows], half[rows] = unit_ball_maps(ax), bounding_radii(ax), _half_widths(ax)
    return minv, rb, half


def _levels_of(centers, minv, rb, half, order) -> np.ndarray:
    """:func:`point_levels` of extents given by their unit-ball maps ``minv`` (N, 3, 3),
    bounding radii ``rb`` (N,) and axis-aligned half widths ``half`` (N, 3)."""
    return _levels([centers, minv, rb, half], order)


def _levels(extents: list, order) -> np.ndarray:
    """:func:`_levels_of` of ``extents`` [centers, minv, rb, half], a list it empties:
    after the first level the kept points' rows are gathered into arrays of their own,
    in order, and the given arrays let go where nothing else holds them (the later
    levels then touch only their own points' rows)."""
    centers, minv, rb, half = extents
    extents.clear()
    centers = np.ascontiguousarray(centers, dtype=np.float64)
    minv = np.ascontiguousarray(minv)
    rb = np.ascontiguousarray(rb)
    level = np.zeros(centers.shape[0], dtype=np.int8)
    points = np.ascontiguousarray(order, dtype=np.int64)  # the candidates' points
    del order
    candidates = points  # and their rows of the arrays
    lv = 0
    while candidates.size >= 2 * SMALLEST_LEVEL and lv < 60:
        factor = LEVEL_FACTOR ** (lv + 1)
        grown = np.ascontiguousarray(half * factor)
        keep = _select(candidates, centers, minv, rb, grown, factor)
        del grown
        if not keep.any() or keep.all():
            break
        rows = candidates[keep]
        points = points[keep]
        centers, minv, rb, half = take(centers, rows), take(minv, rows), rb[rows], take(half, rows)
        candidates = np.arange(rows.size, dtype=np.int64)
        lv += 1
        level[points] = lv
    return level


def _select(candidates, centers, minv, rb, grown, factor, chunks: int | None = None) -> np.ndarray:
    """:func:`._levels.select_level` of ``candidates`` in slabs (:func:`._levels.slab_order`
    from :data:`SLABS_FROM` candidates on), each
    slab with a pool of ``chunks`` chunks (default a quarter of its candidates: about
    twice what a level uses), doubled until it suffices; the result in the candidates'
    order."""
    from . import _levels

    hbase = _levels.hash_base(candidates, centers, grown)
    by_slab, starts = None, np.array([0, candidates.size], dtype=np.int64)
    if candidates.size >= SLABS_FROM:
        by_slab, starts = _levels.slab_order(candidates, centers, rb, factor, MOST_SLABS)
        by_slab = None if starts.size == 2 else by_slab
    order = candidates if by_slab is None else candidates[by_slab]
    sizes = np.diff(starts)
    chunks = sizes // 4 + 1024 if chunks is None else np.full(sizes.size, chunks)
    while True:
        index = _levels.new_buckets(sizes, chunks, hbase)
        kept = _levels.select_level(order, starts, centers, minv, rb, grown, factor, index)
        if not index.state[:, _levels.OVERFLOWED].any():
            break
        chunks *= 2
    if by_slab is None:
        return kept
    keep = np.empty_like(kept)
    keep[by_slab] = kept
    return keep


def prefix_ranks(level: np.ndarray, seed: int = 0) -> np.ndarray:
    """(N,) int64: each point's place in the hierarchical order, coarsest level first,
    a random order (``seed``) within each level."""
    rng = np.random.default_rng([seed, 0x1E7E15])
    shuffle = rng.permutation(level.size)  # each point's random key
    # the points by key, then stably by level, coarsest first: the order of
    # lexsort((shuffle, -level)), a radix sort of int8 levels instead of a lexsort
    by_key = np.empty(level.size, dtype=np.int64)
    by_key[shuffle] = np.arange(level.size)
    order = by_key[np.argsort(np.negative(level[by_key], dtype=np.int16), kind="stable")]
    ranks = np.empty(level.size, dtype=np.int64)
    ranks[order] = np.arange(level.size)
    return ranks


def level_sizes(level: np.ndarray) -> list[int]:
    """Points in each level, finest (the whole set) first: the prefixes of the
    hierarchical order that are exact Poisson sets (level l's grown by LEVEL_FACTOR^l)."""
    top = int(level.max()) if level.size else 0
    return [int(np.count_nonzero(level >= lv)) for lv in range(top + 1)]


@with_small_pages
def hierarchical_order(splats, seed: int | None = None):
    """``splats`` with its hierarchical order: the keys ``sphere_prefix_rank`` and
    ``ellipsoid_prefix_rank`` (each point's place in the order) and ``meta["levels"]``
    (:func:`level_sizes`, with ``meta["level_factor"]``).

    Parameters
    ----------
    splats : SplatSet
    seed : int, optional
        Seed of the order within each level; default the set's own (``meta["seed"]``).

    Returns
    -------
    SplatSet
    """
    from dataclasses import replace

    from ..errors import require
    from ..splatset import SplatSet

    require(splats, SplatSet, "splats", "a SplatSet")
    seed = int(splats.meta.get("seed", 0)) if seed is None else seed
    level = _levels([splats.centers(), *_set_extents(splats)], splats.order())
    ranks = prefix_ranks(level, seed)
    n = splats.n_spheres
    meta = {**splats.meta, "levels": level_sizes(level), "level_factor": LEVEL_FACTOR}
    return replace(splats, sphere_prefix_rank=ranks[:n], ellipsoid_prefix_rank=ranks[n:], meta=meta)
