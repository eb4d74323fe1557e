"""curvisplat: fast direct volume rendering of curvilinear grids by Poisson
sphere/ellipsoid splatting (after Mao, Hong and Kaufman, IEEE Visualization 1995).

:func:`resample`, :func:`render` and :class:`RenderOptions` load on first use: their
modules start numba, and the command line picks numba's code generation target before
that (see :mod:`curvisplat.prebuilt`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.3.0"

from . import datasets, prebuilt
from .analysis import cell_quality, grid_size, jacobian, scalar_variance
from .camera import Camera
from .errors import (
    CameraError,
    CurvisplatError,
    FieldError,
    FileFormatError,
    GridError,
    ImageError,
    OutputError,
    ParameterError,
    SplatFileError,
    TransferFunctionError,
)
from .grid import CurvilinearGrid
from .image import save_png, save_raw
from .io import (
    Plot3DFormat,
    as_grid,
    from_vtk,
    read,
    read_blocks,
    read_plot3d,
    read_series,
    write_npz,
    write_plot3d,
)
from .raycast import raycast
from .splatset import SplatSet
from .transfer import TransferFunction

if TYPE_CHECKING:
    from .sampling import kernel_weights, resample
    from .splatting import RenderOptions, SplatRenderer, render
    from .viewer.app import view

_LAZY = {
    "kernel_weights": "sampling",
    "resample": "sampling",
    "render": "splatting",
    "RenderOptions": "splatting",
    "SplatRenderer": "splatting",
    "view": "viewer.app",
}


def __getattr__(name: str) -> Any:
    """Import :data:`_LAZY`'s names from their subpackages on first use."""
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__all__ = [
    "Camera",
    "CameraError",
    "CurvilinearGrid",
    "CurvisplatError",
    "FieldError",
    "FileFormatError",
    "GridError",
    "ImageError",
    "OutputError",
    "ParameterError",
    "Plot3DFormat",
    "RenderOptions",
    "SplatFileError",
    "SplatRenderer",
    "SplatSet",
    "TransferFunction",
    "TransferFunctionError",
    "as_grid",
    "cell_quality",
    "datasets",
    "from_vtk",
    "grid_size",
    "jacobian",
    "kernel_weights",
    "prebuilt",
    "raycast",
    "read",
    "read_blocks",
    "read_plot3d",
    "read_series",
    "render",
    "resample",
    "save_png",
    "save_raw",
    "scalar_variance",
    "view",
    "write_npz",
    "write_plot3d",
]
