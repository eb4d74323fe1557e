"""The curvisplat grid .npz layout, readable and writable without any optional extra.

Layout (numpy ``.npz``, arrays stored uncompressed or compressed):

- ``points``: (I, J, K, 3) float, node positions, ``points[i, j, k]``;
- ``iblank``: (I, J, K) int, optional;
- ``fields/<name>``: (I, J, K) or (I, J, K, 3) float, one per point field;
- ``meta``: optional 0-d string holding a JSON object of facts.

A multi-block file prefixes every key of block ``b`` with ``block<b>/`` (``block0/points``,
``block1/fields/density``, ...).
"""

from __future__ import annotations

import json
import os
import re
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import CurvisplatError, FileFormatError, GridError, located
from ..grid import CurvilinearGrid
from ._atomic import atomic_path

_BLOCK = re.compile(r"^block(\d+)/(.*)$")


def _jsonable_meta(meta: dict) -> dict:
    out = {}
    for k, v in meta.items():
        try:
            json.dumps(v)
        except TypeError:
            continue
        out[k] = v
    return out


def write_npz(
    path: str | os.PathLike[str], grids: CurvilinearGrid | Sequence[CurvilinearGrid]
) -> None:
    """Write one grid, or several blocks, in the curvisplat .npz layout (atomically)."""
    blocks = [grids] if isinstance(grids, CurvilinearGrid) else list(grids)
    arrays: dict[str, np.ndarray] = {}
    for b, g in enumerate(blocks):
        pre = f"block{b}/" if len(blocks) > 1 else ""
        arrays[pre + "points"] = g.points
        if g.iblank is not None:
            arrays[pre + "iblank"] = g.iblank
        for name, arr in g.fields.items():
            arrays[f"{pre}fields/{name}"] = np.asarray(arr)
        arrays[pre + "meta"] = np.array(json.dumps(_jsonable_meta(g.meta)))
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)


def load_arrays(
    path: str | os.PathLike[str], error: type[CurvisplatError], what: str
) -> dict[str, np.ndarray]:
    """Every array of an .npz file (no pickles), read at once.

    Raises
    ------
    error
        "<path>: not a readable <what> (<why>)" when the file cannot be read as .npz.
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise error(located(p, f"not a readable {what} ({exc})")) from None


def read_npz(path: str | os.PathLike[str]) -> list[CurvilinearGrid]:
    """Read a grid .npz file; returns one grid per block.

    Raises
    ------
    FileFormatError
        When the file is not a readable .npz or lacks ``points``.
    GridError
        When the arrays do not form a valid grid.
    """
    p = Path(path)
    data = load_arrays(p, FileFormatError, ".npz file")
    groups: dict[int, dict[str, np.ndarray]] = {}
    for key, arr in data.items():
        m = _BLOCK.match(key)
        b, rest = (int(m.group(1)), m.group(2)) if m else (0, key)
        groups.setdefault(b, {})[rest] = arr
    grids = []
    for b in sorted(groups):
        g = groups[b]
        if "points" not in g:
            raise FileFormatError(located(p, f"block {b} has no 'points' array"))
        fields = {k[len("fields/") :]: v for k, v in g.items() if k.startswith("fields/")}
        meta = {}
        if "meta" in g:
            try:
                meta = json.loads(str(g["meta"]))
            except json.JSONDecodeError:
                raise FileFormatError(located(p, "'meta' is not a JSON string")) from None
        meta["source"] = str(p)
        try:
            grids.append(CurvilinearGrid(g["points"], fields, g.get("iblank"), meta))
        except GridError as exc:
            raise GridError(located(p, str(exc))) from None
    return grids
