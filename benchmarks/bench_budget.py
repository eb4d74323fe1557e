"""Budget frames: the first n points of the hierarchical order against the full set.

The blunt fin (density, default transfer function) at 512 x 512 (``--size``), four views
(two orthographic, two perspective): for budgets of 1/2 to 1/16 of the points, PSNR of
the budget frame against the full frame over black and over white (the worst view and
the mean), and the frame time (median, min and max of ``--frames`` turning frames), at
each thread count; then the cost of the hierarchical order itself inside ``resample``.

    python benchmarks/bench_budget.py [--size 512] [--frames 20] [--threads 1 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine, table

VIEWS = [(-110, 55, False), (30, 20, False), (-60, 35, True), (160, -25, True)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()

    import curvisplat as cs
    from curvisplat.compare import compare_images
    from curvisplat.sampling import hierarchical_order
    from curvisplat.splatting import RenderOptions, SplatRenderer

    grid = cs.datasets.blunt_fin()
    splats = cs.resample(grid, "density")
    n = splats.n_points
    size = args.size
    rows = []
    for div in (1, 2, 4, 8, 16):
        budget = n // div
        quality = []
        renderer = SplatRenderer(splats)
        for az, el, persp in VIEWS:
            cam = cs.Camera.orbit(
                grid.bounds, size, size, azimuth=az, elevation=el, perspective=persp
            )
            full = renderer.render(cam).astype(float)
            quality.append(compare_images(full, renderer.render(cam, budget=budget).astype(float)))
        for threads in args.threads:
            r = SplatRenderer(splats, options=RenderOptions(threads=threads))
            r.render(cs.Camera.orbit(grid.bounds, size, size), budget=budget)
            ms = []
            for f in range(args.frames):
                cam = cs.Camera.orbit(grid.bounds, size, size, azimuth=5.0 * f, elevation=20)
                t0 = time.perf_counter()
                r.render(cam, budget=budget)
                ms.append(1e3 * (time.perf_counter() - t0))
            rows.append(
                [
                    f"1/{div}" if div > 1 else "all",
                    budget,
                    threads,
                    "-" if div == 1 else f"{min(q['psnr_black'] for q in quality):.2f}",
                    "-" if div == 1 else f"{statistics.mean(q['psnr_black'] for q in quality):.2f}",
                    "-" if div == 1 else f"{min(q['psnr_white'] for q in quality):.2f}",
                    "-" if div == 1 else f"{statistics.mean(q['psnr_white'] for q in quality):.2f}",
                    f"{statistics.median(ms):.1f}",
                    f"{min(ms):.1f}",
                    f"{max(ms):.1f}",
                ]
            )
    print(f"budget frames of the blunt fin, {size} x {size}, {machine()}")
    header = ["budget", "points", "threads", "min black dB", "mean black dB"]
    header += ["min white dB", "mean white dB", "median ms", "min ms", "max ms"]
    print(table(header, rows))
    plain = cs.resample(grid, "density", hierarchy=False)
    hierarchical_order(plain)  # compiled
    secs = []
    for _ in range(5):
        t0 = time.perf_counter()
        hierarchical_order(plain)
        secs.append(time.perf_counter() - t0)
    levels = splats.meta["levels"]
    print(
        f"\nthe hierarchical order of {n} points: {statistics.median(secs):.3f} s median"
        f" ({min(secs):.3f}-{max(secs):.3f}, 5 runs), levels {levels}"
    )


if __name__ == "__main__":
    main()
