"""Camera arithmetic of the splatting kernels: eye and clip coordinates, pixel
positions (CONTRACT.md), and the Jacobian of the pixel position by the eye position."""

from __future__ import annotations

from .._jit import inline


@inline
def eye_clip(view, proj, x, y, z):
    """A world point's eye coordinates and clip-space w."""
    e0 = view[0, 0] * x + view[0, 1] * y + view[0, 2] * z + view[0, 3]
    e1 = view[1, 0] * x + view[1, 1] * y + view[1, 2] * z + view[1, 3]
    e2 = view[2, 0] * x + view[2, 1] * y + view[2, 2] * z + view[2, 3]
    w = proj[3, 0] * e0 + proj[3, 1] * e1 + proj[3, 2] * e2 + proj[3, 3]
    return e0, e1, e2, w


@inline
def pixel(proj, e0, e1, e2, w, width, height):
    """Normalised device x, y and pixel position (CONTRACT.md) of an eye point."""
    nx = (proj[0, 0] * e0 + proj[0, 1] * e1 + proj[0, 2] * e2 + proj[0, 3]) / w
    ny = (proj[1, 0] * e0 + proj[1, 1] * e1 + proj[1, 2] * e2 + proj[1, 3]) / w
    return nx, ny, (nx + 1.0) * 0.5 * width - 0.5, (1.0 - ny) * 0.5 * height - 0.5


@inline
def jacobian_row(proj, i, ndc, scale):
    """Row ``i`` of the Jacobian of pixel position by eye position at normalised device
    coordinate ``ndc`` along that axis, times ``scale`` (half the image size over w)."""
    return (
        scale * (proj[i, 0] - ndc * proj[3, 0]),
        scale * (proj[i, 1] - ndc * proj[3, 1]),
        scale * (proj[i, 2] - ndc * proj[3, 2]),
    )
