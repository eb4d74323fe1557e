"""Per-point kernel weights: the volume each point of a splat set owns.

An extent's weight is its volume times its mean Shepard share: its kernel's value over
the sum of the values of all the kernels holding a point (world units cubed); the part
of an extent outside the grid (or in blanked cells) owns nothing. Rendering with
``normalisation="weights"`` scales each kernel to hold that volume, so that overlapping
truncated kernels sum to about one (the paper's "not summing to one"). The same points
give the fraction of each kernel's mass inside the grid, which a renderer that cuts
kernels at the grid's boundary divides by.

The mean share of an extent wholly inside the grid comes from points spread evenly over
each cell, shared by every extent holding them: the ratio of the sums of its share and
of its kernel's value over them, times the kernel's mean over the unit ball (the share
goes mostly with the kernel's value, so the ratio leaves little of the points' uneven
fall in radius), and all of its kernel is inside. An extent that can meet the grid's
boundary (or too small to hold enough of the cells' points) has ``samples`` points of its
own, stratified in radius, located in the grid.
"""

from __future__ import annotations

import functools
from dataclasses import replace

import numba
import numpy as np

from .._sparse import sparse_zeros, trim_heap, with_small_pages
from .._take import take
from ..errors import SplatFileError
from ..geometry import bounding_radii, extent_volumes, unit_ball_maps
from ..geometry.blocks import block_set, with_tree
from ..geometry.cells import cell_boxes_float32, morton_codes
from ..kernels import SIGMA, check_kernel, profile
from ..splatset import SplatSet


def _build_lists(splats: SplatSet, grids: list, blocks, order: np.ndarray, cells: np.ndarray,
                 point_blocks: np.ndarray):  # fmt: skip
    """The per-cell extent lists of ``splats``, its extents numbered in acceptance order
    (``order``), as the sampler builds them; ``cells`` (N, 3) and ``point_blocks`` (N,)
    the points' cells and blocks in that order."""
    from . import _lists

    centers = take(splats.centers(), order)
    axes = take(splats.axes(), order)
    minv = np.ascontiguousarray(unit_ball_maps(axes))
    half = np.ascontiguousarray(np.sqrt(np.einsum("nab,nab->nb", axes, axes)))
    rb = np.ascontiguousarray(bounding_radii(axes))
    # a sphere's unit-ball map r / r^2 (as _lists.sphere_map), 0 for an ellipsoid
    unit = np.where((np.arange(splats.n_points) < splats.n_spheres)[order], rb / rb**2, 0.0)
    ni = blocks.lattice[point_blocks, 0]
    nj = blocks.lattice[point_blocks, 1]
    start = blocks.offset[point_blocks] + cells[:, 0] + ni * (cells[:, 1] + nj * cells[:, 2])
    n_cells = int(blocks.offset[-1])
    chunks = 2 * n_cells + 2 * centers.shape[0]  # doubled if it overflows
    boxes = np.concatenate([cell_boxes_float32(g.points) for g in grids])
    per = np.array([g.bounds for g in grids], dtype=np.float64)  # (a pass over the nodes each)
    block_boxes = np.ascontiguousarray(per[:, [0, 2, 4, 1, 3, 5]])
    while True:
        lists = _lists.new_lists(blocks, chunks, centers.shape[0])
        _lists.build_lists(centers, minv, half, rb, unit, start, boxes, blocks, block_boxes,
                           lists)  # fmt: skip
        if not lists.state[_lists.OVERFLOWED]:
            return lists
        chunks *= 2  # again with more room


def _cell_order(cells: np.ndarray, blocks: np.ndarray) -> np.ndarray:
    """(N,) int64 the points sorted stably by block, then by the Morton code of their
    cell (``cells`` (N, 3) non-negative int, ``blocks`` (N,)): ``np.lexsort``'s order, by
    one sort of (block, code, index) packed in an int64 where they fit (four times as
    quick at 2 M points)."""
    from . import _weights

    n = cells.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    code_bits = 3 * max(1, int(cells.max()).bit_length())
    block_bits = max(1, int(blocks.max()).bit_length())
    index_bits = max(1, (n - 1).bit_length())
    if code_bits + block_bits + index_bits > 63:
        return np.lexsort((morton_codes(cells), blocks)).astype(np.int64)
    key = _weights.order_keys(cells, blocks, code_bits, index_bits)
    key.sort()
    return key & ((1 << index_bits) - 1)


