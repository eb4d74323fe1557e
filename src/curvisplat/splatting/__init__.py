"""Splatting renderer: a splat set to an image, in stages (ALGORITHM.md section 5).

:mod:`.options` says how (kernel, order, normalisation, filters), :mod:`.prepare` puts a
set in the renderer's layout (geometry once, colours per transfer function),
:mod:`.renderer` runs a frame's stages, whose numba kernels are the underscored
modules, and :mod:`.reference` is the plain-numpy twin the tests compare them with.
"""

from .oneshot import render
from .options import RenderOptions, Timings
from .reference import render_reference
from .renderer import SplatRenderer

__all__ = ["RenderOptions", "SplatRenderer", "Timings", "render", "render_reference"]
