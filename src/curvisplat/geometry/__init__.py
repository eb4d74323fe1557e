"""Geometry of curvilinear grids and of sphere/ellipsoid extents, written once for every
stage: the trilinear map and its Jacobian, cell boxes and volumes, uniform points in a
grid's volume, point location, and which extents hold a point.

Plain numpy here; the numba twins (``_trilinear``, ``_locate``, ``_extents``) are what
the sampling, splatting and ray casting kernels import.
"""

from .cells import (
    all_cells,
    cell_boxes,
    cell_volumes,
    corner_weights,
    det3,
    det_jacobian,
    trilinear,
    trilinear_jacobian,
    uniform_points,
)
from .extents import ExtentIndex, bounding_radii, extent_volumes, unit_ball_maps
from .locate import CellBins, cell_bins, locate_cells

__all__ = [
    "CellBins",
    "ExtentIndex",
    "all_cells",
    "bounding_radii",
    "cell_bins",
    "cell_boxes",
    "cell_volumes",
    "corner_weights",
    "det3",
    "det_jacobian",
    "extent_volumes",
    "locate_cells",
    "trilinear",
    "trilinear_jacobian",
    "uniform_points",
    "unit_ball_maps",
]
