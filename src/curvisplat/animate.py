"""Turntable animations: GIF through Pillow, MP4 through imageio's ffmpeg (extra
``curvisplat[video]``)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from .errors import CurvisplatError
from .image import to_rgb8
from .io._atomic import atomic_path
from .splatset import SplatSet
from .splatting import RenderOptions, SplatRenderer
from .transfer import TransferFunction


def write_turntable(
    splats: SplatSet,
    tf: TransferFunction,
    options: RenderOptions,
    path: str | os.PathLike[str],
    *,
    frames: int,
    camera_for: Callable[[float], object],
    background=None,
    fps: float = 24.0,
    progress: bool = False,
) -> None:
    """Render ``frames`` views turning a full circle and write them as a GIF or MP4.

    Parameters
    ----------
    camera_for : callable
        Camera for an azimuth offset in degrees.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise CurvisplatError(f"{path}: the animation must be a .gif or an .mp4")
    if frames < 1:
        raise CurvisplatError("--frames must be >= 1")
    if suffix == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError:
            raise CurvisplatError("MP4 output needs pip install 'curvisplat[video]'") from None
    renderer = SplatRenderer(splats, tf, options)
    steps = range(frames)
    if progress:
        from tqdm import tqdm

        steps = tqdm(steps, desc="rendering", unit="frame", leave=False)
    images = [to_rgb8(renderer.render(camera_for(360.0 * f / frames)), background) for f in steps]
    with atomic_path(path, suffix=suffix) as tmp:
        if suffix == ".gif":
            from PIL import Image

            pics = [Image.fromarray(im) for im in images]
            pics[0].save(
                tmp,
                format="GIF",
                save_all=True,
                append_images=pics[1:],
                duration=round(1000 / fps),
                loop=0,
            )
        else:
            import imageio.v2 as imageio

            with imageio.get_writer(tmp, fps=fps, format="FFMPEG", codec="libx264") as w:
                for im in images:
                    w.append_data(im)
