"""The tiled renderer against analytic footprints and the serial numpy reference."""

from __future__ import annotations

import functools

import hypothesis.extra.numpy as hnp
import hypothesis.strategies as st
import numpy as np
import pytest
from helpers import box_grid, curved_grid
from hypothesis import given, settings

import curvisplat as cs
from curvisplat.kernels import footprint, peak
from curvisplat.splatting import RenderOptions, render_reference

BOX = (-1.2, 1.2, -1.2, 1.2, -1.2, 1.2)


def one_splat(axes: np.ndarray | None = None, radius: float = 1.0) -> cs.SplatSet:
    z3 = np.zeros((0, 3), np.float32)
    if axes is None:
        return cs.SplatSet(
            np.zeros((1, 3)), np.array([radius]), np.ones(1), z3, np.zeros((0, 3, 3)), np.zeros(0)
        )
    return cs.SplatSet(
        np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros((1, 3)), axes[None], np.ones(1)
    )


CONST_TF = cs.TransferFunction(
    np.array([[0.0, 1.0, 1.0, 1.0], [2.0, 1.0, 1.0, 1.0]]),
    np.array([[0.0, 0.3], [2.0, 0.3]]),
    opacity_unit_distance=0.5,
)
TAU = -np.log(1 - 0.3) / 0.5


def _top_camera(size=48):
    return cs.Camera.orbit(BOX, size, size, azimuth=0.0, elevation=90.0)


# the tent kernels' rasterisers compile for about 10 s each: in the full suite only
TENT = pytest.param("tent", marks=pytest.mark.slow)
TABLE = pytest.param("tent-table", marks=pytest.mark.slow)


@pytest.mark.parametrize("kernel", [TENT, TABLE, "gaussian"])
def test_single_sphere_gives_the_analytic_alpha_profile(kernel):
    cam = _top_camera()
    opts = RenderOptions(
        kernel=kernel, normalisation="paper", lowpass=0.0, postfilter=0.0, t_min=0.0
    )
    img = cs.render(one_splat(radius=0.9), cam, CONST_TF, opts)
    origins, _ = cam.rays()
    b = np.hypot(origins[..., 0], origins[..., 1]) / 0.9
    expected = 1 - np.exp(-TAU * (2.0 / peak(kernel)) * 0.9 * footprint(kernel, np.minimum(b, 1.0)))
    expected[b >= 1] = 0
    tol = 3e-4 if kernel == "tent-table" else 2e-6  # the paper's 100-entry table
    np.testing.assert_allclose(img[..., 3], expected, atol=tol)
    np.testing.assert_allclose(img[..., 0], img[..., 3], atol=1e-6)  # white, premultiplied
    assert img[..., 3].max() > 0.3


def _rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q


@pytest.mark.parametrize("kernel", [TENT, "gaussian"])
def test_single_ellipsoid_gives_the_analytic_alpha_profile(kernel):
    rot = _rotation(5)
    axes = np.array([1.0, 0.6, 0.3])[:, None] * rot  # rows: orthogonal semi-axes
    cam = _top_camera(64)
    opts = RenderOptions(
        kernel=kernel, normalisation="paper", lowpass=0.0, postfilter=0.0, t_min=0.0
    )
    img = cs.render(one_splat(axes), cam, CONST_TF, opts)
    origins, _ = cam.rays()
    # the vertical line through (x, y) in unit-ball coordinates u = minv @ p
    minv = axes / np.sum(axes**2, axis=1, keepdims=True)
    p0 = np.stack([origins[..., 0], origins[..., 1], np.zeros_like(origins[..., 0])], axis=-1)
    u0 = p0 @ minv.T
    m = minv @ np.array([0.0, 0.0, 1.0])
    mhat = m / np.linalg.norm(m)
    b = np.sqrt(np.maximum(np.sum(u0**2, -1) - (u0 @ mhat) ** 2, 0))
    depth = TAU * (2.0 / peak(kernel)) / np.linalg.norm(m) * footprint(kernel, np.minimum(b, 1.0))
    expected = np.where(b < 1, 1 - np.exp(-depth), 0.0)
    np.testing.assert_allclose(img[..., 3], expected, atol=2e-6)
    assert (img[..., 3] > 0).sum() > 100


