"""Image quality of the splatter against the reference ray caster.

The blunt fin (density) and a synthetic sheared shell with a sharp front, 256 x 256,
four views (two orthographic, two perspective); PSNR and SSIM against the ray caster
and the time of each, for the paper's method and for our default.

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
        ("paper", RenderOptions.paper(), False),
        ("default", RenderOptions(), False),
        ("default + weights", RenderOptions(), True),
    ]
    tf = cs.TransferFunction.default()
    rows = []
    summary: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for name, grid, scalar in data:
        splats = cs.resample(grid, scalar, progress=False)
        t0 = time.perf_counter()
        weighted = splats.with_weights(grid)
        print(f"{name}: weights in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        for az, el, persp in VIEWS:
            cam = cs.Camera.orbit(
                grid.bounds, args.size, args.size, azimuth=az, elevation=el, perspective=persp
            )
            t0 = time.perf_counter()
            truth = cs.raycast(grid, scalar, cam, tf)[..., :3]
            t_ray = time.perf_counter() - t0
            for mode, opts, use_weights in modes:
                r = SplatRenderer(weighted if use_weights else splats, tf, opts)
                r.render(cam)
                t0 = time.perf_counter()
                img = r.render(cam)[..., :3]
                t_splat = time.perf_counter() - t0
                m = metrics(truth.astype(float), img.astype(float))
                summary.setdefault((name, mode), []).append((m["psnr"], m["ssim"]))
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
    print(f"splat quality against the ray caster, {args.size} x {args.size}, {machine()}")
    print(table(["data set", "view", "mode", "PSNR dB", "SSIM", "splat ms", "ray cast s"], rows))
    print()
    print(
        table(
            ["data set", "mode", "mean PSNR dB", "mean SSIM"],
            [
                [
                    n,
                    m,
                    f"{statistics.mean(p for p, _ in v):.2f}",
                    f"{statistics.mean(s for _, s in v):.4f}",
                ]
                for (n, m), v in summary.items()
            ],
        )
    )


if __name__ == "__main__":
    main()
