"""Multi-block fidelity: the blunt fin cut into 4 blocks and the overset pair against the
single grid, whose image is the ideal one.

For four views (two orthographic, two perspective): PSNR of the union's splat render
against the single grid's splat render, over black and over white; the same for the
ray casts; and, as the splatter's own noise floor, the single grid resampled with seed
1 against seed 0.

    python benchmarks/bench_multiblock.py [--size 256]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine, table

VIEWS = [(-110, 55, False), (30, 20, False), (-60, 35, True), (160, -25, True)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=256)
    args = parser.parse_args()

    import numpy as np

    import curvisplat as cs

    def psnr(a: np.ndarray, b: np.ndarray) -> float:
        mse = float(np.mean((a.astype(float) - b.astype(float)) ** 2))
        return float("inf") if mse == 0 else 10 * np.log10(1.0 / mse)

    def pair(a: np.ndarray, b: np.ndarray) -> str:
        white = [img[..., :3] + (1.0 - img[..., 3:4]) for img in (a, b)]
        return f"{psnr(a[..., :3], b[..., :3]):.2f} / {psnr(*white):.2f}"

    fin = cs.datasets.blunt_fin()
    single = cs.resample(fin)
    cases = [
        ("4 blocks", cs.datasets.blunt_fin_blocks(fin)),
        ("overset 2 blocks", cs.datasets.blunt_fin_overset(fin)),
    ]
    sets = {name: cs.resample(blocks) for name, blocks in cases}
    other_seed = cs.resample(fin, seed=1)
    rows = []
    for az, el, persp in VIEWS:
        cam = cs.Camera.orbit(
            fin.bounds, args.size, args.size, azimuth=az, elevation=el, perspective=persp
        )
        view = f"az {az} el {el} {'persp' if persp else 'ortho'}"
        ideal, ideal_ray = cs.render(single, cam), cs.raycast(fin, "density", cam)
        for name, blocks in cases:
            splat = pair(ideal, cs.render(sets[name], cam))
            ray = pair(ideal_ray, cs.raycast(blocks, "density", cam))
            rows.append([view, name, splat, ray])
        rows.append([view, "single, seed 1", pair(ideal, cs.render(other_seed, cam)), "-"])
    print(
        f"multi-block against the single blunt fin, {args.size} x {args.size}, {machine()}; "
        "PSNR dB over black / over white"
    )
    print(table(["view", "data set", "splat render", "ray cast"], rows))


if __name__ == "__main__":
    main()
