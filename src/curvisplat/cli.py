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
