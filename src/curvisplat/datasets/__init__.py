"""Data sets shipped inside the package.

The NASA blunt fin (Hung and Buning, 1985): a 40 x 32 x 32 single-block PLOT3D grid and
solution of supersonic flow over a fin on a flat plate, big-endian float32 without record
markers. It is the default input of every command.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from ..geometry.cells import trilinear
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


# ------------------------------------------------------------------ multi-block cases


def _sub(grid: CurvilinearGrid, lo: tuple[int, int, int], hi: tuple[int, int, int], block: int):
    """The nodes lo .. hi (inclusive) of ``grid`` as a block of their own."""
    sl = tuple(slice(a, b + 1) for a, b in zip(lo, hi, strict=True))
    fields = {name: np.ascontiguousarray(a[sl]) for name, a in grid.fields.items()}
    iblank = None if grid.iblank is None else grid.iblank[sl]
    return CurvilinearGrid(grid.points[sl], fields, iblank, {**grid.meta, "block": block})


def split_blocks(grid: CurvilinearGrid, cuts: tuple, shared: int = 2) -> list[CurvilinearGrid]:
    """``grid`` cut into abutting blocks that share ``shared`` node layers at each cut.

    Parameters
    ----------
    grid : CurvilinearGrid
    cuts : three sequences of int
        Per lattice direction, the node indices where it is cut (the blocks on both sides
        hold the nodes ``cut`` .. ``cut + shared - 1``).
    shared : int, default: 2
        Node layers both neighbours hold (1: a shared face; 2: a shared cell layer).
    """
    ranges = []
    for axis, axis_cuts in enumerate(cuts):
        n = grid.dims[axis]
        starts = [0, *axis_cuts]
        ends = [c + shared - 1 for c in axis_cuts] + [n - 1]
        ranges.append(list(zip(starts, ends, strict=True)))
    blocks = []
    for ri in ranges[0]:
        for rj in ranges[1]:
            for rk in ranges[2]:
                lo, hi = (ri[0], rj[0], rk[0]), (ri[1], rj[1], rk[1])
                blocks.append(_sub(grid, lo, hi, len(blocks)))
    return blocks


def refine(grid: CurvilinearGrid, lo: tuple[int, int, int], hi: tuple[int, int, int],
           factor: int = 2) -> CurvilinearGrid:  # fmt: skip
    """The cells between nodes ``lo`` and ``hi`` of ``grid`` subdivided ``factor``-fold
    along each direction, positions and fields by the trilinear map: the finer block's
    interpolant is the coarse one exactly (a trilinear function is trilinear on every
    sub-box)."""
    axes = [np.arange(a * factor, b * factor + 1) / factor for a, b in zip(lo, hi, strict=True)]
    ii, jj, kk = np.meshgrid(*axes, indexing="ij")
    at = np.stack([ii, jj, kk], axis=-1).reshape(-1, 3)
    last = np.array(grid.dims) - 2
    cells = np.minimum(np.floor(at).astype(np.int64), last)
    uvw = at - cells
    shape = ii.shape
    points = trilinear(grid.points, cells, uvw).reshape(*shape, 3)
    fields = {}
    for name, a in grid.fields.items():
        values = trilinear(a, cells, uvw)
        fields[name] = values.reshape(*shape, *np.shape(a)[3:])
    return CurvilinearGrid(points, fields, None, {**grid.meta, "block": 1})


def blunt_fin_blocks(grid: CurvilinearGrid | None = None) -> list[CurvilinearGrid]:
    """The blunt fin as 4 abutting blocks (cut at node i = 20 and j = 16), each pair of
    neighbours sharing two node layers (one layer of cells): a multi-block case whose
    union is the single-block grid."""
    return split_blocks(blunt_fin() if grid is None else grid, ([20], [16], []), shared=2)


#: the hole cut in the background of :func:`blunt_fin_overset` (nodes, inclusive) and
#: the refined block laid over it
OVERSET_HOLE = ((12, 24), (6, 14), (5, 14))
OVERSET_REFINED = ((9, 27), (3, 17), (2, 17))


def blunt_fin_overset(grid: CurvilinearGrid | None = None) -> list[CurvilinearGrid]:
    """An overset (Chimera) case from the blunt fin: the whole grid as a background
    block with a hole cut (IBLANK 0 at the nodes of :data:`OVERSET_HOLE`), and a block
    of its cells around the hole subdivided 2-fold (:func:`refine`) over it, its outer
    node layer marked as fringe (IBLANK -1, interpolated from block 0). Where both are
    valid (a shell around the hole) the refined block's finer cells win; the union's
    interpolant is the single grid's exactly."""
    g = blunt_fin() if grid is None else grid
    iblank = np.ones(g.dims, dtype=np.int32)
    (i0, i1), (j0, j1), (k0, k1) = OVERSET_HOLE
    iblank[i0 : i1 + 1, j0 : j1 + 1, k0 : k1 + 1] = 0
    background = CurvilinearGrid(g.points, g.fields, iblank, {**g.meta, "block": 0})
    lo = tuple(r[0] for r in OVERSET_REFINED)
    hi = tuple(r[1] for r in OVERSET_REFINED)
    fine = refine(g, lo, hi)
    fringe = np.ones(fine.dims, dtype=np.int32)
    fringe[[0, -1], :, :] = fringe[:, [0, -1], :] = fringe[:, :, [0, -1]] = -1
    return [background, CurvilinearGrid(fine.points, fine.fields, fringe, fine.meta)]
