"""SplatSet: the resampled points with their sphere or ellipsoid extents.

Saved as ``.npz`` with exactly these keys (float32 unless noted):

====================  ==========  ===================================================
key                   shape       meaning
====================  ==========  ===================================================
sphere_centers        (N, 3)      world position
sphere_radii          (N,)        world units
sphere_values         (N,)        scalar at the centre (trilinear interpolation)
ellipsoid_centers     (M, 3)
ellipsoid_axes        (M, 3, 3)   ``axes[m, a]``: the a-th semi-axis vector
ellipsoid_values      (M,)
sphere_cells          (N, 3)      uint16 (int32 for lattices over 65,535 cells)
                                  computational cell (i, j, k) of the centre
sphere_uvw            (N, 3)      offsets (u, v, w) in that cell
sphere_rank           (N,)        int32 acceptance order among all points
ellipsoid_cells       (M, 3)      uint16 (or int32)
ellipsoid_uvw         (M, 3)
ellipsoid_rank        (M,)        int32
meta                  ()          JSON string: source, scalar, parameters, seed, version
====================  ==========  ===================================================

A set resampled from a multi-block grid says which block each point came from
(``sphere_blocks`` (N,), ``ellipsoid_blocks`` (M,), int32; its cells and offsets are in
that block's lattice); a single-block set may omit them.

Optional per-point kernel weights (``sphere_weights``, ``ellipsoid_weights``) may follow,
with the fraction of each kernel's mass inside the grid (``sphere_inside``,
``ellipsoid_inside``), and the grid's boundary surface (``boundary_points`` (B, 3),
``boundary_quads`` (Q, 4) int32 node indices), with which the renderer leaves every
pixel whose ray misses the grid empty and cuts kernels where rays leave it, as the
volume rendering integral has no optical depth outside the grid.

A set in hierarchical order (:func:`curvisplat.sampling.hierarchical_order`, which
``resample`` applies) holds each point's place in it (``sphere_prefix_rank`` (N,),
``ellipsoid_prefix_rank`` (M,), int32): every prefix of that order is a coarser Poisson
set (:meth:`SplatSet.prefix`), and ``meta["levels"]`` gives the prefix sizes that are
exact ones.

A set made ready for shading (:func:`curvisplat.sampling.with_gradients`) holds the
scalar's world-space gradient at each point (``sphere_gradients`` (N, 3),
``ellipsoid_gradients`` (M, 3), scalar units per world unit), which
:meth:`SplatSet.revalue` keeps in step with the values.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ._columns import column_max, column_min
from .errors import SplatFileError, located
from .geometry import ExtentIndex, trilinear, trilinear_gradient, unit_ball_maps
from .geometry import bounding_radii as _bounding_radii
from .grid import CurvilinearGrid
from .io.npz import load_arrays

#: point density of a maximal Poisson sphere/ellipsoid sampling: points per extent volume
#: (a renderer assumes it for a set that records no volume)
PACKING = 2.3

_SHAPES: dict[str, tuple[str, ...]] = {
    "sphere_centers": ("N", "3"),
    "sphere_radii": ("N",),
    "sphere_values": ("N",),
    "ellipsoid_centers": ("M", "3"),
    "ellipsoid_axes": ("M", "3", "3"),
    "ellipsoid_values": ("M",),
    "sphere_cells": ("N", "3"),
    "sphere_uvw": ("N", "3"),
    "sphere_rank": ("N",),
    "ellipsoid_cells": ("M", "3"),
    "ellipsoid_uvw": ("M", "3"),
    "ellipsoid_rank": ("M",),
    "sphere_blocks": ("N",),
    "ellipsoid_blocks": ("M",),
    "sphere_weights": ("N",),
    "ellipsoid_weights": ("M",),
    "sphere_inside": ("N",),
    "ellipsoid_inside": ("M",),
    "sphere_prefix_rank": ("N",),
    "ellipsoid_prefix_rank": ("M",),
    "sphere_gradients": ("N", "3"),
    "ellipsoid_gradients": ("M", "3"),
    "boundary_points": ("B", "3"),
    "boundary_quads": ("Q", "4"),
}
REQUIRED = (
    "sphere_centers",
    "sphere_radii",
    "sphere_values",
    "ellipsoid_centers",
    "ellipsoid_axes",
    "ellipsoid_values",
)
_INT_KEYS = (
    "sphere_cells",
    "ellipsoid_cells",
    "sphere_rank",
    "ellipsoid_rank",
    "sphere_blocks",
    "ellipsoid_blocks",
    "sphere_prefix_rank",
    "ellipsoid_prefix_rank",
    "boundary_quads",
)


def _check(arrays: dict[str, np.ndarray], where: str) -> None:
    """Shapes agree with the table, values are finite, radii and axes positive."""
    sizes: dict[str, int] = {}
    for key, dims in _SHAPES.items():
        if key not in arrays:
            continue
        a = arrays[key]
        if a.ndim != len(dims):
            raise SplatFileError(located(where, f"{key} has shape {a.shape}, expected {dims}"))
        for d, name in zip(a.shape, dims, strict=True):
            if name.isdigit():
                if d != int(name):
                    raise SplatFileError(
                        located(where, f"{key} has shape {a.shape}, expected {dims}")
                    )
            elif sizes.setdefault(name, d) != d:
                raise SplatFileError(
                    located(where, f"{key} has {d} rows, other {name}-arrays have {sizes[name]}")
                )
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            raise SplatFileError(located(where, f"{key} holds NaN or infinite values"))
    if np.any(arrays["sphere_radii"] <= 0):
        raise SplatFileError(located(where, "sphere_radii must be positive"))
    ax = arrays["ellipsoid_axes"]
    if ax.size and np.any(np.linalg.norm(ax, axis=2) <= 0):
        raise SplatFileError(located(where, "ellipsoid_axes has a zero-length axis"))
    for key in ("sphere_inside", "ellipsoid_inside"):
        if key in arrays and np.any((arrays[key] < 0) | (arrays[key] > 1)):
            raise SplatFileError(located(where, f"{key} must lie in [0, 1]"))
    if ("boundary_points" in arrays) != ("boundary_quads" in arrays):
        raise SplatFileError(located(where, "boundary_points and boundary_quads come together"))
    if "boundary_quads" in arrays:
        q, nb = arrays["boundary_quads"], arrays["boundary_points"].shape[0]
        if q.size and (q.min() < 0 or q.max() >= nb):
            raise SplatFileError(
                located(
                    where, f"boundary_quads indices must lie in [0, {nb}), got {q.min()}..{q.max()}"
                )
            )


def _joined(spheres: np.ndarray | None, ellipsoids: np.ndarray | None) -> np.ndarray | None:
    """An optional per-point array, spheres then ellipsoids, float64; None if either is."""
    if spheres is None or ellipsoids is None:
        return None
    return np.concatenate([spheres, ellipsoids]).astype(np.float64)


@dataclass(frozen=True, eq=False)
class SplatSet:
    """Resampled points of a grid: spheres and ellipsoids with their values.

    Construct with :func:`curvisplat.resample` or :meth:`load`. Arrays are float32 (the
    integer ones int32, the cells uint16 where they fit), spheres and ellipsoids each in
    acceptance order.
    """

    sphere_centers: np.ndarray
    sphere_radii: np.ndarray
    sphere_values: np.ndarray
    ellipsoid_centers: np.ndarray
    ellipsoid_axes: np.ndarray
    ellipsoid_values: np.ndarray
    sphere_cells: np.ndarray | None = None
    sphere_uvw: np.ndarray | None = None
    sphere_rank: np.ndarray | None = None
    ellipsoid_cells: np.ndarray | None = None
    ellipsoid_uvw: np.ndarray | None = None
    ellipsoid_rank: np.ndarray | None = None
    sphere_blocks: np.ndarray | None = None
    ellipsoid_blocks: np.ndarray | None = None
    sphere_weights: np.ndarray | None = None
    ellipsoid_weights: np.ndarray | None = None
    sphere_inside: np.ndarray | None = None
    ellipsoid_inside: np.ndarray | None = None
    sphere_prefix_rank: np.ndarray | None = None
    ellipsoid_prefix_rank: np.ndarray | None = None
    sphere_gradients: np.ndarray | None = None
    ellipsoid_gradients: np.ndarray | None = None
    boundary_points: np.ndarray | None = None
    boundary_quads: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        arrays = self._arrays()
        _check(arrays, "SplatSet")
        for key, a in arrays.items():
            dtype = np.int32 if key in _INT_KEYS else np.float32
            if key.endswith("_cells") and (a.size == 0 or (a.min() >= 0 and a.max() < 2**16)):
                dtype = np.uint16  # 6 bytes a point; any lattice under 65,536 cells a side
            object.__setattr__(self, key, np.ascontiguousarray(a, dtype=dtype))

    def _arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for key in _SHAPES:
            a = getattr(self, key)
            if a is not None:
                out[key] = np.asarray(a)
        return out

    # -------------------------------------------------------------- sizes

    @property
    def n_spheres(self) -> int:
        """Number of sphere points N."""
        return int(self.sphere_radii.shape[0])

    @property
    def n_ellipsoids(self) -> int:
        """Number of ellipsoid points M."""
        return int(self.ellipsoid_values.shape[0])

    @property
    def n_points(self) -> int:
        """N + M."""
        return self.n_spheres + self.n_ellipsoids

    def __len__(self) -> int:
        return self.n_points

    def __repr__(self) -> str:
        return (
            f"SplatSet({self.n_spheres} spheres, {self.n_ellipsoids} ellipsoids, "
            f"scalar={self.meta.get('scalar')!r})"
        )

    # -------------------------------------------------------------- unified view

    def order(self) -> np.ndarray:
        """(N + M,) indices into the concatenation [spheres, ellipsoids] in acceptance
        order (storage order when ranks are absent)."""
        if self.sphere_rank is None or self.ellipsoid_rank is None:
            return np.arange(self.n_points)
        return np.argsort(np.concatenate([self.sphere_rank, self.ellipsoid_rank]), kind="stable")

    def centers(self) -> np.ndarray:
        """(N + M, 3) float64 centres, spheres first."""
        return np.concatenate([self.sphere_centers, self.ellipsoid_centers]).astype(np.float64)

    def values(self) -> np.ndarray:
        """(N + M,) float64 values, spheres first."""
        return np.concatenate([self.sphere_values, self.ellipsoid_values]).astype(np.float64)

    def blocks(self) -> np.ndarray:
        """(N + M,) int64 the block each point came from, spheres first (0 for a set
        without block keys)."""
        if self.sphere_blocks is None or self.ellipsoid_blocks is None:
            return np.zeros(self.n_points, dtype=np.int64)
        return np.concatenate([self.sphere_blocks, self.ellipsoid_blocks]).astype(np.int64)

    def weights(self) -> np.ndarray | None:
        """(N + M,) per-point kernel weights (volume units) or None when not computed."""
        return _joined(self.sphere_weights, self.ellipsoid_weights)

    def gradients(self) -> np.ndarray | None:
        """(N + M, 3) float64 the scalar's gradient at each point, or None when not
        computed (:func:`curvisplat.sampling.with_gradients`)."""
        if self.sphere_gradients is None or self.ellipsoid_gradients is None:
            return None
        return np.concatenate([self.sphere_gradients, self.ellipsoid_gradients]).astype(np.float64)

    def inside_fractions(self) -> np.ndarray | None:
        """(N + M,) fraction of each kernel's mass inside the grid, or None when not
        computed (:func:`curvisplat.sampling.kernel_weights` computes it)."""
        return _joined(self.sphere_inside, self.ellipsoid_inside)

    def prefix_order(self) -> np.ndarray | None:
        """(N + M,) indices into [spheres, ellipsoids] in hierarchical order, coarsest
        level first; None for a set without it."""
        if self.sphere_prefix_rank is None or self.ellipsoid_prefix_rank is None:
            return None
        ranks = np.concatenate([self.sphere_prefix_rank, self.ellipsoid_prefix_rank])
        return np.argsort(ranks, kind="stable")

    def _subset_arrays(self, keep: np.ndarray) -> dict[str, Any]:
        """The arrays of the points ``keep`` (ascending indices into [spheres,
        ellipsoids]), the boundary surface kept whole."""
        keep = np.asarray(keep, dtype=np.int64)
        sph, ell = keep[keep < self.n_spheres], keep[keep >= self.n_spheres] - self.n_spheres
        arrays: dict[str, Any] = {}
        for key, a in self._arrays().items():
            if key.startswith("boundary_"):
                arrays[key] = a
            elif key.startswith("sphere_"):
                arrays[key] = a[sph]
            else:
                arrays[key] = a[ell]
        return arrays

    def subset(self, keep: np.ndarray) -> SplatSet:
        """The points ``keep`` (N,) ascending indices into [spheres, ellipsoids] as a set
        of their own, with this set's boundary surface and meta (its bounds and scalar
        range, so that it renders as part of this set); without the hierarchical order.
        """
        keep = np.asarray(keep, dtype=np.int64)
        if (
            keep.ndim != 1
            or np.any(np.diff(keep) <= 0)
            or (keep.size and not 0 <= keep[0] <= keep[-1] < self.n_points)
        ):
            from .errors import ParameterError

            raise ParameterError("subset takes ascending indices of distinct points of the set")
        arrays = self._subset_arrays(keep)
        for key in ("sphere_prefix_rank", "ellipsoid_prefix_rank"):
            arrays.pop(key, None)
        meta = dict(self.meta)
        meta.pop("levels", None)
        return SplatSet(**arrays, meta=meta)

    def prefix(self, n: int) -> SplatSet:
        """The first ``n`` points of the hierarchical order as a set of its own, every
        kernel grown by (N + M over n)^(1/3) and its weight by N + M over n, so that the
        coarser set's kernels cover the volume as the whole set's do.

        Raises
        ------
        ParameterError
            For a set without a hierarchical order, or ``n`` not in 1 .. N + M.
        """
        from .errors import ParameterError

        order = self.prefix_order()
        if order is None:
            raise ParameterError(
                "this splat set has no hierarchical order (resample it again, or use "
                "curvisplat.sampling.hierarchical_order)"
            )
        if (
            isinstance(n, bool)
            or not isinstance(n, int | np.integer)
            or not 1 <= n <= self.n_points
        ):
            raise ParameterError(f"a prefix holds 1 .. {self.n_points} points, got {n!r}")
        n = int(n)
        if n == self.n_points:
            return self
        arrays = self._subset_arrays(np.sort(order[:n]))
        grow = (self.n_points / n) ** (1.0 / 3.0)
        arrays["sphere_radii"] = arrays["sphere_radii"] * grow
        arrays["ellipsoid_axes"] = arrays["ellipsoid_axes"] * grow
        for key in ("sphere_weights", "ellipsoid_weights"):
            if key in arrays:
                arrays[key] = arrays[key] * grow**3
        for key in ("sphere_prefix_rank", "ellipsoid_prefix_rank"):
            arrays.pop(key)  # a prefix of a prefix would need the levels redone
        meta = {**self.meta, "prefix_of": self.n_points, "kernel_growth": grow}
        meta.pop("levels", None)
        return SplatSet(**arrays, meta=meta)

    def axes(self) -> np.ndarray:
        """(N + M, 3, 3) float64 semi-axis vectors (rows), spheres as r times identity."""
        sph = self.sphere_radii.astype(np.float64)[:, None, None] * np.eye(3)
        return np.concatenate([sph, self.ellipsoid_axes.astype(np.float64)])

    def inverse_axes(self) -> np.ndarray:
        """(N + M, 3, 3) matrices mapping a world offset to unit-ball coordinates."""
        return unit_ball_maps(self.axes())

    def bounding_radii(self) -> np.ndarray:
        """(N + M,) longest semi-axis of each extent."""
        return _bounding_radii(self.axes())

    @cached_property
    def bounds(self) -> np.ndarray:
        """(3, 2) float64 world box ``[[xmin, xmax], [ymin, ymax], [zmin, zmax]]`` of the
        data: the grid's bounding box recorded at resampling (``meta["bounds"]``), else
        the box holding every extent. ``bounds.ravel()`` is the
        ``(xmin, xmax, ymin, ymax, zmin, zmax)`` that :meth:`Camera.orbit` takes."""
        recorded = self.meta.get("bounds")
        if recorded is not None and len(recorded) == 6 and np.all(np.isfinite(recorded)):
            box = np.asarray(recorded, dtype=np.float64).reshape(3, 2)
        elif self.n_points == 0:
            box = np.zeros((3, 2))
        else:
            c = self.centers()
            r = self.bounding_radii()[:, None]
            box = np.stack([column_min(c - r), column_max(c + r)], axis=1)
        box.setflags(write=False)
        return box

    @cached_property
    def _index(self) -> ExtentIndex:
        """Spatial index over all extents, in acceptance order."""
        order = self.order()
        return ExtentIndex(self.centers()[order], self.axes()[order])

    # -------------------------------------------------------------- checks

    def contains(self, queries: np.ndarray) -> np.ndarray:
        """(Q,) bool: which query points (Q, 3) lie inside at least one extent."""
        return self._index.contains(queries)

    def coverage(self, grid: CurvilinearGrid, n: int = 100_000, seed: int = 0) -> float:
        """Fraction of ``n`` random points, uniform in the grid's physical volume (the
        union of its blocks' valid cells), that lie inside at least one sphere or
        ellipsoid. ``grid`` may be a list of blocks, or a pyvista or VTK structured grid."""
        from .geometry import union_uniform_points
        from .io import as_blocks

        pts = union_uniform_points(as_blocks(grid), n, seed)
        return float(self.contains(pts).mean())

    def poisson_violations(self) -> int:
        """Number of points whose centre lies inside the extent of a point accepted
        before them (0 for a valid Poisson sphere/ellipsoid sampling)."""
        return self._index.violations()

    # -------------------------------------------------------------- other fields

    def computational_coordinates(self, n_blocks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each point's cell (N + M, 3) int64, offsets in it (N + M, 3) float64 and block
        (N + M,) int64, spheres first, for a grid of ``n_blocks`` blocks.

        Raises
        ------
        SplatFileError
            For a set without them, or points of more blocks than the grid has.
        """
        if self.sphere_cells is None or self.ellipsoid_cells is None:
            raise SplatFileError("this splat set has no computational coordinates")
        cells = np.concatenate([self.sphere_cells, self.ellipsoid_cells]).astype(np.int64)
        uvw = np.concatenate([self.sphere_uvw, self.ellipsoid_uvw]).astype(np.float64)
        blocks = self.blocks()
        if blocks.size and blocks.max() >= n_blocks:
            raise SplatFileError(
                f"the splat set's points come from {blocks.max() + 1} blocks, the grid has"
                f" {n_blocks}"
            )
        return cells, uvw, blocks

    def revalue(self, grid, scalar: str | np.ndarray | list) -> SplatSet:
        """The same points and extents with values of another scalar of ``grid`` (a grid,
        or the list of blocks the set was resampled from), interpolated at each point's
        computational coordinates (no resampling).

        Raises
        ------
        SplatFileError
            When the set has no computational coordinates or they do not fit the grid.
        """
        from .io import as_blocks

        grids = as_blocks(grid)
        per_block = scalar if isinstance(scalar, list | tuple) else [scalar] * len(grids)
        if len(per_block) != len(grids):
            raise SplatFileError(f"{len(per_block)} scalar arrays for {len(grids)} blocks")
        cells, uvw, blocks = self.computational_coordinates(len(grids))
        new = np.empty(self.n_points)
        shaded = self.sphere_gradients is not None and self.ellipsoid_gradients is not None
        grads = np.empty((self.n_points, 3)) if shaded else None
        ranges, name = [], "<array>"
        for b, (g, v) in enumerate(zip(grids, per_block, strict=True)):
            values, name = g.scalar_values(v)
            mine = blocks == b
            if np.any(cells[mine].max(axis=0, initial=0) > np.array(g.dims) - 2):
                raise SplatFileError("the splat set's cells do not fit this grid's dims")
            new[mine] = trilinear(values, cells[mine], uvw[mine])
            if grads is not None:
                grads[mine] = trilinear_gradient(values, g.points, cells[mine], uvw[mine])
            ranges.append(_finite_range(values))
        known = [r for r in ranges if r is not None]
        scalar_range = [min(r[0] for r in known), max(r[1] for r in known)] if known else None
        meta = {**self.meta, "scalar": name, "scalar_range": scalar_range}
        more = {}
        if grads is not None:
            more = {
                "sphere_gradients": grads[: self.n_spheres],
                "ellipsoid_gradients": grads[self.n_spheres :],
            }
        return replace(
            self,
            sphere_values=new[: self.n_spheres],
            ellipsoid_values=new[self.n_spheres :],
            meta=meta,
            **more,
        )

    # -------------------------------------------------------------- files

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the set as ``.npz`` with the keys of the module table (atomically)."""
        from .io._atomic import atomic_path

        arrays = self._arrays()
        arrays["meta"] = np.array(json.dumps(self.meta, sort_keys=True))
        with atomic_path(path, suffix=".npz") as tmp:
            write_npz_reproducibly(tmp, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SplatSet:
        """Read a set saved by :meth:`save`; shapes and finiteness are validated.

        Raises
        ------
        SplatFileError
            When the file is unreadable, lacks a key, or holds bad arrays.
        """
        p = Path(path)
        data = load_arrays(p, SplatFileError, "splat .npz file")
        missing = [k for k in REQUIRED if k not in data]
        if missing:
            raise SplatFileError(located(p, f"not a splat file: missing {', '.join(missing)}"))
        meta: dict[str, Any] = {}
        if "meta" in data:
            try:
                meta = json.loads(str(data["meta"]))
            except json.JSONDecodeError:
                raise SplatFileError(located(p, "'meta' is not a JSON string")) from None
        arrays = {k: data[k] for k in _SHAPES if k in data}
        _check(arrays, str(p))
        return cls(**arrays, meta=meta)


def write_npz_reproducibly(path: str | os.PathLike[str], arrays: dict[str, np.ndarray]) -> None:
    """Like ``numpy.savez`` but with fixed zip timestamps, so that the same arrays give
    a byte-identical file."""
    import io

    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as z:
        for name, arr in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            z.writestr(info, buf.getvalue())


def _finite_range(values: np.ndarray) -> list[float] | None:
    """[min, max] of the finite values, None when there are none."""
    finite = values[np.isfinite(values)]
    return [float(finite.min()), float(finite.max())] if finite.size else None
