"""A plain, serial numpy splatter: the reference the tiled numba renderer is tested
against. Same splats, same maths, none of the speed: projection by matrix algebra
(general inverses, no orthogonality shortcut), numpy's sort and exp, one splat at a time
over its whole bounding box."""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from ..splatset import SplatSet
from ..transfer import TransferFunction
from .footprint import footprint
from .splat import RenderOptions, amplitude_weights, resolve_tf


def render_reference(
    splats: SplatSet,
    camera: Camera,
    tf: TransferFunction | None = None,
    options: RenderOptions | None = None,
) -> np.ndarray:
    """Render like :func:`curvisplat.render`, slowly: (H, W, 4) float64."""
    options = options or RenderOptions()
    tf = resolve_tf(splats, tf or TransferFunction.default())
    values = splats.values()
    tau = tf.extinction(values)
    weight = amplitude_weights(splats, options)
    keep = tau > 0
    centers = splats.centers()[keep]
    axes = splats.axes()[keep]
    scale = (tau * weight)[keep]
    colour = tf.colour(values[keep])
    width, height = camera.width, camera.height
    view, proj = camera.view_matrix, camera.projection_matrix
    rot = view[:3, :3]

    eye = centers @ rot.T + view[:3, 3]
    clip = np.concatenate([eye, np.ones((eye.shape[0], 1))], axis=1) @ proj.T
    w = clip[:, 3]
    ndc = clip[:, :2] / w[:, None]
    sx = (ndc[:, 0] + 1) * 0.5 * width - 0.5
    sy = (1 - ndc[:, 1]) * 0.5 * height - 0.5
    # d(pixel)/d(eye), (N, 2, 3)
    jac = np.empty((eye.shape[0], 2, 3))
    jac[:, 0] = 0.5 * width * (proj[0, :3][None] - ndc[:, 0:1] * proj[3, :3][None]) / w[:, None]
    jac[:, 1] = -0.5 * height * (proj[1, :3][None] - ndc[:, 1:2] * proj[3, :3][None]) / w[:, None]
    sigma_eye = rot @ np.einsum("nai,naj->nij", axes, axes) @ rot.T
    sigma2 = jac @ sigma_eye @ np.transpose(jac, (0, 2, 1))
    det0 = np.linalg.det(sigma2)
    sigma2 = sigma2 + options.lowpass * np.eye(2)
    det = np.linalg.det(sigma2)
    conic = np.linalg.inv(sigma2)
    if camera.perspective:
        d = eye / np.linalg.norm(eye, axis=1, keepdims=True)
    else:
        d = np.broadcast_to([0.0, 0.0, 1.0], eye.shape)
    a_eye = np.linalg.inv(sigma_eye)
    half_chord = 1.0 / np.sqrt(np.einsum("ni,nij,nj->n", d, a_eye, d))
    amp = scale * half_chord * np.sqrt(np.maximum(det0, 0) / det)
    depth = -eye[:, 2]

    trans = np.ones((height, width))
    rgb = np.zeros((height, width, 3))
    order = np.argsort(depth.astype(np.float32), kind="stable")
    for n in order:
        if w[n] <= 1e-12:
            continue
        rx, ry = np.sqrt(sigma2[n, 0, 0]), np.sqrt(sigma2[n, 1, 1])
        x0, x1 = max(0, int(np.ceil(sx[n] - rx))), min(width - 1, int(np.floor(sx[n] + rx)))
        y0, y1 = max(0, int(np.ceil(sy[n] - ry))), min(height - 1, int(np.floor(sy[n] + ry)))
        if x0 > x1 or y0 > y1:
            continue
        xs, ys = np.meshgrid(np.arange(x0, x1 + 1) - sx[n], np.arange(y0, y1 + 1) - sy[n])
        q = conic[n, 0, 0] * xs**2 + 2 * conic[n, 0, 1] * xs * ys + conic[n, 1, 1] * ys**2
        tr = trans[y0 : y1 + 1, x0 : x1 + 1]
        live = (q < 1.0) & (tr > options.t_min)
        f = footprint(options.kernel, np.sqrt(np.clip(q, 0.0, 1.0)))
        new = tr * np.exp(-np.where(live, amp[n] * f, 0.0))
        rgb[y0 : y1 + 1, x0 : x1 + 1] += (tr - new)[..., None] * colour[n]
        trans[y0 : y1 + 1, x0 : x1 + 1] = new
    out = np.concatenate([rgb, (1.0 - trans)[..., None]], axis=2)
    if options.clip_to_grid and splats.boundary_points is not None:
        inside = silhouette_reference(splats.boundary_points, splats.boundary_quads, camera)
        if inside is not None:
            out *= inside[..., None]
    return out


def silhouette_reference(
    points: np.ndarray, quads: np.ndarray, camera: Camera
) -> np.ndarray | None:
    """(H, W) bool: pixel centres inside the projection of any boundary triangle (edges
    included); None when a node is at or behind the eye."""
    clip = (
        np.concatenate([points, np.ones((points.shape[0], 1))], axis=1)
        @ (camera.projection_matrix @ camera.view_matrix).T
    )
    if np.any(clip[:, 3] <= 1e-12):
        return None
    ndc = clip[:, :2] / clip[:, 3:4]
    px = np.stack(
        [(ndc[:, 0] + 1) * 0.5 * camera.width - 0.5, (1 - ndc[:, 1]) * 0.5 * camera.height - 0.5],
        axis=1,
    )
    inside = np.zeros((camera.height, camera.width), dtype=bool)
    for tri in np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]):
        v = px[tri]  # (3, 2)
        lo = np.maximum(np.ceil(v.min(axis=0)).astype(int), 0)
        hi = np.minimum(np.floor(v.max(axis=0)).astype(int), [camera.width - 1, camera.height - 1])
        if np.any(lo > hi):
            continue
        xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        m = np.array(
            [[v[1, 0] - v[0, 0], v[2, 0] - v[0, 0]], [v[1, 1] - v[0, 1], v[2, 1] - v[0, 1]]]
        )
        if abs(np.linalg.det(m)) < 1e-300:
            continue
        st = np.linalg.solve(m, np.stack([xs.ravel() - v[0, 0], ys.ravel() - v[0, 1]]))
        eps = 1e-9
        hit = (st[0] >= -eps) & (st[1] >= -eps) & (st[0] + st[1] <= 1 + eps)
        inside[ys.ravel()[hit], xs.ravel()[hit]] = True
    return inside