def random_splats(seed=0, n_sph=150, n_ell=40) -> cs.SplatSet:
    rng = np.random.default_rng(seed)
    ell_axes = np.stack(
        [rng.uniform(0.05, 0.3, 3)[:, None] * _rotation(seed + i) for i in range(n_ell)]
    )
    return cs.SplatSet(
        rng.uniform(-1, 1, (n_sph, 3)),
        rng.uniform(0.02, 0.4, n_sph),
        rng.uniform(0, 1, n_sph),
        rng.uniform(-1, 1, (n_ell, 3)),
        ell_axes,
        rng.uniform(0, 1, n_ell),
        meta={"volume": 8.0},
    )


@pytest.mark.parametrize("perspective", [False, True])
@pytest.mark.parametrize("kernel", ["gaussian", TENT, TABLE])
def test_tiled_renderer_matches_the_numpy_reference(kernel, perspective):
    splats = random_splats()
    tf = cs.TransferFunction.default()
    opts = RenderOptions(kernel=kernel, lowpass=0.3)
    for az, el in ((20, 30), (200, -60)):
        cam = cs.Camera.orbit(BOX, 72, 56, azimuth=az, elevation=el, perspective=perspective)
        fast = cs.render(splats, cam, tf, opts)
        slow = render_reference(splats, cam, tf, opts)
        assert fast.shape == (56, 72, 4) and fast.dtype == np.float32
        assert slow[..., 3].max() > 0.2
        np.testing.assert_allclose(fast, slow, atol=1e-5)


def test_early_termination_matches_reference_when_opaque():
    splats = random_splats(seed=2, n_sph=400)
    tf = cs.TransferFunction(
        np.array([[0, 1, 0, 0], [1, 0, 0, 1]]),
        np.array([[0, 0.99], [1, 0.99]]),
        opacity_unit_distance=0.01,
    )
    cam = cs.Camera.orbit(BOX, 40, 40, azimuth=10, elevation=10)
    fast = cs.render(splats, cam, tf, RenderOptions(t_min=1e-3))
    slow = render_reference(splats, cam, tf, RenderOptions(t_min=1e-3))
    assert fast[..., 3].max() > 0.999
    np.testing.assert_allclose(fast, slow, atol=1e-5)


def test_transparent_splats_are_skipped():
    from curvisplat.splatting import SplatRenderer

    splats = random_splats()
    half = cs.TransferFunction(
        np.array([[0, 0, 0, 1], [1, 1, 0, 0]]),
        np.array([[0, 0], [0.5, 0], [1, 0.5]]),
        relative=True,
    )
    r = SplatRenderer(splats, half)
    kept = r.geometry.order()[r.prepared.index]  # the kept points of the set
    values = splats.values()
    lo, hi = values.min(), values.max()
    assert np.all(values[kept] > lo + 0.5 * (hi - lo))
    assert kept.size < splats.n_points
    ellipsoids = kept >= splats.n_spheres  # some of each kind kept and some dropped
    assert 0 < ellipsoids.sum() < splats.n_ellipsoids and 0 < (~ellipsoids).sum()
    cam = cs.Camera.orbit(BOX, 48, 40, azimuth=30, elevation=20, perspective=True)
    fast = r.render(cam)
    assert fast[..., 3].max() > 0.1
    np.testing.assert_allclose(fast, render_reference(splats, cam, half), atol=1e-5)


def test_axis_order_uses_the_presorted_list():
    from curvisplat.splatting import SplatRenderer
    from curvisplat.splatting.renderer import axis_order

    splats = random_splats(seed=3)
    r = SplatRenderer(splats, cs.TransferFunction.default(), RenderOptions(order="axis"))
    cam = cs.Camera.orbit(BOX, 32, 32, azimuth=0, elevation=5)  # looking along -x
    for opacity in ([[0.0, 0.0], [1.0, 0.5]], [[0.0, 0.0], [0.5, 0.0], [1.0, 0.5]]):
        # the second transfer function hides the lower half: the lists keep only the rest
        tf = cs.TransferFunction(splats_rgb(), np.array(opacity), relative=True)
        r.set_transfer_function(tf)
        assert r.render(cam)[..., 3].max() > 0
        order = axis_order(r.prepared, cam)
        assert np.array_equal(np.sort(order), np.arange(r.prepared.centers.shape[0]))
        x = r.prepared.centers[order, 0]
        assert np.all(np.diff(x) <= 0)  # the eye is at +x: front to back is decreasing x


