"""Multi-block files: CGNS/HDF5 (written by an independent writer, ``cgns_writer.py``)
and VTK .vtm (written by VTK's own writer), read to the arrays VTK's readers give."""

from __future__ import annotations

import numpy as np
import pytest

import curvisplat as cs

pytest.importorskip("h5py", reason="h5py (the cgns extra) is not installed")
vtk = pytest.importorskip("vtk", reason="the vtk extra is not installed")
from cgns_writer import write_cgns  # noqa: E402
from vtkmodules.util import numpy_support as ns  # noqa: E402


def _zone(name: str, grid: cs.CurvilinearGrid, cell: bool = False) -> dict:
    rho = grid.field("density")
    zone = {
        "name": name,
        "points": grid.points,
        "vertex": {
            "Density": rho,
            "MomentumX": grid.field("momentum_x"),
            "MomentumY": grid.field("momentum_y"),
            "MomentumZ": grid.field("momentum_z"),
            "EnergyStagnationDensity": grid.field("stagnation_energy"),
        },
    }
    if grid.iblank is not None:
        zone["vertex"]["Iblank"] = grid.iblank.astype(np.float64)
    if cell:
        x = grid.points[..., 0]
        centre = 0.125 * sum(
            x[di : x.shape[0] - 1 + di, dj : x.shape[1] - 1 + dj, dk : x.shape[2] - 1 + dk]
            for di in (0, 1)
            for dj in (0, 1)
            for dk in (0, 1)
        )
        zone["cell"] = {"CellX": centre}
    return zone


@pytest.fixture(scope="module")
def cases(blunt_fin):
    return {
        "split": cs.datasets.blunt_fin_blocks(blunt_fin),
        "overset": cs.datasets.blunt_fin_overset(blunt_fin),
    }


def _vtk_cgns_zones(path):
    from vtkmodules.vtkIOCGNSReader import vtkCGNSReader

    r = vtkCGNSReader()
    r.SetFileName(str(path))
    r.UpdateInformation()
    r.EnableAllBases()
    r.EnableAllPointArrays()
    r.EnableAllCellArrays()
    r.Update()
    out = r.GetOutput()
    zones = []
    for b in range(out.GetNumberOfBlocks()):
        base = out.GetBlock(b)
        for z in range(base.GetNumberOfBlocks()):
            zones.append(base.GetBlock(z))
    return zones


def _vtk_grid_arrays(sg):
    dims = [0, 0, 0]
    sg.GetDimensions(dims)
    pts = ns.vtk_to_numpy(sg.GetPoints().GetData()).reshape(*dims, 3, order="F")
    pd = sg.GetPointData()
    point = {}
    for a in range(pd.GetNumberOfArrays()):
        values = ns.vtk_to_numpy(pd.GetArray(a))
        if values.ndim == 1:
            point[pd.GetArrayName(a)] = values.reshape(dims, order="F")
        else:  # VTK joins MomentumX/Y/Z into one vector, Momentum
            point[pd.GetArrayName(a)] = values.reshape(*dims, values.shape[1], order="F")
    cd = sg.GetCellData()
    cells = [d - 1 for d in dims]
    cell = {
        cd.GetArrayName(a): ns.vtk_to_numpy(cd.GetArray(a)).reshape(cells, order="F")
        for a in range(cd.GetNumberOfArrays())
        if cd.GetArray(a).GetNumberOfComponents() == 1
    }
    return tuple(dims), pts, point, cell


@pytest.mark.parametrize("case", ["split", "overset"])
def test_cgns_reads_to_the_arrays_vtk_reads(case, cases, tmp_path):
    blocks = cases[case]
    # the first zone in one base, the others in a second: every base is read
    zones = [_zone(f"zone{b}", g, cell=(b == 0)) for b, g in enumerate(blocks)]
    path = tmp_path / "case.cgns"
    write_cgns(path, [("Base1", zones[:1]), ("Base2", zones[1:])])
    assert cs.io.detect_format(path) == "cgns"
    ours = cs.read_blocks(path)
    theirs = _vtk_cgns_zones(path)
    assert len(ours) == len(theirs) == len(blocks)
    for b, (g, sg) in enumerate(zip(ours, theirs, strict=True)):
        dims, pts, point, cell = _vtk_grid_arrays(sg)
        assert g.dims == dims
        np.testing.assert_array_equal(g.points, pts)
        for name in ("Density", "EnergyStagnationDensity"):
            np.testing.assert_array_equal(g.field(name), point[name])  # the file's names ...
        np.testing.assert_array_equal(g.field("density"), point["Density"])  # ... snake case
        np.testing.assert_array_equal(
            g.field("stagnation_energy"), point["EnergyStagnationDensity"]
        )
        np.testing.assert_array_equal(g.field("momentum"), point["Momentum"])
        np.testing.assert_array_equal(g.field("MomentumX"), point["Momentum"][..., 0])
        # the derived fields follow, exactly as from the blunt fin's own Q file
        np.testing.assert_allclose(g.field("pressure"), blocks[b].field("pressure"), rtol=1e-12)
        if blocks[b].iblank is not None:
            np.testing.assert_array_equal(g.iblank, blocks[b].iblank)
        if b == 0:  # a cell-centred field: VTK's cell data, averaged to our nodes
            assert g.meta["cell_averaged"] == ["CellX"]
            centre = cell["CellX"]
            inner = g.field("cell_x")[1:-1, 1:-1, 1:-1]
            np.testing.assert_allclose(
                inner,
                0.125
                * sum(
                    centre[
                        di : di + inner.shape[0], dj : dj + inner.shape[1], dk : dk + inner.shape[2]
                    ]
                    for di in (0, 1)
                    for dj in (0, 1)
                    for dk in (0, 1)
                ),
            )


