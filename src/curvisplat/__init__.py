"""curvisplat: fast direct volume rendering of curvilinear grids by Poisson
sphere/ellipsoid splatting (after Mao, Hong and Kaufman, IEEE Visualization 1995)."""

from __future__ import annotations

__version__ = "0.3.0"

from . import datasets
from .analysis import cell_quality, grid_size, jacobian, scalar_variance
from .camera import Camera
from .errors import (
    CameraError,
    CurvisplatError,
    FieldError,
    FileFormatError,
    GridError,
    ImageError,
    SplatFileError,
    TransferFunctionError,
)
from .grid import CurvilinearGrid
from .image import save_png, save_raw
from .io import Plot3DFormat, from_vtk, read, read_blocks, read_plot3d, write_npz, write_plot3d
from .raycast import raycast
from .sampling import resample
from .splatset import SplatSet
from .splatting import RenderOptions, render
from .transfer import TransferFunction

__all__ = [
    "Camera",
    "CameraError",
    "CurvilinearGrid",
    "CurvisplatError",
    "FieldError",
    "FileFormatError",
    "GridError",
    "ImageError",
    "Plot3DFormat",
    "RenderOptions",
    "SplatFileError",
    "SplatSet",
    "TransferFunction",
    "TransferFunctionError",
    "cell_quality",
    "datasets",
    "from_vtk",
    "grid_size",
    "jacobian",
    "raycast",
    "read",
    "read_blocks",
    "read_plot3d",
    "render",
    "resample",
    "save_png",
    "save_raw",
    "scalar_variance",
    "write_npz",
    "write_plot3d",
]