def splats_rgb() -> np.ndarray:
    return cs.TransferFunction.default().rgb_points


def test_weights_make_a_uniform_box_sum_to_its_volume():
    from helpers import box_grid

    g = box_grid((6, 6, 6), (1.0, 1.0, 1.0))
    s = cs.resample(g, np.ones(g.dims), lam=0.9, weights=True)
    w = s.weights()
    assert w is not None and np.all(w >= 0)
    # the owned volumes tile the box (Monte Carlo: within a few percent)
    assert w.sum() == pytest.approx(1.0, rel=0.05)
    # the share of each kernel inside the box: all of it away from the faces
    inside = s.inside_fractions()
    c, r = s.centers(), s.bounding_radii()
    gap = np.minimum(c, 1.0 - c).min(axis=1)  # distance to the nearest face
    assert inside.shape == (s.n_points,) and np.all((inside >= 0) & (inside <= 1))
    assert np.all(inside[gap >= r] == 1.0)
    assert inside[gap < 0.5 * r].mean() < 0.95
    from curvisplat.splatset import REQUIRED

    back = cs.SplatSet(**{k: getattr(s, k) for k in REQUIRED})
    assert back.weights() is None


# ------------------------------------------------------------------ clipping to the grid


def test_boundary_surface_of_a_box_is_its_six_faces():
    g = box_grid((4, 3, 5), (3.0, 2.0, 4.0))
    pts, quads = g.boundary_surface()
    assert quads.shape == (2 * (3 * 2 + 3 * 4 + 2 * 4), 4)
    corners = pts[quads]  # (Q, 4, 3)
    # every quad lies in a face of the box
    on_face = np.isclose(corners, 0.0).all(axis=1) | np.isclose(corners, [3.0, 2.0, 4.0]).all(
        axis=1
    )
    assert on_face.any(axis=1).all()
    # consistently oriented: every normal points out of the box
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    outward = corners.mean(axis=1) - np.array([1.5, 1.0, 2.0])
    assert np.all(np.einsum("qa,qa->q", normal, outward) > 0)
    # and the quads' areas add up to the box's surface
    area = 0.5 * np.linalg.norm(
        np.cross(corners[:, 2] - corners[:, 0], corners[:, 3] - corners[:, 1]), axis=1
    )
    assert area.sum() == pytest.approx(2 * (3 * 2 + 3 * 4 + 2 * 4))


def test_silhouette_of_a_box_seen_from_above_is_its_rectangle():
    from curvisplat.splatting.renderer import grid_mask

    g = box_grid((3, 4, 2), (1.3, 0.7, 0.5), origin=(-0.6, -0.3, -0.25))
    cam = cs.Camera.orbit(BOX, 64, 48, azimuth=0.0, elevation=90.0)
    mask = grid_mask(g.boundary_surface(), cam).astype(bool)
    # pixel centres inside the projected box, from the camera's own unprojection
    origin, _ = cam.rays()
    x, y = origin[..., 0], origin[..., 1]
    # from above at azimuth 0 the image x axis is world y and image up is world -x
    inside = (x > -0.6) & (x < 0.7) & (y > -0.3) & (y < 0.4)
    assert inside.sum() > 100
    np.testing.assert_array_equal(mask, inside)


@pytest.mark.parametrize("perspective", [False, True])
def test_silhouette_matches_the_numpy_reference_on_a_curved_grid(perspective):
    from curvisplat.splatting.reference import silhouette_reference
    from curvisplat.splatting.renderer import grid_mask

    g = curved_grid()
    pts, quads = g.boundary_surface()
    for az, el in ((30, 25), (-120, -40)):
        cam = cs.Camera.orbit(g.bounds, 80, 60, azimuth=az, elevation=el, perspective=perspective)
        fast = grid_mask((pts, quads.astype(np.int32)), cam).astype(bool)
        slow = silhouette_reference(pts, quads, cam)
        assert 0.1 < slow.mean() < 0.9
        np.testing.assert_array_equal(fast, slow)


