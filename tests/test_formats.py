"""The .npz layout, VTK files and objects, and reading by detection."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import curved_grid

import curvisplat as cs

SHARED = Path(__file__).resolve().parent / "data"


def test_npz_round_trip_single_and_multi(tmp_path):
    g = curved_grid()
    g = cs.CurvilinearGrid(
        g.points,
        {"s": g.points[..., 0] ** 2, "v": g.points * 2},
        np.ones(g.dims, int),
        {"note": "x"},
    )
    cs.write_npz(tmp_path / "a.npz", g)
    back = cs.read(tmp_path / "a.npz")
    assert isinstance(back, cs.CurvilinearGrid)
    np.testing.assert_array_equal(back.points, g.points)
    np.testing.assert_array_equal(back.fields["v"], g.fields["v"])
    np.testing.assert_array_equal(back.iblank, g.iblank)
    assert back.meta["note"] == "x"
    cs.write_npz(tmp_path / "m.npz", [g, curved_grid((3, 3, 3))])
    m = cs.read(tmp_path / "m.npz")
    assert [b.dims for b in m] == [g.dims, (3, 3, 3)]


def test_npz_without_points_is_typed(tmp_path):
    np.savez(tmp_path / "bad.npz", other=np.zeros(3))
    with pytest.raises(cs.FileFormatError, match=r"bad\.npz: block 0 has no 'points'"):
        cs.read(tmp_path / "bad.npz")


def test_npz_with_nan_is_typed(tmp_path):
    pts = curved_grid().points.copy()
    pts[0, 0, 0, 0] = np.nan
    np.savez(tmp_path / "nan.npz", points=pts)
    with pytest.raises(cs.GridError, match=r"nan\.npz: 1 grid node"):
        cs.read(tmp_path / "nan.npz")


vtk = pytest.importorskip("vtk", reason="the vtk extra is not installed")


def test_vts_file_reads_with_snake_case_fields():
    path = SHARED / "StructuredGrid.vts"
    if not path.exists():
        pytest.skip("shared data not present")
    g = cs.read(path)
    assert g.dims == (6, 12, 9)
    assert {"density", "momentum", "stagnation_energy"} <= set(g.fields)
    assert g.fields["momentum"].shape == (6, 12, 9, 3)


def _to_vtk(g: cs.CurvilinearGrid):
    from vtkmodules.util import numpy_support as ns

    sg = vtk.vtkStructuredGrid()
    sg.SetDimensions(*g.dims)
    pts = vtk.vtkPoints()
    pts.SetData(ns.numpy_to_vtk(g.points.reshape(-1, 3, order="F").copy(), deep=True))
    sg.SetPoints(pts)
    arr = ns.numpy_to_vtk(g.fields["s"].reshape(-1, order="F").copy(), deep=True)
    arr.SetName("MyScalar")
    sg.GetPointData().AddArray(arr)
    return sg


def test_vtk_object_and_legacy_file(tmp_path):
    g = curved_grid()
    g = g.with_fields(s=np.arange(g.n_points, dtype=float).reshape(g.dims))
    sg = _to_vtk(g)
    got = cs.from_vtk(sg)
    np.testing.assert_allclose(got.points, g.points)
    np.testing.assert_array_equal(got.fields["my_scalar"], g.fields["s"])
    w = vtk.vtkStructuredGridWriter()
    w.SetFileName(str(tmp_path / "g.vtk"))
    w.SetInputData(sg)
    w.SetFileTypeToBinary()
    w.Write()
    legacy = cs.read(tmp_path / "g.vtk")
    np.testing.assert_allclose(legacy.points, g.points, rtol=1e-6)
    xw = vtk.vtkXMLStructuredGridWriter()
    xw.SetFileName(str(tmp_path / "g.vts"))
    xw.SetInputData(sg)
    xw.Write()
    np.testing.assert_allclose(cs.read(tmp_path / "g.vts").points, g.points)


def test_truncated_vts_is_typed(tmp_path):
    path = SHARED / "StructuredGrid.vts"
    if not path.exists():
        pytest.skip("shared data not present")
    (tmp_path / "t.vts").write_bytes(path.read_bytes()[:900])
    with pytest.raises(cs.CurvisplatError, match=r"t\.vts"):
        cs.read(tmp_path / "t.vts")


def test_pyvista_structured_grid_if_available():
    pv = pytest.importorskip("pyvista")
    x, y, z = np.meshgrid(np.arange(3.0), np.arange(4.0), np.arange(2.0), indexing="ij")
    grid = pv.StructuredGrid(x, y, z)
    got = cs.from_vtk(grid)
    assert got.dims == (3, 4, 2)


def test_writers_name_the_file_they_cannot_write(tmp_path):
    from curvisplat.io._atomic import atomic_path

    rgba = np.zeros((4, 4, 4), dtype=np.float32)
    with pytest.raises(cs.OutputError, match="x.png: cannot write: no folder"):
        cs.save_png(rgba, tmp_path / "no" / "x.png")
    with pytest.raises(cs.OutputError, match="cannot write: is a folder"):
        cs.save_raw(rgba, tmp_path)
    with pytest.raises(cs.OutputError, match="y.bin: cannot write: disk full"):
        with atomic_path(tmp_path / "y.bin") as tmp:
            tmp.write_bytes(b"partial")
            raise OSError(28, "disk full")
    assert list(tmp_path.iterdir()) == []  # no partial file, no temporary left behind