def _row_extents(splats: SplatSet, rows: np.ndarray):
    """(axes, minv, radius, sphere) of the set's points ``rows`` (N,) in that order, as
    :func:`._weights.point_weights` reads them: the ellipsoids' semi-axes and unit-ball
    maps (N, 3, 3) float64, the spheres' rows zeros that cost no memory, and the
    spheres' radii (N,) float64 (0 for an ellipsoid) and which rows are spheres."""
    n, ns = rows.size, splats.n_spheres
    sphere = np.ascontiguousarray(rows < ns)
    radius = np.zeros(n)
    radius[sphere] = splats.sphere_radii[rows[sphere]]
    ell = np.flatnonzero(~sphere)
    axes, minv = sparse_zeros((n, 3, 3)), sparse_zeros((n, 3, 3))
    axes[ell] = splats.ellipsoid_axes[rows[ell] - ns]
    minv[ell] = unit_ball_maps(axes[ell])
    return axes, minv, radius, sphere


def _volumes(splats: SplatSet, step: int = 1 << 18) -> np.ndarray:
    """(N + M,) float64 :func:`extent_volumes` of the set's extents, a few at a time
    (not the whole (N + M, 3, 3) axes at once)."""
    out = np.empty(splats.n_points)
    ns = splats.n_spheres
    # a sphere's from its radius r alone, bit for bit what its axes r I give: the
    # squared lengths are r * r (plus exact zeros), their product taken in order
    r2 = splats.sphere_radii.astype(np.float64) ** 2
    out[:ns] = 4.0 / 3.0 * np.pi * np.sqrt(r2 * r2 * r2)
    del r2
    for lo in range(0, splats.n_ellipsoids, step):
        ax = splats.ellipsoid_axes[lo : lo + step]
        out[ns + lo : ns + lo + ax.shape[0]] = extent_volumes(ax)
    return out


#: the points of the cells per extent (:func:`._weights.cell_shares`), over its pattern
#: points ``samples``: the ratio of the shares' sum to the kernel's over the same points
#: leaves the mean share of a kernel whose points fall unevenly in its radius as close
#: as (at 128^3, 64^3 and on the blunt fin) the pattern's
CELL_SHARE = 0.75


@functools.cache
def _ball_mean(kernel: str, steps: int = 1 << 16) -> float:
    """The mean of the kernel's profile over the unit ball, 3 int_0^1 h(r) r^2 dr (the
    midpoint rule: 1e-9 close), once per kernel."""
    r = (np.arange(steps) + 0.5) / steps
    return float(3.0 * np.sum(profile(kernel, r * r) * r * r) / steps)


def _cell_seed(seed: int) -> int:
    """The cells' points' seed (:func:`._weights.cell_key`) from the weights' ``seed``."""
    return int(np.random.default_rng([seed, 1]).integers(0, 2**63))


