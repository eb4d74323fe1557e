"""Orchestration of Poisson sphere/ellipsoid resampling.

Reading of the paper's sampling rate (ALGORITHM.md section 2). Per grid dimension d,
with grid size S_d and scalar variance sigma_d interpolated at the dart:

    r_d = lam / S_d * g(sigma_d / nu_bar),   nu_bar = nu * mean(sigma),
    g(x) = 1 for x <= 1, else sqrt(x) ("sqrt", the default) or x ("linear", the paper).

sigma is a squared difference, so the paper's linear ratio raises the rate with the
square of the local gradient and explodes at shocks; the square root raises it in
proportion to the gradient, the natural reading of "raised when the scalar varies
faster". The local radii are R_d = 1 / r_d; a sphere of radius min(R) when
max(R) / min(R) <= C, else an ellipsoid along the Jacobian's columns (section 3).

Where both lattice neighbours of a node coincide with it along a dimension (a collapsed
edge, as at the blunt fin's plate corner), S_d there is the smaller grid size of the
node's other dimensions, so that a degenerate edge does not shrink the extents to zero.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..analysis import grid_size, jacobian, scalar_variance
from ..errors import CurvisplatError, FieldError
from ..grid import CurvilinearGrid
from ..splatset import SplatSet
from . import _kernels as k
from .volume import all_cells, cell_volumes

#: point density of maximal Poisson sampling: points per extent volume
PACKING = 2.3
FILL_MOST = 12  # gap filling throws at most this many darts along a cell direction
SLACK = 1.0 + 1e-5  # darts must clear earlier extents by this factor (float32 storage)
MOST_POINTS = 20_000_000  # a larger predicted set needs max_points (memory: ~0.3 kB a point)


@dataclass(frozen=True)
class SamplingParameters:
    """Everything that decides a resampling, recorded in the splat set's meta."""

    lam: float
    nu: float
    ratio_threshold: float
    variance_mode: str
    max_misses: int
    fill: float
    seed: int


def node_grid_size(points: np.ndarray) -> np.ndarray:
    """Per-dimension grid size S (I, J, K, 3), zero-length neighbours left out.

    S_d is the smaller non-zero distance to the two lattice neighbours along d; where
    both are zero, the smallest S of the node's other dimensions.
    """
    out = grid_size(points, skip_zero=True)
    fallback = np.nanmin(out, axis=-1, keepdims=True) if np.isfinite(out).any() else 1.0
    out = np.where(np.isnan(out), fallback, out)
    if np.isnan(out).any():  # a node with every edge collapsed
        out = np.where(np.isnan(out), np.nanmin(out), out)
    return out


@dataclass
class _Prepared:
    grid_arrays: tuple
    n_lattice_cells: int
    cells: np.ndarray
    cell_volume: np.ndarray
    nubar: float
    rmin: float
    diag: float


def cell_boxes(points: np.ndarray) -> np.ndarray:
    """Axis-aligned bounding box of every lattice cell, (n_cells, 6) as
    (xmin, ymin, zmin, xmax, ymax, zmax), cells numbered i fastest."""
    ni, nj, nk = (d - 1 for d in points.shape[:3])
    corners = np.stack(
        [
            points[di : ni + di, dj : nj + dj, dk : nk + dk]
            for di in (0, 1)
            for dj in (0, 1)
            for dk in (0, 1)
        ]
    )
    lo = corners.min(axis=0).transpose(2, 1, 0, 3).reshape(-1, 3)
    hi = corners.max(axis=0).transpose(2, 1, 0, 3).reshape(-1, 3)
    return np.ascontiguousarray(np.concatenate([lo, hi], axis=1))