def test_a_camera_inside_the_grid_does_not_clip():
    from curvisplat.splatting.renderer import grid_mask

    g = box_grid((5, 5, 5), (2.0, 2.0, 2.0), origin=(-1.0, -1.0, -1.0))
    small = (-0.05, 0.05, -0.05, 0.05, -0.05, 0.05)  # orbiting a small box inside the grid
    cam = cs.Camera.orbit(small, 16, 16, azimuth=10, elevation=10, perspective=True)
    eye = -cam.view_matrix[:3, :3].T @ cam.view_matrix[:3, 3]
    assert np.all(np.abs(eye) < 1.0)  # the eye is inside the box
    assert grid_mask(g.boundary_surface(), cam).all()
    # nor scale the kernels by their share inside the grid: the frame is rendered uncut
    s = cs.resample(g, np.ones(g.dims), lam=0.6)
    assert s.inside_fractions().min() < 1
    inside_view = cs.render(s, cam)
    np.testing.assert_array_equal(
        inside_view, cs.render(s, cam, options=RenderOptions(clip_to_grid=False))
    )


@pytest.mark.parametrize("perspective", [False, True])
def test_clipping_leaves_pixels_off_the_grid_empty_and_matches_reference(perspective):
    g = curved_grid()
    pts, quads = g.boundary_surface()
    rng = np.random.default_rng(5)
    n, m = 300, 60
    cells = np.stack([rng.integers(0, d - 1, n + m) for d in g.dims], axis=1)
    centres = g.map(cells, rng.random((n + m, 3)))
    rot = np.linalg.qr(rng.normal(size=(m, 3, 3)))[0]  # random orthonormal axes
    ell_axes = rot * rng.uniform(0.05, 0.4, (m, 3, 1))
    splats = cs.SplatSet(
        centres[:n], rng.uniform(0.1, 0.3, n), rng.random(n), centres[n:], ell_axes,
        rng.random(m), boundary_points=pts, boundary_quads=quads, meta={"volume": 1.0},
    )  # fmt: skip
    tf = cs.TransferFunction.default()
    cam = cs.Camera.orbit(g.bounds, 64, 48, azimuth=40, elevation=30, perspective=perspective)
    plain = RenderOptions(postfilter=0.0, ray_normalise=False)
    clipped = cs.render(splats, cam, tf, plain)
    unclipped = cs.render(splats, cam, tf, RenderOptions(postfilter=0.0, clip_to_grid=False))
    from curvisplat.splatting.reference import silhouette_reference

    inside = silhouette_reference(pts, quads, cam)
    assert np.all(clipped[~inside] == 0)
    assert unclipped[~inside, 3].max() > 0.01  # the kernels did spill past the grid
    # cutting kernels at the boundary only removes optical depth (up to where a pixel
    # stops, transmittance t_min = 1e-4), and does remove some
    assert np.all(clipped[..., 3] <= unclipped[..., 3] + 1e-4)
    assert (unclipped[..., 3] - clipped[..., 3])[inside].max() > 0.01
    # and with the image filter, over the pixels inside only
    with_filter = RenderOptions(postfilter=0.6)
    filtered = cs.render(splats, cam, tf, with_filter)
    assert np.all(filtered[~inside] == 0)
    np.testing.assert_allclose(filtered, render_reference(splats, cam, tf, with_filter), atol=1e-5)
    np.testing.assert_allclose(clipped, render_reference(splats, cam, tf, plain), atol=1e-5)
    normalised = RenderOptions(postfilter=0.0)
    np.testing.assert_allclose(
        cs.render(splats, cam, tf, normalised),
        render_reference(splats, cam, tf, normalised),
        atol=1e-5,
    )


def test_a_kernel_on_the_grid_face_keeps_the_half_inside():
    # a sphere splat centred on the top face of a box, seen from above: every ray
    # enters the grid at the kernel's centre depth, so half of each chord's Gaussian is
    # inside and the optical depth is half the uncut one (the box is deep enough that
    # its bottom cuts nothing: 12 sigma below the centre)
    g = box_grid((3, 3, 3), (2.0, 2.0, 3.0), origin=(-1.0, -1.0, -3.0))
    pts, quads = g.boundary_surface()
    splats = cs.SplatSet(
        np.zeros((1, 3)), np.array([0.5]), np.ones(1), np.zeros((0, 3)), np.zeros((0, 3, 3)),
        np.zeros(0), boundary_points=pts, boundary_quads=quads,
    )  # fmt: skip
    cam = cs.Camera.orbit((-1.2, 1.2, -1.2, 1.2, -3.0, 0.0), 48, 48, azimuth=0.0, elevation=90.0)
    opts = RenderOptions(lowpass=0.0, postfilter=0.0, ray_normalise=False)
    cut = cs.render(splats, cam, CONST_TF, opts)[..., 3].astype(float)
    uncut = RenderOptions(lowpass=0.0, postfilter=0.0, clip_to_grid=False)
    full = cs.render(splats, cam, CONST_TF, uncut)
    od_full = -np.log1p(-full[..., 3].astype(float))
    assert od_full.max() > 0.1
    np.testing.assert_allclose(cut, 1 - np.exp(-0.5 * od_full), atol=2e-6)


