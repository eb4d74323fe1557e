"""Readers and writers. :func:`read` picks the reader from the file's bytes.

========================  ============================================
file                      recognised by
========================  ============================================
curvisplat grid .npz      zip magic ``PK``, a ``points`` array
curvisplat splat set      zip magic ``PK``, a ``sphere_centers`` array (not a grid)
VTK XML ``.vts``          ``<?xml`` / ``<VTKFile`` at the start
VTK XML ``.vtm``          the same, with ``type="vtkMultiBlockDataSet"``
legacy VTK ``.vtk``       ``# vtk DataFile`` at the start
CGNS (HDF5 storage)       the HDF5 signature (an ADF file is recognised and refused)
PLOT3D (any variant)      anything else (see :mod:`curvisplat.io.plot3d`)
========================  ============================================
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..errors import FileFormatError, GridError, ParameterError, located
from ..grid import CurvilinearGrid
from .blockfile import BlockFile, block_files
from .cgns import is_cgns, read_cgns
from .npz import read_npz, write_npz
from .plot3d import Plot3DFormat, read_plot3d, read_plot3d_format, write_plot3d
from .series import Series, read_series, series_variance
from .vtkio import from_vtk, from_vtk_multiblock, is_vtk_grid, is_vtk_multiblock, read_vtk, read_vtm

__all__ = [
    "BlockFile",
    "Plot3DFormat",
    "Series",
    "as_blocks",
    "as_grid",
    "block_files",
    "detect_format",
    "from_vtk",
    "read",
    "read_blocks",
    "read_cgns",
    "read_npz",
    "read_plot3d",
    "read_plot3d_format",
    "read_series",
    "read_vtk",
    "read_vtm",
    "series_variance",
    "write_npz",
    "write_plot3d",
]


def detect_format(path: str | os.PathLike[str]) -> str:
    """``"npz"`` (a grid), ``"splats"`` (a saved splat set), ``"vts"``, ``"vtm"``,
    ``"vtk"``, ``"cgns"`` or ``"plot3d"``, from the file's first bytes (and, for a zip,
    its member names)."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            head = fh.read(64)
    except OSError as exc:
        raise FileFormatError(located(p, f"cannot read: {exc.strerror or exc}")) from None
    stripped = head.lstrip()
    if head.startswith(b"PK"):
        return (
            "splats" if _npz_holds(p, "sphere_centers") and not _npz_holds(p, "points") else "npz"
        )
    if stripped.startswith((b"<?xml", b"<VTKFile")):
        return "vtm" if b"vtkMultiBlockDataSet" in head + _more(p) else "vts"
    if head.startswith(b"# vtk DataFile"):
        return "vtk"
    if is_cgns(head):
        return "cgns"
    return "plot3d"


def _more(path: Path, size: int = 512) -> bytes:
    """The first ``size`` bytes of a file (enough for an XML header)."""
    with open(path, "rb") as fh:
        return fh.read(size)


def _npz_holds(path: Path, key: str) -> bool:
    """Does the .npz file hold an array ``key`` (at top level or in a block)?"""
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False
    return any(n == f"{key}.npy" or n.endswith(f"/{key}.npy") for n in names)


def read_blocks(
    path: str | os.PathLike[str],
    q: str | os.PathLike[str] | None = None,
    *,
    format: str | None = None,
    **options: Any,
) -> list[CurvilinearGrid]:
    """Read any supported grid file; always returns a list, one grid per block.

    Parameters
    ----------
    path : path-like
        Grid file.
    q : path-like, optional
        PLOT3D solution file for a PLOT3D grid.
    format : {"plot3d", "npz", "vts", "vtk", "vtm", "cgns"}, optional
        Skip detection.
    **options
        Passed to :func:`read_plot3d` (``f``, ``function_names``, ``gamma``, layout
        overrides such as ``byte_order="little"``).
    """
    kind = format or detect_format(path)
    if kind == "splats":
        raise FileFormatError(
            located(path, "is a splat set (resampled points), not a grid; render it directly")
        )
    if kind != "plot3d" and (q is not None or options):
        raise FileFormatError(located(path, f"a {kind} file takes no Q file or PLOT3D options"))
    if kind == "npz":
        return read_npz(path)
    if kind in ("vts", "vtk"):
        return read_vtk(path)
    if kind == "vtm":
        return read_vtm(path)
    if kind == "cgns":
        return read_cgns(path)
    if kind == "plot3d":
        return read_plot3d(path, q, **options)
    raise ParameterError(f"unknown format {format!r}; choose from plot3d, npz, vts, vtk")


def read(
    path: str | os.PathLike[str],
    q: str | os.PathLike[str] | None = None,
    **options: Any,
) -> CurvilinearGrid | list[CurvilinearGrid]:
    """Read a grid file: a single-block file gives a grid, a multi-block file a list.

    See :func:`read_blocks` for the parameters.

    Examples
    --------
    >>> import curvisplat
    >>> xyz, q = curvisplat.datasets.blunt_fin_paths()
    >>> grid = curvisplat.read(xyz, q)
    >>> grid.dims
    (40, 32, 32)
    """
    blocks = read_blocks(path, q, **options)
    multi = len(blocks) > 1 or bool(
        getattr(blocks[0].meta.get("plot3d_format"), "multiblock", False)
    )
    return blocks if multi else blocks[0]


def as_grid(obj: Any) -> CurvilinearGrid:
    """A :class:`~curvisplat.CurvilinearGrid` from what the API accepts as a grid: a
    grid itself, or a ``pyvista.StructuredGrid`` / ``vtkStructuredGrid`` (converted by
    :func:`from_vtk`; its array names then keep working as VTK spells them).

    Raises
    ------
    GridError
        For anything else (a multi-block list, a path, an unstructured VTK dataset).
    """
    if isinstance(obj, CurvilinearGrid):
        return obj
    if is_vtk_grid(obj):
        return from_vtk(obj)
    kind = type(obj).__name__
    hint = "; read a file with curvisplat.read first" if isinstance(obj, str | os.PathLike) else ""
    raise GridError(f"expected a CurvilinearGrid or a VTK structured grid, got a {kind}{hint}")


def as_blocks(obj: Any) -> list[CurvilinearGrid]:
    """The blocks of what the API accepts as a (multi-block) grid: a grid, a list or
    tuple of grids (as :func:`read_blocks` returns), a pyvista or VTK structured grid
    (:func:`as_grid`), or a pyvista.MultiBlock / vtkMultiBlockDataSet of them.

    Raises
    ------
    GridError
        For an empty list or anything that is not a grid.
    """
    if isinstance(obj, list | tuple):
        if not obj:
            raise GridError("a multi-block grid needs at least one block")
        return [as_grid(g) for g in obj]
    if is_vtk_multiblock(obj):
        return from_vtk_multiblock(obj)
    return [as_grid(obj)]
