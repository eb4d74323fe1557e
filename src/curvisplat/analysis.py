"""Grid analysis per node (ALGORITHM.md section 1) and a cell-quality report.

All functions are plain vectorised numpy; they run once per grid.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .grid import CurvilinearGrid


def jacobian(points: np.ndarray) -> np.ndarray:
    """Jacobian of the lattice map at every node.

    Central differences ``(P[i+1] - P[i-1]) / 2`` inside, one-sided at the borders.

    Parameters
    ----------
    points : (I, J, K, 3) float
        Node positions.

    Returns
    -------
    (I, J, K, 3, 3) float64
        ``J[..., :, d]`` is the column dP/d(xi_d), world units per lattice step.
    """
    pts = np.asarray(points, dtype=np.float64)
    return np.stack([np.gradient(pts, axis=a, edge_order=1) for a in range(3)], axis=-1)


def _neighbour_terms(a: np.ndarray, axis: int, op) -> tuple[np.ndarray, np.ndarray]:
    """Per node, ``op(node, previous)`` and ``op(next, node)`` along ``axis``, NaN where
    the neighbour does not exist."""
    n = a.shape[axis]
    d = op(np.take(a, range(1, n), axis=axis), np.take(a, range(0, n - 1), axis=axis))
    pad_shape = list(d.shape)
    pad_shape[axis] = 1
    nan = np.full(pad_shape, np.nan)
    before = np.concatenate([nan, d], axis=axis)
    after = np.concatenate([d, nan], axis=axis)
    return before, after


def grid_size(points: np.ndarray, skip_zero: bool = False) -> np.ndarray:
    """Per-dimension grid size S: the smaller distance to the two lattice neighbours.

    Parameters
    ----------
    points : (I, J, K, 3) float
    skip_zero : bool, default: False
        Leave zero distances (collapsed edges) out; NaN where both are zero.

    Returns
    -------
    (I, J, K, 3) float64
        ``S[..., d]`` in world units (one neighbour at the borders).
    """
    pts = np.asarray(points, dtype=np.float64)
    out = np.empty((*pts.shape[:3], 3))

    def dist(hi: np.ndarray, lo: np.ndarray) -> np.ndarray:
        d = np.linalg.norm(hi - lo, axis=-1)
        return np.where(d > 0, d, np.nan) if skip_zero else d

    for axis in range(3):
        before, after = _neighbour_terms(pts, axis, dist)
        out[..., axis] = np.fmin(before, after)
    return out


def scalar_variance(values: np.ndarray) -> np.ndarray:
    """Per-dimension scalar variance sigma.

    ``sigma_d = ((V[i-1] - V[i])^2 + (V[i+1] - V[i])^2) / 2``, the mean of the one
    available term at the borders.

    Parameters
    ----------
    values : (I, J, K) float

    Returns
    -------
    (I, J, K, 3) float64
        In squared scalar units.
    """
    v = np.asarray(values, dtype=np.float64)
    out = np.empty((*v.shape, 3))
    for axis in range(3):
        before, after = _neighbour_terms(v, axis, lambda hi, lo: (hi - lo) ** 2)
        out[..., axis] = np.nanmean(np.stack([before, after]), axis=0)
    return out


@dataclass(frozen=True)
class CellQuality:
    """Cell-quality report of a grid.

    Attributes
    ----------
    min_edge, max_edge : float
        Shortest and longest cell edge, world units.
    edge_ratio : float
        ``max_edge / min_edge`` (inf when an edge has zero length).
    degenerate_cells : int
        Cells with a zero-length edge.
    inverted_cells : int
        Cells with a corner Jacobian determinant of the sign opposite to the grid's
        orientation (or zero without a zero-length edge).
    orientation : str
        ``"right-handed"`` or ``"left-handed"``: the sign most corner determinants have.
    """

    min_edge: float
    max_edge: float
    edge_ratio: float
    degenerate_cells: int
    inverted_cells: int
    orientation: str

    def as_dict(self) -> dict:
        """The report as a JSON-ready dict."""
        d = asdict(self)
        if not np.isfinite(d["edge_ratio"]):
            d["edge_ratio"] = None
        return d


def cell_quality(grid: CurvilinearGrid | np.ndarray) -> CellQuality:
    """Edge lengths, degenerate and inverted cells of a grid.

    The corner Jacobian at a corner is the determinant of the three cell edges leaving
    it along +xi, +eta, +zeta, the trilinear map's Jacobian at that corner.
    """
    p = grid.points if isinstance(grid, CurvilinearGrid) else np.asarray(grid, np.float64)
    ni, nj, nk = p.shape[:3]

    def corner(di: int, dj: int, dk: int) -> np.ndarray:
        return p[di : ni - 1 + di, dj : nj - 1 + dj, dk : nk - 1 + dk]

    c = {(a, b, d): corner(a, b, d) for a in (0, 1) for b in (0, 1) for d in (0, 1)}
    edges = []  # per axis: (4, cells, 3)
    for axis in range(3):
        e = []
        for key in c:
            if key[axis] == 0:
                hi = list(key)
                hi[axis] = 1
                e.append(c[tuple(hi)] - c[key])
        edges.append(e)
    lengths = np.stack([np.linalg.norm(v, axis=-1) for e in edges for v in e])  # (12, cells)
    degenerate = np.any(lengths == 0.0, axis=0)
    dets = []
    for key in c:
        cols = []
        for axis in range(3):
            lo = list(key)
            lo[axis] = 0
            hi = list(key)
            hi[axis] = 1
            cols.append(c[tuple(hi)] - c[tuple(lo)])
        dets.append(np.einsum("...i,...i->...", cols[0], np.cross(cols[1], cols[2])))
    det = np.stack(dets)  # (8, cells)
    sign = 1.0 if np.count_nonzero(det > 0) >= np.count_nonzero(det < 0) else -1.0
    inverted = np.any(det * sign <= 0.0, axis=0) & ~degenerate
    lmin, lmax = float(lengths.min()), float(lengths.max())
    return CellQuality(
        min_edge=lmin,
        max_edge=lmax,
        edge_ratio=lmax / lmin if lmin > 0 else float("inf"),
        degenerate_cells=int(np.count_nonzero(degenerate)),
        inverted_cells=int(np.count_nonzero(inverted)),
        orientation="right-handed" if sign > 0 else "left-handed",
    )


def _finite_range(a: np.ndarray) -> list[float | None]:
    finite = a[np.isfinite(a)]
    if finite.size == 0:
        return [None, None]
    return [float(finite.min()), float(finite.max())]


def grid_summary(grid: CurvilinearGrid) -> dict:
    """JSON-ready facts of one grid: dims, bounds, node and cell counts, every scalar
    field's finite range (``[None, None]`` when none is finite), the vector fields,
    blanking and :func:`cell_quality`.

    Returns
    -------
    dict
        Keys ``dims``, ``bounds``, ``points``, ``cells``, ``fields``, ``vectors``,
        ``iblank``, ``blanked_points``, ``blanked_cells``, ``quality``, and ``name`` (a
        zone's or block's name in its file, or None) and ``cell_averaged`` (the fields
        the file gave at cell centres, averaged to the nodes).
    """
    scalars, vectors = {}, []
    with np.errstate(all="ignore"):
        for name in grid.field_names():
            values = grid.field(name)
            if values.ndim == 4:
                vectors.append(name)
            else:
                scalars[name] = _finite_range(values)
    blanked = int(np.count_nonzero(grid.iblank == 0)) if grid.iblank is not None else 0
    return {
        "dims": list(grid.dims),
        "bounds": list(grid.bounds),
        "points": grid.n_points,
        "cells": grid.n_cells,
        "fields": scalars,
        "vectors": vectors,
        "iblank": grid.iblank is not None,
        "blanked_points": blanked,
        "blanked_cells": int(np.count_nonzero(grid.cell_blanked())),
        "quality": cell_quality(grid).as_dict(),
        "name": grid.meta.get("block_name"),
        "cell_averaged": list(grid.meta.get("cell_averaged", [])),
    }
