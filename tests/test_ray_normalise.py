"""Ray normalisation: each pixel's optical depths scaled so that its kernels sum to one
along the ray (RenderOptions.ray_normalise). Checked against brute-force references:
the length a ray spends inside the grid, and the exact ray cast of a constant field,
whose image depends on nothing but that length."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import curved_grid

import curvisplat as cs
from curvisplat.splatting import RenderOptions, render_reference
from curvisplat.splatting.reference import inside_length_reference
from curvisplat.splatting.renderer import grid_hull

VIEWS = [(30, 25, False), (-70, 40, True), (120, -30, False)]
# seen along the shell's chord, some rays leave it through the concave side and enter
# again: their length inside is well short of far - near
CHORD_VIEWS = [(120, 0, False), (120, 0, True)]


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((np.asarray(a, float) - np.asarray(b, float)) ** 2)
    return float(10 * np.log10(1.0 / mse)) if mse > 0 else np.inf


def mirrored(grid: cs.CurvilinearGrid) -> cs.CurvilinearGrid:
    """The grid reflected in x: a left-handed grid, its boundary quads wound the other way."""
    return cs.CurvilinearGrid(grid.points * np.array([-1.0, 1.0, 1.0]))


@pytest.mark.parametrize("handed", ["right", "left"])
@pytest.mark.parametrize("az, el, persp", VIEWS + CHORD_VIEWS)
def test_the_length_inside_the_grid_is_the_brute_force_ones(handed, az, el, persp):
    g = curved_grid((13, 11, 9))
    if handed == "left":  # the mirror image, seen from the mirrored azimuth
        g, az = mirrored(g), 180 - az
    pts, quads = g.boundary_surface()
    cam = cs.Camera.orbit(g.bounds, 96, 80, azimuth=az, elevation=el, perspective=persp)
    (near, far, length), cut = grid_hull((pts.astype(np.float64), quads.astype(np.int32)), cam)
    assert cut
    ref = inside_length_reference(pts, quads, cam)
    live = near <= far
    assert live.sum() > 500
    np.testing.assert_allclose(length[live], ref[live], rtol=1e-5, atol=1e-6)
    if (az if handed == "right" else 180 - az, el, persp) in CHORD_VIEWS:
        assert (ref[live] < 0.9 * (far - near)[live]).sum() >= 20


def test_a_missed_ray_has_no_length():
    g = curved_grid((13, 11, 9))
    pts, quads = g.boundary_surface()
    cam = cs.Camera.orbit(g.bounds, 64, 64, azimuth=10, elevation=20)
    (near, far, length), _ = grid_hull((pts.astype(np.float64), quads.astype(np.int32)), cam)
    miss = near > far
    assert miss.sum() > 100
    assert np.all(length[miss] == 0)
    assert np.all(inside_length_reference(pts, quads, cam)[miss] == 0)


@pytest.fixture(scope="module")
def constant_case():
    g = curved_grid((13, 11, 9))
    g = g.with_fields(c=np.full(g.dims, 0.5))
    diag = float(np.linalg.norm(np.subtract(g.bounds[1::2], g.bounds[0::2])))
    tf = cs.TransferFunction.default().resolve(0.0, 1.0, diag)
    return g, cs.resample(g, "c", seed=3), tf


@pytest.mark.parametrize("az, el, persp", VIEWS[:2])
def test_a_constant_field_renders_as_its_exact_integral(constant_case, az, el, persp):
    """A constant field's image is 1 - exp(-tau L) per pixel: without normalisation the
    kernels' uneven sum along each ray shows as grain (measured 34 dB alpha); with it,
    53-57 dB."""
    g, splats, tf = constant_case
    cam = cs.Camera.orbit(g.bounds, 96, 96, azimuth=az, elevation=el, perspective=persp)
    truth = cs.raycast(g, "c", cam, tf)
    ours = cs.render(splats, cam, tf)
    plain = cs.render(splats, cam, tf, RenderOptions(ray_normalise=False))
    assert psnr(ours[..., 3], truth[..., 3]) >= 48
    assert psnr(ours[..., 3], truth[..., 3]) >= psnr(plain[..., 3], truth[..., 3]) + 10
    assert psnr(ours[..., :3], truth[..., :3]) >= 48


def test_normalised_with_half_the_data_hidden_matches_the_reference(constant_case):
    """Transparent kernels still count in each ray's sum: the renderer keeps them."""
    g, _, _ = constant_case
    g = g.with_fields(x=g.points[..., 0])
    splats = cs.resample(g, "x", seed=2, lam=0.6)
    tf = cs.TransferFunction.from_colormap("viridis", [(0.0, 0.0), (0.5, 0.0), (1.0, 0.6)])
    cam = cs.Camera.orbit(g.bounds, 48, 40, azimuth=-40, elevation=30)
    ours = cs.render(splats, cam, tf)
    np.testing.assert_allclose(ours, render_reference(splats, cam, tf), atol=1e-5)
    assert ours[..., 3].max() > 0.05 and (ours[..., 3] == 0).sum() > 100


def test_ray_normalise_must_be_a_bool():
    with pytest.raises(cs.ParameterError, match="ray_normalise"):
        RenderOptions(ray_normalise=1)
