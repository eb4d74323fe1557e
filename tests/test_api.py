"""The library-first API: grids from pyvista and VTK, VTK's array names, the default view,
transfer-function changes on a kept renderer, quiet by default, and the Poisson check
against an independent brute force."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import box_grid, brute_force_violations, curved_grid
from hypothesis import given, settings
from hypothesis import strategies as st

import curvisplat as cs
from curvisplat.cli import main
from curvisplat.splatting import SplatRenderer


def _density(g: cs.CurvilinearGrid) -> np.ndarray:
    x, y, z = np.moveaxis(g.points, -1, 0)
    return 1.0 + 0.5 * np.sin(2 * x) * np.cos(y) + 0.2 * z


SET_KEYS = (
    "sphere_centers", "sphere_radii", "sphere_values", "ellipsoid_centers", "ellipsoid_axes",
    "ellipsoid_values", "sphere_cells", "sphere_uvw", "sphere_weights", "ellipsoid_weights",
)  # fmt: skip


def _same_set(a: cs.SplatSet, b: cs.SplatSet) -> None:
    for key in SET_KEYS:
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_resample_takes_a_pyvista_grid_with_vtk_array_names():
    pv = pytest.importorskip("pyvista", reason="pyvista is not installed")
    g = curved_grid((9, 7, 5))
    rho = _density(g)
    x, y, z = (g.points[..., a] for a in range(3))
    mesh = pv.StructuredGrid(x, y, z)
    mesh.point_data["Density"] = rho.ravel(order="F")
    ours = cs.CurvilinearGrid(g.points, {"density": rho})
    for name in ("Density", "density"):
        _same_set(cs.resample(mesh, name, lam=0.7), cs.resample(ours, "density", lam=0.7))
    assert cs.resample(mesh, "Density", lam=0.7).meta["scalar"] == "density"
    # the ray caster and the checks take it too
    cam = cs.Camera.orbit(g.bounds, 24, 20)
    np.testing.assert_array_equal(
        cs.raycast(mesh, "Density", cam), cs.raycast(ours, "density", cam)
    )
    splats = cs.resample(ours, "density", lam=0.7)
    assert splats.coverage(mesh, n=2000) == splats.coverage(ours, n=2000)


def test_resample_takes_a_plain_vtk_structured_grid():
    pytest.importorskip("vtk", reason="the vtk extra is not installed")
    from vtkmodules.util import numpy_support as ns
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkStructuredGrid

    g = curved_grid((6, 5, 4))
    rho = _density(g)
    sg = vtkStructuredGrid()
    sg.SetDimensions(*g.dims)
    pts = vtkPoints()
    pts.SetData(ns.numpy_to_vtk(g.points.reshape(-1, 3, order="F").copy(), deep=True))
    sg.SetPoints(pts)
    arr = ns.numpy_to_vtk(rho.ravel(order="F").copy(), deep=True)
    arr.SetName("StagnationDensity")
    sg.GetPointData().AddArray(arr)
    ours = cs.CurvilinearGrid(g.points, {"stagnation_density": rho})
    _same_set(
        cs.resample(sg, "StagnationDensity", lam=0.8),
        cs.resample(ours, lam=0.8, scalar="stagnation_density"),
    )


def test_fields_answer_to_their_vtk_spelling():
    g = box_grid().with_fields(stagnation_energy=np.ones((5, 4, 3)))
    np.testing.assert_array_equal(g.field("StagnationEnergy"), g.field("stagnation_energy"))
    assert g.field_name("StagnationEnergy") == "stagnation_energy"
    with pytest.raises(cs.FieldError, match="unknown field 'Pressure'"):
        g.field("Pressure")


def test_render_without_a_camera_is_the_command_lines_default_view(fin_splats, tmp_path):
    default = cs.render(fin_splats)
    assert default.shape == (512, 512, 4) and default[..., 3].max() > 0.5
    np.testing.assert_array_equal(
        default, cs.render(fin_splats, cs.Camera.default_view(fin_splats.bounds))
    )
    fin_splats.save(tmp_path / "fin.npz")
    raw = tmp_path / "fin.npy"
    assert (
        main(
            ["render", str(tmp_path / "fin.npz"), "-o", str(tmp_path / "f.png"), "--raw", str(raw)]
        )
        == 0
    )
    np.testing.assert_array_equal(np.load(raw), default)


def test_splat_bounds_are_the_grids_box(blunt_fin, fin_splats):
    b = fin_splats.bounds
    assert b.shape == (3, 2)
    np.testing.assert_allclose(b.ravel(), blunt_fin.bounds)
    bare = cs.SplatSet(
        fin_splats.sphere_centers, fin_splats.sphere_radii, fin_splats.sphere_values,
        fin_splats.ellipsoid_centers, fin_splats.ellipsoid_axes, fin_splats.ellipsoid_values,
    )  # fmt: skip
    c, r = bare.centers(), bare.bounding_radii()[:, None]
    np.testing.assert_allclose(bare.bounds[:, 0], (c - r).min(axis=0))
    np.testing.assert_allclose(bare.bounds[:, 1], (c + r).max(axis=0))


def test_set_transfer_function_is_a_new_renderer(fin_splats):
    cam = cs.Camera.orbit(fin_splats.bounds.ravel(), 96, 80, azimuth=30, elevation=20)
    hidden = cs.TransferFunction.from_colormap("viridis", [(0.0, 0.0), (0.5, 0.0), (1.0, 0.6)])
    r = SplatRenderer(fin_splats)
    first = r.render(cam)
    r.set_transfer_function(hidden)
    np.testing.assert_array_equal(r.render(cam), SplatRenderer(fin_splats, hidden).render(cam))
    # Ray normalisation needs every kernel's geometric depth, the transparent ones too.
    assert r.prepared.centers.shape[0] == fin_splats.n_points
    r.set_transfer_function(cs.TransferFunction.default())
    np.testing.assert_array_equal(r.render(cam), first)
    plain = SplatRenderer(fin_splats, options=cs.RenderOptions(ray_normalise=False))
    plain.set_transfer_function(hidden)
    assert plain.prepared.centers.shape[0] < fin_splats.n_points  # the hidden ones dropped
    np.testing.assert_array_equal(
        plain.render(cam), SplatRenderer(fin_splats, hidden, options=plain.options).render(cam)
    )


def test_the_library_is_quiet_unless_asked(capsys):
    g = box_grid((5, 5, 4))
    cs.resample(g, np.ones(g.dims), lam=0.8)
    assert capsys.readouterr().err == ""
    cs.resample(g, np.ones(g.dims), lam=0.8, progress=True)
    assert "resampling" in capsys.readouterr().err


def test_curvisplat_errors_are_value_errors():
    assert issubclass(cs.CurvisplatError, ValueError)
    with pytest.raises(ValueError, match="lam must be"):
        cs.resample(box_grid(), np.ones((5, 4, 3)), lam=-1.0)


# ------------------------------------------------------------------ the Poisson check


def test_the_index_and_the_brute_force_agree_on_resampled_sets():
    for g, lam in ((box_grid((5, 4, 3)), 1.0), (curved_grid((7, 6, 4)), 0.8)):
        s = cs.resample(g, np.ones(g.dims), lam=lam)
        assert s.poisson_violations() == brute_force_violations(s) == 0


@st.composite
def extent_sets(draw):
    """Random extents: centres in a box, semi-axes of random lengths along random
    orthonormal frames (spheres and ellipsoids), in storage order."""
    n = draw(st.integers(2, 40))
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    centers = rng.random((n, 3)) * draw(st.floats(0.5, 4.0))
    frames = np.linalg.qr(rng.normal(size=(n, 3, 3)))[0]
    lengths = rng.uniform(0.05, 0.6, size=(n, 3))
    ns = draw(st.integers(0, n))
    axes = frames[ns:] * lengths[ns:, :, None]
    return cs.SplatSet(
        centers[:ns], lengths[:ns, 0], np.zeros(ns), centers[ns:], axes, np.zeros(n - ns)
    )


@settings(max_examples=60, deadline=None)
@given(extent_sets())
def test_the_index_and_the_brute_force_agree_on_random_extents(splats):
    """The hash index finds exactly the violations the all-pairs check finds."""
    assert splats.poisson_violations() == brute_force_violations(splats)
