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
    """A uniform bin grid over a grid's bounding box, listing the cells whose bounding
    boxes meet each bin (compressed rows), for :func:`._locate.locate`."""

    lo: np.ndarray  #: (3,) float64 corner of the bin grid, world units
    inv: np.ndarray  #: (3,) float64 bins per world unit along each axis
    dims: np.ndarray  #: (3,) int64 bins along each axis
    start: np.ndarray  #: (bins + 1,) int64 bin b's entries are start[b] .. start[b + 1] - 1
    cells: np.ndarray  #: (entries,) int64 lattice id of each entry's cell
    boxes: np.ndarray  #: (entries, 6) float64 each entry's cell box, widened by 1e-6 of it


def cell_bins(points: np.ndarray, target: int = 48) -> CellBins:
    """The bin grid of a grid's cells, about ``target`` bins along its longest side.

    Parameters
    ----------
    points : (I, J, K, 3) float
    target : int, default: 48
    """
    boxes = cell_boxes(points)
    lo = boxes[:, :3].min(axis=0)
    hi = boxes[:, 3:].max(axis=0)
    span = np.maximum(hi - lo, 1e-12)
    dims = np.maximum(1, np.round(target * span / span.max())).astype(np.int64)
    inv = dims / span
    i0 = np.clip(np.floor((boxes[:, :3] - lo) * inv).astype(np.int64), 0, dims - 1)
    i1 = np.clip(np.floor((boxes[:, 3:] - lo) * inv).astype(np.int64), 0, dims - 1)
    span_bins = i1 - i0 + 1  # (cells, 3) bins per axis
    counts = np.prod(span_bins, axis=1)
    cell_ids = np.repeat(np.arange(boxes.shape[0]), counts)
    # each cell's block of bins, enumerated z fastest
    first = np.repeat(np.cumsum(counts) - counts, counts)
    r = np.arange(cell_ids.size) - first
    ny, nz = span_bins[cell_ids, 1], span_bins[cell_ids, 2]
    bx = i0[cell_ids, 0] + r // (ny * nz)
    by = i0[cell_ids, 1] + (r // nz) % ny
    bz = i0[cell_ids, 2] + r % nz
    bins = (bx * dims[1] + by) * dims[2] + bz
    order = np.argsort(bins, kind="stable")
    start = np.zeros(int(np.prod(dims)) + 1, dtype=np.int64)
    np.add.at(start, bins + 1, 1)
    listed = cell_ids[order].astype(np.int64)
    pad = 1e-6 * (boxes[:, 3:] - boxes[:, :3]).max(axis=1, keepdims=True) + 1e-300
    wide = np.concatenate([boxes[:, :3] - pad, boxes[:, 3:] + pad], axis=1)
    return CellBins(lo, inv, dims, np.cumsum(start), listed, np.ascontiguousarray(wide[listed]))


def locate_cells(
    points: np.ndarray,
    blanked: np.ndarray,
    queries: np.ndarray,
    start_cells: np.ndarray | None = None,
    bins: CellBins | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The cell holding each world point, and the point's offsets in it.

    Parameters
    ----------
    points : (I, J, K, 3) float
        Node positions.
    blanked : (I-1, J-1, K-1) bool
        Cells that are not part of the grid.
    queries : (Q, 3) float
        World points.
    start_cells : (Q, 3) int, optional
        A cell near each point: the search is then a short walk.
    bins : CellBins, optional
        :func:`cell_bins` of ``points``, when already made.

    Returns
    -------
    ids : (Q,) int64
        Lattice id ``i + (I-1) (j + (J-1) k)`` of the unblanked cell holding each point,
        -1 outside the grid or in blanked cells.
    uvw : (Q, 3) float64
        The offsets in that cell (meaningless where ``ids`` is -1).
    """
    from . import _locate

    pts = np.ascontiguousarray(points, dtype=np.float64)
    q = np.ascontiguousarray(np.asarray(queries, dtype=np.float64).reshape(-1, 3))
    start = (
        np.full((q.shape[0], 3), -1, dtype=np.int64)
        if start_cells is None
        else np.ascontiguousarray(start_cells, dtype=np.int64)
    )
    ids = np.empty(q.shape[0], dtype=np.int64)
    uvw = np.empty((q.shape[0], 3))
    _locate.locate_all(pts, blanked, q, start, bins or cell_bins(pts), ids, uvw)
    return ids, uvw
