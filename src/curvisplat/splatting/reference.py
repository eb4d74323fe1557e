"""A plain, serial numpy splatter: the reference the tiled numba renderer is tested
against. Same splats, same maths, none of the speed: projection by matrix algebra
(general inverses, no orthogonality shortcut), numpy's sort and exp, one splat at a time
over its whole bounding box. Cutting kernels at the grid's boundary uses the same
formulas as the renderer, reached another way (3 x 3 solves instead of a basis)."""

from __future__ import annotations

import math

import numpy as np

from ..camera import Camera
from ..kernels import SIGMA, footprint
from ..splatset import SplatSet
from ..transfer import TransferFunction
from .options import RenderOptions
from .prepare import amplitude_weights, resolve_tf
from .regions import regions_of
from .renderer import filter_sigma


def render_reference(
    splats: SplatSet,
    camera: Camera,
    tf: TransferFunction | None = None,
    options: RenderOptions | None = None,
) -> np.ndarray:
    """Render like :func:`curvisplat.render`, slowly: (H, W, 4) float64 (in the same
    k-d regions, :mod:`.regions`, each composited alone, then front to back)."""
    options = options or RenderOptions()
    tf = resolve_tf(splats, tf or TransferFunction.default())
    values = splats.values()
    tau = tf.extinction(values)
    hull = None
    if options.clip_to_grid and splats.boundary_points is not None:
        hull = hull_reference(splats.boundary_points, splats.boundary_quads, camera)
    inside = None
    if hull is not None and options.ray_normalise:
        inside = inside_length_reference(splats.boundary_points, splats.boundary_quads, camera)
    weight = amplitude_weights(splats, options, cut=hull is not None)
    normalise = options.ray_normalise and hull is not None
    keep = np.ones(tau.shape, dtype=bool) if normalise else tau > 0
    centers = splats.centers()[keep]
    axes = splats.axes()[keep]
    scale = (tau * weight)[keep]
    geo_scale = weight[keep]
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
    dad = np.einsum("ni,nij,nj->n", d, a_eye, d)
    half_chord = 1.0 / np.sqrt(dad)
    amp = scale * half_chord * np.sqrt(np.maximum(det0, 0) / det)
    geo = geo_scale * half_chord * np.sqrt(np.maximum(det0, 0) / det)
    depth = -eye[:, 2]
    if hull is not None:
        # the kernel's depth on the ray through a pixel offset: the eye offset across the
        # ray direction u that maps to it (3 x 3 solve), then the kernel's peak along u
        u = d if camera.perspective else np.broadcast_to([0.0, 0.0, -1.0], eye.shape)
        cz = -u[:, 2]
        system = np.concatenate([jac, u[:, None, :]], axis=1)  # (N, 3, 3)
        offsets = np.linalg.solve(system, np.broadcast_to(np.eye(3)[:, :2], (len(u), 3, 2)))
        grad = -np.einsum("ni,nij,njk->nk", u, a_eye, offsets) / dad[:, None] * cz[:, None]
        spread = SIGMA * half_chord * cz  # sigma of the kernel along the ray, in depth
    else:
        grad = spread = None

    order = np.argsort(depth.astype(np.float32), kind="stable")
    runs = [order]
    if options.regions > 1 and options.order == "depth":
        # k-d regions front to back, each composited alone from full transmittance, and
        # left out where the regions before have made the pixel opaque
        tree = regions_of(splats.centers(), splats.bounds, options.regions)
        rank = tree.ranks(camera)[tree.leaf_of(splats.centers()[keep])][order]
        runs = [order[rank == r] for r in range(tree.n_regions)]
    trans = np.ones((height, width))
    rgb = np.zeros((height, width, 3))
    kernels = np.zeros((height, width))
    for run in runs:
        t, c, k = _composite_run(run, w, sigma2, sx, sy, conic, options, hull, depth, grad,
                                 spread, amp, geo, colour, width, height)  # fmt: skip
        seen = trans > options.t_min  # a pixel opaque before the run takes nothing of it
        rgb += np.where(seen[..., None], trans[..., None] * c, 0.0)
        trans = np.where(seen, trans * t, trans)
        kernels += np.where(seen, k, 0.0)
    if normalise:
        trans, rgb = _normalised_rays(trans, rgb, kernels, hull, inside, camera)
    out = np.concatenate([rgb, (1.0 - trans)[..., None]], axis=2)
    live = np.ones((height, width), dtype=bool) if hull is None else hull[0] <= hull[1]
    out *= live[..., None]
    sigma = filter_sigma(options.postfilter, int(live.sum()))
    if sigma > 0:
        out = post_filter_reference(out, live, sigma)
    return out


