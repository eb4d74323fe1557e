"""Compile time of every numba kernel a default resampling, render and ray cast use.

Runs the work in a fresh process with an empty numba cache (numba's own target, no
shipped kernels) and listens to numba's ``numba:compile`` events: each kernel's own
time (its compilation less that of the kernels it calls, which compile inside it) and
its whole time, in seconds, largest first.

    python benchmarks/bench_compile.py [--top N]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

_CHILD = r"""
import json, sys, time
from collections import defaultdict
from numba.core import event

stack, own, whole, count = [], defaultdict(float), defaultdict(float), defaultdict(int)

class Listener(event.Listener):
    def on_start(self, ev):
        stack.append([time.perf_counter(), 0.0])
    def on_end(self, ev):
        t0, inner = stack.pop()
        d = ev.data["dispatcher"]
        name = f"{d.py_func.__module__.removeprefix('curvisplat.')}.{d.py_func.__name__}"
        spent = time.perf_counter() - t0
        own[name] += spent - inner
        whole[name] += spent
        count[name] += 1
        if stack:
            stack[-1][1] += spent

event.register("numba:compile", Listener())
import curvisplat as cs
from curvisplat.datasets import blunt_fin

t = {}
t0 = time.perf_counter()
grid = blunt_fin()
splats = cs.resample(grid, "density")
t["resample"] = time.perf_counter() - t0
t0 = time.perf_counter()
cam = cs.Camera.orbit(grid.bounds, 128, 128, azimuth=-110, elevation=55)
cs.render(splats, cam)
t["render"] = time.perf_counter() - t0
t0 = time.perf_counter()
cs.raycast(grid, "density", cam.with_size(16, 16))
t["raycast"] = time.perf_counter() - t0
t0 = time.perf_counter()
splats.coverage(grid, n=1000), splats.poisson_violations()
t["checks"] = time.perf_counter() - t0
json.dump({"own": own, "whole": whole, "count": count, "stages": t}, sys.stdout)
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=25, help="rows to print (default 25)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp, CURVISPLAT_NO_CACHE="1")
        out = subprocess.run(
            [sys.executable, "-c", _CHILD], env=env, check=True, capture_output=True, text=True
        ).stdout
    res = json.loads(out)
    own, whole, count = res["own"], res["whole"], res["count"]
    print("| kernel | compilations | own s | with callees s |")
    print("|---|---|---|---|")
    for name in sorted(own, key=own.get, reverse=True)[: args.top]:
        print(f"| {name} | {count[name]} | {own[name]:.2f} | {whole[name]:.2f} |")
    print(f"\nall kernels: {sum(own.values()):.1f} s of compilation in {len(own)} kernels")
    stages = ", ".join(f"{k} {v:.1f} s" for k, v in res["stages"].items())
    print(f"wall clock per stage (compilation and work): {stages}")


if __name__ == "__main__":
    main()
