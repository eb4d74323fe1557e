"""VTK structured grids: XML ``.vts``, legacy ``.vtk``, XML multi-block ``.vtm`` files of
structured grids, and in-memory vtkStructuredGrid / pyvista.StructuredGrid objects and
vtkMultiBlockDataSet / pyvista.MultiBlock collections of them. Needs the optional extra
``curvisplat[vtk]``.

Point-data array names are turned to snake case (``StagnationEnergy`` becomes
``stagnation_energy``) so that fields are named alike whatever file they came from.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CurvisplatError, FileFormatError, GridError, located
from ..grid import CurvilinearGrid, snake_case


def _vtk() -> Any:
    try:
        import vtkmodules.all as vtk
        from vtkmodules.util import numpy_support
    except ImportError:
        raise CurvisplatError(
            "reading VTK files needs the vtk extra: pip install 'curvisplat[vtk]'"
        ) from None
    return vtk, numpy_support


def is_vtk_multiblock(obj: Any) -> bool:
    """Is ``obj`` a vtkMultiBlockDataSet (a pyvista.MultiBlock is one)?"""
    import sys

    if "vtkmodules" not in sys.modules:
        return False
    from vtkmodules.vtkCommonDataModel import vtkMultiBlockDataSet

    return isinstance(obj, vtkMultiBlockDataSet)


def from_vtk_multiblock(
    dataset: Any, source: str = "<vtkMultiBlockDataSet>"
) -> list[CurvilinearGrid]:
    """The structured grids of a vtkMultiBlockDataSet (or pyvista.MultiBlock), nested
    collections flattened depth first; empty blocks skipped.

    Raises
    ------
    GridError
        When a block is another kind of dataset (an unstructured grid, a polydata), or
        there is no block.
    """
    vtk, _ = _vtk()
    grids: list[CurvilinearGrid] = []

    def walk(node: Any, path: str) -> None:
        for b in range(node.GetNumberOfBlocks()):
            child = node.GetBlock(b)
            name = (
                path + "/" + str(node.GetMetaData(b).Get(vtk.vtkCompositeDataSet.NAME()) or b)
                if node.HasMetaData(b)
                else f"{path}/{b}"
            )
            if child is None:
                continue
            if isinstance(child, vtk.vtkMultiBlockDataSet):
                walk(child, name)
            elif isinstance(child, vtk.vtkStructuredGrid):
                if child.GetNumberOfPoints() == 0:
                    continue
                grid = from_vtk(child, f"{source}{name}")
                grid.meta.update(
                    {"source": source, "block": len(grids), "block_name": name.lstrip("/")}
                )
                grids.append(grid)
            else:
                raise GridError(
                    f"{source}{name}: a {type(child).__name__} block; only structured grids are read"
                )

    walk(dataset, "")
    if not grids:
        raise GridError(f"{source}: holds no structured grid")
    return grids


def is_vtk_grid(obj: Any) -> bool:
    """Is ``obj`` a vtkStructuredGrid (a pyvista.StructuredGrid is one)? Without importing
    VTK when no VTK object can be in play."""
    import sys

    if "vtkmodules" not in sys.modules:
        return False
    from vtkmodules.vtkCommonDataModel import vtkStructuredGrid

    return isinstance(obj, vtkStructuredGrid)


def from_vtk(dataset: Any, source: str = "<vtkStructuredGrid>") -> CurvilinearGrid:
    """A grid from a vtkStructuredGrid (pyvista.StructuredGrid is one).

    Parameters
    ----------
    dataset : vtkStructuredGrid or pyvista.StructuredGrid
    source : str
        Recorded as ``meta["source"]`` and used in error messages.
    """
    vtk, ns = _vtk()
    if not isinstance(dataset, vtk.vtkStructuredGrid):
        raise GridError(f"{source}: expected a vtkStructuredGrid, got {type(dataset).__name__}")
    dims_out = [0, 0, 0]
    dataset.GetDimensions(dims_out)
    dims = tuple(int(d) for d in dims_out)
    if dataset.GetPoints() is None or dataset.GetNumberOfPoints() != int(np.prod(dims)):
        raise GridError(f"{source}: structured grid has no points or a point count unlike its dims")
    pts = ns.vtk_to_numpy(dataset.GetPoints().GetData()).astype(np.float64)
    points = pts.reshape((*dims, 3), order="F")
    fields: dict[str, np.ndarray] = {}
    pd = dataset.GetPointData()
    iblank = None
    for a in range(pd.GetNumberOfArrays()):
        arr = pd.GetArray(a)
        if arr is None:
            continue
        values = ns.vtk_to_numpy(arr)
        name = arr.GetName() or f"array{a}"
        if name == "vtkGhostType":
            continue
        if name.lower() in ("iblank", "vtkvalidpointmask"):
            iblank = values.reshape(dims, order="F").astype(np.int32)
            continue
        ncomp = arr.GetNumberOfComponents()
        if ncomp == 1:
            fields[snake_case(name)] = values.reshape(dims, order="F").astype(np.float64)
        elif ncomp == 3:
            fields[snake_case(name)] = values.reshape((*dims, 3), order="F").astype(np.float64)
    try:
        return CurvilinearGrid(points, fields, iblank, {"source": source})
    except GridError as exc:
        raise GridError(located(source, str(exc))) from None


def read_vtm(path: str | os.PathLike[str]) -> list[CurvilinearGrid]:
    """Read a ``.vtm`` XML multi-block file of structured grids (its ``.vts`` pieces beside
    it): one grid per block, in the file's order."""
    vtk, _ = _vtk()
    p = Path(path)
    reader = vtk.vtkXMLMultiBlockDataReader()
    if not reader.CanReadFile(str(p)):
        raise FileFormatError(located(p, "not a VTK XML multi-block (.vtm) file"))
    out_window = vtk.vtkOutputWindow()
    out_window.SetGlobalWarningDisplay(0)
    reader.SetFileName(str(p))
    reader.Update()
    out_window.SetGlobalWarningDisplay(1)
    data = reader.GetOutput()
    if data is None:
        raise FileFormatError(located(p, "holds no multi-block data set"))
    try:
        return from_vtk_multiblock(data, str(p))
    except GridError as exc:
        raise FileFormatError(str(exc)) from None


def read_vtk(path: str | os.PathLike[str]) -> list[CurvilinearGrid]:
    """Read a ``.vts`` (XML) or legacy ``.vtk`` structured grid file."""
    vtk, _ = _vtk()
    p = Path(path)
    head = p.read_bytes()[:256]
    legacy = head.startswith(b"# vtk DataFile")
    reader = vtk.vtkStructuredGridReader() if legacy else vtk.vtkXMLStructuredGridReader()
    if not legacy and not reader.CanReadFile(str(p)):
        raise FileFormatError(located(p, "not a VTK XML StructuredGrid (.vts) file"))
    out_window = vtk.vtkOutputWindow()
    out_window.SetGlobalWarningDisplay(0)
    reader.SetFileName(str(p))
    reader.Update()
    out_window.SetGlobalWarningDisplay(1)
    data = reader.GetOutput()
    if data is None or data.GetNumberOfPoints() == 0:
        raise FileFormatError(
            located(p, "holds no structured grid (truncated or another dataset type)")
        )
    return [from_vtk(data, str(p))]
