"""Compile the renderer's numba kernels ahead of the first frame, in a process of their
own.

numba compiles each kernel on its first call and caches the machine code on disk. Right
after installing, the first ``curvisplat render`` of a grid would compile the sampling
kernels, resample, then compile the renderer's kernels, all on one core. The command line
instead starts ``python -m curvisplat.splatting.warmup`` when it has to resample: that
process renders a tiny splat set, so the renderer's kernels compile on the other core
while the main process compiles and runs the sampling, and the first frame then loads
them from numba's cache. The helper leaves out the image filter's kernels: the default
frame does not filter (``RenderOptions.postfilter`` is 0 since ray normalisation), and
:func:`warm_up_filter` compiles them for a caller that asks for the filter. With the cache already warm it
only loads them (about a second of the other core). Any failure here only costs the
main process its own compilation.
"""

from __future__ import annotations

import subprocess
import sys
from types import TracebackType

import numpy as np


def warm_up(image_filter: bool = True) -> None:
    """Render a 160 x 160 image of a few splats in a unit box with the default options,
    so that every kernel of the default frame (with ``image_filter``, the image filter's
    too) is compiled with the argument types a real splat set gives them."""
    from ..camera import Camera
    from ..grid import CurvilinearGrid
    from ..splatset import SplatSet
    from ..transfer import TransferFunction
    from .oneshot import render
    from .options import RenderOptions

    axis = np.linspace(0.0, 1.0, 3)
    points = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1)
    grid = CurvilinearGrid(points, {"density": points[..., 0]})
    boundary_points, boundary_quads = grid.boundary_surface()
    splats = SplatSet(
        np.array([[0.3, 0.5, 0.5], [0.7, 0.5, 0.5]]),
        np.array([0.3, 0.3]),
        np.array([0.2, 0.8]),
        np.array([[0.5, 0.5, 0.5]]),
        np.diag([0.4, 0.2, 0.1])[None],
        np.array([0.5]),
        boundary_points=boundary_points,
        boundary_quads=boundary_quads,
        meta={"volume": 1.0},
    )
    options = RenderOptions(postfilter=0.6 if image_filter else 0.0)
    render(splats, Camera.orbit(grid.bounds, 160, 160), TransferFunction.default(), options)


def warm_up_filter() -> None:
    """Compile the image filter's kernels (see :func:`warm_up`) on a tiny image, with
    the argument types of a real frame."""
    from ._filter import live_pixels
    from .renderer import post_filter

    near = np.zeros((4, 4), dtype=np.float32)
    far = np.ones((4, 4), dtype=np.float32)
    live_pixels(near, far)
    post_filter(np.zeros((4, 4, 4), dtype=np.float32), (near, far), 0.6)


def start() -> subprocess.Popen | None:
    """Start :func:`warm_up` without the image filter in a background process (None if
    that fails, or when numba is not compiling at all)."""
    import numba

    if numba.config.DISABLE_JIT:
        return None
    try:
        return subprocess.Popen(
            [sys.executable, "-m", "curvisplat.splatting.warmup", "--no-filter"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    except OSError:
        return None


def finish(process: subprocess.Popen | None, timeout: float = 120.0) -> None:
    """Wait for a process from :func:`start` (compiling the same kernels twice at once
    gains nothing); stop it after ``timeout`` seconds."""
    if process is None:
        return
    if timeout > 0:
        try:
            process.wait(timeout=timeout)
            return
        except subprocess.TimeoutExpired:
            pass
    process.kill()
    process.wait()


class Alongside:
    """A context for a resampling during which the renderer's kernels compile in a
    helper process (:func:`start`, when :meth:`start` is called: on a cache miss), and
    after which the helper is waited for. Nothing happens when ``enabled`` is False or the shipped kernels are
    in numba's cache (:func:`curvisplat.prebuilt.ready`). An exception in the block
    stops the helper at once.

    Examples
    --------
    >>> with Alongside(True) as helper:  # doctest: +SKIP
    ...     splats = cached_resample(..., on_miss=helper.start)
    """

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self.process: subprocess.Popen | None = None

    def start(self) -> None:
        from .. import prebuilt

        if self.enabled and self.process is None and not prebuilt.ready():
            self.process = start()

    def __enter__(self) -> Alongside:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.process is None:
            return
        if kind is None:
            finish(self.process)
        else:
            finish(self.process, timeout=0.0)  # stopped at once


if __name__ == "__main__":
    warm_up(image_filter="--no-filter" not in sys.argv[1:])
