"""Prebuilt numba kernels, so that the first ``curvisplat render`` after installing does
not spend twenty seconds compiling.

numba compiles each kernel on its first call and caches the object code on disk, keyed
by the source file's content hash, the numba and Python versions, the argument types and
the code generation target (CPU name and features). The subfolders here hold the cache
entries of the kernels a default ``curvisplat render`` of a grid uses (resampling,
rendering, the image filter) and those of the reference ray caster, compiled by ``tools/build_prebuilt.py`` for the portable
target :data:`PORTABLE_CPU` (x86-64-v3: AVX2, FMA, BMI2; Intel since 2013, AMD since
2015) with the numba and Python versions in ``build.json``.

The command line (:func:`curvisplat.cli.run`) calls :func:`select_target` before numba
starts: where the CPU has those features and the user has not chosen a target
(``NUMBA_CPU_NAME``, ``NUMBA_CPU_FEATURES``), numba then compiles for x86-64-v3 in that
process, and :func:`seed` copies the shipped entries into numba's cache beside the
installed sources. Where anything differs (another numba or Python, another CPU, an
edited source file) numba finds no matching entry and compiles as it always does: the
shipped kernels are a head start, never a different program.
``CURVISPLAT_NATIVE_KERNELS=1`` keeps numba's own target (the host CPU) for the command
line too. The library (``import curvisplat``) never changes numba's target by itself:
that would change the code numba makes for the caller's own functions. A script or a
notebook that wants the shipped kernels calls :func:`activate` before its first
resampling or render.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import tempfile
from pathlib import Path

__all__ = ["PORTABLE_CPU", "activate", "ready", "seed", "select_target", "shipped_info"]

PORTABLE_CPU = "x86-64-v3"
#: LLVM's names of the x86-64-v3 level's features (v2's included)
V3_FEATURES = (
    "cx16", "popcnt", "sse3", "ssse3", "sse4.1", "sse4.2",
    "avx", "avx2", "bmi", "bmi2", "f16c", "fma", "lzcnt", "movbe", "xsave",
)  # fmt: skip
#: the subpackages whose ``_kernels`` module the shipped entries belong to
PACKAGES = ("raycast", "sampling", "splatting")
#: the files each package's kernels are compiled from: numba keys its cache to the
#: kernel module's content only, so ``build.json`` records them all and a package whose
#: files differ from the build's is not seeded
SOURCES = {
    "raycast": ("_kernels.py",),
    "sampling": ("_kernels.py", "_hash.py"),
    "splatting": ("_kernels.py", "footprint.py"),
}
HERE = Path(__file__).resolve().parent

_state = {"selected": False, "ready": None}


def shipped_info() -> dict:
    """What ``build.json`` says the shipped kernels were built with (empty if absent)."""
    try:
        return json.loads((HERE / "build.json").read_text())
    except (OSError, ValueError):
        return {}


def source_hashes(package: str) -> dict[str, str]:
    """SHA-256 (hex) of each of :data:`SOURCES` ``[package]`` as installed."""
    folder = HERE.parent / package
    return {
        name: hashlib.sha256((folder / name).read_bytes()).hexdigest() for name in SOURCES[package]
    }


def host_supports_portable_target() -> bool:
    """Does this CPU run x86-64-v3 code?"""
    import platform

    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        import llvmlite.binding as ll

        features = ll.get_host_cpu_features()
    except Exception:  # no llvmlite or no answer: keep numba's default
        return False
    return all(features.get(name, False) for name in V3_FEATURES)


def select_target() -> bool:
    """Make numba compile for :data:`PORTABLE_CPU` in this process (and the processes it
    starts), so that the shipped kernels apply. Call before anything imports numba's
    compiled code (numba sets its target up when the first kernel is defined). Returns
    whether it did; it does nothing where the user chose a target, set
    ``CURVISPLAT_NATIVE_KERNELS``, or numba's target is already set up."""
    env = os.environ
    if env.get("CURVISPLAT_NATIVE_KERNELS") or "NUMBA_CPU_NAME" in env:
        return False
    if "NUMBA_CPU_FEATURES" in env or not host_supports_portable_target():
        return False
    import sys

    if any(f"curvisplat.{p}._kernels" in sys.modules for p in PACKAGES):
        return False  # too late: numba's target is already set up
    env["NUMBA_CPU_NAME"] = PORTABLE_CPU
    env["NUMBA_CPU_FEATURES"] = ""
    if "numba" in sys.modules:
        from numba.core import config

        config.reload_config()
    _state["selected"] = True
    return True


