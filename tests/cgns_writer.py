"""A small, independent CGNS/HDF5 writer for tests (numpy and h5py only).

It follows the CGNS/HDF5 file mapping, not the package's reader: every CGNS node is an
HDF5 group (creation order tracked, as the CGNS library does) with the attributes

* ``name`` and ``label``: fixed-length, NUL-terminated ASCII strings of 33 bytes,
* ``type``: the data type code (``MT``, ``C1``, ``I4``, ``I8``, ``R4``, ``R8``), 3 bytes,
* ``flags``: one 32-bit integer (1),

and, unless the type is ``MT``, its data in a dataset named ``" data"`` (leading space).
Arrays are Fortran-ordered: an (I, J, K) array with i fastest is an HDF5 dataset of
dims (K, J, I), which is the numpy array's transpose. A C1 string is a 1-D 8-bit integer
array of its characters, without a terminating NUL. The root group carries the name
``HDF5 MotherNode``, the label ``Root Node of HDF5 File``, the datasets ``" format"`` and
``" hdf5version"`` (NUL-terminated 8-bit character arrays) and a ``CGNSLibraryVersion``
node.

Zones are written as ``Zone_t`` nodes with ``ZoneType``, ``GridCoordinates``
(``CoordinateX/Y/Z``, R8), a vertex ``FlowSolution`` and, when cell fields are given, a
second ``FlowSolution_t`` with ``GridLocation`` ``CellCenter``. An unstructured zone (for
tests that a reader rejects it) gets one ``Elements_t`` node of HEXA_8 cells.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import h5py
import numpy as np
import numpy.typing as npt

__all__ = ["write_cgns"]

_NAME_LENGTH = 32  # CGNS names and labels: at most 32 characters (33 bytes with the NUL)
_NUMPY_TYPES: dict[str, type[np.generic]] = {
    "C1": np.int8,
    "I4": np.int32,
    "I8": np.int64,
    "R4": np.float32,
    "R8": np.float64,
}
_HEXA_8 = 17  # the ElementType_t enumeration value of an 8-node hexahedron
_CGNS_VERSION = 4.2

Zone = Mapping[str, Any]


def _string_attr(obj: h5py.Group, key: str, value: str, size: int) -> None:
    """A scalar, fixed-length (``size`` bytes), NUL-terminated ASCII string attribute."""
    raw = value.encode("ascii")
    if len(raw) >= size:
        raise ValueError(f"{key} {value!r} is longer than {size - 1} characters")
    tid = h5py.h5t.C_S1.copy()
    tid.set_size(size)
    tid.set_strpad(h5py.h5t.STR_NULLTERM)
    aid = h5py.h5a.create(obj.id, key.encode(), tid, h5py.h5s.create(h5py.h5s.SCALAR))
    aid.write(np.array(raw, dtype=f"S{size}"), mtype=tid)


def _chars(text: str, size: int | None = None) -> npt.NDArray[np.int8]:
    """``text`` as 8-bit characters, NUL-padded to ``size`` when given."""
    raw = text.encode("ascii")
    if size is not None:
        raw = raw.ljust(size, b"\0")
    return np.frombuffer(raw, dtype=np.int8).copy()


def _node(
    parent: h5py.Group, name: str, label: str, dtype: str = "MT", data: Any = None
) -> h5py.Group:
    """Create the CGNS node ``name`` under ``parent``.

    ``data`` is in CGNS (Fortran) index order, e.g. (I, J, K) with i fastest; it is stored
    transposed, so HDF5 sees dims (K, J, I). For ``C1`` give a ``str``.
    """
    node = parent.create_group(name, track_order=True)
    _string_attr(node, "name", name, _NAME_LENGTH + 1)
    _string_attr(node, "label", label, _NAME_LENGTH + 1)
    _string_attr(node, "type", dtype, 3)
    node.attrs.create("flags", np.array([1], dtype=np.int32))
    if dtype != "MT":
        if dtype == "C1" and isinstance(data, str):
            values = _chars(data)
        else:
            values = np.asarray(data, dtype=_NUMPY_TYPES[dtype])
        node.create_dataset(" data", data=np.ascontiguousarray(values.T))
    return node


def _solution(
    zone: h5py.Group, name: str, location: str, fields: Mapping[str, npt.ArrayLike]
) -> None:
    sol = _node(zone, name, "FlowSolution_t")
    _node(sol, "GridLocation", "GridLocation_t", "C1", location)
    for field, values in fields.items():
        _node(sol, field, "DataArray_t", "R8", values)


def _coordinates(zone: h5py.Group, points: npt.NDArray[np.float64]) -> None:
    coords = _node(zone, "GridCoordinates", "GridCoordinates_t")
    for axis, letter in enumerate("XYZ"):
        _node(coords, f"Coordinate{letter}", "DataArray_t", "R8", points[..., axis])


def _structured_zone(base: h5py.Group, zone: Zone) -> None:
    points = np.asarray(zone["points"], dtype=np.float64)
    if points.ndim != 4 or points.shape[-1] != 3:
        raise ValueError(f"zone {zone['name']!r}: points must be (I, J, K, 3), got {points.shape}")
    nodes = np.array(points.shape[:3])
    # Fortran (IndexDimension, 3): the columns are vertex, cell and boundary-vertex sizes
    size = np.stack([nodes, nodes - 1, np.zeros(3, dtype=int)], axis=1)
    z = _node(base, zone["name"], "Zone_t", "I4", size)
    _node(z, "ZoneType", "ZoneType_t", "C1", "Structured")
    _coordinates(z, points)
    _solution(z, "FlowSolution", "Vertex", zone.get("vertex", {}))
    cell = zone.get("cell", {})
    if cell:
        _solution(z, "FlowSolutionCellCenter", "CellCenter", cell)


def _unstructured_zone(base: h5py.Group, zone: Zone) -> None:
    points = np.asarray(zone["points"], dtype=np.float64)
    hexa = np.asarray(zone["hexa"], dtype=np.int64)
    if points.ndim != 2 or points.shape[1] != 3 or hexa.ndim != 2 or hexa.shape[1] != 8:
        raise ValueError(f"zone {zone['name']!r}: need points (N, 3) and hexa (M, 8)")
    size = np.array([[len(points), len(hexa), 0]])  # Fortran (1, 3)
    z = _node(base, zone["name"], "Zone_t", "I4", size)
    _node(z, "ZoneType", "ZoneType_t", "C1", "Unstructured")
    _coordinates(z, points)
    elements = _node(z, "Elements", "Elements_t", "I4", [_HEXA_8, 0])
    _node(elements, "ElementRange", "IndexRange_t", "I4", [1, len(hexa)])
    _node(elements, "ElementConnectivity", "DataArray_t", "I4", hexa.ravel())
    if zone.get("vertex"):
        _solution(z, "FlowSolution", "Vertex", zone["vertex"])


def write_cgns(path: str | os.PathLike[str], bases: Sequence[tuple[str, Sequence[Zone]]]) -> None:
    """Write a CGNS/HDF5 file.

    bases: list of (base_name, zones); zones: list of dicts with keys
    'name' (str), 'points' ((I, J, K, 3) float64, x y z, index i fastest in the file),
    'vertex' (dict field name -> (I, J, K) float64, optional),
    'cell' (dict field name -> (I-1, J-1, K-1) float64, optional, written in a second
    FlowSolution with GridLocation CellCenter).
    A zone dict may instead have 'unstructured': True with 'points' (N, 3) and
    'hexa' (M, 8) int connectivity (1-based), written as an Unstructured zone with an
    Elements_t node (HEXA_8), so tests can check that a reader rejects it.

    Each base is a 3-D base in 3-D space (``CGNSBase_t`` data [3, 3]). Names are at most
    32 ASCII characters.
    """
    with h5py.File(path, "w", track_order=True, libver=("earliest", "v108")) as f:
        _string_attr(f, "name", "HDF5 MotherNode", _NAME_LENGTH + 1)
        _string_attr(f, "label", "Root Node of HDF5 File", _NAME_LENGTH + 1)
        _string_attr(f, "type", "MT", 3)
        native = "IEEE_LITTLE_32" if np.little_endian else "IEEE_BIG_32"
        f.create_dataset(" format", data=_chars(native + "\0"))
        version = f"HDF5 Version {h5py.version.hdf5_version}"
        f.create_dataset(" hdf5version", data=_chars(version, _NAME_LENGTH + 1))
        _node(f, "CGNSLibraryVersion", "CGNSLibraryVersion_t", "R4", [_CGNS_VERSION])
        for base_name, zones in bases:
            base = _node(f, base_name, "CGNSBase_t", "I4", [3, 3])
            for zone in zones:
                if zone.get("unstructured"):
                    _unstructured_zone(base, zone)
                else:
                    _structured_zone(base, zone)
