"""The ``curvisplat`` command-line tool.

``main(argv)`` takes a token list, so tests call it directly. Each command is a thin
layer over the library; every :class:`CurvisplatError` becomes one line on stderr and
exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from .errors import CurvisplatError
from .grid import CurvilinearGrid


def _add_input(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "file",
        nargs="?",
        help="grid file (PLOT3D, .vts, .vtk, .npz); default: the bundled NASA blunt fin",
    )
    p.add_argument("--q", help="PLOT3D solution (Q) file for a PLOT3D grid")
    p.add_argument("--f", help="PLOT3D function (F) file for a PLOT3D grid")


def load_blocks(args: argparse.Namespace) -> list[CurvilinearGrid]:
    """The grids named by the input arguments (the blunt fin when none is given)."""
    from .datasets import blunt_fin_paths
    from .io import read_blocks

    if args.file is None:
        xyz, q = blunt_fin_paths()
        return read_blocks(xyz, q if args.q is None else args.q)
    options = {"f": args.f} if getattr(args, "f", None) else {}
    return read_blocks(args.file, args.q, **options)


def _add_sampling(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scalar", default="density", help="field to render (default: density)")
    p.add_argument("--block", type=int, default=0, help="block of a multi-block file (default 0)")
    p.add_argument("--lam", type=float, help="sampling density lambda (default 0.79)")
    p.add_argument("--nu", type=float, help="variance threshold nu (default 4)")
    p.add_argument("--ratio", type=float, help="sphere/ellipsoid ratio threshold C (default 10)")
    p.add_argument("--target-points", type=int, help="find lambda for this many points")
    p.add_argument("--seed", type=int, help="random seed (default 0)")


def sampling_params(args: argparse.Namespace) -> dict:
    """Keywords of :func:`curvisplat.resample` given on the command line."""
    names = {
        "lam": "lam",
        "nu": "nu",
        "ratio": "ratio_threshold",
        "target_points": "target_points",
        "seed": "seed",
    }
    return {kw: getattr(args, a) for a, kw in names.items() if getattr(args, a, None) is not None}


def is_splat_file(path: str | None) -> bool:
    """Does ``path`` hold a saved SplatSet (rather than a grid)?"""
    if path is None or not str(path).lower().endswith(".npz"):
        return False
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            return "sphere_centers.npy" in z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def input_files(args: argparse.Namespace) -> list:
    """The files a grid is read from, for the cache key."""
    from .datasets import blunt_fin_paths

    if args.file is None:
        xyz, q = blunt_fin_paths()
        return [xyz, args.q or q, None]
    return [args.file, args.q, getattr(args, "f", None)]


def pick_block(args: argparse.Namespace) -> CurvilinearGrid:
    """The block of the input named by ``--block``."""
    from .errors import CurvisplatError

    blocks = load_blocks(args)
    if not 0 <= args.block < len(blocks):
        raise CurvisplatError(f"--block {args.block}: the file has {len(blocks)} block(s)")
    return blocks[args.block]


def load_splats(args: argparse.Namespace, progress: bool = True):
    """A SplatSet from a splat file, or the input grid resampled (through the cache)."""
    from .cache import cached_resample
    from .splatset import SplatSet

    if is_splat_file(args.file):
        return SplatSet.load(args.file), True
    grid = pick_block(args)  # read once here: bad input fails before any sampling
    grid.scalar(args.scalar)  # an unknown field fails now, with the list of known ones
    return cached_resample(
        lambda: grid, input_files(args), args.block, args.scalar, sampling_params(args), progress
    )


def _range(a: np.ndarray) -> list[float | None]:
    finite = a[np.isfinite(a)]
    if finite.size == 0:
        return [None, None]
    return [float(finite.min()), float(finite.max())]


def block_summary(grid: CurvilinearGrid) -> dict:
    """JSON-ready facts of one block: dims, bounds, fields and their ranges, quality."""
    from .analysis import cell_quality

    scalars, vectors = {}, []
    with np.errstate(all="ignore"):
        for name in grid.field_names():
            values = grid.field(name)
            if values.ndim == 4:
                vectors.append(name)
            else:
                scalars[name] = _range(values)
    return {
        "dims": list(grid.dims),
        "bounds": list(grid.bounds),
        "points": grid.n_points,
        "cells": grid.n_cells,
        "fields": scalars,
        "vectors": vectors,
        "iblank": grid.iblank is not None,
        "blanked_points": int(np.count_nonzero(grid.iblank == 0)) if grid.iblank is not None else 0,
        "quality": cell_quality(grid).as_dict(),
    }


def cmd_info(args: argparse.Namespace) -> int:
    blocks = load_blocks(args)
    summary = {"blocks": [block_summary(g) for g in blocks]}
    if args.json:
        print(json.dumps(summary))
        return 0
    source = blocks[0].meta.get("source", "")
    print(f"{source}: {len(blocks)} block(s)")
    for b, s in enumerate(summary["blocks"]):
        i, j, k = s["dims"]
        x0, x1, y0, y1, z0, z1 = s["bounds"]
        print(f"block {b}: {i} x {j} x {k} = {s['points']} points, {s['cells']} cells")
        print(f"  bounds  x {x0:.6g} .. {x1:.6g}  y {y0:.6g} .. {y1:.6g}  z {z0:.6g} .. {z1:.6g}")
        iblank = f"yes ({s['blanked_points']} blanked points)" if s["iblank"] else "no"
        print(f"  iblank  {iblank}")
        width = max((len(n) for n in s["fields"]), default=0)
        for name, (lo, hi) in s["fields"].items():
            rng = "no finite value" if lo is None else f"{lo:.6g} .. {hi:.6g}"
            print(f"  {name:<{width}}  {rng}")
        if s["vectors"]:
            print(f"  vectors {', '.join(s['vectors'])}")
        qd = s["quality"]
        ratio = "inf" if qd["edge_ratio"] is None else f"{qd['edge_ratio']:.4g}"
        print(
            f"  cells   edge {qd['min_edge']:.4g} .. {qd['max_edge']:.4g} (ratio {ratio}), "
            f"{qd['degenerate_cells']} degenerate, {qd['inverted_cells']} inverted, "
            f"{qd['orientation']}"
        )
    return 0


def cmd_resample(args: argparse.Namespace) -> int:
    import time

    from .sampling import resample

    grid = pick_block(args)
    t0 = time.perf_counter()
    splats = resample(grid, args.scalar, progress=not args.quiet, **sampling_params(args))
    seconds = time.perf_counter() - t0
    coverage = splats.coverage(grid, n=100_000)
    splats.save(args.output)
    print(
        f"{args.output}: {splats.n_spheres} spheres, {splats.n_ellipsoids} ellipsoids, "
        f"{seconds:.2f} s, coverage {100 * coverage:.2f} %"
    )
    return 0


def cmd_samples(args: argparse.Namespace) -> int:
    from .plates import save_samples_png

    splats, _ = load_splats(args)
    save_samples_png(
        splats, args.output, size=args.size, azimuth=args.azimuth, elevation=args.elevation
    )
    print(f"{args.output}: {splats.n_spheres} sphere and {splats.n_ellipsoids} ellipsoid centres")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every command."""
    parser = argparse.ArgumentParser(
        prog="curvisplat",
        description="Direct volume rendering of curvilinear grids by sphere/ellipsoid splatting.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", help="summarise a grid file: dims, bounds, fields, cell quality")
    _add_input(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("resample", help="resample a grid with Poisson sphere/ellipsoid points")
    _add_input(p)
    _add_sampling(p)
    p.add_argument("-o", "--output", required=True, help="splat set to write (.npz)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_resample)

    p = sub.add_parser("samples", help="draw sphere and ellipsoid centres (paper Plates 1a, 1b)")
    p.add_argument("file", nargs="?", help="splat set (.npz) or grid file; default: the blunt fin")
    p.add_argument("--q", help="PLOT3D solution (Q) file for a PLOT3D grid")
    _add_sampling(p)
    p.add_argument("-o", "--output", required=True, help="PNG to write")
    p.add_argument("--size", type=int, default=512, help="panel size in pixels (default 512)")
    p.add_argument("--azimuth", type=float, default=-60.0, help="view azimuth, degrees")
    p.add_argument("--elevation", type=float, default=25.0, help="view elevation, degrees")
    p.set_defaults(func=cmd_samples)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the tool; returns the exit status (0 success, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except CurvisplatError as exc:
        print(f"curvisplat {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("curvisplat: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
