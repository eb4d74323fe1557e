"""Resampling on a Dask cluster with the blocks read on the workers
(:class:`~curvisplat.io.blockfile.BlockFile` references, not arrays).

The client never holds the grid. It plans from small per-block summaries computed on
the workers, in two rounds: first each block's box, scalar variance sum, scalar range,
cell volumes' sum and median and its boundary surface; then, with the whole grid's rate
constants from those, the largest extent of each block. That is what one process
derives from the whole grid for blocks whose boxes meet no other block's (no cell of one
can overlap a cell of another): the order of sampling (finest block first), the parts
(blocks whose boxes, grown by twice their largest extent, overlap), the set's boundary
surface and meta. So the set equals the one-process set bit for bit. Blocks whose boxes
meet (overset grids) need their cells side by side to decide which block owns what:
they are read here and sampled as ``resample`` samples arrays.
"""

from __future__ import annotations

import inspect
from dataclasses import asdict

import numpy as np

from ..errors import ParameterError
from . import poisson


def _summary(ref, scalar: str, multi: bool) -> dict:
    """Round one on a worker: what the plan needs of one block."""
    from .. import prebuilt
    from ..analysis import scalar_variance
    from ..geometry.blocks import block_set
    from ..geometry.boundary import union_boundary

    prebuilt.activate()
    grid, values, name = ref.load_scalar(scalar)
    sigma = scalar_variance(values)
    blocks = block_set([grid])
    valid = ~blocks.blanked
    if not valid.any():
        raise ParameterError(f"{ref.path}: every cell of block {ref.block} is blanked")
    volumes = blocks.volume[valid]
    if multi or grid.iblank is not None:
        boundary = union_boundary(blocks)
    else:
        boundary = grid.boundary_surface()
    return {
        "dims": tuple(grid.dims),
        "bounds": tuple(grid.bounds),
        "sigma_sum": float(sigma.sum()),
        "sigma_size": int(sigma.size),
        "range": (float(values.min()), float(values.max())),
        "volume": float(volumes.sum()),
        "fineness": float(np.median(volumes)),
        "cells": int(valid.sum()),
        "boundary": boundary,
        "meta": dict(grid.meta),
        "name": name,
    }


def _reach(ref, scalar: str, nu: float, nubar: float, rmin: float, lam: float, linear: bool,
           ratio: float) -> tuple[float, float]:  # fmt: skip
    """Round two on a worker: a block's largest extent at the whole grid's rate
    constants, and its predicted point count."""
    from . import _darts
    from .poisson import PACKING, _prepare, _rate

    grid, values, _ = ref.load_scalar(scalar)
    prep = _prepare([grid], [values], nu, nubar=nubar, rmin=rmin)
    rate = _rate(prep, lam, linear, ratio)
    radii = _darts.cell_extent_radii(prep.grid, rate, _darts.new_scratch(1))
    expect = PACKING * _darts.extent_volume_integral(prep.grid, rate, prep.cell_volume,
                                                     _darts.new_scratch(1))  # fmt: skip
    return float(radii.max()), float(expect)


class _Box:
    """What :func:`curvisplat.grid.union_bounds` reads of a block."""

    def __init__(self, bounds) -> None:
        self.bounds = bounds


def boxes_apart(bounds: list) -> bool:
    """Whether no two of these (xmin, xmax, ...) boxes meet."""
    b = np.asarray(bounds, dtype=np.float64)
    lo, hi = b[:, 0::2], b[:, 1::2]
    meet = np.all((lo[:, None] <= hi[None]) & (lo[None] <= hi[:, None]), axis=2)
    np.fill_diagonal(meet, False)
    return not meet.any()


