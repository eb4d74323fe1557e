"""The cells of a curvilinear lattice: the trilinear (isoparametric) map and its Jacobian,
cell corners, boxes and volumes, and points drawn uniformly in the grid's volume.

Cell ``(i, j, k)`` is the hexahedron of the 8 nodes ``(i..i+1, j..j+1, k..k+1)``; its
corner ``c = di + 2 dj + 4 dk`` is node ``(i + di, j + dj, k + dk)``. Inside it position
and every field are trilinear in the computational offsets ``(u, v, w) in [0, 1]^3``
(ALGORITHM.md section 0). Cells are numbered ``i + (I-1) (j + (J-1) k)`` (i fastest)
where a flat number is needed (the lattice id).

Plain vectorised numpy on arrays; :mod:`._trilinear` holds the numba twins of the map.
"""

from __future__ import annotations

import numpy as np

#: (8, 3) int: corner c's offsets (di, dj, dk)
CORNERS = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)], dtype=np.int64)
_GAUSS = (0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0))


def corner_weights(uvw: np.ndarray, axis: int | None = None) -> np.ndarray:
    """Trilinear weights of the 8 cell corners, or their derivatives.

    Parameters
    ----------
    uvw : (N, 3) float
        Computational offsets in the cell.
    axis : {None, 0, 1, 2}, default: None
        None: the weights; 0, 1 or 2: their derivatives by u, v or w.

    Returns
    -------
    (N, 8) float64
        Weight (or derivative) of corner ``c = di + 2 dj + 4 dk``.
    """
    uvw = np.asarray(uvw, dtype=np.float64)
    out = np.ones((uvw.shape[0], 8))
    for c, offsets in enumerate(CORNERS):
        for a in range(3):
            t = uvw[:, a]
            if a == axis:
                out[:, c] *= 1.0 if offsets[a] else -1.0
            else:
                out[:, c] *= t if offsets[a] else 1.0 - t
    return out


