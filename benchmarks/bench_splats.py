"""Frames of many splats: a kept renderer at 1024 x 1024 on sets of 2 M to 10 M splats.

A set of ``--base`` points is resampled from ``_common.warped_grid`` (one point per node
of an n^3 grid), then each of its splats is split into ``k`` for each ``--split k``:
``k`` kernels of the same kind inside the parent (centres uniform in it, shrunk so that
they stay inside), each ``k^(-1/3)`` of its size and ``1/k`` of its weight, so the set
sums to the same volume and renders like the parent. Real 10 M-point sets need a grid of
some 10 M nodes, beyond what resampling does on a small machine today (`bench_scale.py`);
the split sets stand in for them: the same volume, the same image size, ``k`` times the
splats. Printed per set: splats, the renderer's memory per splat (its arrays beyond the
set), and the frame's median (min-max) ms over 5 views with the stages of the median one.

    python benchmarks/bench_splats.py [--base 128] [--split 1 2 5] [--threads 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine, table


def split(splats, k: int, seed: int = 0):
    """``splats`` with each kernel split into ``k`` inside it (see the module)."""
    import curvisplat as cs

    if k == 1:
        return splats
    rng = np.random.default_rng(seed)
    shrink = k ** (-1.0 / 3.0)
    arrays = {}
    for key, a in splats._arrays().items():
        if key.startswith("boundary_") or key.endswith("prefix_rank"):
            continue
        arrays[key] = np.repeat(a, k, axis=0)

    def offsets(n: int) -> np.ndarray:  # uniform in the unit ball, scaled to stay inside
        u = rng.standard_normal((n, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        return u * (rng.random((n, 1)) ** (1.0 / 3.0)) * (1.0 - shrink)

    r = arrays["sphere_radii"]
    arrays["sphere_centers"] = arrays["sphere_centers"] + offsets(r.size) * r[:, None]
    arrays["sphere_radii"] = r * shrink
    axes = arrays["ellipsoid_axes"]
    if axes.shape[0]:
        u = offsets(axes.shape[0])
        arrays["ellipsoid_centers"] = arrays["ellipsoid_centers"] + np.einsum("na,nab->nb", u, axes)
        arrays["ellipsoid_axes"] = axes * shrink
    for key in ("sphere_weights", "ellipsoid_weights"):
        if key in arrays:
            arrays[key] = arrays[key] / k
    meta = dict(splats.meta)
    meta.pop("levels", None)
    return cs.SplatSet(
        **arrays,
        boundary_points=splats.boundary_points,
        boundary_quads=splats.boundary_quads,
        meta=meta,
    )


def renderer_bytes(renderer) -> int:
    """Bytes of the numpy arrays a renderer holds (its own and its prepared splats')."""
    seen, total = set(), 0

    def add(a) -> None:
        nonlocal total
        if isinstance(a, np.ndarray):
            base = a if a.base is None else a.base
            while isinstance(base, np.ndarray) and base.base is not None:
                base = base.base
            if id(base) not in seen:
                seen.add(id(base))
                total += base.nbytes if isinstance(base, np.ndarray) else a.nbytes
        elif isinstance(a, tuple):
            for b in a:
                add(b)

    for obj in (renderer, renderer.prepared, getattr(renderer, "geometry", None)):
        if obj is None:
            continue
        for value in vars(obj).values() if hasattr(obj, "__dict__") else []:
            add(value)
        for name in getattr(type(obj), "__dataclass_fields__", {}):
            add(getattr(obj, name))
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", type=int, default=128, help="n of the n^3 grid")
    parser.add_argument("--split", type=int, nargs="+", default=[1, 2, 5])
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--frames", type=int, default=5)
    args = parser.parse_args()

    import numba
    from _common import warped_grid

    import curvisplat as cs
    from curvisplat.splatting import RenderOptions, SplatRenderer

    if args.threads:
        numba.set_num_threads(args.threads)
    grid = warped_grid(args.base)
    base = cs.resample(grid, "density", target_points=args.base**3, hierarchy=False)
    rows = []
    for k in args.split:
        splats = split(base, k)
        r = SplatRenderer(splats, options=RenderOptions(threads=args.threads))
        ms, stages = [], []
        for f in range(args.frames + 1):
            cam = cs.Camera.orbit(grid.bounds, 1024, 1024, azimuth=30 + 5 * f, elevation=25)
            t = time.perf_counter()
            r.render(cam)
            if f:
                ms.append(1e3 * (time.perf_counter() - t))
                stages.append(r.timings)
        mid = stages[sorted(range(len(ms)), key=ms.__getitem__)[len(ms) // 2]]
        rows.append(
            [
                f"{splats.n_points:,}",
                f"{renderer_bytes(r) / splats.n_points:.0f}",
                f"{statistics.median(ms):.0f} ({min(ms):.0f}-{max(ms):.0f})",
                f"{1e3 * mid.project:.0f} / {1e3 * mid.sort:.0f} / {1e3 * mid.bin:.0f}"
                f" / {1e3 * mid.rasterise:.0f}",
                f"{mid.pairs:,}",
            ]
        )
        del r, splats
        print(f"  split {k} done", file=sys.stderr, flush=True)
    print(f"splats at 1024 x 1024, warped {args.base}^3 split, {machine()}, threads "
          f"{args.threads or 'all'}")  # fmt: skip
    header = ["splats", "renderer B/splat", "frame ms", "project+hull / sort / bin / raster ms"]
    print(table([*header, "tile pairs"], rows))


if __name__ == "__main__":
    main()
