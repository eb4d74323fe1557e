"""Numba kernel of compositing regions' raw frames (:meth:`SplatRenderer.render_raw`)
front to back into the image, with the rasteriser's own per-pixel arithmetic: what one
process does in its tiles when it composites in regions (:mod:`._raster`)."""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._jit import fast_parallel_kernel
from ._raster import Hull, RayScale, _ray_scale

ONE32 = np.float32(1.0)
ZERO32 = np.float32(0.0)


@fast_parallel_kernel
def composite(planes, boxes, hull: Hull, ray: RayScale, t_min, image) -> None:
    """``image`` (H, W, 4) premultiplied RGBA of the regions' raw planes, front to back.

    A pixel whose transmittance is at most ``t_min`` takes nothing of the regions behind
    (not their kernel sum either), as the rasteriser stops it.

    Parameters
    ----------
    planes : (P,) float32
        The regions' (h, w, 5) R, G, B, T, D over their boxes one after the other, in
        front-to-back order.
    boxes : (R, 5) int64
        Each one's top row, left column, height, width, and where it starts in
        ``planes``; outside its box a region is empty (T = 1, nothing else).
    hull : Hull of the whole grid for this camera
    ray : RayScale
    t_min : float
        The rasteriser's stopping transmittance (``RenderOptions.t_min``).
    image : (H, W, 4) float32, written
    """
    height, width = image.shape[0], image.shape[1]
    for y in prange(height):
        for x in range(width):
            live = hull.near[y, x] <= hull.far[y, x]
            trans = ONE32 if live else ZERO32
            r, g, b, kernels = ZERO32, ZERO32, ZERO32, ZERO32
            for k in range(boxes.shape[0]):
                if trans <= t_min:
                    break  # hidden behind the regions before
                ly, lx = y - boxes[k, 0], x - boxes[k, 1]
                if ly < 0 or lx < 0 or ly >= boxes[k, 2] or lx >= boxes[k, 3]:
                    continue
                o = boxes[k, 4] + 5 * (ly * boxes[k, 3] + lx)
                r += trans * planes[o]
                g += trans * planes[o + 1]
                b += trans * planes[o + 2]
                trans = trans * planes[o + 3]
                kernels += planes[o + 4]
            colour = ONE32
            if ray.on and live and kernels > ZERO32 and trans < ONE32:
                s = _ray_scale(ray, x, y, hull.length[y, x], kernels)
                scaled = math.exp(s * math.log(trans)) if trans > ZERO32 else 0.0
                colour = np.float32((1.0 - scaled) / (1.0 - trans))
                trans = np.float32(scaled)
            image[y, x, 0] = r * colour
            image[y, x, 1] = g * colour
            image[y, x, 2] = b * colour
            image[y, x, 3] = (ONE32 - trans) if live else ZERO32