def test_a_cgns_multi_block_file_renders_like_the_blocks(cases, tmp_path, capsys):
    from curvisplat.cli import main

    blocks = cases["overset"]
    path = tmp_path / "overset.cgns"
    write_cgns(path, [("Base", [_zone(f"z{b}", g) for b, g in enumerate(blocks)])])
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "2 block(s)" in out and "(Base/z1)" in out and "cells hidden" in out
    cam = cs.Camera.orbit(blocks[0].bounds, 48, 40)
    np.testing.assert_array_equal(
        cs.raycast(cs.read_blocks(path), "Density", cam), cs.raycast(blocks, "density", cam)
    )


def test_cgns_refuses_unstructured_zones_and_adf_files(tmp_path, blunt_fin):
    hexa = np.array([[1, 2, 4, 3, 5, 6, 8, 7]])
    cube = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=float)
    path = tmp_path / "u.cgns"
    write_cgns(path, [("B", [{"name": "U", "unstructured": True, "points": cube, "hexa": hexa}])])
    with pytest.raises(cs.FileFormatError, match="zone B/U is unstructured"):
        cs.read_blocks(path)
    adf = tmp_path / "old.cgns"
    adf.write_bytes(b"#!<ADF> ADF Database Version A02011>" + bytes(200))
    with pytest.raises(cs.FileFormatError, match="ADF"):
        cs.read_blocks(adf)
    broken = tmp_path / "broken.cgns"
    broken.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(100))
    with pytest.raises(cs.FileFormatError, match="not a readable CGNS"):
        cs.read_blocks(broken)


@pytest.mark.parametrize("case", ["split", "overset"])
def test_vtm_reads_to_the_arrays_vtk_reads(case, cases, tmp_path):
    pv = pytest.importorskip("pyvista", reason="pyvista is not installed")
    blocks = cases[case]
    mb = pv.MultiBlock()
    for b, g in enumerate(blocks):
        x, y, z = (g.points[..., a] for a in range(3))
        sg = pv.StructuredGrid(x, y, z)
        sg.point_data["Density"] = g.field("density").ravel(order="F")
        if g.iblank is not None:
            sg.point_data["IBLANK"] = g.iblank.ravel(order="F")
        mb[f"block{b}"] = sg
    path = tmp_path / "case.vtm"
    mb.save(path)  # VTK's XML multi-block writer, with a .vts per block
    assert cs.io.detect_format(path) == "vtm"
    ours = cs.read_blocks(path)
    reader = vtk.vtkXMLMultiBlockDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    theirs = [reader.GetOutput().GetBlock(b) for b in range(reader.GetOutput().GetNumberOfBlocks())]
    assert [g.meta["block_name"] for g in ours] == [f"block{b}" for b in range(len(blocks))]
    for g, sg, want in zip(ours, theirs, blocks, strict=True):
        dims, pts, point, _ = _vtk_grid_arrays(sg)
        assert g.dims == dims
        np.testing.assert_array_equal(g.points, pts)
        np.testing.assert_array_equal(g.field("Density"), point["Density"])
        if want.iblank is not None:
            np.testing.assert_array_equal(g.iblank, want.iblank)
    # a pyvista.MultiBlock is a multi-block grid too
    assert [g.dims for g in cs.io.as_blocks(mb)] == [g.dims for g in blocks]


def test_the_command_line_draws_every_block_or_those_named(cases, tmp_path, capsys, monkeypatch):
    from curvisplat.cli import main

    monkeypatch.setenv("CURVISPLAT_CACHE_DIR", str(tmp_path / "cache"))
    blocks = cases["split"]
    xyz, q = tmp_path / "fin.xyz", tmp_path / "fin.q"
    cs.write_plot3d(xyz, blocks, cs.Plot3DFormat(multiblock=True, precision=8), q=q)
    base = ["render", str(xyz), "--q", str(q), "--size", "48", "--lam", "0.4"]
    assert main([*base, "-o", str(tmp_path / "a.png"), "--raw", str(tmp_path / "a.npy")]) == 0
    splats = cs.resample(cs.read_blocks(xyz, q), lam=0.4)
    cam = cs.Camera.default_view(splats.bounds, 48, 48)
    np.testing.assert_array_equal(np.load(tmp_path / "a.npy"), cs.render(splats, cam))
    assert main(["resample", str(xyz), "--q", str(q), "--blocks", "0,2", "--lam", "0.4",
                 "-o", str(tmp_path / "s.npz"), "--quiet"]) == 0  # fmt: skip
    assert "from 2 blocks" in capsys.readouterr().out
    two = cs.SplatSet.load(tmp_path / "s.npz")
    assert two.meta["grid_dims"] == [list(blocks[0].dims), list(blocks[2].dims)]
    assert main([*base, "--block", "3", "-o", str(tmp_path / "b.png")]) == 0
    capsys.readouterr()
    for bad, message in (
        (["--blocks", "0,9"], "block 9: the file has 4 block(s)"),
        (["--blocks", "0,x"], "--blocks must be numbers"),
        (["--block", "0", "--blocks", "1"], "give --block or --blocks"),
    ):
        assert main([*base, *bad, "-o", str(tmp_path / "c.png")]) == 2
        assert message in capsys.readouterr().err
