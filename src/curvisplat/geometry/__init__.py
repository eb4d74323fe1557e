"""Geometry of curvilinear grids and of sphere/ellipsoid extents, written once for every
stage: the trilinear map and its Jacobian, cell boxes and volumes, uniform points in a
grid's volume, the union of a multi-block grid's blocks and point location in it, and
which extents hold a point.

Plain numpy here; the numba twins (``_trilinear``, ``_blocks``, ``_extents``) are what
the sampling, splatting and ray casting kernels import.
"""

from .blocks import BlockSet, block_set
from .boundary import union_boundary, union_uniform_points
from .cells import (
    all_cells,
    cell_boxes,
    cell_volumes,
    corner_weights,
    det3,
    det_jacobian,
    trilinear,
    trilinear_gradient,
    trilinear_jacobian,
    uniform_points,
)
from .extents import ExtentIndex, bounding_radii, extent_volumes, unit_ball_maps
from .locate import locate_points

__all__ = [
    "BlockSet",
    "ExtentIndex",
    "all_cells",
    "block_set",
    "bounding_radii",
    "cell_boxes",
    "cell_volumes",
    "corner_weights",
    "det3",
    "det_jacobian",
    "extent_volumes",
    "locate_points",
    "trilinear",
    "trilinear_gradient",
    "trilinear_jacobian",
    "uniform_points",
    "union_boundary",
    "union_uniform_points",
    "unit_ball_maps",
]
