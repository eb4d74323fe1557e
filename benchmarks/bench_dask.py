"""Resampling on a Dask LocalCluster: 8 blocks apart (eight parts, eight tasks) on one
and on two worker processes, against one process.

Each block is the same warped grid (``_common.warped_grid``: wall clustering and a thin
shear layer) of ``--n``^3 nodes, shifted so that no two meet. Per worker count, ``--runs``
resamplings on a running cluster (the first, which loads the kernels on the workers, is
left out), median, min and max; the scaling (each worker one process of one thread,
numba's included); the bytes the tasks carry to the workers
and back (pickled sizes of each part's arguments and result). One process resamples the
same blocks in the same run for reference (its threads sample the parts in parallel).

    python benchmarks/bench_dask.py [--n 24] [--runs 3] [--workers 1 2]
"""

from __future__ import annotations

import argparse
import pickle
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine, table, warped_grid

BLOCKS = 8


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=24, help="nodes along each edge of a block")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    import curvisplat as cs

    cs.prebuilt.activate()
    from dask.distributed import Client, LocalCluster, wait

    from curvisplat.sampling import poisson

    base = warped_grid(args.n)
    width = float(np.ptp(base.points[..., 0]))
    blocks = [
        cs.CurvilinearGrid(base.points + np.array([3.0 * width * b, 0, 0]), dict(base.fields))
        for b in range(BLOCKS)
    ]
    print(machine())
    print(f"{BLOCKS} blocks of {args.n}^3 = {args.n**3:,} nodes, apart; density\n")
    t0 = time.perf_counter()
    one = cs.resample(blocks, "density")
    local = time.perf_counter() - t0
    rows = [["one process (threads)", "-", f"{local:.2f}", "", one.n_points, ""]]
    prep = poisson._prepare(blocks, [b.scalar("density") for b in blocks], 4.0)
    rate = poisson._rate(prep, 0.79, False, 10.0)
    tasks = poisson.component_tasks(prep, poisson._components(prep, rate),
                                    poisson.SamplingParameters(0.79, 4.0, 10.0, "sqrt", 4, 3.0, 0),
                                    1.0)  # fmt: skip
    sent = sum(len(pickle.dumps(t)) for (t,) in tasks)
    back = sum(len(pickle.dumps(poisson.sample_component(t))) for (t,) in tasks[:1]) * len(tasks)
    base_s = None
    for workers in args.workers:
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=":0", env={"NUMBA_NUM_THREADS": "1"}) as cluster, Client(cluster) as client:  # fmt: skip
            times = []
            for r in range(args.runs + 1):
                t0 = time.perf_counter()
                dset = cs.resample(blocks, "density", client=client)
                wait(dset.futures)
                got = dset.gather()
                if r:
                    times.append(time.perf_counter() - t0)
            same = all(np.array_equal(getattr(got, k), getattr(one, k)) for k in one._arrays())
        med = statistics.median(times)
        base_s = base_s or med
        rows.append([
            f"{workers} worker(s)", dset.n_parts,
            f"{med:.2f} ({min(times):.2f}-{max(times):.2f})",
            f"{base_s / med:.2f}x", got.n_points, "yes" if same else "NO",
        ])  # fmt: skip
    print(table(["run", "tasks", "seconds, median (min-max)", "scaling", "points",
                 "equals one process"], rows))  # fmt: skip
    print(f"\nto the workers: {sent / 1e6:.1f} MB of blocks and fields; back: about "
          f"{back / 1e6:.1f} MB of points (pickled)")  # fmt: skip


if __name__ == "__main__":
    main()
