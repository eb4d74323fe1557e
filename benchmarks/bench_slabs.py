"""A single block's sampling in parallel slabs against the serial sampler, same run.

For the blunt fin (paper parameters) and synthetic warped grids (``_common.warped_grid``:
cells clustered toward a wall, a thin shear layer), the sampling alone
(``weights=False, hierarchy=False``) in slabs (the default) and with the slabs turned
off (the serial sampler every block used before), interleaved run by run, at 1 and 2
threads. Printed: points, the slab plan, seconds of each (median, min, max), the
serial / slabs ratio per pair of runs, and the points per second.

    python benchmarks/bench_slabs.py [--runs 7] [--sizes 48 64]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine, table, warped_grid


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--sizes", type=int, nargs="+", default=[48, 64])
    parser.add_argument("--lam", type=float, default=0.5, help="lambda of the warped grids")
    args = parser.parse_args()

    import numba

    import curvisplat as cs
    from curvisplat.sampling import slabs

    planned = slabs.plan_slabs
    plans: list = []

    def spy(*a, **k):
        plans.append(planned(*a, **k))
        return plans[-1]

    data = [("blunt fin", cs.datasets.blunt_fin(), 0.79)]
    data += [(f"warped {n}^3", warped_grid(n), args.lam) for n in args.sizes]
    rows = []
    for name, grid, lam in data:
        cs.resample(grid, "density", lam=lam, weights=False, hierarchy=False)  # compile
        for threads in (1, 2):
            numba.set_num_threads(threads)
            times: dict[str, list[float]] = {"slabs": [], "serial": []}
            points = {}
            for _ in range(args.runs):
                for mode in times:
                    slabs.plan_slabs = spy if mode == "slabs" else (lambda *a, **k: None)
                    plans.clear()
                    t = time.perf_counter()
                    s = cs.resample(grid, "density", lam=lam, weights=False, hierarchy=False)
                    times[mode].append(time.perf_counter() - t)
                    points[mode] = s.n_points
                    if mode == "slabs":
                        last = [p for p in plans if p is not None]
                        plan = f"{last[-1].n_slabs} across {'ijk'[last[-1].axis]}" if last else "-"
                        tries = len(plans)
            slabs.plan_slabs = planned
            ratio = [b / a for a, b in zip(times["slabs"], times["serial"], strict=True)]
            a, b = times["slabs"], times["serial"]
            rows.append(
                [
                    name,
                    threads,
                    f"{points['slabs']:,} / {points['serial']:,}",
                    f"{plan} ({tries} plan{'s' if tries > 1 else ''})",
                    f"{statistics.median(a):.2f} ({min(a):.2f}-{max(a):.2f})",
                    f"{statistics.median(b):.2f} ({min(b):.2f}-{max(b):.2f})",
                    f"{statistics.median(ratio):.2f} ({min(ratio):.2f}-{max(ratio):.2f})",
                    f"{points['slabs'] / statistics.median(a) / 1e3:.0f}",
                ]
            )
            print(f"  {name} at {threads} threads done", file=sys.stderr, flush=True)
    print(f"sampling in slabs against the serial sampler, {machine()}; {args.runs} runs each")
    header = ["grid", "threads", "points (slabs / serial)", "slabs", "slabs s", "serial s"]
    print(table([*header, "serial / slabs", "k points/s (slabs)"], rows))


if __name__ == "__main__":
    main()
