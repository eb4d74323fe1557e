"""A colour legend beside the image: the transfer function's colour ramp, its opacity
curve, and the scalar range."""

from __future__ import annotations

import os

import numpy as np
from PIL import Image, ImageDraw

from .image import to_rgb8
from .io._atomic import atomic_path
from .transfer import TransferFunction


def legend_image(tf: TransferFunction, height: int, background, title: str = "") -> Image.Image:
    """A (height x 110) legend: colour bar, opacity curve, labels."""
    width = 110
    bg = tuple(round(255 * c) for c in background)
    fg = (0, 0, 0) if sum(bg) > 382 else (230, 230, 230)
    img = Image.new("RGB", (width, height), bg)
    draw = ImageDraw.Draw(img)
    lo = float(min(tf.rgb_points[0, 0], tf.opacity_points[0, 0]))
    hi = float(max(tf.rgb_points[-1, 0], tf.opacity_points[-1, 0]))
    top, bottom = 24, height - 24
    s = np.linspace(hi, lo, max(2, bottom - top))
    colours = (np.clip(tf.colour(s), 0, 1) * 255).astype(np.uint8)
    for row, c in enumerate(colours):
        draw.line([(12, top + row), (32, top + row)], fill=tuple(int(v) for v in c))
    a = tf.opacity(s)
    pts = [(36 + 20 * float(v), top + row) for row, v in enumerate(a)]
    draw.line(pts, fill=fg)
    draw.text((40, top - 6), f"{hi:.4g}", fill=fg)
    draw.text((40, bottom - 6), f"{lo:.4g}", fill=fg)
    if title:
        draw.text((6, 4), title[:16], fill=fg)
    return img


def save_png_with_colorbar(
    rgba: np.ndarray,
    path: str | os.PathLike[str],
    tf: TransferFunction,
    background,
    title: str = "",
) -> None:
    """The image with its legend on the right, as a PNG (atomically)."""
    from .image import parse_background

    bg = parse_background(background)
    pic = Image.fromarray(to_rgb8(rgba, bg), "RGB")
    legend = legend_image(tf, pic.height, bg, title)
    out = Image.new("RGB", (pic.width + legend.width, pic.height))
    out.paste(pic, (0, 0))
    out.paste(legend, (pic.width, 0))
    with atomic_path(path, suffix=".png") as tmp:
        out.save(tmp, format="PNG")
