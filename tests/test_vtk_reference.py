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
