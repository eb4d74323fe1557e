"""The one-shot :func:`render`: one frame of a set, in this process or on the cluster
that holds it."""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from ..transfer import TransferFunction
from .options import RenderOptions
from .renderer import SplatRenderer


def render(
    splats,
    camera: Camera | None = None,
    tf: TransferFunction | None = None,
    options: RenderOptions | None = None,
) -> np.ndarray:
    """Render a splat set: (H, W, 4) float32 premultiplied RGBA (CONTRACT.md).

    Parameters
    ----------
    splats : SplatSet or DistributedSplatSet
        A set resampled on a Dask cluster renders there, region by region
        (:class:`.distributed.DistributedRenderer`: keep one for several frames).
    camera : Camera, optional
        Default :meth:`Camera.default_view` of ``splats.bounds``: the command line's
        default view, 512 x 512.
    tf : TransferFunction, optional
        Default :meth:`TransferFunction.default` (blue to red, linear opacity ramp).
    options : RenderOptions, optional

    Returns
    -------
    (H, W, 4) float32
        Colour premultiplied by alpha, and alpha = 1 - transmittance.

    Notes
    -----
    To render several frames of one set, keep a :class:`SplatRenderer`: this prepares
    the set each call.
    """
    from ..sampling.distributed import DistributedSplatSet

    if isinstance(splats, DistributedSplatSet):
        from .distributed import DistributedRenderer

        with DistributedRenderer(splats, tf, options) as renderer:
            return renderer.render(camera)
    return SplatRenderer(splats, tf, options).render(camera)
