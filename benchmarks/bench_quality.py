"""Image quality of the splatter against the reference ray caster.

The blunt fin (density) and a synthetic sheared shell with a sharp front, 256 x 256,
four views (two orthographic, two perspective); PSNR and SSIM against the ray caster
and the time of each, for the paper's method, for our default, and for the steps in
between (what each improvement buys): the Gaussian kernel with exact depth order and a
low-pass filter (one normalisation for the whole set), then kernels cut at the grid's
boundary, then per-point weights, then the image filter over the grid's pixels (the
default).

    python benchmarks/bench_quality.py [--size 256]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine, sheared_shell, table

VIEWS = [(-110, 55, False), (30, 20, False), (-60, 35, True), (160, -25, True)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=256)
    args = parser.parse_args()

    import curvisplat as cs
    from curvisplat.compare import metrics
    from curvisplat.splatting import RenderOptions, SplatRenderer

    data = [
        ("blunt fin", cs.datasets.blunt_fin(), "density"),
        ("sheared shell", sheared_shell(), "front"),
    ]
    modes = [
        ("paper", RenderOptions.paper()),
        (
            "gaussian, depth order",
            RenderOptions(normalisation="mass", clip_to_grid=False, postfilter=0.0),
        ),
        ("+ clip to grid", RenderOptions(normalisation="mass", postfilter=0.0)),
        ("+ weights", RenderOptions(postfilter=0.0)),
        ("+ image filter (default)", RenderOptions()),
    ]
    tf = cs.TransferFunction.default()
    rows = []
    summary: dict[tuple[str, str], list[tuple[float, float, float]]] = {}
    for name, grid, scalar in data:
        splats = cs.resample(grid, scalar, progress=False)  # with weights
        for az, el, persp in VIEWS:
            cam = cs.Camera.orbit(
                grid.bounds, args.size, args.size, azimuth=az, elevation=el, perspective=persp
            )
            t0 = time.perf_counter()
            truth = cs.raycast(grid, scalar, cam, tf)[..., :3]
            t_ray = time.perf_counter() - t0
            for mode, opts in modes:
                r = SplatRenderer(splats, tf, opts)
                r.render(cam)
                times = []
                for _ in range(5):
                    t0 = time.perf_counter()
                    img = r.render(cam)[..., :3]
                    times.append(time.perf_counter() - t0)
                t_splat = statistics.median(times)
                m = metrics(truth.astype(float), img.astype(float))
                summary.setdefault((name, mode), []).append((m["psnr"], m["ssim"], 1e3 * t_splat))
                view = f"az {az} el {el} {'persp' if persp else 'ortho'}"
                rows.append(
                    [
                        name,
                        view,
                        mode,
                        f"{m['psnr']:.2f}",
                        f"{m['ssim']:.4f}",
                        f"{1e3 * t_splat:.1f}",
                        f"{t_ray:.1f}",
                    ]
                )
    print(
        f"splat quality against the ray caster, {args.size} x {args.size}, {machine()}; "
        "splat ms: median of 5 frames at all threads"
    )
    print(table(["data set", "view", "mode", "PSNR dB", "SSIM", "splat ms", "ray cast s"], rows))
    print()
    print(
        table(
            ["data set", "mode", "mean PSNR dB", "mean SSIM", "mean splat ms"],
            [
                [
                    n,
                    m,
                    f"{statistics.mean(x[0] for x in v):.2f}",
                    f"{statistics.mean(x[1] for x in v):.4f}",
                    f"{statistics.mean(x[2] for x in v):.1f}",
                ]
                for (n, m), v in summary.items()
            ],
        )
    )


if __name__ == "__main__":
    main()
