"""Benchmark of the splatting renderer.

For each case: 30 frames (after a warm-up frame) with the camera turning 5 degrees a
frame about the blunt fin, orthographic; prints median, min and max milliseconds per
frame and the median split into project, sort, bin, rasterise and the image filter.

A second table compares, interleaved frame by frame at each size and thread count, the
default frame (ray normalisation) with the frame before it (``ray_normalise=False`` and
the 0.6 px image filter, the default until then): ratio of each pair, median, min, max.

A peer table measures VTK's projected tetrahedra (``vtkProjectedTetrahedraMapper``,
offscreen through EGL: Mesa's llvmpipe on a CPU-only machine, all its threads) on the
same grid, view, transfer function and image size, interleaved frame by frame with our
kept renderer's frame at 512 x 512, and prints the ratio (``--no-vtk`` skips it).

A fourth table compares the default frame, composited in 8 k-d tree regions, with one
depth order for the whole set (``regions=1``), interleaved likewise.

A fifth table compares, in the same run and at each thread count, a kept renderer's
frame at 512 x 512 with a one-shot ``cs.render`` (which prepares the set every call) and
with ``SplatRenderer.set_transfer_function`` (alternating two colormaps, one of them
hiding the lower half of the range), interleaved so that the host's load falls on all
three alike.

    python benchmarks/bench_render.py [--frames 30] [--threads 1 2] [--sizes 300 512 1024]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine, table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--sizes", type=int, nargs="+", default=[300, 512, 1024])
    parser.add_argument("--quick", action="store_true", help="only the default case")
    parser.add_argument("--no-vtk", action="store_true", help="skip VTK's projected tetrahedra")
    parser.add_argument("--vtk-frames", type=int, default=10)
    args = parser.parse_args()

    import numpy as np

    import curvisplat as cs
    from curvisplat.splatting import RenderOptions, SplatRenderer

    BEFORE = RenderOptions(ray_normalise=False, postfilter=0.6)  # the default until issue 16
    grid = cs.datasets.blunt_fin()
    splats = cs.resample(grid, "density", progress=False)
    default_tf = cs.TransferFunction.default()
    upper_half = cs.TransferFunction(
        default_tf.rgb_points, np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.5]]), relative=True
    )
    cases = [("blunt fin", splats, "default", default_tf, RenderOptions())]
    if not args.quick:
        cases += [
            ("blunt fin", splats, "lower half transparent", upper_half, RenderOptions()),
            ("blunt fin", splats, "before ray normalisation", default_tf, BEFORE),
            ("blunt fin", splats, "lower half transparent, before", upper_half, BEFORE),
            ("blunt fin", splats, "paper mode", default_tf, RenderOptions.paper()),
        ]
        # multi-block sets are one set of splats: one depth sort, whatever the blocks
        for name, blocks in (
            ("blunt fin, 4 blocks", cs.datasets.blunt_fin_blocks(grid)),
            ("blunt fin, overset 2 blocks", cs.datasets.blunt_fin_overset(grid)),
        ):
            cases.append((name, cs.resample(blocks), "default", default_tf, RenderOptions()))
    rows = []
    for threads in args.threads:
        for size in args.sizes:
            for data_set, case_splats, name, tf, options in cases:
                opts = RenderOptions(**{**options.__dict__, "threads": threads})
                renderer = SplatRenderer(case_splats, tf, opts)
                renderer.render(cs.Camera.orbit(grid.bounds, size, size, azimuth=0, elevation=20))
                total, stages = [], []
                for f in range(args.frames):
                    cam = cs.Camera.orbit(grid.bounds, size, size, azimuth=5.0 * f, elevation=20)
                    t0 = time.perf_counter()
                    renderer.render(cam)
                    total.append(1e3 * (time.perf_counter() - t0))
                    tm = renderer.timings
                    stages.append(
                        [
                            1e3 * tm.project,
                            1e3 * tm.sort,
                            1e3 * tm.bin,
                            1e3 * tm.rasterise,
                            1e3 * tm.filter,
                        ]
                    )
                split = [statistics.median(s[i] for s in stages) for i in range(5)]
                rows.append(
                    [
                        data_set,
                        name,
                        renderer.timings.visible,
                        f"{size} x {size}",
                        threads,
                        f"{statistics.median(total):.1f}",
                        f"{min(total):.1f}",
                        f"{max(total):.1f}",
                        " / ".join(f"{v:.1f}" for v in split),
                    ]
                )

    def interleaved(other: RenderOptions) -> list[list[object]]:
        """The default frame against ``other``'s, frame by frame, alternating which goes
        first: a row per size and thread count."""
        rows = []
        for threads in args.threads:
            for size in args.sizes:
                pair = [
                    SplatRenderer(splats, default_tf, RenderOptions(threads=threads)),
                    SplatRenderer(
                        splats, default_tf, RenderOptions(**{**other.__dict__, "threads": threads})
                    ),
                ]
                ms: list[list[float]] = [[], []]
                for f in range(args.frames + 1):
                    cam = cs.Camera.orbit(grid.bounds, size, size, azimuth=5.0 * f, elevation=20)
                    for i in (f % 2, 1 - f % 2):
                        t0 = time.perf_counter()
                        pair[i].render(cam)
                        if f:
                            ms[i].append(1e3 * (time.perf_counter() - t0))
                ratios = [a / b for a, b in zip(ms[0], ms[1], strict=True)]
                rows.append([
                    f"{size} x {size}", threads, f"{statistics.median(ms[0]):.1f}",
                    f"{statistics.median(ms[1]):.1f}", f"{statistics.median(ratios):.2f}",
                    f"{min(ratios):.2f}", f"{max(ratios):.2f}",
                ])  # fmt: skip
        return rows

    ratio_rows = interleaved(BEFORE)
    region_rows = interleaved(RenderOptions(regions=1))
    peer_rows, peer_note = [], ""
    if not args.no_vtk:
        try:
            from _vtk_peer import ProjectedTetrahedra

            peer = ProjectedTetrahedra(grid, "density", default_tf, 512, 512)
        except Exception as exc:  # no vtk, or no EGL: say so and go on
            peer, peer_note = None, f"VTK's projected tetrahedra skipped: {exc}"
        if peer is not None:
            peer_note = f"{peer.n_tets} tetrahedra, {peer.window_type}"
            for threads in args.threads:
                ours_r = SplatRenderer(splats, default_tf, RenderOptions(threads=threads))
                ours_ms, vtk_ms = [], []
                for f in range(args.vtk_frames + 1):
                    cam = cs.Camera.orbit(grid.bounds, 512, 512, azimuth=5.0 * f, elevation=20)
                    t0 = time.perf_counter()
                    ours_r.render(cam)
                    t1 = time.perf_counter()
                    seconds = peer.render(cam)
                    if f:
                        ours_ms.append(1e3 * (t1 - t0))
                        vtk_ms.append(1e3 * seconds)
                ratios = [v / o for v, o in zip(vtk_ms, ours_ms, strict=True)]
                peer_rows.append(
                    [
                        threads,
                        f"{statistics.median(ours_ms):.1f}",
                        f"{statistics.median(vtk_ms):.0f}",
                        f"{min(vtk_ms):.0f}-{max(vtk_ms):.0f}",
                        f"{statistics.median(ratios):.1f}",
                        f"{min(ratios):.1f}-{max(ratios):.1f}",
                    ]
                )
    api_rows = []
    for threads in args.threads:
        opts = RenderOptions(threads=threads)
        renderer = SplatRenderer(splats, default_tf, opts)
        tfs = [
            cs.TransferFunction.from_colormap("viridis"),
            cs.TransferFunction.from_colormap("coolwarm", [(0.0, 0.0), (0.5, 0.0), (1.0, 0.5)]),
        ]
        kept, oneshot, change = [], [], []
        for f in range(args.frames + 1):
            cam = cs.Camera.orbit(grid.bounds, 512, 512, azimuth=5.0 * f, elevation=20)
            t0 = time.perf_counter()
            renderer.render(cam)
            t1 = time.perf_counter()
            cs.render(splats, cam, default_tf, opts)
            t2 = time.perf_counter()
            renderer.set_transfer_function(tfs[f % 2])
            t3 = time.perf_counter()
            renderer.set_transfer_function(default_tf)
            if f:  # the first round warms up
                kept.append(1e3 * (t1 - t0))
                oneshot.append(1e3 * (t2 - t1))
                change.append(1e3 * (t3 - t2))
        frame = statistics.median(kept)
        for name, values in (
            ("kept renderer frame", kept),
            ("one-shot cs.render", oneshot),
            ("set_transfer_function", change),
        ):
            med = statistics.median(values)
            api_rows.append(
                [
                    name,
                    threads,
                    f"{med:.1f}",
                    f"{min(values):.1f}",
                    f"{max(values):.1f}",
                    f"{med / frame:.2f}",
                ]
            )
    print(f"splat rendering, {machine()}, {args.frames} frames turning 5 degrees, orthographic")
    print(
        table(
            [
                "data set",
                "case",
                "splats drawn",
                "image",
                "threads",
                "median ms",
                "min ms",
                "max ms",
                "project / sort / bin / rasterise / filter ms",
            ],
            rows,
        )
    )
    print("\nblunt fin, the default frame against the one before ray normalisation, interleaved")
    print(
        table(
            ["image", "threads", "default ms", "before ms", "ratio", "min ratio", "max ratio"],
            ratio_rows,
        )
    )
    print("\nblunt fin, the default frame (8 k-d regions) against one depth order (regions=1)")
    print(
        table(
            ["image", "threads", "8 regions ms", "1 region ms", "ratio", "min ratio",
             "max ratio"],
            region_rows,
        )
    )  # fmt: skip
    if peer_note:
        print(
            f"\nblunt fin, 512 x 512, against VTK's projected tetrahedra ({peer_note}), interleaved"
        )
    if peer_rows:
        print(
            table(
                ["our threads", "ours ms", "VTK ms", "VTK min-max", "VTK / ours", "min-max"],
                peer_rows,
            )
        )
    print("\nblunt fin, 512 x 512, interleaved in one loop; ratio: median over the kept frame's")
    print(
        table(["operation", "threads", "median ms", "min ms", "max ms", "x kept frame"], api_rows)
    )


if __name__ == "__main__":
    main()
