"""A block of a grid file by reference (:class:`BlockFile`): what a Dask task is given
so that it reads its block on the worker, instead of the client sending the arrays."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..grid import CurvilinearGrid


@dataclass(frozen=True)
class BlockFile:
    """Block ``block`` of the grid file ``path`` (with the PLOT3D solution ``q`` and
    reader ``options`` of :func:`curvisplat.io.read_blocks`), read where :meth:`load`
    runs. ``cs.resample([BlockFile(...), ...], scalar, client=client)`` reads each block
    on the workers; without a client the blocks are read here."""

    path: str
    block: int = 0
    q: str | None = None
    options: dict[str, Any] = field(default_factory=dict)

    def load(self) -> CurvilinearGrid:
        """The block as a grid (the whole file is parsed; its other blocks let go)."""
        from ..errors import FileFormatError, located
        from . import read_blocks

        blocks = read_blocks(self.path, self.q, **self.options)
        if not 0 <= self.block < len(blocks):
            raise FileFormatError(
                located(self.path, f"has {len(blocks)} blocks, not a block {self.block}")
            )
        return blocks[self.block]

    def load_scalar(self, scalar: str):
        """(grid, values (I, J, K) float64, the field's name) of the block's scalar.

        Raises
        ------
        FieldError
            For an unknown field, or values that are not finite.
        """
        import numpy as np

        from ..errors import FieldError

        grid = self.load()
        values, name = grid.scalar_values(scalar)
        if not np.all(np.isfinite(values)):
            raise FieldError(f"{self.path}: scalar {name!r} has NaN or infinite values")
        return grid, values, name


def block_files(
    path: str | os.PathLike[str], q: str | os.PathLike[str] | None = None, **options: Any
) -> list[BlockFile]:
    """A :class:`BlockFile` for every block of a grid file: the blocks are counted from
    a PLOT3D file's header; other formats are read here once to count them."""
    from . import detect_format, read_blocks

    p = str(Path(path))
    qs = None if q is None else str(Path(q))
    if detect_format(p) == "plot3d":
        from .plot3d import _parse

        count = len(_parse(Path(p), "xyz", dict(options)).dims)
    else:
        count = len(read_blocks(p, qs, **options))
    return [BlockFile(p, b, qs, dict(options)) for b in range(count)]
