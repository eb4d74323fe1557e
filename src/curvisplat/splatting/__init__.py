"""Splatting renderer: footprints, the tiled numba rasteriser and its numpy reference."""

from .reference import render_reference
from .splat import RenderOptions, SplatRenderer, Timings, render

__all__ = ["RenderOptions", "SplatRenderer", "Timings", "render", "render_reference"]
