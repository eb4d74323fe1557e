"""Prebuilt numba kernels, so that the first ``curvisplat render`` after installing does
not wait for numba to compile every kernel (the README gives the times).

numba compiles each kernel on its first call and caches the machine code on disk, keyed
by the module file's content, the numba and Python versions, the argument types and the
code generation target (CPU name and features). The subfolders here hold, per package,
the cache entries of the kernels a default ``curvisplat render`` of a grid uses
(resampling, rendering, the image filter) and those of the reference ray caster,
compiled by ``tools/build_prebuilt.py`` for the portable target :data:`PORTABLE_CPU`
(x86-64-v3: AVX2, FMA, BMI2; Intel since 2013, AMD since 2015) with the numba and
Python versions in ``build.json``, which also records, per kernel module, the hash of
its source and of every curvisplat module it imports (:func:`module_hash`).

The command line (:func:`curvisplat.cli.run`) calls :func:`select_target` before numba
starts: where the CPU has those features and the user has not chosen a target
(``NUMBA_CPU_NAME``, ``NUMBA_CPU_FEATURES``), numba then compiles for x86-64-v3 in that
process, and :func:`seed` copies the shipped entries into numba's cache. A kernel module
whose sources differ from the build's (an edited kernel, or a helper it imports), another
numba or Python, or another CPU is simply not seeded, and numba compiles as it always
does: the shipped kernels are a head start, never a different program, and a stale
build costs only the first run's speed (``python tools/build_prebuilt.py`` renews it).
``CURVISPLAT_NATIVE_KERNELS=1`` keeps numba's own target (the host CPU) for the command
line too. The library (``import curvisplat``) never changes numba's target by itself:
that would change the code numba makes for the caller's own functions. A script or a
notebook that wants the shipped kernels calls :func:`activate` before its first
resampling or render.

numba's private cache API is used only through :mod:`curvisplat._numba_cache`.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
from pathlib import Path

from .. import _numba_cache as nc

__all__ = [
    "PORTABLE_CPU",
    "activate",
    "kernel_modules",
    "module_hash",
    "ready",
    "seed",
    "select_target",
    "shipped_info",
    "stale_modules",
]

PORTABLE_CPU = "x86-64-v3"
#: LLVM's names of the x86-64-v3 level's features (v2's included)
V3_FEATURES = (
    "cx16", "popcnt", "sse3", "ssse3", "sse4.1", "sse4.2",
    "avx", "avx2", "bmi", "bmi2", "f16c", "fma", "lzcnt", "movbe", "xsave",
)  # fmt: skip
HERE = Path(__file__).resolve().parent

_state: dict[str, object] = {"selected": False, "ready": None}


def kernel_modules() -> list[str]:
    """Every curvisplat module that defines numba kernels (imports ``curvisplat._jit``)."""
    out = []
    for path in sorted(nc.PACKAGE_DIR.rglob("*.py")):
        rel = path.relative_to(nc.PACKAGE_DIR).with_suffix("")
        module = ".".join(["curvisplat", *(p for p in rel.parts if p != "__init__")])
        if "curvisplat._jit" in nc.imports(module):
            out.append(module)
    return out


def module_hash(module: str) -> str:
    """SHA-256 (hex) of a kernel module's source and of every curvisplat module it
    imports (:func:`curvisplat._numba_cache.dependencies`), as installed."""
    h = hashlib.sha256(nc.module_file(module).read_bytes())
    h.update(nc.dependency_stamp(module).encode())
    return h.hexdigest()


def shipped_info() -> dict:
    """What ``build.json`` says the shipped kernels were built with (empty if absent)."""
    try:
        return json.loads((HERE / "build.json").read_text())
    except (OSError, ValueError):
        return {}


def stale_modules() -> list[str]:
    """The kernel modules whose installed sources differ from those the shipped kernels
    were built from (or that the build lacks)."""
    built = shipped_info().get("modules", {})
    return [m for m in kernel_modules() if built.get(m) != module_hash(m)]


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
    import sys

    env = os.environ
    if env.get("CURVISPLAT_NATIVE_KERNELS") or "NUMBA_CPU_NAME" in env:
        return False
    if "NUMBA_CPU_FEATURES" in env or not host_supports_portable_target():
        return False
    if "curvisplat._jit" in sys.modules:
        return False  # too late: kernels are defined, numba's target is set up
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
    module; returns whether every kernel module's entries are now there. Only after
    :func:`select_target` chose the portable target (other targets' keys would not match
    anyway). Modules built from other sources or by another numba are left out (numba
    compiles those), and any failure leaves numba's cache as it was for that module."""
    if not _state["selected"]:
        return False
    if _state["ready"] is None:
        info = shipped_info()
        built = info.get("modules", {})
        import numba

        if info.get("numba") != numba.__version__:
            _state["ready"] = False
        else:
            _state["ready"] = all([_seed_module(m, built.get(m)) for m in kernel_modules()])
    return bool(_state["ready"])


def _own_dispatcher(module):
    """One of the module's own cached kernels (its cache folder and source stamp are the
    module's)."""
    for value in vars(module).values():
        func = getattr(value, "py_func", None)
        if func is not None and func.__module__ == module.__name__ and hasattr(value, "_cache"):
            return value
    return None


def _seed_module(module_name: str, built_hash: str | None) -> bool:
    """:func:`seed` for one kernel module."""
    if built_hash != module_hash(module_name):
        return False  # built from other sources than these
    shipped_dir = HERE / module_name.split(".")[1]
    stem = module_name.rpartition(".")[2]
    indexes = sorted(shipped_dir.glob(f"{stem}.*.nbi"))
    try:
        module = importlib.import_module(module_name)
        dispatcher = _own_dispatcher(module)
        if dispatcher is None:
            return True  # only helpers inlined elsewhere: nothing to seed
        folder = nc.cache_folder(dispatcher)
        stamp = nc.source_stamp(dispatcher)
        complete = True
        for index in indexes:
            base = index.name[: -len(".nbi")]
            entries = nc.load_index(shipped_dir, base, stamp)
            if not entries:
                complete = False
                continue
            nc.merge_entries(entries, shipped_dir, folder, base, stamp)
        nc.write_stamp(folder, module_name)
        return complete
    except Exception:  # a damaged or foreign file, an unwritable folder: numba compiles
        return False
