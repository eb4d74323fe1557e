"""Animations: turntables of one solution and time series (one resampling, each step
revalued), as GIF through Pillow or MP4 through imageio's ffmpeg (extra
``curvisplat[video]``), with the frames optionally also written one by one as PNGs and
as raw CONTRACT.md images."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

from .errors import CurvisplatError
from .image import to_rgb8
from .io._atomic import atomic_path
from .splatset import SplatSet
from .splatting import RenderOptions, SplatRenderer
from .transfer import TransferFunction


def check_animation_path(path: str | os.PathLike[str]) -> str:
    """The output's suffix (".gif" or ".mp4"); MP4 needs imageio."""
    suffix = Path(path).suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise CurvisplatError(f"{path}: the animation must be a .gif or an .mp4")
    if suffix == ".mp4":
        try:
            import imageio.v2  # noqa: F401
        except ImportError:
            raise CurvisplatError("MP4 output needs pip install 'curvisplat[video]'") from None
    return suffix


def frame_folder(path: str | os.PathLike[str] | None) -> Path | None:
    """A folder for numbered frames, made when missing (None stays None)."""
    if path is None:
        return None
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise CurvisplatError(f"{folder}: exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CurvisplatError(f"{folder}: cannot make the folder ({exc.strerror or exc})") from None
    return folder


class FrameSink:
    """Where an animation's frames go: kept for the GIF or MP4, and written as
    ``frame_0000.png`` ... into ``frames_dir`` and ``frame_0000.npy`` ... into
    ``raw_dir`` as they come."""

    def __init__(self, background=None, frames_dir=None, raw_dir=None) -> None:
        self.background = background
        self.frames_dir = frame_folder(frames_dir)
        self.raw_dir = frame_folder(raw_dir)
        self.images: list = []

    def add(self, rgba) -> None:
        from .image import save_png, save_raw

        k = len(self.images)
        if self.raw_dir is not None:
            save_raw(rgba, self.raw_dir / f"frame_{k:04d}.npy")
        if self.frames_dir is not None:
            save_png(rgba, self.frames_dir / f"frame_{k:04d}.png", self.background)
        self.images.append(to_rgb8(rgba, self.background))

    def write(self, path: str | os.PathLike[str], fps: float) -> None:
        write_video(self.images, path, fps)


def write_video(images: list, path: str | os.PathLike[str], fps: float) -> None:
    """(H, W, 3) uint8 frames as a GIF or an MP4 (atomically)."""
    suffix = check_animation_path(path)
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


def _steps(n: int, progress: bool, what: str):
    if not progress:
        return range(n)
    from tqdm import tqdm

    return tqdm(range(n), desc=what, unit="frame", leave=False)


def write_series(
    splats: SplatSet,
    steps: Sequence,
    scalar: str,
    tf: TransferFunction,
    options: RenderOptions,
    path: str | os.PathLike[str],
    *,
    camera_for: Callable[[int], object],
    value_range: str | tuple[float, float] = "series",
    sink: FrameSink | None = None,
    fps: float = 24.0,
    progress: bool = False,
) -> list[tuple[float, float]]:
    """Animate a time series: each step revalues ``splats`` (its points' computational
    coordinates, no resampling) and is rendered with ``camera_for(step)``.

    Parameters
    ----------
    steps : sequence of list of CurvilinearGrid
        Each step's blocks, in the order of the blocks the set was resampled from
        (a :class:`curvisplat.io.series.Series`, maybe restricted to some blocks).
    value_range : "series", "step" or (lo, hi)
        What the transfer function spans: the scalar's range over every step (fixed,
        the default), each step's own, or a given one.

    Returns
    -------
    list of (lo, hi)
        The range each step was rendered with.
    """
    import numpy as np

    check_animation_path(path)
    sink = sink or FrameSink()
    if len(steps) < 1:
        raise CurvisplatError("the series has no step")
    box = splats.bounds
    diagonal = float(np.linalg.norm(box[:, 1] - box[:, 0])) or 1.0
    fixed = None
    if isinstance(value_range, tuple):
        fixed = value_range
    elif value_range == "series":
        per_step = [_range(step, scalar) for step in steps]
        fixed = (min(r[0] for r in per_step), max(r[1] for r in per_step))
    elif value_range != "step":
        raise CurvisplatError(f"the range must be series, step or LO,HI, got {value_range!r}")
    renderer = SplatRenderer(splats, tf, options)
    used = []
    for k in _steps(len(steps), progress, "rendering steps"):
        stepped = splats.revalue(steps[k], scalar)
        lo, hi = fixed if fixed is not None else _range(steps[k], scalar)
        renderer.set_values(stepped, tf.resolve(lo, hi if hi > lo else lo + 1.0, diagonal))
        sink.add(renderer.render(camera_for(k)))
        used.append((lo, hi))
    sink.write(path, fps)
    return used


def _range(blocks, scalar: str) -> tuple[float, float]:
    values = [g.scalar(g.field_name(scalar)) for g in blocks]
    return min(float(v.min()) for v in values), max(float(v.max()) for v in values)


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
    sink: FrameSink | None = None,
) -> None:
    """Render ``frames`` views turning a full circle and write them as a GIF or MP4.

    Parameters
    ----------
    camera_for : callable
        Camera for an azimuth offset in degrees.
    sink : FrameSink, optional
        Where the frames also go (numbered PNGs and raw images); its background wins.
    """
    check_animation_path(path)
    if frames < 1:
        raise CurvisplatError("--frames must be >= 1")
    sink = sink or FrameSink(background)
    renderer = SplatRenderer(splats, tf, options)
    for f in _steps(frames, progress, "rendering"):
        sink.add(renderer.render(camera_for(360.0 * f / frames)))
    sink.write(path, fps)
