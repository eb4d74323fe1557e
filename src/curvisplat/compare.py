"""Image comparison: RMSE, PSNR and SSIM between two images (raw .npy or PNG)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import ImageError, located


def load_image(path: str | os.PathLike[str]) -> np.ndarray:
    """An image as (H, W, 3) RGB over black in [0, 1]: a raw premultiplied RGBA .npy
    (its colour is already over black) or an 8-bit PNG."""
    p = Path(path)
    if p.suffix.lower() == ".npy":
        try:
            a = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ImageError(located(p, f"not a readable .npy image ({exc})")) from None
        if a.ndim != 3 or a.shape[2] not in (3, 4) or not np.all(np.isfinite(a)):
            raise ImageError(located(p, f"expected a finite (H, W, 4) array, got shape {a.shape}"))
        return a[..., :3].astype(np.float64)
    try:
        from PIL import Image

        with Image.open(p) as im:
            return np.asarray(im.convert("RGB"), dtype=np.float64) / 255.0
    except (OSError, ValueError, SyntaxError, EOFError, Image.DecompressionBombError) as exc:
        # what Pillow raises for a file it cannot decode varies with the format
        raise ImageError(located(p, f"not a readable image ({exc})")) from None


def metrics(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """RMSE, PSNR (peak 1, RGB over black) and SSIM (scikit-image, RGB) of two images."""
    if a.shape != b.shape:
        raise ImageError(f"images differ in shape: {a.shape} and {b.shape}")
    mse = float(np.mean((a - b) ** 2))
    rmse = float(np.sqrt(mse))
    psnr = float("inf") if mse == 0 else float(10 * np.log10(1.0 / mse))
    try:
        from skimage.metrics import structural_similarity
    except ImportError:
        raise ImageError("SSIM needs scikit-image: pip install 'curvisplat[quality]'") from None
    win = min(7, min(a.shape[:2]) // 2 * 2 + 1)
    ssim = float(structural_similarity(a, b, data_range=1.0, channel_axis=-1, win_size=win))
    return {"rmse": rmse, "psnr": psnr, "ssim": ssim}


def save_diff(a: np.ndarray, b: np.ndarray, path: str | os.PathLike[str]) -> None:
    """A PNG of |a - b| (all channels' largest), scaled so the largest difference is white."""
    from .image import save_png

    d = np.abs(a - b).max(axis=2)
    d = d / d.max() if d.max() > 0 else d
    rgba = np.stack([d, d, d, np.ones_like(d)], axis=-1)
    save_png(rgba, path)
