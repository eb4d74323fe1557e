"""Image quality of the splatter against the reference ray caster.

The blunt fin (density) and a synthetic sheared shell with a sharp front, at 256, 512
and 1024 pixels square, four views (two orthographic, two perspective): PSNR of the
colour over black, of the colour over white and of alpha, and SSIM over white, against
the ray caster, with the splatter's frame time, for the paper's method, for our default,
and for the steps in between (what each improvement buys): the Gaussian kernel with
exact depth order and a low-pass filter (one normalisation for the whole set), then
kernels cut at the grid's boundary, then per-point weights, then the image filter over
the grid's pixels (the default before ray normalisation), then ray normalisation without
the filter, in one depth order for the whole set, and composited in 8 k-d tree regions
(the default).

    python benchmarks/bench_quality.py [--sizes 256 512 1024] [--cache DIR]

``--cache DIR`` keeps the ray casts (the slow part at 1024) as .npy files for a rerun.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine, sheared_shell, table

VIEWS = [(-110, 55, False), (30, 20, False), (-60, 35, True), (160, -25, True)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 512, 1024])
    parser.add_argument("--cache", type=Path, help="directory to keep the ray casts in")
    parser.add_argument("--frames", type=int, default=5, help="timed frames per case")
    args = parser.parse_args()

    import curvisplat as cs
    from curvisplat.compare import compare_images
    from curvisplat.splatting import RenderOptions, SplatRenderer

    data = [
        ("blunt fin", cs.datasets.blunt_fin(), "density"),
        ("sheared shell", sheared_shell(), "front"),
    ]
    unnormalised = dict(ray_normalise=False)
    modes = [
        ("paper", RenderOptions.paper()),
        (
            "gaussian, depth order",
            RenderOptions(normalisation="mass", clip_to_grid=False, **unnormalised),
        ),
        ("+ clip to grid", RenderOptions(normalisation="mass", **unnormalised)),
        ("+ weights", RenderOptions(**unnormalised)),
        ("+ image filter (old default)", RenderOptions(postfilter=0.6, **unnormalised)),
        ("weights + ray normalisation, one depth order", RenderOptions(regions=1)),
        ("weights + ray normalisation, 8 regions (default)", RenderOptions()),
    ]
    tf = cs.TransferFunction.default()
    rows = []
    summary: dict[tuple[str, int, str], list[dict]] = {}
    if args.cache:
        args.cache.mkdir(parents=True, exist_ok=True)
    for name, grid, scalar in data:
        splats = cs.resample(grid, scalar, progress=False)  # with weights
        for size in args.sizes:
            for az, el, persp in VIEWS:
                cam = cs.Camera.orbit(
                    grid.bounds, size, size, azimuth=az, elevation=el, perspective=persp
                )
                key = f"{name.replace(' ', '_')}_{size}_{az}_{el}_{int(persp)}.npy"
                t0 = time.perf_counter()
                if args.cache and (args.cache / key).exists():
                    truth = np.load(args.cache / key)
                else:
                    truth = cs.raycast(grid, scalar, cam, tf)
                    if args.cache:
                        np.save(args.cache / key, truth)
                t_ray = time.perf_counter() - t0
                for mode, opts in modes:
                    r = SplatRenderer(splats, tf, opts)
                    r.render(cam)
                    times = []
                    for _ in range(args.frames):
                        t0 = time.perf_counter()
                        img = r.render(cam)
                        times.append(time.perf_counter() - t0)
                    m = compare_images(truth.astype(float), img.astype(float))
                    m["ms"] = 1e3 * statistics.median(times)
                    summary.setdefault((name, size, mode), []).append(m)
                    view = f"az {az} el {el} {'persp' if persp else 'ortho'}"
                    rows.append(
                        [
                            name,
                            size,
                            view,
                            mode,
                            f"{m['psnr_black']:.2f}",
                            f"{m['psnr_white']:.2f}",
                            f"{m['psnr_alpha']:.2f}",
                            f"{m['ssim_white']:.4f}",
                            f"{m['ms']:.1f}",
                            f"{t_ray:.1f}",
                        ]
                    )
                print(f"  {name} {size} az {az} done", file=sys.stderr, flush=True)
    print(
        f"splat quality against the ray caster, {machine()}; PSNR dB of the colour over "
        "black, over white, and of alpha; SSIM over white; splat ms: median of "
        f"{args.frames} frames at all threads"
    )
    header = ["data set", "size", "view", "mode", "black", "white", "alpha", "SSIM white"]
    print(table([*header, "splat ms", "ray cast s"], rows))
    print()
    print("worst of the four views (the bars hold on every view); mean frame time")
    worst = ["min black", "min white", "min alpha", "min SSIM white", "mean splat ms"]
    print(
        table(
            ["data set", "size", "mode", *worst],
            [
                [
                    n,
                    s,
                    m,
                    f"{min(x['psnr_black'] for x in v):.2f}",
                    f"{min(x['psnr_white'] for x in v):.2f}",
                    f"{min(x['psnr_alpha'] for x in v):.2f}",
                    f"{min(x['ssim_white'] for x in v):.4f}",
                    f"{statistics.mean(x['ms'] for x in v):.1f}",
                ]
                for (n, s, m), v in summary.items()
            ],
        )
    )


if __name__ == "__main__":
    main()
