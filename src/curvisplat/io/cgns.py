"""CGNS files (the CGNS/HDF5 storage; needs the optional extra ``curvisplat[cgns]``,
h5py): every structured zone of every base as a block.

Each CGNS node is an HDF5 group whose attributes give its name, label (``Zone_t``, ...)
and data type, its data in a dataset named ``" data"``, stored in Fortran order (an
(I, J, K) array appears with its dimensions reversed). A zone's ``GridCoordinates``
give ``CoordinateX/Y/Z``; its ``FlowSolution`` nodes give the fields, under the file's
names in snake case (``Density`` is ``density``, and ``field("Density")`` finds it);
cell-centred solutions are averaged to the nodes (``meta["cell_averaged"]`` lists
them); a field named ``Iblank`` (any case) gives the blanking; ``Density``,
``MomentumX/Y/Z`` and ``EnergyStagnationDensity`` make the Q fields (``density``,
``momentum``, ``stagnation_energy``) from which pressure, Mach and the rest derive.
ADF (non-HDF5) files and unstructured zones are refused with one line saying so.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CurvisplatError, FileFormatError, GridError, located
from ..grid import CurvilinearGrid, snake_case

HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
Q_NAMES = {"Density": "density", "EnergyStagnationDensity": "stagnation_energy"}
MOMENTUM = ("MomentumX", "MomentumY", "MomentumZ")


def is_cgns(head: bytes) -> bool:
    """Does a file starting with ``head`` look like CGNS (HDF5 or ADF storage)?"""
    return head.startswith(HDF5_MAGIC) or is_adf(head)


def is_adf(head: bytes) -> bool:
    """Does a file starting with ``head`` look like ADF storage (CGNS before HDF5)?"""
    return head.startswith(b"#!<ADF")


def _h5py() -> Any:
    try:
        import h5py
    except ImportError:
        raise CurvisplatError(
            "reading CGNS files needs the cgns extra: pip install 'curvisplat[cgns]'"
        ) from None
    return h5py


def _text(value: Any) -> str:
    """A CGNS string: an attribute (fixed-length bytes) or a C1 node's data."""
    if isinstance(value, bytes | np.bytes_):
        return bytes(value).split(b"\0", 1)[0].decode("ascii", "replace").strip()
    if isinstance(value, np.ndarray):
        return (
            bytes(value.astype(np.uint8).ravel())
            .split(b"\0", 1)[0]
            .decode("ascii", "replace")
            .strip()
        )
    return str(value).strip()


def _label(group: Any) -> str:
    return _text(group.attrs.get("label", b""))


def _data(group: Any) -> np.ndarray | None:
    """A node's data as a C-ordered array with the Fortran axes in order (i first)."""
    if " data" not in group:
        return None
    a = np.asarray(group[" data"][()])
    return np.ascontiguousarray(a.transpose()) if a.ndim > 1 else a


def _children(group: Any, label: str) -> list[Any]:
    import h5py

    return [
        group[name]
        for name in group
        if isinstance(group[name], h5py.Group) and _label(group[name]) == label
    ]


def _to_nodes(cell: np.ndarray) -> np.ndarray:
    """Cell values (I-1, J-1, K-1) averaged to the nodes (I, J, K): each node the mean of
    the cells it is a corner of."""
    ci, cj, ck = cell.shape
    total = np.zeros((ci + 1, cj + 1, ck + 1))
    count = np.zeros_like(total)
    for di in (0, 1):
        for dj in (0, 1):
            for dk in (0, 1):
                total[di : di + ci, dj : dj + cj, dk : dk + ck] += cell
                count[di : di + ci, dj : dj + cj, dk : dk + ck] += 1.0
    return total / count


