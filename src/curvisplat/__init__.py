"""curvisplat: fast direct volume rendering of curvilinear grids by Poisson
sphere/ellipsoid splatting (after Mao, Hong and Kaufman, IEEE Visualization 1995)."""

from __future__ import annotations

__version__ = "0.1.0"

from . import datasets
from .analysis import cell_quality, grid_size, jacobian, scalar_variance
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
from .io import Plot3DFormat, from_vtk, read, read_blocks, read_plot3d, write_npz, write_plot3d
from .sampling import resample
from .splatset import SplatSet

__all__ = [
    "CameraError",
    "CurvilinearGrid",
    "CurvisplatError",
    "FieldError",
    "FileFormatError",
    "GridError",
    "ImageError",
    "Plot3DFormat",
    "SplatFileError",
    "SplatSet",
    "TransferFunctionError",
    "cell_quality",
    "datasets",
    "from_vtk",
    "grid_size",
    "jacobian",
    "read",
    "read_blocks",
    "read_plot3d",
    "resample",
    "scalar_variance",
    "write_npz",
    "write_plot3d",
]
