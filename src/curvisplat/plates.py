"""Pictures of the sample points themselves, like the paper's Plates 1a and 1b."""

from __future__ import annotations

import os

import numpy as np
from PIL import Image, ImageDraw

from .errors import CurvisplatError
from .io._atomic import atomic_path
from .splatset import SplatSet


def _view_basis(azimuth: float, elevation: float) -> np.ndarray:
    az, el = np.radians(azimuth), np.radians(elevation)
    eye = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.cross([0.0, 0.0, 1.0], eye)
    right /= np.linalg.norm(right)
    up = np.cross(eye, right)
    return np.stack([right, up, eye])


def _panel(
    points: np.ndarray, lo: np.ndarray, hi: np.ndarray, size: int, title: str, colour
) -> Image.Image:
    img = np.zeros((size, size), dtype=np.float64)
    margin = 0.06 * size
    span = float(max(hi[0] - lo[0], hi[1] - lo[1])) or 1.0
    scale = (size - 2 * margin) / span
    centre = 0.5 * (lo + hi)
    if points.shape[0]:
        x = size / 2 + (points[:, 0] - centre[0]) * scale
        y = size / 2 - (points[:, 1] - centre[1]) * scale
        ix = np.clip(x.astype(int), 0, size - 1)
        iy = np.clip(y.astype(int), 0, size - 1)
        np.add.at(img, (iy, ix), 1.0)
    # dot density to brightness: one point is clearly visible, crowds saturate
    level = 1.0 - np.exp(-img / 1.5)
    rgb = (np.stack([level * c for c in colour], axis=-1) * 255).astype(np.uint8)
    panel = Image.fromarray(rgb, "RGB")
    ImageDraw.Draw(panel).text((8, 6), title, fill=(230, 230, 230))
    return panel


def save_samples_png(
    splats: SplatSet,
    path: str | os.PathLike[str],
    *,
    size: int = 512,
    azimuth: float = -60.0,
    elevation: float = 25.0,
) -> None:
    """Write sphere centres (left) and ellipsoid centres (right) as two panels.

    Parameters
    ----------
    splats : SplatSet
    path : path-like
        PNG to write (atomically).
    size : int, default: 512
        Height and width of each panel in pixels.
    azimuth, elevation : float, default: -60, 25
        View direction in degrees, as in :meth:`Camera.orbit`.
    """
    if not isinstance(size, int | np.integer) or isinstance(size, bool) or not 16 <= size <= 8192:
        raise CurvisplatError(f"panel size must be an integer in 16 .. 8192 pixels, got {size!r}")
    basis = _view_basis(azimuth, elevation)
    sph = splats.sphere_centers.astype(np.float64) @ basis[:2].T
    ell = splats.ellipsoid_centers.astype(np.float64) @ basis[:2].T
    both = np.concatenate([sph, ell]) if splats.n_points else np.zeros((1, 2))
    lo, hi = both.min(axis=0), both.max(axis=0)
    left = _panel(sph, lo, hi, size, f"{splats.n_spheres} sphere points", (0.55, 0.8, 1.0))
    right = _panel(ell, lo, hi, size, f"{splats.n_ellipsoids} ellipsoid points", (1.0, 0.75, 0.4))
    out = Image.new("RGB", (2 * size + 4, size), (40, 40, 40))
    out.paste(left, (0, 0))
    out.paste(right, (size + 4, 0))
    with atomic_path(path, suffix=".png") as tmp:
        out.save(tmp, format="PNG")