def _prepare(grid: CurvilinearGrid, values: np.ndarray, nu: float) -> _Prepared:
    points = np.ascontiguousarray(grid.points)
    jac = np.ascontiguousarray(jacobian(points))
    size = np.ascontiguousarray(node_grid_size(points))
    sigma = np.ascontiguousarray(scalar_variance(values))
    cells = all_cells(grid)
    if cells.shape[0] == 0:
        raise CurvisplatError("every cell of the grid is blanked: nothing to resample")
    lo, hi = points.reshape(-1, 3).min(0), points.reshape(-1, 3).max(0)
    diag = float(np.linalg.norm(hi - lo)) or 1.0
    lattice = np.array([d - 1 for d in grid.dims], dtype=np.int64)
    return _Prepared(
        grid_arrays=(
            points,
            jac,
            size,
            sigma,
            np.ascontiguousarray(values, dtype=np.float64),
            cells,
            cell_boxes(points),
            lattice,
        ),
        n_lattice_cells=int(np.prod(lattice)),
        cells=cells,
        cell_volume=cell_volumes(points, cells),
        nubar=float(nu * sigma.mean()),
        rmin=1e-7 * diag,
        diag=diag,
    )


def _expected_points(prep: _Prepared, lam: float, linear: bool, ratio: float) -> float:
    kparams = (lam, prep.nubar, linear, ratio, prep.rmin, SLACK)
    scratch = k.new_scratch(1)
    return PACKING * k.extent_volume_integral(prep.grid_arrays, kparams, prep.cell_volume, scratch)


def _run(
    prep: _Prepared,
    params: SamplingParameters,
    max_points: int | None,
    progress: bool,
) -> tuple[dict[str, np.ndarray], int]:
    """One sampling at fixed lambda. Arrays are sized from the predicted count and, if
    they or the per-cell lists fill up, grown and the run started again from the seed
    (so the result does not depend on the first guess)."""
    linear = params.variance_mode == "linear"
    expect = _expected_points(prep, params.lam, linear, params.ratio_threshold)
    if max_points is None and expect > MOST_POINTS:
        raise CurvisplatError(
            f"lam={params.lam:g} would make about {expect:.3g} points, more than the"
            f" {MOST_POINTS:,} resample makes unless max_points allows it (each point needs"
            " about 0.3 kB while sampling); lower lam, or give target_points or max_points"
        )
    ncell = prep.cells.shape[0]
    stop_at = max_points if max_points is not None else 2**62
    cap = int(min(max(4096, 1.6 * expect + ncell), 2**31 - 2, stop_at))
    chunks = int(max(4096, 2 * prep.n_lattice_cells + 2 * cap))
    kparams = (params.lam, prep.nubar, linear, params.ratio_threshold, prep.rmin, SLACK)
    while True:
        out = (
            np.zeros((cap, 3)),  # centers
            np.zeros((cap, 3, 3)),  # minv
            np.zeros(cap),  # rb
            np.zeros((cap, 3, 3)),  # axes
            np.zeros(cap, dtype=np.bool_),  # is_sphere
            np.zeros(cap),  # values
            np.zeros((cap, 3), dtype=np.int32),  # cells
            np.zeros((cap, 3)),  # uvw
            np.zeros((cap, 3)),  # half widths of the bounding boxes
        )
        lists = k.new_lists(prep.n_lattice_cells, chunks)
        scratch = k.new_scratch(prep.n_lattice_cells)
        misses = np.zeros(ncell, dtype=np.int64)
        active = np.arange(ncell, dtype=np.int64)
        covered = np.zeros(ncell, dtype=np.bool_)
        state = np.array([0, 0, ncell], dtype=np.int64)
        limit = min(cap, stop_at)
        k.seed_rng(params.seed)
        bar = _bar(progress, int(expect))
        while state[2] > 0 and state[0] < limit and not lists[5][1]:
            before = state[0]
            k.dart_passes(
                prep.grid_arrays,
                kparams,
                out,
                lists,
                scratch,
                misses,
                active,
                covered,
                state,
                params.max_misses,
                limit,
                4,
            )
            bar.update(int(state[0] - before))
        step = max(1, ncell // 20)
        for first in range(0, ncell, step):
            if state[0] >= limit or lists[5][1]:
                break
            before = state[0]
            k.gap_fill(
                prep.grid_arrays,
                kparams,
                out,
                lists,
                scratch,
                covered,
                state,
                params.fill,
                FILL_MOST,
                first,
                min(ncell, first + step),
                limit,
            )
            bar.update(int(state[0] - before))
        bar.close()
        n = int(state[0])
        if lists[5][1]:
            chunks *= 2
        elif n >= cap and n < stop_at:
            cap = min(2 * cap, 2**31 - 2)
        else:
            break
    names = ("centers", "minv", "rb", "axes", "is_sphere", "values", "cells", "uvw", "half")
    return {name: a[:n] for name, a in zip(names, out, strict=True)}, int(state[1]), lists


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _bar(progress: bool, total: int):
    if not progress:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, unit="pt", desc="resampling", leave=False, dynamic_ncols=True)


