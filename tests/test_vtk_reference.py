"""Q-derived fields against vtkMultiBlockPLOT3DReader on the blunt fin (needs the vtk extra)."""

from __future__ import annotations

import numpy as np
import pytest

import curvisplat as cs

vtk = pytest.importorskip("vtk", reason="the vtk extra is not installed")
from vtkmodules.util import numpy_support as ns  # noqa: E402

# VTK function numbers and array names for the fields we derive
VTK_FUNCTIONS = {
    110: ("Pressure", "pressure"),
    112: ("MachNumber", "mach"),
    120: ("Temperature", "temperature"),
    130: ("Enthalpy", "enthalpy"),
    153: ("VelocityMagnitude", "velocity_magnitude"),
    170: ("Entropy", "entropy"),
    200: ("Velocity", "velocity"),
    201: ("Vorticity", "vorticity"),
}


@pytest.fixture(scope="module")
def vtk_block():
    xyz, q = cs.datasets.blunt_fin_paths()
    r = vtk.vtkMultiBlockPLOT3DReader()
    r.SetXYZFileName(str(xyz))
    r.SetQFileName(str(q))
    r.AutoDetectFormatOn()
    for fn in VTK_FUNCTIONS:
        r.AddFunction(fn)
    r.Update()
    return r.GetOutput().GetBlock(0)


def _vtk_array(block, name):
    arr = block.GetPointData().GetArray(name)
    if arr is None:
        pytest.skip(f"this VTK does not compute {name}")
    return ns.vtk_to_numpy(arr).astype(np.float64), arr.GetRange(
        -1 if arr.GetNumberOfComponents() > 1 else 0
    )


def _ours(grid, name):
    a = grid.field(name)
    return a.reshape(-1, 3, order="F") if a.ndim == 4 else a.reshape(-1, order="F")


def test_points_and_q_fields_equal_vtk(vtk_block, blunt_fin):
    pts = ns.vtk_to_numpy(vtk_block.GetPoints().GetData()).astype(np.float64)
    np.testing.assert_array_equal(pts, blunt_fin.points.reshape(-1, 3, order="F"))
    for vname, ours in (
        ("Density", "density"),
        ("Momentum", "momentum"),
        ("StagnationEnergy", "stagnation_energy"),
    ):
        theirs, _ = _vtk_array(vtk_block, vname)
        np.testing.assert_array_equal(theirs, _ours(blunt_fin, ours))


@pytest.mark.parametrize("fn", sorted(VTK_FUNCTIONS))
def test_derived_field_matches_vtk(vtk_block, blunt_fin, fn):
    vname, ours = VTK_FUNCTIONS[fn]
    theirs, (lo, hi) = _vtk_array(vtk_block, vname)
    mine = _ours(blunt_fin, ours)
    scale = np.nanmax(np.abs(theirs))
    # VTK computes in double and stores float32: agree to float32 rounding
    np.testing.assert_allclose(mine, theirs, rtol=2e-6, atol=2e-6 * scale)
    if mine.ndim == 1:
        assert np.nanmin(mine) == pytest.approx(lo, rel=1e-5, abs=1e-6)
        assert np.nanmax(mine) == pytest.approx(hi, rel=1e-5)


def test_vorticity_magnitude_is_the_length_of_vtks_vorticity(vtk_block, blunt_fin):
    vort, _ = _vtk_array(vtk_block, "Vorticity")
    np.testing.assert_allclose(
        _ours(blunt_fin, "vorticity_magnitude"), np.linalg.norm(vort, axis=1), rtol=1e-5, atol=1e-3
    )


@pytest.mark.parametrize(
    "fmt",
    [
        cs.Plot3DFormat(),
        cs.Plot3DFormat(byte_order="little", record_markers=True),
        cs.Plot3DFormat(record_markers=True, multiblock=True, iblank=True),
        cs.Plot3DFormat(byte_order="little", precision=8, multiblock=True),
    ],
    ids=["big-raw", "little-rec", "big-rec-multi-iblank", "little-f64-multi"],
)
def test_vtk_reads_what_we_write(tmp_path, blunt_fin, fmt):
    """An independent reader agrees on our files: the layouts are the standard ones."""
    sub = cs.CurvilinearGrid(
        blunt_fin.points[::3, ::3, ::3],
        {k: (v[::3, ::3, ::3]) for k, v in blunt_fin.fields.items()},
        np.ones(blunt_fin.points[::3, ::3, ::3].shape[:3], int) if fmt.iblank else None,
    )
    blocks = [sub, sub] if fmt.multiblock else [sub]
    cs.write_plot3d(tmp_path / "g.xyz", blocks, fmt, q=tmp_path / "g.q")
    r = vtk.vtkMultiBlockPLOT3DReader()
    r.SetXYZFileName(str(tmp_path / "g.xyz"))
    r.SetQFileName(str(tmp_path / "g.q"))
    r.AutoDetectFormatOff()
    r.SetByteOrder(0 if fmt.byte_order == "big" else 1)
    r.SetBinaryFile(1)
    r.SetHasByteCount(1 if fmt.record_markers else 0)
    r.SetMultiGrid(1 if fmt.multiblock else 0)
    r.SetDoublePrecision(1 if fmt.precision == 8 else 0)
    r.SetIBlanking(1 if fmt.iblank else 0)
    r.Update()
    out = r.GetOutput()
    assert out.GetNumberOfBlocks() == len(blocks)
    for b in range(len(blocks)):
        blk = out.GetBlock(b)
        pts = ns.vtk_to_numpy(blk.GetPoints().GetData()).astype(np.float64)
        np.testing.assert_allclose(pts, sub.points.reshape(-1, 3, order="F"), rtol=1e-6)
        rho = ns.vtk_to_numpy(blk.GetPointData().GetArray("Density")).astype(np.float64)
        np.testing.assert_allclose(rho, sub.fields["density"].reshape(-1, order="F"), rtol=1e-6)
