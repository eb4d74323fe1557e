"""Images: raw premultiplied RGBA arrays, PNG output, background colours, legends."""

from __future__ import annotations

import os

import numpy as np

from .errors import ImageError
from .io._atomic import atomic_path

NAMED_BACKGROUNDS = {"black": (0.0, 0.0, 0.0), "white": (1.0, 1.0, 1.0)}


def parse_background(text: str | tuple[float, float, float] | None) -> tuple[float, float, float]:
    """``"black"``, ``"white"`` or ``"R,G,B"`` (0-1 or 0-255) to an RGB triple in [0, 1]."""
    if text is None:
        return NAMED_BACKGROUNDS["black"]
    if isinstance(text, tuple):
        return tuple(float(v) for v in text)  # type: ignore[return-value]
    if text.lower() in NAMED_BACKGROUNDS:
        return NAMED_BACKGROUNDS[text.lower()]
    try:
        parts = [float(v) for v in text.split(",")]
    except ValueError:
        parts = []
    if len(parts) != 3 or any(not np.isfinite(v) or v < 0 for v in parts):
        raise ImageError(f"background must be black, white or R,G,B, got {text!r}")
    if max(parts) > 1.0:
        if max(parts) > 255:
            raise ImageError(f"background components must be <= 255, got {text!r}")
        parts = [v / 255.0 for v in parts]
    return (parts[0], parts[1], parts[2])


def to_rgb8(rgba: np.ndarray, background=None) -> np.ndarray:
    """Premultiplied RGBA (H, W, 4) over a background: (H, W, 3) uint8 (CONTRACT.md)."""
    rgba = np.asarray(rgba, dtype=np.float64)
    if rgba.ndim != 3 or rgba.shape[2] != 4:
        raise ImageError(f"expected an (H, W, 4) image, got shape {rgba.shape}")
    bg = np.asarray(parse_background(background))
    rgb = rgba[..., :3] + (1.0 - rgba[..., 3:4]) * bg
    return np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)


def save_png(rgba: np.ndarray, path: str | os.PathLike[str], background=None) -> None:
    """Write a premultiplied RGBA image as an 8-bit RGB PNG over ``background``."""
    from PIL import Image

    with atomic_path(path, suffix=".png") as tmp:
        Image.fromarray(to_rgb8(rgba, background), "RGB").save(tmp, format="PNG")


def save_raw(rgba: np.ndarray, path: str | os.PathLike[str]) -> None:
    """Write the raw float32 (H, W, 4) image with numpy.save (atomically)."""
    with atomic_path(path, suffix=".npy") as tmp:
        np.save(tmp, np.asarray(rgba, dtype=np.float32))