def _corner_sum(values: np.ndarray, cells: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """sum over corners of weights[:, c] * values[corner c of each cell]."""
    return _weighted_corners(corner_values(values, cells), weights)


def corner_values(values: np.ndarray, cells: np.ndarray) -> list[np.ndarray]:
    """The 8 corners' node values of each cell (corner ``c = di + 2 dj + 4 dk``), each
    (N,) or (N, C) float64: gathered once for several sums over them."""
    i, j, k = cells[:, 0], cells[:, 1], cells[:, 2]
    return [values[i + di, j + dj, k + dk].astype(np.float64) for di, dj, dk in CORNERS]


def _weighted_corners(terms: list[np.ndarray], weights: np.ndarray) -> np.ndarray:
    """sum over corners of weights[:, c] * terms[c] (``weights`` (N, 8), or (1, 8) for
    the same weights in every cell)."""
    out = None
    for c, term in enumerate(terms):
        wc = weights[:, c] if term.ndim == 1 else weights[:, c, None]
        out = term * wc if out is None else out + term * wc
    assert out is not None
    return out


def _det_at(corners: list[np.ndarray], uvw: np.ndarray) -> np.ndarray:
    """:func:`det_jacobian` from the cells' gathered corner positions
    (:func:`corner_values`), the same sums; ``uvw`` (N, 3), or (1, 3) for every cell."""
    cols = [_weighted_corners(corners, corner_weights(uvw, axis=a)) for a in range(3)]
    return det3(np.stack(cols, axis=-1))


def trilinear(values: np.ndarray, cells: np.ndarray, uvw: np.ndarray) -> np.ndarray:
    """Interpolate node values trilinearly inside cells.

    Parameters
    ----------
    values : (I, J, K) or (I, J, K, C) array
        Node values (node positions give the trilinear map itself).
    cells : (N, 3) int
        Cell indices ``(i, j, k)``, each in ``[0, dim - 2]``.
    uvw : (N, 3) float
        Offsets in the cell, in ``[0, 1]``.

    Returns
    -------
    (N,) or (N, C) float64
    """
    cells = np.asarray(cells, dtype=np.int64)
    values = np.asarray(values)
    if values.ndim == 3:
        return _trilinear_scalar(values, cells, np.asarray(uvw, dtype=np.float64))
    return _corner_sum(values, cells, corner_weights(uvw))


def _trilinear_scalar(values: np.ndarray, cells: np.ndarray, uvw: np.ndarray) -> np.ndarray:
    """:func:`trilinear` of one scalar: the 8 corners gathered from the flat array, then
    seven lerps (u, then v, then w), the same sum as the corner weights' to rounding."""
    flat = values.reshape(-1)
    _, nj, nk = values.shape
    si, sj = nj * nk, nk
    base = (cells[:, 0] * nj + cells[:, 1]) * nk + cells[:, 2]
    u, v, w = uvw[:, 0], uvw[:, 1], uvw[:, 2]

    def at(offset: int) -> np.ndarray:
        return flat.take(base + offset).astype(np.float64, copy=False)

    def lerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
        return a + (b - a) * t

    c00 = lerp(at(0), at(si), u)
    c10 = lerp(at(sj), at(si + sj), u)
    c01 = lerp(at(1), at(si + 1), u)
    c11 = lerp(at(sj + 1), at(si + sj + 1), u)
    return lerp(lerp(c00, c10, v), lerp(c01, c11, v), w)


def trilinear_jacobian(points: np.ndarray, cells: np.ndarray, uvw: np.ndarray) -> np.ndarray:
    """Jacobian of the trilinear map, world units per unit offset.

    Parameters
    ----------
    points : (I, J, K, 3) float
        Node positions.
    cells : (N, 3) int
    uvw : (N, 3) float

    Returns
    -------
    (N, 3, 3) float64
        ``J[n, :, a]`` is the derivative of the position by offset ``a`` (u, v, w).
    """
    cells = np.asarray(cells, dtype=np.int64)
    cols = [_corner_sum(points, cells, corner_weights(uvw, axis=a)) for a in range(3)]
    return np.stack(cols, axis=-1)


def trilinear_gradient(
    values: np.ndarray, points: np.ndarray, cells: np.ndarray, uvw: np.ndarray
) -> np.ndarray:
    """World-space gradient of the trilinear interpolant of a scalar inside cells: the
    computational gradient through the inverse transposed Jacobian of the map.

    Parameters
    ----------
    values : (I, J, K) float
        Node values.
    points : (I, J, K, 3) float
        Node positions.
    cells : (N, 3) int
    uvw : (N, 3) float

    Returns
    -------
    (N, 3) float64
        Scalar units per world unit; zero where the map is singular (a collapsed cell).
    """
    cells = np.asarray(cells, dtype=np.int64)
    g = np.stack(
        [_corner_sum(values, cells, corner_weights(uvw, axis=a)) for a in range(3)], axis=-1
    )
    jac = trilinear_jacobian(points, cells, uvw)  # (N, 3, 3): column a = d x / d offset a
    # solve J^T grad = g with the adjugate: grad = adj(J^T) g / det(J)
    det = det3(jac)
    a = jac
    adj_t = np.empty_like(a)  # adj(J^T) = adj(J)^T: the cofactor matrix of J
    for r in range(3):
        r1, r2 = (r + 1) % 3, (r + 2) % 3
        for c in range(3):
            c1, c2 = (c + 1) % 3, (c + 2) % 3
            adj_t[:, r, c] = a[:, r1, c1] * a[:, r2, c2] - a[:, r1, c2] * a[:, r2, c1]
    scale = np.abs(jac).max(axis=(1, 2)) ** 3
    ok = np.abs(det) > 1e-12 * scale
    out = np.einsum("nrc,nc->nr", adj_t, g) / np.where(ok, det, 1.0)[:, None]
    out[~ok] = 0.0
    return out


def det3(m: np.ndarray) -> np.ndarray:
    """Determinants of (..., 3, 3) matrices in closed form (the triple product of the
    columns): much quicker than ``numpy.linalg.det`` for many small matrices.

    Returns
    -------
    (...) float64
    """
    m = np.asarray(m, dtype=np.float64)
    return (
        m[..., 0, 0] * (m[..., 1, 1] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 1])
        - m[..., 0, 1] * (m[..., 1, 0] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 0])
        + m[..., 0, 2] * (m[..., 1, 0] * m[..., 2, 1] - m[..., 1, 1] * m[..., 2, 0])
    )


def det_jacobian(points: np.ndarray, cells: np.ndarray, uvw: np.ndarray) -> np.ndarray:
    """Determinant of the trilinear map's Jacobian, world volume per unit (u, v, w).

    Returns
    -------
    (N,) float64
    """
    return det3(trilinear_jacobian(points, cells, uvw))


