"""Point location: which cell of a curvilinear grid holds a world point, and where in it.

A uniform bin grid over the grid's bounding box lists the cells whose bounding boxes
meet each bin (:class:`CellBins`); a point is tried in a nearby cell first, then in the
cells of its bin, by Newton inversion of the trilinear map (:mod:`._locate`). The numba
kernels are imported on first use.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .cells import cell_boxes


class CellBins(NamedTuple):
    """A uniform bin grid over a box, listing the cells whose bounding boxes meet each
    bin (compressed rows), for :mod:`._blocks`."""

    lo: np.ndarray  #: (3,) float64 corner of the bin grid, world units
    inv: np.ndarray  #: (3,) float64 bins per world unit along each axis
    dims: np.ndarray  #: (3,) int64 bins along each axis
    start: np.ndarray  #: (bins + 1,) int64 bin b's entries are start[b] .. start[b + 1] - 1
    cells: np.ndarray  #: (entries,) int64 the id of each entry's cell
    boxes: np.ndarray  #: (entries, 6) float64 each entry's cell box, widened by 1e-6 of it


def bins_of_boxes(boxes: np.ndarray, ids: np.ndarray, target: int = 48) -> CellBins:
    """The bin grid of cells with bounding boxes ``boxes`` (M, 6) and ids ``ids`` (M,),
    about ``target`` bins along the longest side of their union."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 6)
    ids = np.asarray(ids, dtype=np.int64)
    if boxes.shape[0] == 0:  # nothing to list: one empty bin
        return CellBins(
            np.zeros(3), np.ones(3), np.ones(3, dtype=np.int64), np.zeros(2, dtype=np.int64),
            np.zeros(0, dtype=np.int64), np.zeros((0, 6)),
        )  # fmt: skip
    lo = boxes[:, :3].min(axis=0)
    hi = boxes[:, 3:].max(axis=0)
    span = np.maximum(hi - lo, 1e-12)
    dims = np.maximum(1, np.round(target * span / span.max())).astype(np.int64)
    inv = dims / span
    i0 = np.clip(np.floor((boxes[:, :3] - lo) * inv).astype(np.int64), 0, dims - 1)
    i1 = np.clip(np.floor((boxes[:, 3:] - lo) * inv).astype(np.int64), 0, dims - 1)
    span_bins = i1 - i0 + 1  # (cells, 3) bins per axis
    counts = np.prod(span_bins, axis=1)
    rows = np.repeat(np.arange(boxes.shape[0]), counts)
    # each cell's block of bins, enumerated z fastest
    first = np.repeat(np.cumsum(counts) - counts, counts)
    r = np.arange(rows.size) - first
    ny, nz = span_bins[rows, 1], span_bins[rows, 2]
    bx = i0[rows, 0] + r // (ny * nz)
    by = i0[rows, 1] + (r // nz) % ny
    bz = i0[rows, 2] + r % nz
    bins = (bx * dims[1] + by) * dims[2] + bz
    order = np.argsort(bins, kind="stable")
    start = np.zeros(int(np.prod(dims)) + 1, dtype=np.int64)
    np.add.at(start, bins + 1, 1)
    listed = rows[order]
    pad = 1e-6 * (boxes[:, 3:] - boxes[:, :3]).max(axis=1, keepdims=True) + 1e-300
    wide = np.concatenate([boxes[:, :3] - pad, boxes[:, 3:] + pad], axis=1)
    return CellBins(
        lo, inv, dims, np.cumsum(start), ids[listed], np.ascontiguousarray(wide[listed])
    )


def cell_bins(points: np.ndarray, target: int = 48) -> CellBins:
    """The bin grid of every cell of one grid (ids: lattice ids).

    Parameters
    ----------
    points : (I, J, K, 3) float
    target : int, default: 48
    """
    boxes = cell_boxes(points)
    return bins_of_boxes(boxes, np.arange(boxes.shape[0]), target)


def locate_points(blocks, queries: np.ndarray, hints: np.ndarray | None = None):
    """Where each world point lies in the union of the blocks' valid cells.

    Parameters
    ----------
    blocks : BlockSet
        :func:`curvisplat.geometry.blocks.block_set` of the grids.
    queries : (Q, 3) float
        World points.
    hints : (Q, 4) int, optional
        A nearby (block, i, j, k) for each point (block -1: none): the search is then a
        short walk.

    Returns
    -------
    block : (Q,) int64
        The block that owns each point (the finest cell holding it), -1 outside.
    lid : (Q,) int64
        The lattice id ``i + (I-1) (j + (J-1) k)`` of its cell in that block.
    uvw : (Q, 3) float64
        The point's offsets in that cell (meaningless where ``block`` is -1).
    """
    from . import _blocks

    q = np.ascontiguousarray(np.asarray(queries, dtype=np.float64).reshape(-1, 3))
    where = (
        np.full((q.shape[0], 4), -1, dtype=np.int64)
        if hints is None
        else np.array(hints, dtype=np.int64, copy=True).reshape(-1, 4)
    )
    uvw = np.empty((q.shape[0], 3))
    lid = np.empty(q.shape[0], dtype=np.int64)
    _blocks.locate_all(blocks, q, where, uvw, lid)
    return where[:, 0].copy(), lid, uvw