@settings(max_examples=60, deadline=None)
@given(
    hnp.arrays(
        np.float32,
        st.integers(1, 3000),
        elements=st.floats(-1e4, 1e4, width=32, allow_nan=False),
    )
)
def test_depth_sort_is_the_exact_stable_order_of_the_depths(depths):
    """The radix sort orders the float32 depths exactly: numpy's stable argsort."""
    from curvisplat.splatting import _sort

    none = np.empty(0, dtype=np.int32)
    order = _sort.radix_argsort(depths, _sort.sort_buffers(depths.size), none).copy()
    assert np.array_equal(order, np.argsort(depths, kind="stable"))


@settings(max_examples=40, deadline=None)
@given(
    hnp.arrays(np.float32, st.integers(1, 2000), elements=st.floats(-10, 10, width=32)),
    st.integers(1, 9),
    st.randoms(use_true_random=False),
)
def test_layered_depth_sort_is_layer_major_and_restricts_to_each_layer(depths, layers, rnd):
    """With layers the order is layer-major, and within a layer it is the depth order of
    that layer's depths alone (the order a machine holding only that region computes)."""
    from curvisplat.splatting import _sort

    layer = np.array([rnd.randrange(layers) for _ in range(depths.size)], dtype=np.int32)
    order = _sort.radix_argsort(depths, _sort.sort_buffers(depths.size), layer).copy()
    assert np.array_equal(order, np.lexsort((np.arange(depths.size), depths, layer)))
    none = np.empty(0, dtype=np.int32)
    for r in range(layers):
        mine = np.nonzero(layer == r)[0]
        alone = _sort.radix_argsort(depths[mine], _sort.sort_buffers(mine.size), none)
        assert np.array_equal(order[layer[order] == r], mine[alone])


@pytest.mark.parametrize("sigma", [0.6, 1.7])
def test_image_filter_matches_the_direct_2d_filter(sigma):
    from curvisplat.splatting.reference import post_filter_reference
    from curvisplat.splatting.renderer import post_filter

    rng = np.random.default_rng(3)
    image = rng.random((37, 70, 4)).astype(np.float32)
    near = rng.random((37, 70)).astype(np.float32)
    far = np.where(rng.random((37, 70)) < 0.7, 2.0, -2.0).astype(np.float32)  # 70 % live
    live = near <= far
    fast = post_filter(image, (near, far), sigma)
    np.testing.assert_allclose(fast, post_filter_reference(image, live, sigma), atol=1e-5)
    assert np.all(fast[~live] == 0)


def test_image_filter_keeps_a_constant_and_spreads_a_point_as_its_gaussian():
    from curvisplat.splatting.renderer import post_filter

    sigma = 0.6
    live = np.zeros((20, 30), dtype=bool)
    live[3:17, 4:25] = True
    near = np.where(live, 0.0, 1.0).astype(np.float32)
    far = np.zeros_like(near)
    const = np.where(live[..., None], np.float32(0.3), np.float32(0.9)) * np.ones(4, np.float32)
    out = post_filter(const.astype(np.float32), (near, far), sigma)
    np.testing.assert_allclose(out[live], 0.3, atol=1e-6)  # no bleeding in from outside
    assert np.all(out[~live] == 0)
    point = np.zeros((20, 30, 4), np.float32)
    point[10, 14] = 1.0
    out = post_filter(point, (near, far), sigma)[..., 3]
    g = np.exp(-0.5 * (np.arange(-2, 3) / sigma) ** 2)
    expected = np.outer(g, g) / g.sum() ** 2  # every neighbour's window is all live
    np.testing.assert_allclose(out[8:13, 12:17], expected, rtol=1e-5)
    assert out.sum() == pytest.approx(1.0, abs=1e-5)