def all_cells(dims: tuple[int, int, int], blanked: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) int64 indices of a lattice's cells, i fastest (lattice id order).

    Parameters
    ----------
    dims : (I, J, K)
        Node counts.
    blanked : (I-1, J-1, K-1) bool, optional
        Cells to leave out.
    """
    i, j, k = (d - 1 for d in dims)
    kk, jj, ii = np.meshgrid(np.arange(k), np.arange(j), np.arange(i), indexing="ij")
    cells = np.stack([ii.ravel(), jj.ravel(), kk.ravel()], axis=1).astype(np.int64)
    if blanked is not None:
        cells = cells[~blanked[cells[:, 0], cells[:, 1], cells[:, 2]]]
    return cells


def cell_volumes(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Physical volume of each cell (absolute), by 2 x 2 x 2 Gauss quadrature, which is
    exact for the trilinear map's Jacobian determinant.

    Returns
    -------
    (N,) float64, world units cubed
    """
    vol = np.zeros(cells.shape[0])
    for u in _GAUSS:
        for v in _GAUSS:
            for w in _GAUSS:
                uvw = np.broadcast_to(np.array([u, v, w]), (cells.shape[0], 3))
                vol += det_jacobian(points, cells, uvw)
    return np.abs(vol) / 8.0


def lattice_volumes(points: np.ndarray) -> np.ndarray:
    """Physical volume of every lattice cell, in lattice id order: the same sums as
    :func:`cell_volumes` over all cells (bit for bit), by a parallel numba kernel
    (:func:`._lattice.lattice_volumes`; :func:`lattice_volumes_numpy` is its numpy
    twin).

    Parameters
    ----------
    points : (I, J, K, 3) float

    Returns
    -------
    ((I-1) (J-1) (K-1),) float64, world units cubed
    """
    from . import _lattice

    pts = np.ascontiguousarray(points, dtype=np.float64)
    weights = np.array([
        [corner_weights(np.array([[u, v, w]]), axis=a)[0] for a in range(3)]
        for u in _GAUSS for v in _GAUSS for w in _GAUSS
    ])  # fmt: skip
    out = np.empty(int(np.prod([d - 1 for d in pts.shape[:3]])))
    _lattice.lattice_volumes(pts, weights, out)
    return out


def lattice_volumes_numpy(points: np.ndarray) -> np.ndarray:
    """:func:`lattice_volumes` in numpy (the same sums as :func:`cell_volumes`, on the
    lattice's corner slices rather than gathered corners): the reference the kernel is
    tested against."""
    ni, nj, nk = (d - 1 for d in points.shape[:3])
    corners = [
        points[di : ni + di, dj : nj + dj, dk : nk + dk].astype(np.float64)
        for di, dj, dk in CORNERS
    ]
    vol = np.zeros((ni, nj, nk))
    for u in _GAUSS:
        for v in _GAUSS:
            for w in _GAUSS:
                cols = []
                for a in range(3):
                    weights = corner_weights(np.array([[u, v, w]]), axis=a)[0]
                    col = corners[0] * weights[0]
                    for c in range(1, 8):
                        col = col + corners[c] * weights[c]
                    cols.append(col)
                vol += det3(np.stack(cols, axis=-1))
    return np.ascontiguousarray((np.abs(vol) / 8.0).transpose(2, 1, 0).ravel())


def cell_boxes(points: np.ndarray) -> np.ndarray:
    """Axis-aligned bounding box of every lattice cell, in lattice id order (a parallel
    numba kernel; :func:`cell_boxes_numpy` is its numpy twin).

    Parameters
    ----------
    points : (I, J, K, 3) float

    Returns
    -------
    ((I-1) (J-1) (K-1), 6) float64
        ``(xmin, ymin, zmin, xmax, ymax, zmax)``; a cell lies in its corners' box.
    """
    from . import _lattice

    pts = np.ascontiguousarray(points, dtype=np.float64)
    out = np.empty((int(np.prod([d - 1 for d in pts.shape[:3]])), 6))
    _lattice.cell_boxes(pts, out)
    return out


def boxes_float32(boxes: np.ndarray) -> np.ndarray:
    """(C, 6) float32 boxes (lower corner, upper corner) that hold the float64 ``boxes``:
    each bound rounded outward (a parallel numba kernel)."""
    from . import _lattice

    out = np.empty(boxes.shape, dtype=np.float32)
    _lattice.boxes_float32(np.ascontiguousarray(boxes, dtype=np.float64), out)
    return out


