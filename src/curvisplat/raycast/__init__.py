"""The reference ray caster: the volume rendering integral of CONTRACT.md on the
trilinear (isoparametric) interpolant of a curvilinear grid, or of the union of a
multi-block grid's valid cells (each point taken from the finest cell holding it).

Each pixel's ray is clipped to the grid's bounding box and cut into segments of length
``step`` (default: a thousandth of the box diagonal); the integrand is taken at each
segment's ends (the transfer function pre-integrated between them), located by Newton
inversion of the trilinear map in the previous sample's cell or a neighbour it points
to, else among the cells whose boxes hold the point (:mod:`curvisplat.geometry.blocks`).
Outside the grid and in blanked cells the extinction is 0.

The numba kernels are imported on first use, so that importing :mod:`curvisplat` does
not start numba (the command line picks numba's code generation target first, see
:mod:`curvisplat.prebuilt`).
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from ..errors import ParameterError, require
from ..geometry.blocks import block_set, flat_nodes
from ..grid import CurvilinearGrid, union_bounds
from ..shading import Shading
from ..transfer import TransferFunction

__all__ = ["default_step", "raycast"]


def default_step(grid: CurvilinearGrid | list[CurvilinearGrid]) -> float:
    """The default segment length: 1/1000 of the bounding-box diagonal (of every block)."""
    b = np.asarray(union_bounds(grid))
    return float(np.linalg.norm(b[1::2] - b[0::2])) / 1000.0


def raycast(
    grid,
    scalar: str | np.ndarray = "density",
    camera: Camera | None = None,
    tf: TransferFunction | None = None,
    *,
    step: float | None = None,
    t_min: float = 1e-6,
    shade: bool = False,
    shading: Shading | None = None,
) -> np.ndarray:
    """Ray cast a grid's scalar field: (H, W, 4) float32 premultiplied RGBA.

    Parameters
    ----------
    grid : CurvilinearGrid, pyvista or VTK structured grid, or a list of blocks
        A multi-block (or overset) grid is rendered as the union of its blocks' valid
        cells, each point taken from the finest cell holding it.
    scalar : str, (I, J, K) array, or one such array per block, default: "density"
    camera : Camera, optional
        Default :meth:`Camera.default_view` of the grid's bounds (the command line's).
    tf : TransferFunction, optional
        Default blue to red, resolved on the grid's scalar range and box.
    step : float, optional
        Segment length in world units (default :func:`default_step`).
    t_min : float, default: 1e-6
        A ray stops once its transmittance is below this.
    shade : bool, default: False
        Shade with ``shading`` (default :class:`~curvisplat.shading.Shading`), the
        model the splatter uses, here at the middle of every integration segment.
    """
    from ..io import as_blocks
    from . import _kernels as k

    blocks = as_blocks(grid)
    bounds = union_bounds(blocks)
    camera = Camera.default_view(bounds) if camera is None else camera
    require(camera, Camera, "camera", "a Camera")
    if tf is not None:
        require(tf, TransferFunction, "tf", "a TransferFunction")
    per_block = scalar if isinstance(scalar, list | tuple) else [scalar] * len(blocks)
    if len(per_block) != len(blocks):
        raise ParameterError(f"{len(per_block)} scalar arrays for {len(blocks)} blocks")
    values = [g.scalar_values(v)[0] for g, v in zip(blocks, per_block, strict=True)]
    vmin = float(min(v.min() for v in values))
    vmax = float(max(v.max() for v in values))
    b = np.asarray(bounds)
    diag = float(np.linalg.norm(b[1::2] - b[0::2]))
    tf = (tf or TransferFunction.default()).resolve(vmin, vmax, diag)
    if step is not None and (
        not isinstance(step, int | float | np.number) or isinstance(step, bool)
    ):
        raise ParameterError(f"step must be a positive number, got {step!r}")
    step = default_step(blocks) if step is None else float(step)
    if not step > 0 or not np.isfinite(step):
        raise ParameterError(f"step must be a positive number, got {step!r}")
    lo_tf = float(min(tf.rgb_points[0, 0], tf.opacity_points[0, 0], vmin))
    hi_tf = float(max(tf.rgb_points[-1, 0], tf.opacity_points[-1, 0], vmax))
    xs = np.linspace(lo_tf, hi_tf, 8192)
    rgb = np.ascontiguousarray(tf.colour(xs))
    tau = np.ascontiguousarray(tf.extinction(xs))
    lo, hi = b[0::2], b[1::2]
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
    tables = k.TFTables(
        float(xs[0]), (xs.size - 1) / (xs[-1] - xs[0]) if xs[-1] > xs[0] else 0.0,
        float(dx), rgb, tau, tf_int,
    )  # fmt: skip
    require(shade, bool | np.bool_, "shade", "True or False")
    model = shading or Shading()
    require(model, Shading, "shading", "a Shading")
    params = np.array(
        [model.ambient, model.diffuse, model.specular, model.shininess, model.gradient_opacity]
    )
    k.cast(
        block_set(blocks),
        flat_nodes(values),
        np.ascontiguousarray(origins),
        np.ascontiguousarray(ends),
        box,
        step,
        tables,
        t_min,
        image,
        bool(shade),
        params,
    )
    return image.astype(np.float32)
