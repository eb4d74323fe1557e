"""The curvilinear grid model and its trilinear (isoparametric) map.

A curvilinear grid is an I x J x K lattice of nodes at arbitrary physical positions.
Cell ``(i, j, k)`` is the hexahedron of the 8 nodes ``(i..i+1, j..j+1, k..k+1)``; inside
it position and every field are trilinear in the computational offsets
``(u, v, w) in [0, 1]^3`` (ALGORITHM.md section 0).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._columns import column_max, column_min
from .errors import FieldError, GridError
from .fields import derivable_names, derive
from .geometry.cells import CORNERS, all_cells, trilinear


def snake_case(name: str) -> str:
    """``"StagnationEnergy"`` -> ``"stagnation_energy"``; spaces and dashes become ``_``."""
    s = re.sub(r"[\s\-]+", "_", name.strip())
    s = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", s)
    return s.lower()


@dataclass(frozen=True, eq=False)
class CurvilinearGrid:
    """A structured, warped grid with named point fields.

    Parameters
    ----------
    points : (I, J, K, 3) float64
        Node positions in world units; index ``i`` varies fastest in PLOT3D files.
    fields : dict of str to (I, J, K) or (I, J, K, 3) arrays, default: {}
        Named point fields (scalars or 3-vectors).
    iblank : (I, J, K) int or None, default: None
        PLOT3D blanking flags; 0 marks a node that is not part of the field.
    meta : dict, default: {}
        Free-form facts from the file (source path, Q properties, gamma, gas constant).

    Raises
    ------
    GridError
        When coordinates are not finite, shapes disagree, or a dimension is below 2.
    """

    points: np.ndarray
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    iblank: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        try:
            pts = np.asarray(self.points, dtype=np.float64)
        except (TypeError, ValueError):
            raise GridError(
                f"points must be an (I, J, K, 3) array of numbers, got {self.points!r:.60}"
            ) from None
        if pts.ndim != 4 or pts.shape[3] != 3:
            raise GridError(f"points must have shape (I, J, K, 3), got {pts.shape}")
        if min(pts.shape[:3]) < 2:
            raise GridError(
                f"every grid dimension must be >= 2 (a grid with volume), got {pts.shape[:3]}"
            )
        if not np.all(np.isfinite(pts)):
            bad = int(np.count_nonzero(~np.isfinite(pts).all(axis=3)))
            raise GridError(f"{bad} grid node(s) have NaN or infinite coordinates")
        dims = pts.shape[:3]
        clean: dict[str, np.ndarray] = {}
        for name, arr in self.fields.items():
            a = np.asarray(arr)
            if a.shape != dims and a.shape != (*dims, 3):
                raise GridError(
                    f"field {name!r} has shape {a.shape}, expected {dims} or {(*dims, 3)}"
                )
            clean[name] = a
        ib = None
        if self.iblank is not None:
            ib = np.asarray(self.iblank)
            if ib.shape != dims:
                raise GridError(f"iblank has shape {ib.shape}, expected {dims}")
            ib = ib.astype(np.int32)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "fields", clean)
        object.__setattr__(self, "iblank", ib)
        object.__setattr__(self, "meta", dict(self.meta))

    @property
    def dims(self) -> tuple[int, int, int]:
        """Node counts ``(I, J, K)``."""
        i, j, k = self.points.shape[:3]
        return int(i), int(j), int(k)

    @property
    def n_points(self) -> int:
        """Number of nodes, I * J * K."""
        return int(np.prod(self.dims))

    @property
    def n_cells(self) -> int:
        """Number of hexahedral cells, (I-1)(J-1)(K-1)."""
        i, j, k = self.dims
        return (i - 1) * (j - 1) * (k - 1)

    @property
    def bounds(self) -> tuple[float, float, float, float, float, float]:
        """Axis-aligned box ``(xmin, xmax, ymin, ymax, zmin, zmax)`` of the nodes."""
        p = self.points.reshape(-1, 3)
        lo, hi = column_min(p), column_max(p)
        return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]), float(lo[2]), float(hi[2]))

    def field_names(self) -> list[str]:
        """Every field name this grid can give: stored ones and those derivable from them."""
        names = list(self.fields)
        names += [n for n in derivable_names(self.fields) if n not in names]
        return names

    def field_name(self, name: str) -> str:
        """The name this grid knows a field by: ``name`` itself when stored or derivable,
        else its snake-case form when that is (``"Density"`` is ``"density"``, as VTK
        files spell their arrays), else ``name`` unchanged."""
        if name in self.fields:
            return name
        known = self.field_names()
        if name in known:
            return name
        alias = snake_case(name)
        return alias if alias in known else name

    def field(self, name: str) -> np.ndarray:
        """A stored or derived point field by name.

        Parameters
        ----------
        name : str
            A stored field (``grid.fields``) or a Q-derived one (``pressure``, ``mach``,
            ...; see :mod:`curvisplat.fields`), in snake case or as a VTK file spells it
            (``"Density"``, ``"StagnationEnergy"``).

        Returns
        -------
        (I, J, K) or (I, J, K, 3) float64

        Raises
        ------
        FieldError
            When the name is neither stored nor derivable.
        """
        if not isinstance(name, str):
            raise FieldError(f"a field name must be a string, got {name!r}")
        name = self.field_name(name)
        if name in self.fields:
            return np.asarray(self.fields[name], dtype=np.float64)
        return derive(self.fields, self.points, self.meta, name)

    def scalar(self, name: str) -> np.ndarray:
        """Like :meth:`field` but the field must be scalar: shape (I, J, K)."""
        values = self.field(name)
        if values.ndim != 3:
            raise FieldError(f"field {name!r} is a vector; pick a scalar such as {name}_magnitude")
        return values

    def scalar_values(self, scalar: str | np.ndarray) -> tuple[np.ndarray, str]:
        """A scalar given by name (:meth:`scalar`) or as an (I, J, K) node array, and the
        name it goes by (``"<array>"`` for an array).

        Raises
        ------
        FieldError
            For an unknown name, or an array that is not (I, J, K) numbers.
        """
        if isinstance(scalar, str):
            return self.scalar(scalar), self.field_name(scalar)
        try:
            values = np.asarray(scalar, dtype=np.float64)
        except (TypeError, ValueError):
            raise FieldError(
                f"a scalar is a field name or an {self.dims} array, got {type(scalar).__name__}"
            ) from None
        if values.shape != self.dims:
            raise FieldError(f"scalar array has shape {values.shape}, the grid {self.dims}")
        return values, "<array>"

    def with_fields(self, **fields: np.ndarray) -> CurvilinearGrid:
        """A copy of this grid with fields added or replaced."""
        return CurvilinearGrid(self.points, {**self.fields, **fields}, self.iblank, self.meta)

    def map(self, cells: np.ndarray, uvw: np.ndarray) -> np.ndarray:
        """Physical positions of computational points (vectorised trilinear map).

        Parameters
        ----------
        cells : (N, 3) int
            Cell indices.
        uvw : (N, 3) float
            Offsets in ``[0, 1]^3``.

        Returns
        -------
        (N, 3) float64
            World positions.
        """
        return trilinear(self.points, cells, uvw)

    def interpolate(
        self, values: str | np.ndarray, cells: np.ndarray, uvw: np.ndarray
    ) -> np.ndarray:
        """Trilinear interpolation of a field (by name or node array) at computational points.

        Returns
        -------
        (N,) or (N, 3) float64
        """
        arr = self.field(values) if isinstance(values, str) else np.asarray(values)
        return trilinear(arr, cells, uvw)

    def boundary_surface(self) -> tuple[np.ndarray, np.ndarray]:
        """The grid's six boundary faces as a closed quad mesh, consistently oriented.

        Returns
        -------
        points : (B, 3) float64
            The nodes of the faces i = 0, i = I-1, j = 0, j = J-1, k = 0, k = K-1 (nodes
            on an edge appear once per face holding them).
        quads : (Q, 4) int64
            Indices into ``points`` of each boundary cell face, corners in order around
            it, counter-clockwise seen from outside for a right-handed grid (clockwise
            for a left-handed one): the faces turned towards a viewer cover exactly
            what the whole surface covers, so a renderer may draw those alone.
        """
        pts, quads, base = [], [], 0
        for axis in range(3):
            for end in (0, -1):
                face = np.take(self.points, [end], axis=axis).squeeze(axis)  # (m, n, 3)
                m, n = face.shape[:2]
                idx = base + np.arange(m * n).reshape(m, n)
                quad = np.stack(
                    [idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1
                ).reshape(-1, 4)
                # (m, n) corner order turns about +e_i, -e_j, +e_k for axis 0, 1, 2:
                # reversed where that points into the grid
                if (end == 0) == (axis != 1):
                    quad = quad[:, ::-1]
                quads.append(quad)
                pts.append(face.reshape(-1, 3))
                base += m * n
        return np.concatenate(pts), np.ascontiguousarray(np.concatenate(quads))

    def cell_blanked(self) -> np.ndarray:
        """Per-cell mask, (I-1, J-1, K-1) bool: True where any corner has IBLANK 0
        (VTK's rule)."""
        i, j, k = self.dims
        if self.iblank is None:
            return np.zeros((i - 1, j - 1, k - 1), dtype=bool)
        zero = self.iblank == 0
        out = np.zeros((i - 1, j - 1, k - 1), dtype=bool)
        for di, dj, dk in CORNERS:
            out |= zero[di : i - 1 + di, dj : j - 1 + dj, dk : k - 1 + dk]
        return out

    def cells(self, skip_blanked: bool = True) -> np.ndarray:
        """(N, 3) int64 indices of the grid's cells, i fastest; with ``skip_blanked``
        the blanked ones (:meth:`cell_blanked`) left out."""
        blanked = self.cell_blanked() if skip_blanked and self.iblank is not None else None
        return all_cells(self.dims, blanked)


def union_bounds(grids) -> tuple[float, float, float, float, float, float]:
    """``(xmin, xmax, ymin, ymax, zmin, zmax)`` of a grid or of every block of a list."""
    if isinstance(grids, CurvilinearGrid):
        return grids.bounds
    b = np.array([g.bounds for g in grids], dtype=np.float64)
    lo, hi = b[:, 0::2].min(axis=0), b[:, 1::2].max(axis=0)
    return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]), float(lo[2]), float(hi[2]))
