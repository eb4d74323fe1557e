"""Rebuild the shipped kernels in ``src/curvisplat/prebuilt/`` (see that module).

Runs a default ``curvisplat render`` of the bundled blunt fin (resampling, rendering,
the image filter) and a small ``curvisplat raycast`` (the reference ray caster) with an
empty numba cache and the portable code generation target, then copies the cache entries of curvisplat's kernel modules into the package. Run it
after changing any ``_kernels.py`` (a test fails while the shipped entries are stale),
from an editable install of this source tree:

    python tools/build_prebuilt.py
"""

from __future__ import annotations

import json
import os
import pickle
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "src" / "curvisplat" / "prebuilt"


def main() -> None:
    import numba
    from numba.core.caching import _CacheLocator

    import curvisplat
    from curvisplat import prebuilt

    if Path(prebuilt.__file__).resolve().parent != OUT:
        sys.exit(f"curvisplat is imported from {curvisplat.__file__}, not from {OUT.parent}")
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "numba"
        env = dict(
            os.environ,
            NUMBA_CACHE_DIR=str(cache),
            NUMBA_CPU_NAME=prebuilt.PORTABLE_CPU,
            NUMBA_CPU_FEATURES="",
            CURVISPLAT_CACHE_DIR=str(Path(tmp) / "splats"),
        )
        env.pop("CURVISPLAT_NATIVE_KERNELS", None)
        tool = [sys.executable, "-m", "curvisplat"]
        for command in (["render", "--quiet"], ["raycast", "--size", "16"]):
            out = str(Path(tmp) / f"{command[0]}.png")
            subprocess.run([*tool, *command, "-o", out], env=env, check=True)
        files = 0
        size = 0
        sources = {package: prebuilt.source_hashes(package) for package in prebuilt.PACKAGES}
        shipped_sources = prebuilt.shipped_info().get("sources", {})
        for package in prebuilt.PACKAGES:
            source = OUT.parent / package / "_kernels.py"
            dest = OUT / package
            built = cache / _CacheLocator.get_suitable_cache_subpath(str(source))
            same_sources = shipped_sources.get(package) == sources[package]
            if not (same_sources and _fresh(dest, built)):
                if dest.exists():
                    shutil.rmtree(dest)
                dest.mkdir()
                for path in sorted(built.glob("*.nb[ic]")):
                    shutil.copy2(path, dest / path.name)
                print(f"{dest.name}: rebuilt")
            for path in dest.glob("*.nb[ic]"):
                files += 1
                size += path.stat().st_size
    info = {
        "numba": numba.__version__,
        "python": platform.python_version(),
        "cpu": prebuilt.PORTABLE_CPU,
        "machine": platform.machine(),
        "files": files,
        "bytes": size,
        "sources": sources,
    }
    (OUT / "build.json").write_text(json.dumps(info, indent=2) + "\n")
    # setuptools copies package data into build/lib and never deletes what has left the
    # source tree, so a later `pip install .` from this tree would ship the entries of
    # kernels that have since moved beside the new ones
    stale = ROOT / "build" / "lib" / "curvisplat" / "prebuilt"
    if stale.exists():
        shutil.rmtree(stale)
        print(f"removed {stale}")
    print(f"{OUT}: {files} files, {size / 1e6:.1f} MB, {info}")


def _entries(index: Path) -> tuple:
    """(numba version, source stamp, overload keys) of a numba cache index."""
    with open(index, "rb") as f:
        version = pickle.load(f)
        stamp, overloads = pickle.loads(f.read())
    return version, stamp, set(overloads)


def _fresh(folder: Path, built: Path) -> bool:
    """Do the shipped entries in ``folder`` hold everything just built in ``built``, for
    the same kernel module and numba? (numba's object files differ from build to build,
    so fresh ones are kept as they are, not copied again.)"""
    for index in built.glob("*.nbi"):
        shipped = folder / index.name
        if not shipped.exists():
            return False
        version, stamp, keys = _entries(index)
        old_version, old_stamp, old_keys = _entries(shipped)
        if (old_version, old_stamp) != (version, stamp) or not keys <= old_keys:
            return False
    return any(built.glob("*.nbi"))


if __name__ == "__main__":
    main()
