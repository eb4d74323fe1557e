"""Time series and shading: what animating steps and shading frames cost.

1. **Series from an empty cache**: a four-step series on the blunt fin grid (a bubble
   added to density, moving with the step; PLOT3D Q files in a temporary folder).
   ``curvisplat animate --q STEP x4 --raw-dir`` against ``curvisplat render --q STEP1``,
   each a fresh process with an empty cache (so each resamples once), ``--runs`` times,
   interleaved.
2. **Revaluing** the blunt fin's 87 k points for one step (``SplatSet.revalue``), and
   preparing the kept renderer for them (``SplatRenderer.set_values``).
3. **Shading**: a shaded frame against the unshaded one of the same kept renderer at
   512 x 512, interleaved frame by frame, at each thread count.

    python benchmarks/bench_series.py [--runs 3] [--frames 30] [--threads 1 2]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine, table

STEPS = 4


def write_series(folder: Path) -> tuple[Path, list[Path]]:
    """The blunt fin grid and STEPS Q files with a moving bubble in density."""
    import curvisplat as cs

    grid = cs.datasets.blunt_fin()
    b = np.asarray(grid.bounds)
    lo, hi = b[0::2], b[1::2]
    span = hi - lo
    qs = []
    for k in range(STEPS):
        centre = (lo + hi) / 2 + np.array([0.3 * (2 * k / (STEPS - 1) - 1), 0, 0]) * span
        r2 = (((grid.points - centre) / (0.18 * span)) ** 2).sum(axis=-1)
        fields = {**grid.fields, "density": grid.field("density") + 4.0 * np.exp(-r2)}
        q = folder / f"sol_{k + 1}.q"
        cs.write_plot3d(folder / "fin.xyz", replace(grid, fields=fields), q=q)
        qs.append(q)
    return folder / "fin.xyz", qs


def timed_process(args: list[str], cache: Path) -> float:
    import os
    import shutil

    shutil.rmtree(cache, ignore_errors=True)
    env = {**os.environ, "CURVISPLAT_CACHE_DIR": str(cache)}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "curvisplat", *args], check=True, env=env,
                   stdout=subprocess.DEVNULL)  # fmt: skip
    return time.perf_counter() - t0


def spread(values: list[float], unit: str = "", scale: float = 1.0) -> str:
    v = [x * scale for x in values]
    return f"{statistics.median(v):.2f}{unit} ({min(v):.2f}-{max(v):.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    import curvisplat as cs
    from curvisplat.sampling import with_gradients

    print(machine())
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        xyz, qs = write_series(folder)
        render_s, animate_s = [], []
        for _ in range(args.runs):
            render_s.append(timed_process(
                ["render", str(xyz), "--q", str(qs[0]), "-o", str(folder / "one.png"), "--quiet"],
                folder / "cache1",
            ))  # fmt: skip
            animate_s.append(timed_process(
                ["animate", str(xyz), "--q", *map(str, qs), "-o", str(folder / "all.gif"),
                 "--raw-dir", str(folder / "raw"), "--quiet"],
                folder / "cache2",
            ))  # fmt: skip
        ratios = [a / r for a, r in zip(animate_s, render_s, strict=True)]
        print(f"\n1. a {STEPS}-step series from an empty cache, {args.runs} runs (fresh processes)")
        print(table(
            ["command", "seconds, median (min-max)"],
            [[f"render, step 1 ({STEPS}-step bar: 1.6x this)", spread(render_s)],
             [f"animate, {STEPS} steps with --raw-dir", spread(animate_s)],
             ["ratio animate / render", spread(ratios, "x")]],
        ))  # fmt: skip

    grid = cs.datasets.blunt_fin()
    splats = cs.resample(grid, "density")
    renderer = cs.SplatRenderer(splats)
    revalue, set_values = [], []
    for k in range(20):
        t0 = time.perf_counter()
        other = splats.revalue(grid, "density" if k % 2 else "stagnation_energy")
        t1 = time.perf_counter()
        renderer.set_values(other)
        t2 = time.perf_counter()
        revalue.append(t1 - t0)
        set_values.append(t2 - t1)
    print(f"\n2. one step of the blunt fin's {splats.n_points} points, 20 times")
    print(table(
        ["stage", "ms, median (min-max)"],
        [["SplatSet.revalue", spread(revalue, scale=1e3)],
         ["SplatRenderer.set_values", spread(set_values, scale=1e3)]],
    ))  # fmt: skip

    shaded_set = with_gradients(splats, grid)
    camera = cs.Camera.default_view(grid.bounds, 512, 512)
    rows = []
    for threads in args.threads:
        plain = cs.SplatRenderer(shaded_set, options=cs.RenderOptions(threads=threads))
        shaded = cs.SplatRenderer(shaded_set, options=cs.RenderOptions(threads=threads, shade=True))
        for r in (plain, shaded):
            r.render(camera)
        tp, ts = [], []
        for f in range(args.frames):
            cam = cs.Camera.orbit(grid.bounds, 512, 512, azimuth=-110 + 3 * f, elevation=55)
            t0 = time.perf_counter()
            plain.render(cam)
            t1 = time.perf_counter()
            shaded.render(cam)
            t2 = time.perf_counter()
            tp.append(t1 - t0)
            ts.append(t2 - t1)
        rows.append([threads, spread(tp, scale=1e3), spread(ts, scale=1e3),
                     spread([s / p for s, p in zip(ts, tp, strict=True)], "x")])  # fmt: skip
    print(f"\n3. blunt fin 512 x 512, kept renderers, {args.frames} turning frames interleaved")
    print(table(["threads", "unshaded ms", "shaded ms", "shaded / unshaded"], rows))


if __name__ == "__main__":
    main()
