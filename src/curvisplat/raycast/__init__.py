"""The reference ray caster: the volume rendering integral of CONTRACT.md on the
trilinear (isoparametric) interpolant of a curvilinear grid.

Each pixel's ray is clipped to the grid's bounding box and cut into segments of length
``step`` (default: a thousandth of the box diagonal); the integrand is taken at each
segment's midpoint (midpoint rule, second order in the step), located by Newton
inversion of the trilinear map in the previous segment's cell or a neighbour it points
to, else through a bin grid of cell bounding boxes. Outside the grid and in blanked
cells the extinction is 0.

The numba kernels are imported on first use, so that importing :mod:`curvisplat` does
not start numba (the command line picks numba's code generation target first, see
:mod:`curvisplat.prebuilt`).
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from ..errors import CurvisplatError
from ..grid import CurvilinearGrid
from ..transfer import TransferFunction

__all__ = ["default_step", "locate_cells", "raycast"]


def locate_cells(
    grid: CurvilinearGrid, queries: np.ndarray, start_cells: np.ndarray | None = None
) -> np.ndarray:
    """(Q,) int64: the lattice id ``i + (I-1) (j + (J-1) k)`` of the unblanked cell
    holding each world point (Q, 3), or -1 outside the grid or in blanked cells.

    ``start_cells`` (Q, 3), a cell near each point, makes the search a short walk.
    """
    from . import _kernels as k

    q = np.ascontiguousarray(np.asarray(queries, dtype=np.float64).reshape(-1, 3))
    start = (
        np.full((q.shape[0], 3), -1, dtype=np.int64)
        if start_cells is None
        else np.ascontiguousarray(start_cells, dtype=np.int64)
    )
    bins, _ = _bins(grid)
    return k.inside_grid(np.ascontiguousarray(grid.points), grid.cell_blanked(), q, start, bins)


def default_step(grid: CurvilinearGrid) -> float:
    """The default segment length: 1/1000 of the bounding-box diagonal."""
    b = np.asarray(grid.bounds)
    return float(np.linalg.norm(b[1::2] - b[0::2])) / 1000.0


def _bins(grid: CurvilinearGrid, target: int = 48):
    """A uniform bin grid over the bounding box listing the cells whose bounding boxes
    meet each bin (CSR arrays), with each listed cell's box widened by 1e-6 of its size
    (beyond the point location's tolerance)."""
    from ..sampling.poisson import cell_boxes

    boxes = cell_boxes(grid.points)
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
    bins = (lo, inv, dims, np.cumsum(start), listed, np.ascontiguousarray(wide[listed]))
    return bins, (lo, hi)


def raycast(
    grid: CurvilinearGrid,
    scalar: str | np.ndarray,
    camera: Camera,
    tf: TransferFunction | None = None,
    *,
    step: float | None = None,
    t_min: float = 1e-6,
) -> np.ndarray:
    """Ray cast a grid's scalar field: (H, W, 4) float32 premultiplied RGBA.

    Parameters
    ----------
    grid : CurvilinearGrid
    scalar : str or (I, J, K) array
    camera : Camera
    tf : TransferFunction, optional
        Default blue to red, resolved on the grid's scalar range and box.
    step : float, optional
        Segment length in world units (default :func:`default_step`).
    t_min : float, default: 1e-6
        A ray stops once its transmittance is below this.
    """
    from . import _kernels as k

    values = (
        grid.scalar(scalar) if isinstance(scalar, str) else np.asarray(scalar, dtype=np.float64)
    )
    if values.shape != grid.dims:
        raise CurvisplatError(f"scalar has shape {values.shape}, the grid {grid.dims}")
    b = np.asarray(grid.bounds)
    diag = float(np.linalg.norm(b[1::2] - b[0::2]))
    tf = (tf or TransferFunction.default()).resolve(float(values.min()), float(values.max()), diag)
    step = default_step(grid) if step is None else float(step)
    if not step > 0:
        raise CurvisplatError(f"step must be > 0, got {step!r}")
    lo_tf = float(min(tf.rgb_points[0, 0], tf.opacity_points[0, 0], values.min()))
    hi_tf = float(max(tf.rgb_points[-1, 0], tf.opacity_points[-1, 0], values.max()))
    xs = np.linspace(lo_tf, hi_tf, 8192)
    rgb = np.ascontiguousarray(tf.colour(xs))
    tau = np.ascontiguousarray(tf.extinction(xs))
    bins, (lo, hi) = _bins(grid)
    # integrals of tau and of colour times tau from xs[0] to each node, exact for the
    # linear interpolants: per interval dx (c0 t0 + (c0 dt + t0 dc) / 2 + dc dt / 3)
    dx = xs[1] - xs[0]
    t0, dt = tau[:-1], np.diff(tau)
    c0, dc = rgb[:-1], np.diff(rgb, axis=0)
    per = np.empty((xs.size - 1, 4))
    per[:, 0] = dx * (t0 + 0.5 * dt)
    per[:, 1:] = dx * (
        c0 * t0[:, None] + 0.5 * (c0 * dt[:, None] + t0[:, None] * dc) + dc * dt[:, None] / 3.0
    )
    tf_int = np.zeros((xs.size, 4))
    tf_int[1:] = np.cumsum(per, axis=0)
    origins, ends = camera.rays()
    image = np.zeros((camera.height, camera.width, 4))
    box = np.concatenate([lo - 1e-9 * diag, hi + 1e-9 * diag])
    k.cast(
        np.ascontiguousarray(grid.points),
        np.ascontiguousarray(values),
        grid.cell_blanked(),
        np.ascontiguousarray(origins),
        np.ascontiguousarray(ends),
        box,
        step,
        xs,
        rgb,
        tau,
        bins,
        tf_int,
        t_min,
        image,
    )
    return image.astype(np.float32)