def cell_boxes_float32(points: np.ndarray) -> np.ndarray:
    """``boxes_float32(cell_boxes(points))``, bit for bit, in one parallel pass: ((I-1)
    (J-1) (K-1), 6) float32 (half the bytes of the float64 boxes, never made)."""
    from . import _lattice

    pts = np.ascontiguousarray(points, dtype=np.float64)
    out = np.empty((int(np.prod([d - 1 for d in pts.shape[:3]])), 6), dtype=np.float32)
    _lattice.cell_boxes_float32(pts, out)
    return out


def cell_boxes_numpy(points: np.ndarray) -> np.ndarray:
    """:func:`cell_boxes` in numpy (the same arrays and shapes): the reference the
    kernel is tested against."""
    ni, nj, nk = (d - 1 for d in points.shape[:3])
    corners = np.stack([points[di : ni + di, dj : nj + dj, dk : nk + dk] for di, dj, dk in CORNERS])
    lo = corners.min(axis=0).transpose(2, 1, 0, 3).reshape(-1, 3)
    hi = corners.max(axis=0).transpose(2, 1, 0, 3).reshape(-1, 3)
    return np.ascontiguousarray(np.concatenate([lo, hi], axis=1))


#: cells a chunk of :func:`uniform_points`'s volumes and bounds (their corners: 192 bytes
#: a cell)
BOUND_CHUNK = 65_536


def uniform_points(points: np.ndarray, cells: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """``n`` points uniformly distributed in the physical volume of the given cells.

    Rejection sampling under an envelope: a cell drawn in proportion to a bound of its
    Jacobian determinant, then (u, v, w) accepted with probability |det J(u, v, w)| /
    bound.

    Parameters
    ----------
    points : (I, J, K, 3) float
    cells : (M, 3) int
        The cells that make up the volume (e.g. the unblanked ones).
    n : int
    seed : int, default: 0

    Returns
    -------
    (n, 3) float64
    """
    rng = np.random.default_rng(seed)
    # the volumes and an upper bound of |det J| per cell from a 3 x 3 x 3 sample (with a
    # margin), a chunk of cells at a time from their corners gathered once: the sums of
    # cell_volumes and det_jacobian, bit for bit, without gathering them 35 times over
    vol = np.zeros(cells.shape[0])
    bound = np.zeros(cells.shape[0])
    for lo in range(0, cells.shape[0], BOUND_CHUNK):
        part = slice(lo, lo + BOUND_CHUNK)
        corners = corner_values(points, cells[part])
        for u in _GAUSS:
            for v in _GAUSS:
                for w in _GAUSS:
                    vol[part] += _det_at(corners, np.array([[u, v, w]]))
        for u in (0.0, 0.5, 1.0):
            for v in (0.0, 0.5, 1.0):
                for w in (0.0, 0.5, 1.0):
                    det = np.abs(_det_at(corners, np.array([[u, v, w]])))
                    bound[part] = np.maximum(bound[part], det)
    vol = np.abs(vol) / 8.0
    bound = bound[vol > 0]
    cells = cells[vol > 0]
    bound *= 1.25
    prob = bound / bound.sum()
    out = []
    have = 0
    while have < n:
        m = max(1024, 2 * (n - have))
        pick = rng.choice(cells.shape[0], size=m, p=prob)
        uvw = rng.random((m, 3))
        det = np.abs(det_jacobian(points, cells[pick], uvw))
        ok = rng.random(m) * bound[pick] < det
        out.append(trilinear(points, cells[pick[ok]], uvw[ok]))
        have += int(ok.sum())
    return np.concatenate(out)[:n]


def _spread(x: np.ndarray) -> np.ndarray:
    """(n,) uint64 the low 21 bits of ``x`` spread to every third bit."""
    x = x.astype(np.uint64) & np.uint64(0x1FFFFF)
    for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                        (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249)):  # fmt: skip
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def morton_codes(ijk: np.ndarray) -> np.ndarray:
    """(n,) uint64 the Morton codes of integer coordinates (n, 3) (i, j, k), each
    below 2^21: bit b of i, j, k at bits 3 b, 3 b + 1, 3 b + 2."""
    return (
        _spread(ijk[:, 0])
        | (_spread(ijk[:, 1]) << np.uint64(1))
        | (_spread(ijk[:, 2]) << np.uint64(2))
    )
