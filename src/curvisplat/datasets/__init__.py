"""Data sets shipped inside the package.

The NASA blunt fin (Hung and Buning, 1985): a 40 x 32 x 32 single-block PLOT3D grid and
solution of supersonic flow over a fin on a flat plate, big-endian float32 without record
markers. It is the default input of every command.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from ..grid import CurvilinearGrid


def blunt_fin_paths() -> tuple[Path, Path]:
    """Paths of the bundled blunt fin's grid (XYZ) and solution (Q) files."""
    root = resources.files(__name__) / "data"
    return Path(str(root / "bluntfinxyz.bin")), Path(str(root / "bluntfinq.bin"))


def blunt_fin() -> CurvilinearGrid:
    """The NASA blunt fin grid with its Q solution (density, momentum, energy and all
    derived fields by name).

    Examples
    --------
    >>> from curvisplat.datasets import blunt_fin
    >>> g = blunt_fin()
    >>> g.dims
    (40, 32, 32)
    """
    from ..io import read_plot3d

    xyz, q = blunt_fin_paths()
    return read_plot3d(xyz, q)[0]


def blunt_fin_wall_distance(xyz: np.ndarray, grid: CurvilinearGrid | None = None) -> np.ndarray:
    """Distance of points to the blunt fin's solid walls: the fin or the flat plate.

    The plate is the grid's k = 0 face, the plane z = 0. The fin is its j = 0 face, a
    prism along z (its cross-section changes with height by under 0.002 length units,
    which a test holds): a half-cylinder nose of radius 0.5 and flat sides, so the
    distance to it is the distance in the xy plane to the face's j = 0, k = 0 row of
    nodes, taken as a polyline (the nose is sampled every 0.2 units, so its chords lie
    within 0.01 of the circle).

    Parameters
    ----------
    xyz : (N, 3) float array
        Points in the grid's physical coordinates (length units of the grid file).
    grid : CurvilinearGrid, optional
        The blunt fin grid, when already read.

    Returns
    -------
    (N,) float64 array
        Distance to the nearer wall, in the grid's length units.
    """
    g = blunt_fin() if grid is None else grid
    outline = np.asarray(g.points[:, 0, 0, :2], dtype=np.float64)
    a, ab = outline[:-1], np.diff(outline, axis=0)
    pts = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    out = np.empty(len(pts))
    for s in range(0, len(pts), 4096):  # chunks bound the (chunk, segments, 2) arrays
        part = slice(s, s + 4096)
        xy = pts[part, None, :2]
        t = np.clip(((xy - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
        gap = xy - (a + t[..., None] * ab)
        out[part] = np.sqrt((gap * gap).sum(-1)).min(axis=1)
    return np.minimum(out, np.abs(pts[:, 2]))
