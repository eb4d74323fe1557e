"""Big grids: resampling and rendering synthetic warped grids from 64^3 nodes up.

Each size runs in its own process (so that its peak memory is its own): the grid is
built (``_common.warped_grid``: cells clustered toward a wall, a thin shear layer), then
resampled at ``target_points`` (default: one point per node) with the default
parameters, first as a whole (``resample``'s default: the weights, and the hierarchical
order beside them), then again with the weights (from the sampler's own lists) and the
order timed apart. Printed per size: nodes, points, seconds for the sampling, the
weights, the hierarchical order and the whole default resampling, peak RSS of the whole process, peak bytes per point beyond the
grid (the peak over the RSS with the grid loaded), and a 1024 x 1024 frame's ms in full, at a budget of 1/8 and at 250,000 points
(median of 5). With ``--fixed``, also how many samplings the search made (and how many
of them it stopped midway) and what it cost against a resampling at the lambda it found (sampling and weights, after the
frames: the issue's bar is 1.3x), and that fixed-lambda resampling's points a second.

    python benchmarks/bench_scale.py [--sizes 64 96 128] [--points-per-node 1.0] [--fixed]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine, table


def _rss() -> int:
    """The process's resident bytes now (Linux), else its peak so far."""
    import resource

    try:
        with open("/proc/self/statm") as f:
            import os

            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def one(n: int, per_node: float, threads: int | None, fixed: bool = False) -> dict:
    import resource
    import statistics
    import time

    import numba

    import curvisplat as cs
    from curvisplat.sampling import hierarchical_order, kernel_weights, poisson
    from curvisplat.sampling import weights as weights_module
    from curvisplat.sampling.slabs import StoppedEarly
    from curvisplat.splatting import RenderOptions, SplatRenderer

    if threads:
        numba.set_num_threads(threads)
    warm = cs.resample(cs.datasets.blunt_fin(), lam=0.3)  # compile outside the timings
    SplatRenderer(warm).render(cs.Camera.orbit(warm.bounds, 64, 64), budget=warm.n_points // 8)
    from _common import warped_grid

    grid = warped_grid(n)
    base = _rss()  # the process with the grid loaded (below the warm-up's peak)
    target = int(per_node * n**3)
    # the weights as resample computes them (from the sampler's own lists), timed apart
    weighing = []

    def timed(*args, **kwargs):
        t = time.perf_counter()
        out = kernel_weights(*args, **kwargs)
        weighing.append(time.perf_counter() - t)
        return out

    # the whole default resampling first (weights and order, the order beside the
    # weights): the bar, and the process's peak
    t = time.perf_counter()
    whole = cs.resample(grid, "density", target_points=target)
    total = time.perf_counter() - t
    del whole
    weights_module.kernel_weights = timed
    samplings = []  # the search's samplings (not its pilot's windows), and how they ended
    run = poisson._run

    def counted(*args, **kwargs):
        try:
            out = run(*args, **kwargs)
        except StoppedEarly:
            samplings.append("stopped")
            raise
        samplings.append("full")
        return out

    poisson._run = counted
    t0 = time.perf_counter()
    splats = cs.resample(grid, "density", target_points=target, hierarchy=False)
    t2 = time.perf_counter()
    t1 = t2 - sum(weighing)
    splats = hierarchical_order(splats)
    t3 = time.perf_counter()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    r = SplatRenderer(splats, options=RenderOptions(threads=threads))
    frames = {}
    budgets = [("full", None), ("eighth", splats.n_points // 8)]
    budgets += [("250k", 250_000)] if splats.n_points > 250_000 else []  # the bar
    for name, budget in budgets:
        ms = []
        for f in range(6):
            cam = cs.Camera.orbit(grid.bounds, 1024, 1024, azimuth=30 + 5 * f, elevation=25)
            t = time.perf_counter()
            r.render(cam, budget=budget)
            if f:
                ms.append(1e3 * (time.perf_counter() - t))
        frames[name] = statistics.median(ms)
    points, lam = splats.n_points, splats.meta["parameters"]["lam"]
    del r, splats
    stopped = samplings.count("stopped")
    search = f"{len(samplings)}" + (f" ({stopped} stopped midway)" if stopped else "")
    fixed_cost = fixed_points = None
    if fixed:  # the same grid at the lambda found, weighed as above
        t = time.perf_counter()
        fixed_points = cs.resample(grid, "density", lam=lam, hierarchy=False).n_points
        fixed_cost = time.perf_counter() - t
    return {
        "n": n,
        "nodes": n**3,
        "points": points,
        "lam": lam,
        "sampling": t1 - t0,
        "weights": t2 - t1,
        "order": t3 - t2,
        "total": total,
        "peak": peak,
        "per_point": (peak - base) / points,
        "frame": frames["full"],
        "frame_eighth": frames["eighth"],
        "frame_250k": frames.get("250k"),
        "samplings": search,
        "search_vs_fixed": None if fixed_cost is None else (t2 - t0) / fixed_cost,
        "fixed_rate": None if fixed_cost is None else fixed_points / fixed_cost,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 96, 128])
    parser.add_argument("--points-per-node", type=float, default=1.0)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--fixed", action="store_true", help="time a fixed-lambda run too")
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(one(args.one, args.points_per_node, args.threads, args.fixed)))
        return
    rows = []
    for n in args.sizes:
        cmd = [sys.executable, __file__, "--one", str(n), "--points-per-node"]
        cmd += (
            [str(args.points_per_node)]
            + (["--threads", str(args.threads)] if args.threads else [])
            + (["--fixed"] if args.fixed else [])
        )
        out = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if out.returncode:
            rows.append([f"{n}^3", "failed: " + out.stderr.strip().splitlines()[-1]] + [""] * 10)
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(
            [
                f"{n}^3",
                f"{r['nodes']:,}",
                f"{r['points']:,}",
                f"{r['lam']:.3f}",
                f"{r['sampling']:.1f}",
                f"{r['weights']:.1f}",
                f"{r['order']:.2f}",
                f"{r['total']:.1f}",
                f"{r['points'] / (r['sampling'] + r['weights']) / 1e3:.0f}",
                f"{r['peak'] / 2**30:.2f}",
                f"{r['per_point']:.0f}",
                f"{r['frame']:.0f} / {r['frame_eighth']:.0f}"
                + (f" / {r['frame_250k']:.0f}" if r.get("frame_250k") else ""),
            ]
            + (
                [f"{r['samplings']}", f"{r['search_vs_fixed']:.2f}", f"{r['fixed_rate'] / 1e3:.0f}"]
                if args.fixed
                else []
            )
        )
        print(f"  {n}^3 done", file=sys.stderr, flush=True)
    print(f"big grids, {machine()}, threads {args.threads or 'all'}")
    header = ["grid", "nodes", "points", "lam", "sampling s", "weights s", "order s"]
    header += ["whole resample s"]
    header += ["k points/s", "peak GB", "peak B/point", "1024 frame ms (full / 1/8 / 250k)"]
    header += (
        ["samplings", "search / fixed lambda", "k points/s at fixed lambda"] if args.fixed else []
    )
    print(table(header, rows))


if __name__ == "__main__":
    main()