def _composite_run(order, w, sigma2, sx, sy, conic, options, hull, depth, grad, spread, amp,
                   geo, colour, width, height):  # fmt: skip
    """(transmittance, colour, kernel sum) of the splats ``order`` composited front to
    back from full transmittance, each one over its whole bounding box."""
    erf = np.vectorize(math.erf, otypes=[float])
    trans = np.ones((height, width))
    rgb = np.zeros((height, width, 3))
    kernels = np.zeros((height, width))  # what the kernels give each ray at unit extinction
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
        if hull is not None:
            zc = depth[n] + grad[n, 0] * xs + grad[n, 1] * ys
            near = hull[0][y0 : y1 + 1, x0 : x1 + 1]
            far = hull[1][y0 : y1 + 1, x0 : x1 + 1]
            scale_z = 1.0 / (np.sqrt(2.0) * spread[n])
            lo = np.clip((near - zc) * scale_z, -30, 30)
            hi = np.clip((far - zc) * scale_z, -30, 30)
            f = f * np.maximum(0.5 * (erf(hi) - erf(lo)), 0.0)
        new = tr * np.exp(-np.where(live, amp[n] * f, 0.0))
        rgb[y0 : y1 + 1, x0 : x1 + 1] += (tr - new)[..., None] * colour[n]
        trans[y0 : y1 + 1, x0 : x1 + 1] = new
        kernels[y0 : y1 + 1, x0 : x1 + 1] += np.where(live, geo[n] * f, 0.0)
    return trans, rgb, kernels


def _normalised_rays(trans, rgb, kernels, hull, inside, camera):
    """Each pixel's transmittance and colour with its optical depths scaled by L / D
    (:attr:`RenderOptions.ray_normalise`): L the world length of its ray inside the grid
    (``inside`` eye depth, stretched along the ray's direction found through the
    inverse projection)."""
    from ._raster import SCALE_MAX, SCALE_MIN

    near, far = hull
    h, w = trans.shape
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    ndc = np.stack([2 * xs / w - 1, 1 - 2 * ys / h, np.ones_like(xs), np.ones_like(xs)], -1)
    stretch = np.ones((h, w))
    if camera.perspective:  # the ray through each pixel, in eye space, per unit depth
        eye = ndc @ np.linalg.inv(camera.projection_matrix).T
        d = eye[..., :3] / eye[..., 3:4]
        stretch = np.linalg.norm(d / -d[..., 2:3], axis=-1)
    live = (near <= far) & (kernels > 0) & (trans < 1)
    length = np.where(live, inside * stretch, 0.0)
    s = np.clip(length / np.where(live, kernels, 1.0), SCALE_MIN, SCALE_MAX)
    scaled = np.where(live, trans**s, trans)
    ratio = np.where(live, (1 - scaled) / np.where(live, 1 - trans, 1.0), 1.0)
    return scaled, rgb * ratio[..., None]


def post_filter_reference(image: np.ndarray, live: np.ndarray, sigma: float) -> np.ndarray:
    """The renderer's image filter done directly in 2-D: each live pixel becomes the
    Gaussian-weighted mean (``sigma`` pixels, radius ceil(3 sigma)) of the live pixels
    around it; the others are zero. (H, W, C) and (H, W) bool in, (H, W, C) float64 out."""
    radius = max(1, math.ceil(3.0 * sigma))
    h, w = live.shape
    m = live.astype(np.float64)
    pad_img = np.pad(image * m[..., None], ((radius, radius), (radius, radius), (0, 0)))
    pad_m = np.pad(m, radius)
    num = np.zeros(image.shape)
    den = np.zeros((h, w))
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            wk = math.exp(-0.5 * (dx * dx + dy * dy) / sigma**2)
            ys, xs = slice(radius + dy, radius + dy + h), slice(radius + dx, radius + dx + w)
            num += wk * pad_img[ys, xs]
            den += wk * pad_m[ys, xs]
    return np.where(live[..., None], num / np.where(live, den, 1.0)[..., None], 0.0)