def _lam_for_target(
    prep: _Prepared,
    target: int,
    base: SamplingParameters,
    progress: bool,
) -> tuple[SamplingParameters, dict[str, np.ndarray], int]:
    """Find lambda whose sampling holds ``target`` points within 5 %.

    The count grows like lambda cubed; the prediction from the extent volumes gives the
    first guess, then the measured counts correct it (secant steps in log-log).
    """
    linear = base.variance_mode == "linear"
    n1 = _expected_points(prep, 1.0, linear, base.ratio_threshold)
    lam = (target / max(n1, 1e-300)) ** (1.0 / 3.0)
    history: list[tuple[float, int]] = []
    for _ in range(12):
        params = SamplingParameters(**{**asdict(base), "lam": float(lam)})
        result, darts, lists = _run(prep, params, None, progress)
        n = result["rb"].shape[0]
        if abs(n - target) <= 0.05 * target:
            return params, result, darts, lists
        history.append((np.log(lam), np.log(max(n, 1))))
        if len(history) >= 2 and history[-1][1] != history[-2][1]:
            (x0, y0), (x1, y1) = history[-2], history[-1]
            slope = (y1 - y0) / (x1 - x0)
            slope = min(max(slope, 1.0), 6.0)
        else:
            slope = 3.0
        lam = float(np.exp(np.log(lam) + (np.log(target) - np.log(max(n, 1))) / slope))
    raise CurvisplatError(f"could not reach {target} points within 5 % (last: {n} points)")


