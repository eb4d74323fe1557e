"""Resampling and rendering on a Dask LocalCluster: 8 blocks apart (eight parts, eight
tasks) on one and on two worker processes, against one process.

Each block is the same warped grid (``_common.warped_grid``: wall clustering and a thin
shear layer) of ``--n``^3 nodes, shifted so that no two meet. Per worker count, ``--runs``
resamplings on a running cluster (after a small one that loads the kernels on the
workers), median, min and max; the scaling (each worker one process of one thread,
numba's included); the bytes the tasks carry to the workers and back (pickled sizes of
each part's arguments and result). One process resamples the same blocks in the same
run for reference (its threads sample the parts in parallel).

Then the set is rendered where it lies: a ``DistributedRenderer`` of 8 regions (its set
up: the k-d tree's histogram rounds and the regions' pieces joined on the workers, once),
``--frames`` frames of ``--size``^2 around the blocks, median, min and max seconds a
frame, the bytes of region frames that came back per frame, and the largest difference
from the one-process render of the gathered set (same options) of each view; the
one-process kept renderer's frame time (2 threads) for reference.

    python benchmarks/bench_dask.py [--n 24] [--runs 3] [--workers 1 2] [--frames 8]
        [--size 512] [--lam 0.79]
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
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--lam", type=float, default=0.79)
    args = parser.parse_args()
    import curvisplat as cs

    cs.prebuilt.activate()
    from dask.distributed import Client, LocalCluster, wait

    from curvisplat.sampling import poisson
    from curvisplat.splatting.distributed import DistributedRenderer

    base = warped_grid(args.n)
    width = float(np.ptp(base.points[..., 0]))
    blocks = [
        cs.CurvilinearGrid(base.points + np.array([3.0 * width * b, 0, 0]), dict(base.fields))
        for b in range(BLOCKS)
    ]
    small = [cs.CurvilinearGrid(b.points[:8, :8, :8].copy(), {"density": b.fields["density"][:8, :8, :8].copy()})
             for b in blocks[:2]]  # fmt: skip
    print(machine())
    print(f"{BLOCKS} blocks of {args.n}^3 = {args.n**3:,} nodes, apart; density\n")
    t0 = time.perf_counter()
    one = cs.resample(blocks, "density", lam=args.lam)
    local = time.perf_counter() - t0
    rows = [["one process (threads)", "-", f"{local:.2f}", "", one.n_points, ""]]
    prep = poisson._prepare(blocks, [b.scalar("density") for b in blocks], 4.0)
    rate = poisson._rate(prep, args.lam, False, 10.0)
    params = poisson.SamplingParameters(args.lam, 4.0, 10.0, "sqrt", 4, 3.0, 0)
    tasks = poisson.component_tasks(prep, poisson._components(prep, rate), params,
                                    1.0)  # fmt: skip
    sent = sum(len(pickle.dumps(t)) for (t,) in tasks)
    base_s = None
    cams = [cs.Camera.orbit(one.bounds.ravel(), args.size, args.size, azimuth=20 + 360 * f / args.frames,
                            elevation=25) for f in range(args.frames)]  # fmt: skip
    kept = cs.SplatRenderer(one, options=cs.RenderOptions(threads=2))
    for cam in cams[:2]:
        kept.render(cam)
    wants, local_frames = [], []
    for cam in cams:
        t0 = time.perf_counter()
        wants.append(kept.render(cam))
        local_frames.append(time.perf_counter() - t0)
    del kept
    frame_rows = [["one process (2 threads)", "-", fmt(local_frames), "", "-", "-"]]
    frame_base = None
    for workers in args.workers:
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=":0", env={"NUMBA_NUM_THREADS": "1"}) as cluster, Client(cluster) as client:  # fmt: skip
            warm = cs.resample(small, "density", client=client)  # the workers load kernels
            wait(warm.futures)
            warm.gather()
            times = []
            for _ in range(args.runs):
                t0 = time.perf_counter()
                dset = cs.resample(blocks, "density", client=client, lam=args.lam)
                wait(dset.futures)
                got = dset.gather()
                times.append(time.perf_counter() - t0)
            back = sum(client.gather([client.submit(pickled_size, f) for f in dset.futures]))
            same = all(np.array_equal(getattr(got, k), getattr(one, k)) for k in one._arrays())
            del got
            t0 = time.perf_counter()
            renderer = DistributedRenderer(dset)
            setup = time.perf_counter() - t0
            for cam in cams[:2]:  # the workers prepare their regions and compile
                renderer.render(cam)
            frames, moved, worst = [], [], 0.0
            for cam, want in zip(cams, wants, strict=True):
                t0 = time.perf_counter()
                image = renderer.render(cam)
                frames.append(time.perf_counter() - t0)
                moved.append(renderer.bytes_last_frame)
                worst = max(worst, float(np.abs(image - want).max()))
            renderer.close()
        med = statistics.median(times)
        base_s = base_s or med
        rows.append([
            f"{workers} worker(s)", dset.n_parts,
            f"{med:.2f} ({min(times):.2f}-{max(times):.2f})",
            f"{base_s / med:.2f}x", one.n_points, "yes" if same else "NO",
        ])  # fmt: skip
        frame_base = frame_base or statistics.median(frames)
        frame_rows.append([
            f"{workers} worker(s)", f"{setup:.2f}", fmt(frames),
            f"{frame_base / statistics.median(frames):.2f}x",
            f"{statistics.median(moved) / 1e6:.1f} ({min(moved) / 1e6:.1f}-{max(moved) / 1e6:.1f})",
            f"{worst:.1e}",
        ])  # fmt: skip
    print(table(["run", "tasks", "seconds, median (min-max)", "scaling", "points",
                 "equals one process"], rows))  # fmt: skip
    print(f"\nto the workers: {sent / 1e6:.1f} MB of blocks and fields; back: "
          f"{back / 1e6:.1f} MB of points (pickled)")  # fmt: skip
    print(f"\nrendering, {args.frames} frames of {args.size} x {args.size}, 8 regions:\n")
    print(table(["run", "set-up s", "ms a frame, median (min-max)", "scaling",
                 "MB back a frame", "max |diff| from one process"], frame_rows))  # fmt: skip


def pickled_size(obj) -> int:
    return len(pickle.dumps(obj))


def fmt(seconds: list[float]) -> str:
    ms = [1e3 * t for t in seconds]
    return f"{statistics.median(ms):.0f} ({min(ms):.0f}-{max(ms):.0f})"


if __name__ == "__main__":
    main()
