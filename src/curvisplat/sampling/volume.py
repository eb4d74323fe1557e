"""Cell volumes and points drawn uniformly in a curvilinear grid's physical volume."""

from __future__ import annotations

import numpy as np

from ..grid import CurvilinearGrid

_GAUSS = (0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0))


def _corners(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(N, 8, 3) corner positions, corner c = di + 2 dj + 4 dk."""
    i, j, k = cells[:, 0], cells[:, 1], cells[:, 2]
    return np.stack(
        [points[i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1)] for c in range(8)], axis=1
    )


def det_jacobian(corners: np.ndarray, uvw: np.ndarray) -> np.ndarray:
    """Determinant of the trilinear map's Jacobian, world volume per unit (u, v, w).

    Parameters
    ----------
    corners : (N, 8, 3) float
    uvw : (N, 3) float

    Returns
    -------
    (N,) float64
    """
    u, v, w = uvw[:, 0:1], uvw[:, 1:2], uvw[:, 2:3]
    c = corners
    du = (1 - v) * (1 - w) * (c[:, 1] - c[:, 0]) + v * (1 - w) * (c[:, 3] - c[:, 2])
    du += (1 - v) * w * (c[:, 5] - c[:, 4]) + v * w * (c[:, 7] - c[:, 6])
    dv = (1 - u) * (1 - w) * (c[:, 2] - c[:, 0]) + u * (1 - w) * (c[:, 3] - c[:, 1])
    dv += (1 - u) * w * (c[:, 6] - c[:, 4]) + u * w * (c[:, 7] - c[:, 5])
    dw = (1 - u) * (1 - v) * (c[:, 4] - c[:, 0]) + u * (1 - v) * (c[:, 5] - c[:, 1])
    dw += (1 - u) * v * (c[:, 6] - c[:, 2]) + u * v * (c[:, 7] - c[:, 3])
    return np.einsum("ni,ni->n", du, np.cross(dv, dw))


def all_cells(grid: CurvilinearGrid, skip_blanked: bool = True) -> np.ndarray:
    """(N, 3) int64 indices of the grid's cells, i fastest; blanked cells left out."""
    i, j, k = (d - 1 for d in grid.dims)
    kk, jj, ii = np.meshgrid(np.arange(k), np.arange(j), np.arange(i), indexing="ij")
    cells = np.stack([ii.ravel(), jj.ravel(), kk.ravel()], axis=1).astype(np.int64)
    if skip_blanked and grid.iblank is not None:
        blanked = grid.cell_blanked()
        cells = cells[~blanked[cells[:, 0], cells[:, 1], cells[:, 2]]]
    return cells


def cell_volumes(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Physical volume of each cell (absolute), by 2 x 2 x 2 Gauss quadrature, which is
    exact for the trilinear map's Jacobian determinant.

    Returns
    -------
    (N,) float64, world units cubed
    """
    corners = _corners(points, cells)
    vol = np.zeros(cells.shape[0])
    for u in _GAUSS:
        for v in _GAUSS:
            for w in _GAUSS:
                uvw = np.broadcast_to(np.array([u, v, w]), (cells.shape[0], 3))
                vol += det_jacobian(corners, uvw)
    return np.abs(vol) / 8.0


def uniform_points(grid: CurvilinearGrid, n: int, seed: int = 0) -> np.ndarray:
    """``n`` points uniformly distributed in the grid's physical volume (blanked cells
    excluded): rejection sampling under an envelope, a cell drawn in proportion to a
    bound of its Jacobian determinant, then (u, v, w) accepted with probability
    |det J(u, v, w)| / bound.

    Returns
    -------
    (n, 3) float64
    """
    rng = np.random.default_rng(seed)
    cells = all_cells(grid)
    vol = cell_volumes(grid.points, cells)
    keep = vol > 0
    cells, vol = cells[keep], vol[keep]
    # an upper bound of |det J| per cell from a 3 x 3 x 3 sample, with a margin
    corners_all = _corners(grid.points, cells)
    bound = np.zeros(cells.shape[0])
    for u in (0.0, 0.5, 1.0):
        for v in (0.0, 0.5, 1.0):
            for w in (0.0, 0.5, 1.0):
                uvw = np.broadcast_to(np.array([u, v, w]), (cells.shape[0], 3))
                bound = np.maximum(bound, np.abs(det_jacobian(corners_all, uvw)))
    bound *= 1.25
    prob = bound / bound.sum()
    out = []
    have = 0
    while have < n:
        m = max(1024, 2 * (n - have))
        pick = rng.choice(cells.shape[0], size=m, p=prob)
        uvw = rng.random((m, 3))
        det = np.abs(det_jacobian(corners_all[pick], uvw))
        ok = rng.random(m) * bound[pick] < det
        out.append(grid.map(cells[pick[ok]], uvw[ok]))
        have += int(ok.sum())
    return np.concatenate(out)[:n]
