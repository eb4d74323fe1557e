"""Benchmark of Poisson sphere/ellipsoid resampling.

Prints a table of data set, parameters, spheres, ellipsoids, seconds of the sampling
alone (``weights=False, hierarchy=False``), with the per-point weights, and with the
hierarchical order too (the default), each the median,
min and max of the repeats after a jit warm-up, coverage (100,000 uniform points),
bytes per point of the saved file (with weights and the boundary surface), the
ellipsoids' share of the points and, on the blunt fin, the share of the ellipsoids that
lie within 0.5 length units (the fin's half-thickness) of the fin or the plate. Rows
with a ``target_points`` also time a run at the lambda the target found, the other
parameters the same, and print the target's cost against it (both with weights). The
multi-block rows are the blunt fin cut into 4 blocks sharing a cell layer at each cut,
an overset pair (a background with a hole cut and a 2-fold refined block over it),
resampled as the union of their valid cells, and two blunt fins apart (blocks that
cannot meet, sampled in parallel threads).

    python benchmarks/bench_resample.py [--repeats 3] [--threads 1 2] [--only "blunt fin"]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine, sheared_shell, stats, table, timed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--only", help="only the data sets whose name holds this text")
    args = parser.parse_args()

    import numba
    import numpy as np

    import curvisplat as cs

    fin = cs.datasets.blunt_fin()
    # a second fin 40 units along x (the fin spans about 13): blocks that cannot meet,
    # sampled in parallel threads
    far = cs.CurvilinearGrid(fin.points + np.array([40.0, 0.0, 0.0]), dict(fin.fields))
    cases = [
        ("blunt fin", fin, "density", {}),
        ("blunt fin", fin, "density", {"target_points": 85_000}),
        ("blunt fin", fin, "density", {"variance_mode": "linear", "target_points": 85_000}),
        ("blunt fin", fin, "density", {"lam": 0.5}),
        ("blunt fin", fin, "density", {"ratio_threshold": 15.0, "target_points": 85_000}),
        ("sheared shell 40x40x20", sheared_shell(), "front", {}),
        ("blunt fin, 4 blocks", cs.datasets.blunt_fin_blocks(fin), "density", {}),
        # (sampled serially, its gap filling in lattice order: a search asks a sampling
        # once the filled cells hold a quarter of the predicted points and again at half;
        # at a quarter the estimate comes from the first block's cells alone, and runs
        # some 5-7 % high)
        (
            "blunt fin, 4 blocks",
            cs.datasets.blunt_fin_blocks(fin),
            "density",
            {"variance_mode": "linear", "target_points": 85_000},
        ),
        ("blunt fin, overset 2 blocks", cs.datasets.blunt_fin_overset(fin), "density", {}),
        ("two blunt fins apart", [fin, far], "density", {}),
    ]
    if args.only:
        cases = [c for c in cases if args.only in c[0]]
    cs.resample(fin, "density", lam=0.3, progress=False)  # jit warm-up (weights too)
    rows = []
    for threads in args.threads:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        for name, grid, scalar, params in cases:
            result = {}

            def run(weights, order, grid=grid, scalar=scalar, params=params, result=result):
                result["s"] = cs.resample(
                    grid, scalar, progress=False, weights=weights, hierarchy=order, **params
                )

            plain = stats(timed(lambda: run(False, False), args.repeats))
            weighted = stats(timed(lambda: run(True, False), args.repeats))
            default = stats(timed(lambda: run(True, True), args.repeats))
            s = result["s"]
            cov = s.coverage(grid, n=100_000)
            with tempfile.TemporaryDirectory() as d:
                path = os.path.join(d, "s.npz")
                s.save(path)
                size = os.path.getsize(path)
            p = s.meta["parameters"]
            shown = (
                f"lam={p['lam']:.3g} nu={p['nu']:g} C={p['ratio_threshold']:g} {p['variance_mode']}"
            )
            against = "-"
            if p["target_points"]:
                shown += f" target={p['target_points']}"
                # the bar: the target's cost against a run at the lambda it found,
                # the other parameters the same (both with weights)
                fixed = {k: v for k, v in params.items() if k != "target_points"}
                fixed["lam"] = p["lam"]
                once = stats(
                    timed(
                        lambda fixed=fixed, grid=grid, scalar=scalar: cs.resample(
                            grid, scalar, progress=False, hierarchy=False, **fixed
                        ),
                        args.repeats,
                    )
                )
                against = f"{weighted[0] / once[0]:.2f}x ({once[0]:.2f} s)"
            near = "-"
            if name.startswith("blunt fin"):
                walls = cs.datasets.blunt_fin_wall_distance(s.ellipsoid_centers, fin)
                near = f"{100 * np.mean(walls < 0.5):.1f} %"
            rows.append(
                [
                    name,
                    shown,
                    threads,
                    s.n_spheres,
                    s.n_ellipsoids,
                    "{:.2f} ({:.2f}-{:.2f})".format(*plain),
                    "{:.2f} ({:.2f}-{:.2f})".format(*weighted),
                    "{:.2f} ({:.2f}-{:.2f})".format(*default),
                    f"{100 * cov:.2f} %",
                    f"{size / s.n_points:.0f}",
                    f"{100 * s.n_ellipsoids / s.n_points:.1f} %",
                    near,
                    against,
                ]
            )
    print(f"resampling, {machine()}, median (min-max) of {args.repeats} after warm-up")
    print(
        table(
            [
                "data set",
                "parameters",
                "threads",
                "spheres",
                "ellipsoids",
                "sampling s",
                "with weights s",
                "+ hierarchical order (default) s",
                "coverage",
                "bytes/point",
                "ellipsoid share",
                "ellipsoids near walls",
                "target against its lambda fixed",
            ],
            rows,
        )
    )


if __name__ == "__main__":
    main()
