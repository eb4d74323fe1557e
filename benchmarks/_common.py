"""Helpers shared by the benchmark scripts: timing statistics and table printing."""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable, Sequence


def timed(fn: Callable[[], object], repeats: int) -> list[float]:
    """Wall-clock seconds of ``repeats`` calls of ``fn``."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def stats(seconds: Sequence[float]) -> tuple[float, float, float]:
    """(median, min, max) of a list of timings."""
    return statistics.median(seconds), min(seconds), max(seconds)


def table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub-style markdown table."""
    cells = [[str(h) for h in header]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    line = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |"  # noqa: E731
    return "\n".join(
        [line(cells[0]), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
        + [line(r) for r in cells[1:]]
    )


def machine() -> str:
    """One line about where the numbers were taken."""
    import platform

    import numba

    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs, "
        f"Python {platform.python_version()}, numba {numba.__version__}"
    )


def sheared_shell(dims: tuple[int, int, int] = (40, 40, 20)):
    """A sheared cylindrical shell, stretched towards its outer wall, with a sharp front
    in the field ``front`` (a tanh across theta = 0.8)."""
    import numpy as np

    import curvisplat as cs

    i, j, k = np.meshgrid(*[np.linspace(0, 1, n) for n in dims], indexing="ij")
    r = 2.0 + 0.2 * i**2
    theta = 1.5 * j + 0.3 * k
    pts = np.stack([r * np.cos(theta), r * np.sin(theta), 1.0 * k + 0.4 * j], axis=-1)
    return cs.CurvilinearGrid(pts, {"front": 1.0 + np.tanh((theta - 0.8) * 25)})


def warped_grid(n: int, dtype=None):
    """A synthetic n x n x n warped grid of the kind CFD codes write: cells clustered
    geometrically toward the wall z = 0 (the first cell 1/1000 of the height), the
    lattice sheared and waved, and a field ``density`` with a thin shear layer (a tanh
    of width 0.02) over a smooth background."""
    import numpy as np

    import curvisplat as cs

    s = np.linspace(0.0, 1.0, n)
    beta = np.log(1000.0 / n) if n < 1000 else 1.0  # first spacing ~ 1/1000
    z = np.expm1(beta * s) / np.expm1(beta)
    i, j, k = np.meshgrid(s, s, z, indexing="ij")
    x = i + 0.15 * np.sin(np.pi * j) * k
    y = j + 0.1 * np.sin(2 * np.pi * i) * (1 - k)
    zz = 0.6 * k + 0.05 * np.sin(2 * np.pi * i) * np.sin(np.pi * j)
    layer = np.tanh((zz - 0.25 - 0.03 * np.sin(3 * np.pi * x)) / 0.02)
    density = 1.0 + 0.3 * layer + 0.1 * np.cos(2 * np.pi * x) * y
    pts = np.stack([x, y, zz], axis=-1)
    if dtype is not None:
        pts, density = pts.astype(dtype), density.astype(dtype)
    return cs.CurvilinearGrid(pts, {"density": density})