def resample_files(refs: list, scalar, params, *, weights: bool, hierarchy: bool,
                   client, fallback):  # fmt: skip
    """``resample`` of :class:`BlockFile` blocks on ``client``; ``fallback(grids)``
    resamples blocks read here (blocks whose boxes meet)."""
    from ..grid import union_bounds
    from .distributed import submit_parts
    from .poisson import (
        MOST_POINTS,
        ComponentTask,
        _component_seed,
        _splat_set,
        _version,
        join_components,
        sample_component,
    )

    if not isinstance(scalar, str):
        raise ParameterError("blocks read on the workers take the scalar by name")
    multi = len(refs) > 1
    summaries = client.gather([client.submit(_summary, r, scalar, multi, pure=False) for r in refs])
    if multi and not boxes_apart([s["bounds"] for s in summaries]):
        return fallback([r.load() for r in refs])
    # the whole grid's rate constants, as _prepare derives them
    sigma_mean = float(sum(s["sigma_sum"] for s in summaries)
                       / sum(s["sigma_size"] for s in summaries))  # fmt: skip
    nubar = float(params.nu * sigma_mean)
    bounds = np.asarray(union_bounds([_Box(s["bounds"]) for s in summaries]))
    rmin = 1e-7 * (float(np.linalg.norm(bounds[1::2] - bounds[0::2])) or 1.0)
    linear = params.variance_mode == "linear"
    reach = client.gather([
        client.submit(_reach, r, scalar, params.nu, nubar, rmin, params.lam, linear,
                      params.ratio_threshold, pure=False)
        for r in refs
    ])  # fmt: skip
    expect = sum(e for _, e in reach)
    if expect > MOST_POINTS:
        raise ParameterError(
            f"lam={params.lam:g} would make about {expect:.3g} points, more than the"
            f" {MOST_POINTS:,} resample makes; lower lam"
        )
    # blocks apart: each its own group, finest (smallest median cell volume) first
    order = sorted(range(len(refs)), key=lambda b: summaries[b]["fineness"])
    group_of = {b: g for g, b in enumerate(order)}
    boxes = np.array([[*s["bounds"][0::2], *s["bounds"][1::2]] for s in summaries])
    grow = 2.0 * np.array([r for r, _ in reach])[:, None]
    lo, hi = boxes[:, :3] - grow, boxes[:, 3:] + grow
    parent = list(range(len(order)))

    def root(g: int) -> int:
        while parent[g] != g:
            g = parent[g]
        return g

    for a in range(len(refs)):
        for b in range(a + 1, len(refs)):
            if np.all(lo[a] <= hi[b]) and np.all(lo[b] <= hi[a]):
                parent[root(group_of[a])] = root(group_of[b])
    members: dict[int, list[int]] = {}
    for g in range(len(order)):
        members.setdefault(root(g), []).append(g)
    parts = sorted(members.values())
    tasks = []
    for k, part in enumerate(parts):
        ids = sorted(order[g] for g in part)
        tasks.append(ComponentTask(
            [refs[b] for b in ids], [scalar] * len(ids), None, np.array(ids, dtype=np.int64),
            params, nubar, rmin, _component_seed(params.seed, k),
            sum(reach[b][1] for b in ids), weights,
        ))  # fmt: skip
    # the set's boundary (the blocks' surfaces, their points numbered on) and meta
    points = [s["boundary"][0] for s in summaries]
    starts = np.cumsum([0] + [len(p) for p in points])
    boundary = (
        np.concatenate(points),
        np.concatenate([s["boundary"][1] + starts[b] for b, s in enumerate(summaries)]),
    )
    first = summaries[0]

    def header(darts: int = -1):
        meta = {
            "source": str(first["meta"].get("source", "")),
            "block": [s["meta"].get("block", b) for b, s in enumerate(summaries)]
            if multi
            else first["meta"].get("block", 0),
            "scalar": first["name"],
            "parameters": {**asdict(params), "target_points": None, "max_points": None},
            "seed": params.seed,
            "darts": darts,
            "grid_dims": [list(s["dims"]) for s in summaries] if multi else list(first["dims"]),
            "volume": _volume(summaries) if multi else first["volume"],
            "bounds": [float(v) for v in bounds],
            "scalar_range": [
                float(min(s["range"][0] for s in summaries)),
                float(max(s["range"][1] for s in summaries)),
            ],
            "version": _version(),
            "generator": "curvisplat",
        }
        return multi, boundary, meta

    def join(results):
        from .levels import hierarchical_order

        arrays, darts, _ = join_components(results)
        _, _, meta = header(darts)
        splats = _splat_set(arrays, multi, boundary, meta)
        if not weights and "weights" in arrays:
            from dataclasses import replace

            splats = replace(splats, sphere_weights=None, ellipsoid_weights=None,
                             sphere_inside=None, ellipsoid_inside=None)  # fmt: skip
        return hierarchical_order(splats) if hierarchy else splats

    return submit_parts(client, sample_component, tasks, join, header, weights)


def _volume(summaries: list) -> float:
    """The union's volume for blocks apart: their cells' volumes, every cell whole (as
    :func:`.poisson.owned_volume` counts cells that overlap none)."""
    total = 0.0
    for s in summaries:
        total += s["volume"]
    return total


def resample(grid, scalar="density", **options):
    """Resample a grid with Poisson sphere/ellipsoid points: :func:`.poisson.resample`,
    and blocks given as :class:`~curvisplat.io.blockfile.BlockFile` references, read on
    the workers of ``client`` (without a client: read here; ``target_points``,
    ``max_points`` and ``variance`` read them here too, and take no client)."""
    from ..io.blockfile import BlockFile

    refs = [grid] if isinstance(grid, BlockFile) else grid
    if not (isinstance(refs, list | tuple) and refs and all(isinstance(r, BlockFile)
                                                           for r in refs)):  # fmt: skip
        return poisson.resample(grid, scalar, **options)
    client = options.get("client")
    local = any(options.get(k) is not None for k in ("target_points", "max_points", "variance"))
    if client is None or local:
        if client is not None:
            raise ParameterError(
                "blocks read on the workers take no target_points, max_points or variance "
                "yet: read them here (BlockFile.load) to use those"
            )
        return poisson.resample([r.load() for r in refs], scalar, **options)
    keywords = {k: v for k, v in options.items() if k not in ("client", "progress")}
    # resample's own defaults for what is not given (one place says them)
    given = {
        name: keywords.get(name, parameter.default)
        for name, parameter in inspect.signature(poisson.resample).parameters.items()
    }
    # the same checks as resample, before anything is read
    poisson._check_parameters(
        given["lam"], given["nu"], given["ratio_threshold"], given["variance_mode"],
        given["max_misses"], given["fill"], None, None, given["seed"], given["weights"],
    )  # fmt: skip
    params = poisson.SamplingParameters(
        given["lam"], given["nu"], given["ratio_threshold"], given["variance_mode"],
        given["max_misses"], given["fill"], given["seed"],
    )  # fmt: skip
    return resample_files(
        list(refs), scalar, params, weights=keywords.get("weights", True),
        hierarchy=keywords.get("hierarchy", True), client=client,
        fallback=lambda grids: poisson.resample(grids, scalar, **options),
    )  # fmt: skip


resample.__signature__ = inspect.signature(poisson.resample)  # type: ignore[attr-defined]
resample.__doc__ = (poisson.resample.__doc__ or "").replace(
    "    grid : CurvilinearGrid, pyvista.StructuredGrid or vtkStructuredGrid\n",
    "    grid : CurvilinearGrid, pyvista.StructuredGrid, vtkStructuredGrid, a list of them,\n"
    "        or BlockFile references (:mod:`curvisplat.io.blockfile`), read on the workers\n"
    "        of ``client`` (:mod:`curvisplat.sampling.files`; without a client, here)\n",
)
