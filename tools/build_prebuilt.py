"""Rebuild the shipped kernels in ``src/curvisplat/prebuilt/`` (see that module).

Runs a default ``curvisplat render`` of the bundled blunt fin (resampling, rendering,
the image filter) and a small ``curvisplat raycast`` (the reference ray caster) with an
empty numba cache and the portable code generation target, then copies the cache
entries of every kernel module into the package. Modules whose sources (their own and
those they import) are unchanged since the last build keep their shipped entries, as
numba's object files differ from one build to the next. Run it from an editable install
of this source tree after changing kernels; until then the first run compiles them:

    python tools/build_prebuilt.py [--check]

``--check`` only says which kernel modules are stale (exit status 1 if any).
"""

from __future__ import annotations

import json
import os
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

    import curvisplat
    from curvisplat import _numba_cache as nc
    from curvisplat import prebuilt

    if Path(prebuilt.__file__).resolve().parent != OUT:
        sys.exit(f"curvisplat is imported from {curvisplat.__file__}, not from {OUT.parent}")
    if "--check" in sys.argv[1:]:
        stale = prebuilt.stale_modules()
        print("stale: " + ", ".join(stale) if stale else "the shipped kernels are fresh")
        sys.exit(1 if stale else 0)
    nc.check()
    modules = prebuilt.kernel_modules()
    hashes = {m: prebuilt.module_hash(m) for m in modules}
    old = prebuilt.shipped_info()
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
        keep = (
            old.get("numba") == numba.__version__ and old.get("python") == platform.python_version()
        )
        for package in sorted({m.split(".")[1] for m in modules}):
            dest = OUT / package
            dest.mkdir(exist_ok=True)
            for module in (m for m in modules if m.split(".")[1] == package):
                stem = module.rpartition(".")[2]
                built = nc.user_cache_folder(cache, nc.module_file(module))
                fresh = keep and old.get("modules", {}).get(module) == hashes[module]
                if fresh and _holds(dest, built, stem, nc):
                    continue
                for path in dest.glob(f"{stem}.*.nb[ic]"):
                    path.unlink()
                for path in sorted(built.glob(f"{stem}.*.nb[ic]")):
                    shutil.copy2(path, dest / path.name)
                print(f"{module}: rebuilt")
    for folder in OUT.iterdir():  # packages no longer holding kernels
        if folder.is_dir() and folder.name != "__pycache__" and not any(folder.iterdir()):
            folder.rmdir()
    files = sorted(OUT.glob("*/*.nb[ic]"))
    info = {
        "numba": numba.__version__,
        "python": platform.python_version(),
        "cpu": prebuilt.PORTABLE_CPU,
        "machine": platform.machine(),
        "files": len(files),
        "bytes": sum(p.stat().st_size for p in files),
        "modules": hashes,
    }
    (OUT / "build.json").write_text(json.dumps(info, indent=2) + "\n")
    # setuptools copies package data into build/lib and never deletes what has left the
    # source tree, so a later `pip install .` from this tree would ship the entries of
    # kernels that have since moved beside the new ones
    stale = ROOT / "build" / "lib" / "curvisplat" / "prebuilt"
    if stale.exists():
        shutil.rmtree(stale)
        print(f"removed {stale}")
    print(f"{OUT}: {info['files']} files, {info['bytes'] / 1e6:.1f} MB")


def _holds(folder: Path, built: Path, stem: str, nc) -> bool:
    """Do the shipped entries of module ``stem`` in ``folder`` hold everything just
    built in ``built``, for the same source and numba?"""
    for index in built.glob(f"{stem}.*.nbi"):
        shipped = folder / index.name
        if not shipped.exists():
            return False
        version, stamp, keys = nc.read_index(index)
        old_version, old_stamp, old_keys = nc.read_index(shipped)
        if (old_version, old_stamp) != (version, stamp) or not keys <= old_keys:
            return False
    return True


if __name__ == "__main__":
    main()