def resample(
    grid: CurvilinearGrid,
    scalar: str | np.ndarray = "density",
    *,
    lam: float = 0.79,
    nu: float = 4.0,
    ratio_threshold: float = 10.0,
    variance_mode: str = "sqrt",
    max_misses: int = 4,
    fill: float = 3.0,
    target_points: int | None = None,
    max_points: int | None = None,
    seed: int = 0,
    weights: bool = True,
    progress: bool = True,
) -> SplatSet:
    """Resample a grid with Poisson sphere/ellipsoid points.

    Parameters
    ----------
    grid : CurvilinearGrid
    scalar : str or (I, J, K) array, default: "density"
        The field whose values the points carry and whose variance raises the rate.
    lam : float, default: 0.79
        Overall density (the paper's lambda): radii are grid size / lam, the point count
        grows like lam cubed (0.79 gives the blunt fin about 87,000 points, the paper's
        85,012). Ignored when ``target_points`` is given.
    nu : float, default: 4.0
        Variance threshold as a multiple of the grid's mean variance (paper: 4).
    ratio_threshold : float, default: 10.0
        The paper's C: an ellipsoid when the local radii differ more than C-fold. On
        the blunt fin C = 10 makes 12.6 % of the points ellipsoids, 95 % of them within
        0.5 of the fin or the plate (its radii differ more than 10-fold at 61 % of the
        nodes); C = 15 with ``target_points=85_000`` gives the paper's split (80,039
        spheres, 5,433 ellipsoids).
    variance_mode : {"sqrt", "linear"}, default: "sqrt"
        How variance above the threshold raises the rate (module docstring).
    max_misses : int, default: 4
        A cell stops receiving random darts after this many consecutive misses; the gap
        filling that follows makes the sampling (near) maximal.
    fill : float, default: 3.0
        Gap filling after the random phase: a jittered lattice of darts in each cell,
        ``fill`` darts per local extent radius along each grid direction.
    target_points : int, optional
        Find lam so that the set holds this many points within 5 %.
    max_points : int, optional
        Stop once this many points are accepted (the paper's "expected count").
        Without it, a ``lam`` whose predicted set exceeds 20 million points (about
        0.3 kB each while sampling) raises :class:`CurvisplatError` before allocating.
    seed : int, default: 0
        Same seed, same grid, same parameters: an identical set.
    weights : bool, default: True
        Also compute per-point kernel weights (:meth:`SplatSet.with_weights`, from the
        sampler's own extent lists), which the renderer uses to make overlapping
        kernels sum to about one: about 3 dB closer to the exact image for 1 to 1.5 s
        more on the blunt fin.
    progress : bool, default: True
        Show a progress bar on stderr.

    Returns
    -------
    SplatSet
    """
    if variance_mode not in ("sqrt", "linear"):
        raise CurvisplatError(f"variance_mode must be 'sqrt' or 'linear', got {variance_mode!r}")
    for name, value in (("lam", lam), ("nu", nu), ("ratio_threshold", ratio_threshold)):
        if not np.isfinite(value) or value <= 0:
            raise CurvisplatError(f"{name} must be a positive number, got {value!r}")
    if ratio_threshold < 1:
        raise CurvisplatError(f"ratio_threshold must be >= 1, got {ratio_threshold!r}")
    if max_misses < 1 or not fill > 0:
        raise CurvisplatError("max_misses must be >= 1 and fill > 0")
    if target_points is not None and not 1 <= target_points <= MOST_POINTS:
        raise CurvisplatError(
            f"target_points must be in 1 .. {MOST_POINTS:,}, got {target_points!r}"
        )
    if max_points is not None and max_points < 1:
        raise CurvisplatError(f"max_points must be >= 1, got {max_points!r}")
    if isinstance(scalar, str):
        values = grid.scalar(scalar)
        scalar_name = scalar
    else:
        values = np.asarray(scalar, dtype=np.float64)
        if values.shape != grid.dims:
            raise FieldError(f"scalar array has shape {values.shape}, the grid {grid.dims}")
        scalar_name = "<array>"
    if not np.all(np.isfinite(values)):
        raise FieldError(f"scalar {scalar_name!r} has NaN or infinite values")
    prep = _prepare(grid, values, nu)
    params = SamplingParameters(lam, nu, ratio_threshold, variance_mode, max_misses, fill, seed)
    if target_points is not None:
        params, result, darts, lists = _lam_for_target(prep, int(target_points), params, progress)
    else:
        result, darts, lists = _run(prep, params, max_points, progress)
    sph = result["is_sphere"]
    boundary = grid.boundary_surface()
    rank = np.arange(sph.size, dtype=np.int64)
    meta = {
        "source": str(grid.meta.get("source", "")),
        "block": grid.meta.get("block", 0),
        "scalar": scalar_name,
        "parameters": {**asdict(params), "target_points": target_points, "max_points": max_points},
        "seed": seed,
        "darts": darts,
        "grid_dims": list(grid.dims),
        "volume": float(prep.cell_volume.sum()),
        "bounds": list(grid.bounds),
        "scalar_range": [float(values.min()), float(values.max())],
        "version": _version(),
        "generator": "curvisplat",
    }
    splats = SplatSet(
        sphere_centers=result["centers"][sph],
        sphere_radii=result["axes"][sph][:, 0, 0],
        sphere_values=result["values"][sph],
        ellipsoid_centers=result["centers"][~sph],
        ellipsoid_axes=result["axes"][~sph],
        ellipsoid_values=result["values"][~sph],
        sphere_cells=result["cells"][sph],
        sphere_uvw=result["uvw"][sph],
        sphere_rank=rank[sph],
        ellipsoid_cells=result["cells"][~sph],
        ellipsoid_uvw=result["uvw"][~sph],
        ellipsoid_rank=rank[~sph],
        boundary_points=boundary[0],
        boundary_quads=boundary[1],
        meta=meta,
    )
    # the sampler's per-cell extent lists serve the weights too (no second build)
    return splats._weighted(grid, lists=lists) if weights else splats


def _version() -> str:
    from .. import __version__

    return __version__
