"""The resampling cache: splat sets of grid files, kept in the user cache directory.

Keyed by the SHA-256 of the input files' bytes, the block, the scalar and every sampling
parameter, so a second render of the same file starts at once and any change resamples.
``CURVISPLAT_CACHE_DIR`` overrides the folder; ``CURVISPLAT_NO_CACHE=1`` turns it off.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .errors import SplatFileError
from .splatset import SplatSet


def cache_dir() -> Path:
    """The folder holding cached splat sets."""
    env = os.environ.get("CURVISPLAT_CACHE_DIR")
    if env:
        return Path(env)
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("curvisplat")) / "splats"


#: what a cached set holds; raised when resample's output gains keys (2: the
#: hierarchical order), so that older entries are not used
CACHE_LAYOUT = 2


def _file_digest(path: str | os.PathLike[str]) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def cache_key(
    files: list[str | os.PathLike[str] | None],
    block: int | list[int],
    scalar: str,
    params: dict[str, Any],
) -> str:
    """A hex key for these input files (by content), blocks, scalar and parameters."""
    from . import __version__

    doc = {
        "files": [None if f is None else _file_digest(f) for f in files],
        "block": block,
        "scalar": scalar,
        "params": params,
        "version": __version__,
        "layout": CACHE_LAYOUT,
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:32]


def cached_resample(
    grid_loader,
    files: list[str | os.PathLike[str] | None],
    block: int | list[int],
    scalar: str,
    params: dict[str, Any],
    progress: bool = False,
    on_miss: Callable[[], None] | None = None,
    extra_key: dict[str, Any] | None = None,
    more_options: Callable[[], dict[str, Any]] | None = None,
) -> tuple[SplatSet, bool]:
    """The splat set of a grid file, from the cache or freshly resampled (then cached).

    Parameters
    ----------
    grid_loader : callable
        Returns the grid or the list of blocks (called only on a cache miss).
    files : list of paths
        The files the grid is read from (grid, Q, F).
    block, scalar, params
        What else decides the sampling (``block``: the block numbers used) (``params`` as keywords of :func:`resample`).
    on_miss : callable, optional
        Called (no arguments) just before resampling, on a cache miss.
    extra_key : dict, optional
        More of what decides the sampling, JSON-able (a series' adaptation).
    more_options : callable, optional
        Returns more keywords of :func:`resample` (arrays such as a series' variance),
        called only on a cache miss; what decides them belongs in ``extra_key``.

    Returns
    -------
    (SplatSet, bool)
        The set and whether it came from the cache.
    """
    from .sampling import resample

    use = os.environ.get("CURVISPLAT_NO_CACHE", "") not in ("1", "true", "yes")
    key_params = params if not extra_key else {**params, "extra": extra_key}
    path = cache_dir() / f"{cache_key(files, block, scalar, key_params)}.npz"
    if use and path.exists():
        try:
            return SplatSet.load(path), True
        except SplatFileError:
            path.unlink(missing_ok=True)  # a damaged entry: resample
    if on_miss is not None:
        on_miss()
    more = more_options() if more_options is not None else {}
    splats = resample(grid_loader(), scalar, progress=progress, **params, **more)
    if not isinstance(splats, SplatSet):  # resampled on a Dask cluster
        splats = splats.gather()
    if use:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            splats.save(path)
        except OSError:
            pass  # an unwritable cache is no reason to fail
    return splats, False
