"""The scalar's gradient at a splat set's points, for shading."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import SplatFileError
from ..geometry import trilinear_gradient
from ..splatset import SplatSet


def with_gradients(splats: SplatSet, grid, scalar: str | None = None) -> SplatSet:
    """The set with the world-space gradient of the scalar's trilinear interpolant at
    each point (``sphere_gradients``, ``ellipsoid_gradients``), from the points'
    computational coordinates in ``grid`` (the grid or the blocks the set came from).

    Parameters
    ----------
    scalar : str, optional
        Default the scalar the set carries (``meta["scalar"]``).

    Raises
    ------
    SplatFileError
        For a set without computational coordinates, or one that does not fit the grid.
    """
    from ..io import as_blocks

    grids = as_blocks(grid)
    name = scalar or splats.meta.get("scalar") or "density"
    cells, uvw, blocks = splats.computational_coordinates(len(grids))
    out = np.zeros((splats.n_points, 3))
    for b, g in enumerate(grids):
        mine = blocks == b
        if np.any(cells[mine].max(axis=0, initial=0) > np.array(g.dims) - 2):
            raise SplatFileError("the splat set's cells do not fit this grid's dims")
        values = g.scalar(g.field_name(name))
        out[mine] = trilinear_gradient(values, g.points, cells[mine], uvw[mine])
    ns = splats.n_spheres
    return replace(splats, sphere_gradients=out[:ns], ellipsoid_gradients=out[ns:])
