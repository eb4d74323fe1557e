"""Data sets shipped inside the package.

The NASA blunt fin (Hung and Buning, 1985): a 40 x 32 x 32 single-block PLOT3D grid and
solution of supersonic flow over a fin on a flat plate, big-endian float32 without record
markers. It is the default input of every command.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from ..grid import CurvilinearGrid


def blunt_fin_paths() -> tuple[Path, Path]:
    """Paths of the bundled blunt fin's grid (XYZ) and solution (Q) files."""
    root = resources.files(__name__) / "data"
    return Path(str(root / "bluntfinxyz.bin")), Path(str(root / "bluntfinq.bin"))


def blunt_fin() -> CurvilinearGrid:
    """The NASA blunt fin grid with its Q solution (density, momentum, energy and all
    derived fields by name).

    Examples
    --------
    >>> from curvisplat.datasets import blunt_fin
    >>> g = blunt_fin()
    >>> g.dims
    (40, 32, 32)
    """
    from ..io import read_plot3d

    xyz, q = blunt_fin_paths()
    return read_plot3d(xyz, q)[0]
