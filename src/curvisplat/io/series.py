"""Time series: one grid and many solutions (PLOT3D Q or function files, a ParaView
``.pvd`` collection, or several ``.vts`` files of one grid).

:func:`read_series` returns the grid and a :class:`Series`, a lazy sequence of steps:
each step (the grid's blocks carrying that step's fields) is read when asked for. The
grid is fixed, so a series is resampled once (adapting to :func:`series_variance`, the
per-node maximum of the scalar variance over the steps) and each step revalues the
points (:meth:`curvisplat.SplatSet.revalue`).
"""

from __future__ import annotations

import glob
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, located
from ..grid import CurvilinearGrid


def natural_key(path: str | os.PathLike[str]) -> list:
    """Sort key that orders ``sol_2`` before ``sol_10`` (digit runs compared as numbers)."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(path))]


def expand(patterns: Sequence[str | os.PathLike[str]]) -> list[str]:
    """File names, with any name that is not a file but holds glob characters expanded;
    each pattern's matches in natural order. A pattern matching nothing is an error."""
    out: list[str] = []
    for p in patterns:
        p = str(p)
        if not os.path.exists(p) and any(c in p for c in "*?["):
            found = sorted(glob.glob(p), key=natural_key)
            if not found:
                raise FileFormatError(located(p, "no file matches this pattern"))
            out += found
        else:
            out.append(p)
    return out


def read_pvd(path: str | os.PathLike[str]) -> list[str]:
    """The dataset files of a ParaView collection, in time order (paths resolved
    against the collection's folder)."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise FileFormatError(located(path, f"not a readable .pvd collection ({exc})")) from None
    rows = []
    for k, ds in enumerate(root.iter("DataSet")):
        name = ds.get("file")
        if not name:
            raise FileFormatError(located(path, "a DataSet without a file attribute"))
        try:
            t = float(ds.get("timestep", k))
        except ValueError:
            raise FileFormatError(located(path, f"timestep {ds.get('timestep')!r}")) from None
        rows.append((t, k, str(path.parent / name)))
    if not rows:
        raise FileFormatError(located(path, "the collection lists no DataSet"))
    return [f for _, _, f in sorted(rows)]


class Series(Sequence):
    """The steps of a time series, read on demand (the last one read is kept).

    Each step is the list of the grid's blocks with that step's fields.
    """

    def __init__(self, grid_file: str | None, step_files: list[str], kind: str, **options):
        self.grid_file = grid_file
        self.files = list(step_files)
        self.kind = kind  # "q", "f" (PLOT3D solution or function files) or "vtk"
        self.options = options
        self._last: tuple[int, list[CurvilinearGrid]] | None = None
        self._reference: list[CurvilinearGrid] | None = None

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        if not -len(self) <= i < len(self):
            raise IndexError(f"step {i} of a series of {len(self)}")
        i %= len(self)
        if self._last is None or self._last[0] != i:
            self._last = (i, self._read(i))
        return self._last[1]

    def _read(self, i: int) -> list[CurvilinearGrid]:
        from .plot3d import read_plot3d
        from .vtkio import read_vtk

        f = self.files[i]
        if self.kind == "q":
            return read_plot3d(self.grid_file, f, **self.options)
        if self.kind == "f":
            return read_plot3d(self.grid_file, None, f, **self.options)
        blocks = read_vtk(f)
        self._check_same_grid(blocks, f)
        return blocks

    def _check_same_grid(self, blocks: list[CurvilinearGrid], path: str) -> None:
        """A .vts step must hold the grid of the first step (the series' grid)."""
        if self._reference is None:
            self._reference = blocks
            return
        ref = self._reference
        if len(blocks) != len(ref) or any(
            a.dims != b.dims for a, b in zip(blocks, ref, strict=False)
        ):
            raise FileFormatError(
                located(
                    path,
                    f"dims {[b.dims for b in blocks]} differ from the series' grid "
                    f"{[b.dims for b in ref]}",
                )
            )
        for a, b in zip(blocks, ref, strict=True):
            scale = float(np.ptp(b.points)) or 1.0
            if not np.allclose(a.points, b.points, rtol=0.0, atol=1e-6 * scale):
                raise FileFormatError(
                    located(path, "the grid moves between steps; a series needs one grid")
                )

    def grid(self) -> list[CurvilinearGrid]:
        """The series' grid: the first step's blocks."""
        return self[0]

    def ranges(self, scalar: str) -> list[tuple[float, float]]:
        """Per step, the scalar's (min, max) over every block's nodes (reads every step)."""
        out = []
        for k in range(len(self)):
            vals = [g.scalar(g.field_name(scalar)) for g in self[k]]
            out.append((min(float(v.min()) for v in vals), max(float(v.max()) for v in vals)))
        return out


def read_series(
    grid_file: str | os.PathLike[str],
    solution_files: Sequence[str | os.PathLike[str]] | None = None,
    *,
    function_files: bool = False,
    **options,
) -> tuple[list[CurvilinearGrid], Series]:
    """A grid and its time series.

    Parameters
    ----------
    grid_file : path-like
        A PLOT3D grid file (with ``solution_files``), a ``.pvd`` collection, or the first
        of several ``.vts`` files.
    solution_files : sequence of path-like, optional
        PLOT3D Q files (or function files with ``function_files=True``), or the further
        ``.vts`` files; glob patterns are expanded in natural order.
    **options
        Passed to :func:`curvisplat.read_plot3d` (layout overrides).

    Returns
    -------
    (blocks, Series)
        The grid's blocks (with the first step's fields) and the lazy steps.

    Raises
    ------
    FileFormatError
        For an unreadable file, or a step whose dimensions differ from the grid's
        (naming that file).
    """
    grid_file = str(grid_file)
    kind = _kind(grid_file)
    files = expand(solution_files or [])
    if grid_file.lower().endswith(".pvd"):
        series = Series(None, read_pvd(grid_file) + files, "vtk")
    elif kind == "vtk":
        series = Series(None, [grid_file, *files], "vtk")
    elif kind == "plot3d":
        if not files:
            raise FileFormatError(located(grid_file, "a PLOT3D series needs solution files"))
        series = Series(grid_file, files, "f" if function_files else "q", **options)
    else:
        raise FileFormatError(located(grid_file, "this kind of file holds no time series"))
    return series.grid(), series


def _kind(path: str) -> str:
    """ "vtk" (an XML or legacy VTK file), "plot3d", or "other" (zip or HDF5 files)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(64)
    except OSError as exc:
        raise FileFormatError(located(path, f"cannot read: {exc.strerror or exc}")) from None
    if head.lstrip().startswith((b"<?xml", b"<VTKFile")) or head.startswith(b"# vtk DataFile"):
        return "vtk"
    if head.startswith((b"PK", b"\x89HDF")):
        return "other"
    return "plot3d"


def series_variance(series: Series, scalar: str, blocks: Sequence[int] | None = None):
    """Per block, the per-node maximum over the steps of the scalar's per-dimension
    variance, (I, J, K, 3) float64 (:func:`curvisplat.analysis.scalar_variance`), for
    the blocks ``blocks`` (default all)."""
    from ..analysis import scalar_variance

    out: list[np.ndarray] | None = None
    for k in range(len(series)):
        step = series[k]
        chosen = [step[b] for b in blocks] if blocks is not None else step
        sig = [scalar_variance(g.scalar(g.field_name(scalar))) for g in chosen]
        out = sig if out is None else [np.maximum(a, b) for a, b in zip(out, sig, strict=True)]
    assert out is not None
    return out