def hull_reference(
    points: np.ndarray, quads: np.ndarray, camera: Camera
) -> tuple[np.ndarray, np.ndarray] | None:
    """(near, far), (H, W): the least and greatest eye depth of the boundary triangles
    holding each pixel centre (edges included; interpolated in 1 / depth under
    perspective), inf and -inf where none does; None when a node is at or behind the
    eye."""
    hits = _triangle_depths(points, quads, camera)
    if hits is None:
        return None
    near = np.full((camera.height, camera.width), np.inf)
    far = np.full((camera.height, camera.width), -np.inf)
    for where, z in hits:
        np.minimum.at(near, where, z)
        np.maximum.at(far, where, z)
    return near, far


def _triangle_depths(points: np.ndarray, quads: np.ndarray, camera: Camera):
    """Per boundary triangle (quads split in two), the pixel centres it holds (edges
    included) as (rows, columns) and its eye depth at each; None when a node is at or
    behind the eye."""
    hom = np.concatenate([points, np.ones((points.shape[0], 1))], axis=1)
    eye = hom @ camera.view_matrix.T
    clip = hom @ (camera.projection_matrix @ camera.view_matrix).T
    if np.any(clip[:, 3] <= 1e-12) or np.any(eye[:, 2] >= 0):
        return None
    ndc = clip[:, :2] / clip[:, 3:4]
    px = np.stack(
        [(ndc[:, 0] + 1) * 0.5 * camera.width - 0.5, (1 - ndc[:, 1]) * 0.5 * camera.height - 0.5],
        axis=1,
    )
    zq = 1.0 / -eye[:, 2] if camera.perspective else -eye[:, 2]
    out = []
    for tri in np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]):
        v = px[tri]  # (3, 2)
        lo = np.maximum(np.ceil(v.min(axis=0)).astype(int), 0)
        hi = np.minimum(np.floor(v.max(axis=0)).astype(int), [camera.width - 1, camera.height - 1])
        if np.any(lo > hi):
            continue
        m = np.array(
            [[v[1, 0] - v[0, 0], v[2, 0] - v[0, 0]], [v[1, 1] - v[0, 1], v[2, 1] - v[0, 1]]]
        )
        if abs(np.linalg.det(m)) < 1e-300:
            continue
        xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        st = np.linalg.solve(m, np.stack([xs.ravel() - v[0, 0], ys.ravel() - v[0, 1]]))
        eps = 1e-9
        hit = (st[0] >= -eps) & (st[1] >= -eps) & (st[0] + st[1] <= 1 + eps)
        z = zq[tri[0]] * (1 - st[0] - st[1]) + zq[tri[1]] * st[0] + zq[tri[2]] * st[1]
        z = 1.0 / z[hit] if camera.perspective else z[hit]
        out.append(((ys.ravel()[hit], xs.ravel()[hit]), z))
    return out


def inside_length_reference(
    points: np.ndarray, quads: np.ndarray, camera: Camera
) -> np.ndarray | None:
    """(H, W): the eye depth each pixel's ray spends inside the closed boundary surface,
    found without the quads' winding: the depths of every triangle holding the pixel
    centre, sorted, the repeats of a centre on a shared edge merged, and paired as entry
    and exit; far - near where they do not pair up. None when a node is at or behind
    the eye."""
    hull = hull_reference(points, quads, camera)
    if hull is None:
        return None
    crossings: dict[tuple[int, int], list[float]] = {}
    for (ys, xs), z in _triangle_depths(points, quads, camera):
        for y, x, d in zip(ys.tolist(), xs.tolist(), z.tolist(), strict=True):
            crossings.setdefault((y, x), []).append(d)
    near, far = hull
    out = np.where(near <= far, far - near, 0.0)
    for (y, x), depths in crossings.items():
        depths.sort()
        merged = [depths[0]]
        for d in depths[1:]:
            if d - merged[-1] > 1e-7 * max(1.0, abs(d)):
                merged.append(d)
        if len(merged) % 2 == 0:
            out[y, x] = sum(merged[1::2]) - sum(merged[0::2])
    return out


def silhouette_reference(
    points: np.ndarray, quads: np.ndarray, camera: Camera
) -> np.ndarray | None:
    """(H, W) bool: pixel centres inside the projection of any boundary triangle (edges
    included); None when a node is at or behind the eye."""
    hull = hull_reference(points, quads, camera)
    return None if hull is None else hull[0] <= hull[1]
