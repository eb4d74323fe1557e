"""Shading: the gradient of the trilinear interpolant (numpy and numba twins against an
analytic field), the headlight's cosine law on a spherical shell in both renderers, and
shaded splats against the shaded ray cast on the blunt fin."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import box_grid, curved_grid

import curvisplat as cs
from curvisplat.cli import main
from curvisplat.geometry import trilinear_gradient
from curvisplat.sampling import with_gradients
from curvisplat.shading import Shading

SLOPE = np.array([2.0, -3.0, 0.5])


def linear_field_grid():
    """A warped grid carrying f = SLOPE . x, whose trilinear interpolant is exact."""
    g = curved_grid((14, 11, 9))
    return replace(g, fields={"f": g.points @ SLOPE})


def test_shading_parameters_are_checked():
    assert Shading.parse("0.1,0.8,0.3,12") == Shading(0.1, 0.8, 0.3, 12.0)
    for bad in ({"ambient": -1}, {"shininess": 0}, {"diffuse": float("nan")}, {"specular": "x"}):
        with pytest.raises(cs.ParameterError):
            Shading(**bad)
    with pytest.raises(cs.ParameterError, match="--shading"):
        Shading.parse("1,2")
    with pytest.raises(cs.ParameterError, match="shading"):
        cs.RenderOptions(shade=True, shading="bright")


def test_gradient_of_the_interpolant_numpy_and_numba():
    from curvisplat.geometry._trilinear import world_gradient

    rng = np.random.default_rng(3)
    g = linear_field_grid()
    n = 200
    cells = np.stack([rng.integers(0, d - 1, n) for d in g.dims], axis=1)
    uvw = rng.random((n, 3))
    grad = trilinear_gradient(g.field("f"), g.points, cells, uvw)
    assert np.allclose(grad, SLOPE, atol=1e-9)
    flat_f = np.ascontiguousarray(g.field("f").reshape(-1))
    flat_p = np.ascontiguousarray(g.points.reshape(-1, 3))
    _, nj, nk = g.dims
    out, q, jac = np.empty(3), np.empty(3), np.empty((3, 3))
    for (i, j, k), (u, v, w), want in zip(cells, uvw, grad, strict=True):
        world_gradient(flat_f, flat_p, (i * nj + j) * nk + k, nj * nk, nk, u, v, w, q, jac, out)
        assert np.allclose(out, want, atol=1e-9)
    # a collapsed cell has no gradient
    flat = box_grid((3, 3, 3))
    pts = flat.points.copy()
    pts[..., 2] = 0.0
    assert np.all(trilinear_gradient(pts[..., 0], pts, np.zeros((1, 3), int), [[0.5] * 3]) == 0)


def test_splat_gradients_follow_revalue():
    g = linear_field_grid()
    g = replace(g, fields={**g.fields, "h": 4.0 * g.points[..., 2]})
    s = with_gradients(cs.resample(g, "f", weights=False), g)
    assert np.allclose(s.gradients(), SLOPE, atol=1e-6)
    h = s.revalue(g, "h")
    assert np.allclose(h.gradients(), [0.0, 0.0, 4.0], atol=1e-6)
    assert cs.resample(g, "f", weights=False).revalue(g, "h").gradients() is None
    with pytest.raises(cs.ParameterError, match="gradients"):
        cs.SplatRenderer(cs.resample(g, "f", weights=False), options=cs.RenderOptions(shade=True))


def _shell():
    """f = 1 - |x| on a box, a white shell of constant opacity where 0.4 <= f <= 0.6
    (radius 0.4 to 0.6), a top-down orthographic camera, diffuse light only."""
    g = box_grid((40, 40, 40), lengths=(2, 2, 2), origin=(-1, -1, -1))
    g = replace(g, fields={"f": 1.0 - np.linalg.norm(g.points, axis=-1)})
    tf = cs.TransferFunction(
        np.array([[0, 1, 1, 1], [1, 1, 1, 1]]),
        np.array([[0.0, 0], [0.39, 0], [0.4, 0.3], [0.6, 0.3], [0.61, 0], [1, 0]]),
        opacity_unit_distance=0.1,
    )
    size = 128
    view = cs.camera.look_at(np.array([0, 0, 4.0]), np.zeros(3), np.array([0, 1.0, 0]))
    camera = cs.Camera(size, size, view, cs.camera.ortho(-1, 1, -1, 1, 2, 6))
    x = 2 * (np.arange(size) + 0.5) / size - 1
    xx, yy = np.meshgrid(x, -x)
    return g, tf, camera, np.hypot(xx, yy)


@pytest.mark.parametrize("renderer", ["raycast", "splats"])
def test_headlight_follows_the_cosine_law_on_a_spherical_shell(renderer):
    """Where a ray crosses the thin shell at image radius rho, its normal makes the angle
    with cos = sqrt(1 - (rho / R)^2) with the view (R = 0.5 the shell's middle); the
    path length grows as 1 / cos, so a pixel's colour over its alpha is that cosine."""
    g, tf, camera, rho = _shell()
    model = Shading(ambient=0.0, diffuse=1.0, specular=0.0)
    if renderer == "raycast":
        shaded = cs.raycast(g, "f", camera, tf, shade=True, shading=model)
        plain = cs.raycast(g, "f", camera, tf)
    else:
        s = with_gradients(cs.resample(g, "f"), g)
        shaded = cs.SplatRenderer(s, tf, cs.RenderOptions(shade=True, shading=model)).render(camera)
        plain = cs.SplatRenderer(s, tf).render(camera)
    cosine = np.sqrt(np.clip(1 - (rho / 0.5) ** 2, 0, 1))
    for image, want, tol in ((shaded, cosine, 0.05), (plain, np.ones_like(rho), 0.01)):
        alpha = image[..., 3]
        keep = (rho < 0.4) & (alpha > 0.05)
        ratio = image[..., 0][keep] / alpha[keep]
        assert keep.sum() > 1000
        assert np.abs(ratio - want[keep]).mean() < tol
    keep = (rho < 0.4) & (shaded[..., 3] > 0.05)
    ratio = shaded[..., 0][keep] / shaded[..., 3][keep]
    assert np.corrcoef(ratio, cosine[keep])[0, 1] > 0.98


def test_gradient_opacity_fades_both_renderers_alike():
    g = linear_field_grid()  # |grad f| = |SLOPE| = 3.64 everywhere
    camera = cs.Camera.orbit(g.bounds, 64, 64, azimuth=30, elevation=25)
    s = with_gradients(cs.resample(g, "f"), g)
    half = Shading(gradient_opacity=2 * float(np.linalg.norm(SLOPE)))
    thin = cs.TransferFunction.from_colormap("viridis", [(0.0, 0.01), (1.0, 0.01)])
    tau = {}
    for name, model in (("whole", Shading()), ("half", half)):
        options = cs.RenderOptions(shade=True, shading=model)
        ray = cs.raycast(g, "f", camera, thin, shade=True, shading=model)
        splat = cs.SplatRenderer(s, thin, options).render(camera)
        tau[name] = [-np.log1p(-np.clip(im[..., 3], 0, 0.999)).sum() for im in (ray, splat)]
    for r in range(2):  # the optical depths halve, in each renderer
        assert tau["half"][r] / tau["whole"][r] == pytest.approx(0.5, rel=0.03)


@pytest.mark.slow
def test_shaded_splats_match_the_shaded_ray_cast(blunt_fin, fin_splats):
    from curvisplat.compare import compare_images

    s = with_gradients(fin_splats, blunt_fin)
    renderer = cs.SplatRenderer(s, options=cs.RenderOptions(shade=True))
    for az, el, persp in [(-110, 55, False), (30, 20, False), (-60, 35, True), (160, -25, True)]:
        cam = cs.Camera.orbit(blunt_fin.bounds, 256, 256, azimuth=az, elevation=el,
                              perspective=persp)  # fmt: skip
        result = compare_images(
            renderer.render(cam), cs.raycast(blunt_fin, "density", cam, shade=True)
        )
        assert result["psnr_black"] >= 40.0 and result["psnr_white"] >= 40.0, (az, el, result)


def test_shade_on_the_command_line(tmp_path, capsys):
    splats = tmp_path / "fin.npz"
    assert main(["resample", "-o", str(splats), "--quiet"]) == 0
    assert main(["render", str(splats), "--shade", "-o", str(tmp_path / "a.png")]) == 2
    assert "gradients" in capsys.readouterr().err
    assert main(["render", "--shade", "--size", "48", "-o", str(tmp_path / "b.png")]) == 0
    assert main(["render", "--size", "48", "-o", str(tmp_path / "c.png")]) == 0
    from PIL import Image

    b, c = (np.asarray(Image.open(tmp_path / n), dtype=int) for n in ("b.png", "c.png"))
    assert np.abs(b - c).mean() > 0.5  # shading changes the picture
    assert main(["render", "--shade", "--shading", "1,2", "-o", str(tmp_path / "d.png")]) == 2
