"""Image comparison: RMSE, PSNR and SSIM between two images (raw .npy or PNG), over
black, over white and of alpha."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import ImageError, located

BACKGROUNDS = ("black", "white", "both")


def load_image(path: str | os.PathLike[str]) -> np.ndarray:
    """An image as (H, W, 3) RGB over black in [0, 1]: a raw premultiplied RGBA .npy
    (its colour is already over black) or an 8-bit PNG."""
    return load_rgba(path)[..., :3]


def load_rgba(path: str | os.PathLike[str]) -> np.ndarray:
    """An image as (H, W, 4) float64 premultiplied RGBA: a raw .npy as written (an
    (H, W, 3) one is taken as opaque), or an 8-bit PNG (opaque, unless it has an alpha
    channel, which is then premultiplied in)."""
    p = Path(path)
    if p.suffix.lower() == ".npy":
        try:
            a = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ImageError(located(p, f"not a readable .npy image ({exc})")) from None
        if a.ndim != 3 or a.shape[2] not in (3, 4) or not np.all(np.isfinite(a)):
            raise ImageError(located(p, f"expected a finite (H, W, 4) array, got shape {a.shape}"))
        return _with_alpha(a.astype(np.float64), np.ones(a.shape[:2]))
    try:
        from PIL import Image

        with Image.open(p) as im:
            if "A" in im.getbands() or "transparency" in im.info:
                rgba = np.asarray(im.convert("RGBA"), dtype=np.float64) / 255.0
                return np.concatenate([rgba[..., :3] * rgba[..., 3:], rgba[..., 3:]], axis=-1)
            return _with_alpha(np.asarray(im.convert("RGB"), dtype=np.float64) / 255.0, 1.0)
    except (OSError, ValueError, SyntaxError, EOFError, Image.DecompressionBombError) as exc:
        # what Pillow raises for a file it cannot decode varies with the format
        raise ImageError(located(p, f"not a readable image ({exc})")) from None


def _with_alpha(a: np.ndarray, alpha) -> np.ndarray:
    if a.shape[2] == 4:
        return a
    return np.concatenate([a, np.broadcast_to(alpha, a.shape[:2])[..., None]], axis=-1)


def over(rgba: np.ndarray, background: float) -> np.ndarray:
    """(H, W, 3): the premultiplied image (H, W, 4) over a grey ``background`` (0 black,
    1 white)."""
    return rgba[..., :3] + background * (1.0 - rgba[..., 3:4])


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR in dB, peak 1, of two arrays of the same shape (inf when equal)."""
    mse = float(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2))
    return float("inf") if mse == 0 else float(10 * np.log10(1.0 / mse))


def compare_images(a: np.ndarray, b: np.ndarray, background: str = "both") -> dict[str, float]:
    """Metrics of two premultiplied RGBA images (H, W, 4) in [0, 1].

    Parameters
    ----------
    a, b : numpy.ndarray
        (H, W, 4) premultiplied RGBA (what :func:`load_rgba` returns).
    background : {"black", "white", "both"}
        Which composite ``rmse``, ``psnr`` and ``ssim`` describe: over black, over
        white, or ``"both"``, the worse of the two.

    Returns
    -------
    dict
        ``rmse``, ``psnr`` (dB) and ``ssim`` over ``background``; ``psnr_black``,
        ``ssim_black``, ``psnr_white``, ``ssim_white`` of each composite; ``psnr_alpha``
        of the alpha channels.
    """
    if background not in BACKGROUNDS:
        raise ImageError(f"background must be one of {', '.join(BACKGROUNDS)}, got {background!r}")
    if a.shape != b.shape:
        raise ImageError(f"images differ in shape: {a.shape} and {b.shape}")
    black, white = metrics(over(a, 0.0), over(b, 0.0)), metrics(over(a, 1.0), over(b, 1.0))
    if background == "both":
        chosen = {k: (max if k == "rmse" else min)(black[k], white[k]) for k in black}
    else:
        chosen = black if background == "black" else white
    return {
        **chosen,
        "psnr_black": black["psnr"],
        "ssim_black": black["ssim"],
        "psnr_white": white["psnr"],
        "ssim_white": white["ssim"],
        "psnr_alpha": psnr(a[..., 3], b[..., 3]),
    }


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
    if min(a.shape[:2]) < 3:
        raise ImageError(f"images of {a.shape[1]} x {a.shape[0]} pixels are too small for SSIM")
    win = min(7, (min(a.shape[:2]) - 1) // 2 * 2 + 1)  # odd, and no larger than the image
    ssim = float(structural_similarity(a, b, data_range=1.0, channel_axis=-1, win_size=win))
    return {"rmse": rmse, "psnr": psnr, "ssim": ssim}


def save_diff(a: np.ndarray, b: np.ndarray, path: str | os.PathLike[str]) -> None:
    """A PNG of |a - b| (all channels' largest), scaled so the largest difference is white."""
    from .image import save_png

    d = np.abs(a - b).max(axis=2)
    d = d / d.max() if d.max() > 0 else d
    rgba = np.stack([d, d, d, np.ones_like(d)], axis=-1)
    save_png(rgba, path)