@with_small_pages
def kernel_weights(
    splats: SplatSet,
    grid,
    kernel: str = "gaussian",
    samples: int = 16,
    seed: int = 0,
    lists=None,
    blocks=None,
) -> SplatSet:
    """The set with per-point kernel weights and inside fractions (module docstring).

    Parameters
    ----------
    splats : SplatSet
        A set resampled from ``grid`` (it needs the points' computational cells).
    grid : CurvilinearGrid, pyvista.StructuredGrid or vtkStructuredGrid
    kernel : {"gaussian", "tent", "tent-table"}, default: "gaussian"
        The kernel whose values share the volume.
    samples : int, default: 16
        Points of its own per extent near the boundary; an extent inside gets about
        :data:`CELL_SHARE` times as many of the cells' points (at least half that).
    seed : int, default: 0
    lists : _lists.CellLists, optional
        The per-cell extent lists the sampler built (extents numbered in acceptance
        order), instead of building them again; they are the weights' own from then:
        their ids are renumbered (in cell order) and their balls reordered in place.
    blocks : curvisplat.geometry.BlockSet, optional
        The block set of ``grid``, where the caller has built it already.

    Returns
    -------
    SplatSet
        ``splats`` with ``sphere_weights``, ``ellipsoid_weights`` (world units cubed) and
        ``sphere_inside``, ``ellipsoid_inside`` (fractions).
    """
    from ..io import as_blocks
    from . import _lists, _weights

    grids = as_blocks(grid)
    check_kernel(kernel)
    if splats.sphere_cells is None or splats.ellipsoid_cells is None:
        raise SplatFileError("weights need the points' computational cells")
    rng = np.random.default_rng(seed)
    # stratified in radius (equal-volume shells) and random in direction
    shell = (np.arange(samples) + rng.random(samples)) / samples
    radius = shell ** (1.0 / 3.0)
    direction = rng.normal(size=(samples, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    pattern = radius[:, None] * direction
    order = splats.order()  # acceptance order, as the lists are built
    cells = take(np.concatenate([splats.sphere_cells, splats.ellipsoid_cells]), order)
    cells = cells.astype(np.int64, copy=False)
    point_blocks = splats.blocks()[order]
    if lists is None:
        blocks = block_set(grids) if blocks is None else with_tree(blocks)
        lists = _build_lists(splats, grids, blocks, order, cells, point_blocks)
    # the extents renumbered in the order of their cells along a Morton curve: points
    # near in space are near in that order, so they read the same lists, and the
    # extents in them, from cache (in acceptance order, or in lattice order across a
    # big grid, a list's extents lie far apart in memory: a miss for each). The lists'
    # ids follow; the sums go over the same entries in the same order, so the weights
    # do not change.
    by_cell = _cell_order(cells, point_blocks)
    n = by_cell.size
    new_id = np.empty(n, dtype=np.int32)
    new_id[by_cell] = np.arange(n, dtype=np.int32)
    end = int(lists.state[_lists.END])
    cuts = np.linspace(0, end, 65).astype(np.int64)
    _lists.renumber(lists.ids, lists.fill, np.stack([cuts[:-1], cuts[1:]], axis=1), new_id)
    del new_id
    # the lists are the weights' own from here (their ids renumbered in place above): the
    # balls follow in place too, the gathered copy freed at once
    balls = take(lists.balls, by_cell)
    lists.balls[:n] = balls  # (the rows past the points: room the sampler left)
    del balls
    rows = order[by_cell]  # each row's point in the set's storage
    del order, cells, point_blocks, by_cell
    # the blocks' tree (what the kernels below search off a block's lattice) made only
    # now, its boxes' temporaries past the renumbering's arrays (64^3: the weights'
    # peak)
    blocks = block_set(grids) if blocks is None else with_tree(blocks)
    # float32 where the set keeps float32 (the kernel reads them as float64: exact)
    centers = take(np.concatenate([splats.sphere_centers, splats.ellipsoid_centers]), rows)
    axes, minv, radii, sphere = _row_extents(splats, rows)
    # (the volumes themselves made again at the end, and the walks' start cells after
    # the cells' points: neither held through the peak of those)
    inverse_volume = 1.0 / _volumes(splats)[rows]
    trim_heap()  # (the freed temporaries' pages back before the kernels' peak)
    # the extents wholly inside the grid: shares at the cells' points
    near = np.zeros(n, dtype=np.bool_)
    _weights.boundary_extents(blocks, lists, centers, minv, radii, sphere, near)
    threads = numba.get_num_threads()
    shares = np.zeros((threads, n), dtype=np.int64)
    held = np.zeros((threads, n), dtype=np.int64)
    counts = np.zeros((threads, n), dtype=np.int32)
    _weights.cell_shares(blocks, blocks.nodes.view(np.uint64), centers, minv, radii, sphere, inverse_volume, near, lists, samples * CELL_SHARE,
                         _cell_seed(seed), kernel == "gaussian", SIGMA, shares, held, counts)  # fmt: skip
    share_sum, held_sum = shares.sum(axis=0), held.sum(axis=0)
    count = counts.sum(axis=0)
    del shares, held, counts, inverse_volume
    near |= count < max(1.0, samples * CELL_SHARE / 2)  # too few points: its own pattern
    frac_sorted = np.divide(share_sum, held_sum, out=np.zeros(n), where=held_sum > 0)
    frac_sorted *= _ball_mean(kernel)
    inside_sorted = np.ones(n)
    del share_sum, held_sum, count
    # the rest (those near the boundary, or too small for the cells' points): over their
    # own pattern points
    mine = np.flatnonzero(near).astype(np.int32)
    hints = np.empty((n, 4), dtype=np.int32)  # (block, i, j, k), read as int64
    hints[:, 0] = splats.blocks()[rows]
    hints[:, 1:] = take(np.concatenate([splats.sphere_cells, splats.ellipsoid_cells]), rows)
    h = np.ascontiguousarray(profile(kernel, radius * radius), dtype=np.float64)
    if splats.sphere_uvw is None or splats.ellipsoid_uvw is None:
        uvw = np.full((n, 3), 0.5)  # the walk's start: the cells' middles
    else:
        uvw = take(np.concatenate([splats.sphere_uvw, splats.ellipsoid_uvw]), rows)
    frac_sorted[mine], inside_sorted[mine] = _weights.point_weights(
        blocks, centers, axes, minv, radii, sphere, lists, np.ascontiguousarray(pattern), h, hints,
        np.ascontiguousarray(uvw), mine, kernel == "gaussian", SIGMA,
    )  # fmt: skip
    del centers, axes, minv, radii, sphere, hints, uvw
    owned = np.empty(splats.n_points)
    owned[rows] = frac_sorted * _volumes(splats)[rows]
    inside = np.empty(splats.n_points)
    inside[rows] = inside_sorted
    n = splats.n_spheres
    meta = {**splats.meta, "weights": {"kernel": kernel, "samples": samples, "seed": seed}}
    return replace(
        splats,
        sphere_weights=owned[:n],
        ellipsoid_weights=owned[n:],
        sphere_inside=inside[:n],
        ellipsoid_inside=inside[n:],
        meta=meta,
    )


__all__ = ["kernel_weights"]
