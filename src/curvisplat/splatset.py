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
sphere_cells          (N, 3)      int32 computational cell (i, j, k) of the centre
sphere_uvw            (N, 3)      offsets (u, v, w) in that cell
sphere_rank           (N,)        int64 acceptance order among all points
ellipsoid_cells       (M, 3)      int32
ellipsoid_uvw         (M, 3)
ellipsoid_rank        (M,)        int64
meta                  ()          JSON string: source, scalar, parameters, seed, version
====================  ==========  ===================================================

Optional per-point kernel weights (``sphere_weights``, ``ellipsoid_weights``) may follow,
with the fraction of each kernel's mass inside the grid (``sphere_inside``,
``ellipsoid_inside``), and the grid's boundary surface (``boundary_points`` (B, 3),
``boundary_quads`` (Q, 4) int32 node indices), with which the renderer leaves every
pixel whose ray misses the grid empty and cuts kernels where rays leave it, as the
volume rendering integral has no optical depth outside the grid.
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

from .errors import SplatFileError, located
from .grid import CurvilinearGrid, trilinear
from .io.npz import load_arrays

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
    "sphere_weights": ("N",),
    "ellipsoid_weights": ("M",),
    "sphere_inside": ("N",),
    "ellipsoid_inside": ("M",),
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
_INT_KEYS = ("sphere_cells", "ellipsoid_cells", "sphere_rank", "ellipsoid_rank", "boundary_quads")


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
    integer ones int32 / int64), spheres and ellipsoids each in acceptance order.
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
    sphere_weights: np.ndarray | None = None
    ellipsoid_weights: np.ndarray | None = None
    sphere_inside: np.ndarray | None = None
    ellipsoid_inside: np.ndarray | None = None
    boundary_points: np.ndarray | None = None
    boundary_quads: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        arrays = self._arrays()
        _check(arrays, "SplatSet")
        for key, a in arrays.items():
            dtype = (
                np.int64 if key.endswith("rank") else np.int32 if key in _INT_KEYS else np.float32
            )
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

    def weights(self) -> np.ndarray | None:
        """(N + M,) per-point kernel weights (volume units) or None when not computed."""
        return _joined(self.sphere_weights, self.ellipsoid_weights)

    def inside_fractions(self) -> np.ndarray | None:
        """(N + M,) fraction of each kernel's mass inside the grid, or None when not
        computed (:meth:`with_weights` computes it)."""
        return _joined(self.sphere_inside, self.ellipsoid_inside)

    def axes(self) -> np.ndarray:
        """(N + M, 3, 3) float64 semi-axis vectors (rows), spheres as r times identity."""
        sph = self.sphere_radii.astype(np.float64)[:, None, None] * np.eye(3)
        return np.concatenate([sph, self.ellipsoid_axes.astype(np.float64)])

    def inverse_axes(self) -> np.ndarray:
        """(N + M, 3, 3) matrices mapping a world offset to unit-ball coordinates."""
        ax = self.axes()
        return ax / np.einsum("nab,nab->na", ax, ax)[:, :, None]

    def bounding_radii(self) -> np.ndarray:
        """(N + M,) longest semi-axis of each extent."""
        return np.linalg.norm(self.axes(), axis=2).max(axis=1)

    @cached_property
    def _index(self) -> tuple:
        """Hash index over all extents, in acceptance order."""
        from .sampling import _hash as k

        order = self.order()
        centers = np.ascontiguousarray(self.centers()[order])
        minv = np.ascontiguousarray(self.inverse_axes()[order])
        rb = np.ascontiguousarray(self.bounding_radii()[order])
        index = k.new_index(centers.shape[0], _hbase(centers, rb))
        k.fill_index(centers, rb, index)
        return centers, minv, rb, index

    # -------------------------------------------------------------- checks

    def contains(self, queries: np.ndarray) -> np.ndarray:
        """(Q,) bool: which query points (Q, 3) lie inside at least one extent."""
        from .sampling import _hash as k

        centers, minv, rb, index = self._index
        q = np.ascontiguousarray(np.asarray(queries, dtype=np.float64).reshape(-1, 3))
        return k.count_covered(q, centers, minv, rb, index)

    def coverage(self, grid: CurvilinearGrid, n: int = 100_000, seed: int = 0) -> float:
        """Fraction of ``n`` random points, uniform in the grid's physical volume, that
        lie inside at least one sphere or ellipsoid."""
        from .sampling.volume import uniform_points

        return float(self.contains(uniform_points(grid, n, seed)).mean())

    def poisson_violations(self) -> int:
        """Number of points whose centre lies inside the extent of a point accepted
        before them (0 for a valid Poisson sphere/ellipsoid sampling)."""
        from .sampling import _hash as k

        centers, minv, rb, index = self._index
        return int(k.count_violations(centers, minv, rb, index))

    def with_weights(
        self, grid: CurvilinearGrid, kernel: str = "gaussian", samples: int = 16, seed: int = 0
    ) -> SplatSet:
        """The set with per-point kernel weights: the volume each point owns.

        ``samples`` stratified points inside each extent are shared among the kernels
        holding them in proportion to the kernels' values (Shepard); an extent's weight
        is its volume times its mean share, world units cubed; the part of an extent
        outside the grid (or in blanked cells) owns nothing. Rendering with
        ``normalisation="weights"`` scales each kernel to hold that volume, so that
        overlapping truncated kernels sum to about one (the paper's "not summing to
        one" problem). The same points give the fraction of each kernel's mass inside
        the grid, which a renderer that cuts kernels at the grid's boundary divides by.
        """
        return self._weighted(grid, kernel, samples, seed)

    def _weighted(
        self,
        grid: CurvilinearGrid,
        kernel: str = "gaussian",
        samples: int = 16,
        seed: int = 0,
        lists: tuple | None = None,
    ) -> SplatSet:
        """:meth:`with_weights`, optionally with the per-cell extent lists the sampler
        built (extents numbered in acceptance order) instead of building them again."""
        from .raycast import locate_cells
        from .sampling import _kernels as k
        from .sampling.poisson import cell_boxes
        from .splatting.footprint import SIGMA

        if self.sphere_cells is None or self.ellipsoid_cells is None:
            raise SplatFileError("weights need the points' computational cells")
        rng = np.random.default_rng(seed)
        # stratified in radius (equal-volume shells) and random in direction
        shell = (np.arange(samples) + rng.random(samples)) / samples
        radius = shell ** (1.0 / 3.0)
        direction = rng.normal(size=(samples, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        pattern = radius[:, None] * direction
        order = self.order()  # acceptance order, as the lists are built
        centers = np.ascontiguousarray(self.centers()[order])
        axes = np.ascontiguousarray(self.axes()[order])
        minv = np.ascontiguousarray(axes / np.einsum("nab,nab->na", axes, axes)[:, :, None])
        half = np.ascontiguousarray(np.sqrt(np.einsum("nab,nab->nb", axes, axes)))
        cells = np.concatenate([self.sphere_cells, self.ellipsoid_cells]).astype(np.int64)[order]
        ni, nj = grid.dims[0] - 1, grid.dims[1] - 1
        start = cells[:, 0] + ni * (cells[:, 1] + nj * cells[:, 2])
        lattice = np.array([d - 1 for d in grid.dims], dtype=np.int64)
        boxes = cell_boxes(grid.points)
        chunks = 2 * int(np.prod(lattice)) + 2 * centers.shape[0]  # doubled if it overflows
        while lists is None:
            lists = k.new_lists(int(np.prod(lattice)), chunks)
            k.build_lists(
                centers, minv, half, start, boxes, np.ascontiguousarray(grid.points), lattice, lists
            )
            if lists[5][1]:  # overflowed: again with more room
                lists = None
                chunks *= 2
        world = np.ascontiguousarray(centers[:, None, :] + pattern @ axes)  # (N, S, 3)
        lid = locate_cells(grid, world.reshape(-1, 3), np.repeat(cells, samples, axis=0))
        by_cell = np.argsort(start, kind="stable")
        frac = k.owned_fractions(
            centers, minv, lists, lid.reshape(-1, samples), world, kernel == "gaussian", SIGMA,
            by_cell,
        )  # fmt: skip
        volume = 4.0 / 3.0 * np.pi * np.abs(np.linalg.det(axes))
        owned = np.empty(self.n_points)
        owned[order] = frac * volume
        # the kernel's mass inside the grid: its values at the pattern points inside
        h = np.array([k.kernel_profile(r * r, kernel == "gaussian", SIGMA) for r in radius])
        inside = np.empty(self.n_points)
        inside[order] = ((lid.reshape(-1, samples) >= 0) * h).sum(axis=1) / h.sum()
        meta = {**self.meta, "weights": {"kernel": kernel, "samples": samples, "seed": seed}}
        return replace(
            self,
            sphere_weights=owned[: self.n_spheres],
            ellipsoid_weights=owned[self.n_spheres :],
            sphere_inside=inside[: self.n_spheres],
            ellipsoid_inside=inside[self.n_spheres :],
            meta=meta,
        )

    # -------------------------------------------------------------- other fields

    def revalue(self, grid: CurvilinearGrid, scalar: str | np.ndarray) -> SplatSet:
        """The same points and extents with values of another scalar of ``grid``,
        interpolated at each point's computational coordinates (no resampling).

        Raises
        ------
        SplatFileError
            When the set has no computational coordinates or they do not fit the grid.
        """
        if self.sphere_cells is None or self.ellipsoid_cells is None:
            raise SplatFileError("this splat set has no computational coordinates to revalue")
        values = grid.scalar(scalar) if isinstance(scalar, str) else np.asarray(scalar, float)
        cells = np.concatenate([self.sphere_cells, self.ellipsoid_cells]).astype(np.int64)
        if cells.size and np.any(cells.max(axis=0) > np.array(grid.dims) - 2):
            raise SplatFileError("the splat set's cells do not fit this grid's dims")
        uvw = np.concatenate([self.sphere_uvw, self.ellipsoid_uvw]).astype(np.float64)
        new = trilinear(values, cells, uvw)
        meta = {**self.meta, "scalar": scalar if isinstance(scalar, str) else "<array>"}
        return replace(
            self,
            sphere_values=new[: self.n_spheres],
            ellipsoid_values=new[self.n_spheres :],
            meta=meta,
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


def _hbase(centers: np.ndarray, rb: np.ndarray) -> float:
    """Finest hash cell size: below the smallest extent, a power of two below the box."""
    if centers.shape[0] == 0:
        return 1.0
    span = float(np.ptp(centers, axis=0).max()) if centers.shape[0] > 1 else 1.0
    small = float(rb.min())
    return max(min(small, span if span > 0 else 1.0), 1e-300)