def read_cgns(path: str | os.PathLike[str]) -> list[CurvilinearGrid]:
    """Read a CGNS/HDF5 file: one grid per structured zone, bases in file order.

    Raises
    ------
    FileFormatError
        When the file is ADF, not CGNS, damaged, or holds an unstructured zone or no
        zone.
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            head = fh.read(16)
    except OSError as exc:
        raise FileFormatError(located(p, f"cannot read: {exc.strerror or exc}")) from None
    if is_adf(head):
        why = "is an ADF CGNS file; only CGNS/HDF5 is read (convert it with adf2hdf)"
        raise FileFormatError(located(p, why))
    h5py = _h5py()
    try:
        with h5py.File(p, "r") as f:
            grids = _read(f, p)
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise FileFormatError(located(p, f"not a readable CGNS/HDF5 file ({exc})")) from None
    if not grids:
        raise FileFormatError(located(p, "holds no zone"))
    return grids


def _read(f: Any, p: Path) -> list[CurvilinearGrid]:
    grids = []
    for base in _children(f, "CGNSBase_t"):
        base_name = _text(base.attrs.get("name", b"")) or base.name.rsplit("/", 1)[-1]
        for zone in _children(base, "Zone_t"):
            zone_name = _text(zone.attrs.get("name", b"")) or zone.name.rsplit("/", 1)[-1]
            where = f"{base_name}/{zone_name}"
            kinds = _children(zone, "ZoneType_t")
            kind = _text(_data(kinds[0])) if kinds else "Structured"
            if kind != "Structured":
                raise FileFormatError(
                    located(p, f"zone {where} is {kind.lower()}; only structured zones are read")
                )
            grids.append(_zone(zone, p, where, len(grids)))
    return grids


def _zone(zone: Any, p: Path, where: str, number: int) -> CurvilinearGrid:
    size = _data(zone)
    if size is None or size.size < 3:
        raise FileFormatError(located(p, f"zone {where} has no size"))
    size = np.asarray(size).reshape(-1, 3) if size.ndim == 1 else size.T  # rows: vertex, cell
    dims = tuple(int(v) for v in size[0])
    coords = _children(zone, "GridCoordinates_t")
    if not coords:
        raise FileFormatError(located(p, f"zone {where} has no GridCoordinates"))
    arrays = {_text(c.attrs.get("name", b"")): c for c in _children(coords[0], "DataArray_t")}
    try:
        xyz = [np.asarray(_data(arrays[f"Coordinate{a}"]), dtype=np.float64) for a in "XYZ"]
    except KeyError as exc:
        raise FileFormatError(located(p, f"zone {where} lacks {exc.args[0]}")) from None
    if any(a.shape != dims for a in xyz):
        raise FileFormatError(
            located(p, f"zone {where}: coordinates of shape {xyz[0].shape}, the zone {dims}")
        )
    points = np.stack(xyz, axis=-1)
    raw: dict[str, np.ndarray] = {}
    averaged: list[str] = []
    iblank = None
    cell_dims = tuple(d - 1 for d in dims)
    for sol in _children(zone, "FlowSolution_t"):
        loc = _children(sol, "GridLocation_t")
        location = _text(_data(loc[0])) if loc else "Vertex"
        if location not in ("Vertex", "CellCenter"):
            raise FileFormatError(
                located(p, f"zone {where}: solution at {location}; only Vertex and CellCenter")
            )
        for arr in _children(sol, "DataArray_t"):
            name = _text(arr.attrs.get("name", b""))
            values = np.asarray(_data(arr), dtype=np.float64)
            want = dims if location == "Vertex" else cell_dims
            if values.shape != want:
                raise FileFormatError(
                    located(p, f"zone {where}: {name} has shape {values.shape}, expected {want}")
                )
            if location == "CellCenter":
                values = _to_nodes(values)
                averaged.append(name)
            if name.lower() == "iblank":
                iblank = np.rint(values).astype(np.int32)
                continue
            raw[name] = values
    fields = {snake_case(n): v for n, v in raw.items() if n not in MOMENTUM}
    for name, ours in Q_NAMES.items():
        if name in raw:
            fields[ours] = raw[name]
    if all(m in raw for m in MOMENTUM):
        fields["momentum"] = np.stack([raw[m] for m in MOMENTUM], axis=-1)
    else:
        fields.update({snake_case(m): raw[m] for m in MOMENTUM if m in raw})
    meta = {"source": str(p), "block": number, "block_name": where, "cell_averaged": averaged}
    try:
        return CurvilinearGrid(points, fields, iblank, meta)
    except GridError as exc:
        raise GridError(located(p, f"zone {where}: {exc}")) from None