def test_warm_up_compiles_what_a_real_frame_uses():
    """The warm-up process (run here in-process) must compile each renderer kernel with
    the argument types of a real resampled set's frame, or the first real frame would
    compile them again."""
    from curvisplat.splatting import _bin, _filter, _hull, _project, _raster, _sort
    from curvisplat.splatting.warmup import warm_up, warm_up_filter

    kernels = [
        _project.project, _sort.radix_argsort, _bin.bin_tiles, _hull.hull_depth,
        _raster._rasterise_gauss,
    ]  # fmt: skip
    warm_up(image_filter=False)  # as the command line's helper process
    before = [set(f.signatures) for f in kernels]
    assert all(before)
    g = curved_grid()
    x = g.points[..., 0]
    splats = cs.resample(g, (x - x.min()) / np.ptp(x), lam=0.6)
    cam = cs.Camera.orbit(g.bounds, 200, 150, azimuth=30, elevation=20)
    assert np.any(cs.render(splats, cam)[..., 3] > 0)
    assert [set(f.signatures) for f in kernels] == before
    # and the image filter, which the default frame does not use, when asked for
    filters = [_filter.live_pixels, _filter.post_filter]
    warm_up_filter()
    before = [set(f.signatures) for f in filters]
    cs.render(splats, cam, options=cs.RenderOptions(postfilter=0.6))
    assert [set(f.signatures) for f in filters] == before


def test_the_rasterisers_erf_is_within_2e6_of_math_erf():
    import math

    from numba import vectorize

    from curvisplat.splatting._simd import erf32

    f = vectorize(["float32(float32)"])(erf32.py_func)
    x = np.linspace(-9.0, 9.0, 36001, dtype=np.float32)
    exact = np.array([math.erf(float(v)) for v in x])
    assert np.abs(f(x) - exact).max() < 2e-6
    assert f(np.float32(0.0)) == 0.0 and f(np.float32(9.0)) == 1.0


def test_the_rasterisers_alpha_series_are_within_4e7_of_expm1():
    from numba import vectorize

    from curvisplat.splatting._simd import SMALL_OD, alpha_of, alpha_small

    def worst(fn, x):
        f = vectorize(["float32(float32)"])(fn.py_func)
        exact = -np.expm1(-x.astype(np.float64))
        return float(np.max(np.abs(f(x) - exact) / exact))

    small = np.concatenate([np.geomspace(1e-12, SMALL_OD, 5000), np.linspace(1e-3, SMALL_OD, 5001)])
    assert worst(alpha_small, small.astype(np.float32)) < 2e-7
    x = np.concatenate([np.geomspace(1e-12, 1.0, 5000), np.linspace(1e-3, 30.0, 5001)])
    assert worst(alpha_of, x.astype(np.float32)) < 4e-7


def test_the_rasterisers_gaussian_footprint_is_within_4e7_of_exp():
    from numba import vectorize

    from curvisplat.splatting import _simd as k

    f = vectorize(["float32(float32)"])(k.fp_gauss.py_func)
    q = np.linspace(0.0, 1.0, 100001, dtype=np.float32)
    exact = k.GAUSS_PEAK * np.exp(-k.GAUSS_K * q.astype(np.float64))
    assert np.max(np.abs(f(q) - exact) / exact) < 4e-7


def test_splat_records_sit_on_cache_lines():
    from curvisplat.splatting import _layout as k

    for n in (1, 7, 1000):
        rec = k.records(n)
        assert rec.shape == (n, k.RECORD) and rec.dtype == np.float32
        assert rec.flags.c_contiguous and rec.ctypes.data % 64 == 0
        assert rec.strides[0] == 64


@functools.cache
def _box_round_trip():
    from numba import njit

    from curvisplat.splatting import _layout as k

    @njit
    def round_trip(rec, x0, x1, y0, y1):
        words = rec.view(np.int32)
        words[0, k.R_BOX_X] = x0 | (x1 << 16)
        words[0, k.R_BOX_Y] = y0 | (y1 << 16)
        return k.box(words, 0)

    return round_trip


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 32767), st.integers(0, 32767), st.integers(0, 32767), st.integers(0, 32767))
def test_a_records_box_packs_and_unpacks_exactly(x0, x1, y0, y1):
    """The box of any image the camera allows (up to 32768 pixels a side) survives its
    packing into two int32 words."""
    from curvisplat.splatting import _layout as k

    assert _box_round_trip()(k.records(1), x0, x1, y0, y1) == (x0, x1, y0, y1)