def activate() -> bool:
    """Use the shipped kernels in this Python process: :func:`select_target`, then
    :func:`seed`. Call it before the first :func:`curvisplat.resample` or
    :func:`curvisplat.render` (``import curvisplat`` alone does not start numba). It sets
    numba's code generation target for the whole process, the caller's own numba
    functions included. Returns whether every shipped kernel is now in numba's cache.

    Examples
    --------
    >>> import curvisplat as cs
    >>> cs.prebuilt.activate()  # doctest: +SKIP
    True
    """
    select_target()
    return seed()


def ready() -> bool:
    """Has :func:`seed` put every shipped kernel in numba's cache (nothing to compile)?"""
    return bool(_state["ready"])


def seed() -> bool:
    """Copy the shipped cache entries that numba's cache lacks into it, for each kernel
    module; returns whether every shipped entry is now there. Only after
    :func:`select_target` chose the portable target (other targets' keys would not match
    anyway). Entries for another numba version or for edited sources are left out (numba
    compiles those), and any failure leaves numba's cache as it was for that function."""
    if not _state["selected"]:
        return False
    if _state["ready"] is None:
        _state["ready"] = all([_seed_package(p) for p in PACKAGES])
    return bool(_state["ready"])


def _seed_package(package: str) -> bool:
    """:func:`seed` for one ``curvisplat.<package>._kernels`` module."""
    shipped_dir = HERE / package
    indexes = sorted(shipped_dir.glob("*.nbi"))
    if not indexes or shipped_info().get("sources", {}).get(package) != source_hashes(package):
        return False  # none shipped, or built from other sources than these
    try:
        from numba.core.caching import IndexDataCacheFile

        module = importlib.import_module(f"curvisplat.{package}._kernels")
        cache = _function_cache(module)
        target_dir = Path(cache._cache_path)
        stamp = cache._cache_file._source_stamp  # the installed file's content hash
    except (ImportError, AttributeError, OSError):
        return False
    complete = True
    for index in indexes:
        base = index.name[: -len(".nbi")]
        try:
            ours = IndexDataCacheFile(str(shipped_dir), base, stamp)._load_index()
            theirs = IndexDataCacheFile(str(target_dir), base, stamp)
            complete &= bool(ours) and _merge(ours, shipped_dir, theirs, target_dir)
        except Exception:  # a damaged or foreign file: numba compiles
            complete = False
    return complete


def _function_cache(module):
    """The numba cache object of one of the module's own cached kernels (they share the
    module's folder and source stamp; kernels it imports have their own file's stamp)."""
    for value in vars(module).values():
        cache = getattr(value, "_cache", None)
        func = getattr(value, "py_func", None)
        if (
            hasattr(cache, "_cache_file")
            and func is not None
            and func.__module__ == module.__name__
        ):
            return cache
    raise AttributeError(f"{module.__name__} has no cached numba kernel")


def _merge(ours: dict, shipped_dir: Path, theirs, target_dir: Path) -> bool:
    """Add the shipped entries ``ours`` (key -> data file name) that the index ``theirs``
    lacks, each data file under a name that index does not use; True when done."""
    present = theirs._load_index()
    missing = {
        key: name
        for key, name in ours.items()
        if key not in present or not (target_dir / present[key]).exists()
    }
    if not missing:
        return True
    target_dir.mkdir(parents=True, exist_ok=True)
    used = set(present.values())
    number = 1
    for key, name in missing.items():
        while theirs._data_name(number) in used:
            number += 1
        new_name = theirs._data_name(number)
        used.add(new_name)
        fd, tmp = tempfile.mkstemp(dir=target_dir, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as out:
                out.write((shipped_dir / name).read_bytes())
            os.replace(tmp, target_dir / new_name)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        present[key] = new_name
    theirs._save_index(present)  # numba writes it to a temporary name, then renames
    return True
