"""The hierarchical order: every level a coarser Poisson set that covers the volume,
prefixes as sets of their own, and budget renders against the full render."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import brute_force_violations, curved_grid

import curvisplat as cs
from curvisplat.sampling import hierarchical_order
from curvisplat.sampling.levels import LEVEL_FACTOR
from curvisplat.splatting import SplatRenderer


@pytest.fixture(scope="module")
def shell():
    g = curved_grid((17, 13, 9))
    g = g.with_fields(density=g.points[..., 0] + 0.3 * g.points[..., 2] ** 2)
    return g, cs.resample(g, "density", lam=1.2)


def level_set(splats: cs.SplatSet, level: int) -> cs.SplatSet:
    """The points of ``level`` and coarser, in acceptance order, extents grown by
    LEVEL_FACTOR**level (what the order claims each level is)."""
    size = splats.meta["levels"][level]
    keep = np.sort(splats.prefix_order()[:size])
    n = splats.n_spheres
    sph, ell = keep[keep < n], keep[keep >= n] - n
    f = LEVEL_FACTOR**level
    return cs.SplatSet(
        splats.sphere_centers[sph], splats.sphere_radii[sph] * f, splats.sphere_values[sph],
        splats.ellipsoid_centers[ell], splats.ellipsoid_axes[ell] * f,
        splats.ellipsoid_values[ell], sphere_rank=splats.sphere_rank[sph],
        ellipsoid_rank=splats.ellipsoid_rank[ell],
    )  # fmt: skip


def test_every_level_is_a_poisson_set_of_its_grown_extents(shell):
    _, splats = shell
    sizes = splats.meta["levels"]
    assert len(sizes) >= 3 and sizes[0] == splats.n_points
    for lv in range(1, len(sizes)):
        assert sizes[lv] <= 0.6 * sizes[lv - 1]  # each level at most about half the last
        coarse = level_set(splats, lv)
        assert brute_force_violations(coarse) == 0
        # and it is tight: the same points with extents grown a step more are not
        grown = level_set(splats, lv)
        bigger = cs.SplatSet(
            grown.sphere_centers, grown.sphere_radii * 1.3, grown.sphere_values,
            grown.ellipsoid_centers, grown.ellipsoid_axes * 1.3, grown.ellipsoid_values,
            sphere_rank=grown.sphere_rank, ellipsoid_rank=grown.ellipsoid_rank,
        )  # fmt: skip
        assert brute_force_violations(bigger) > 0


def test_every_level_covers_the_volume_with_its_extents_a_little_grown(shell):
    grid, splats = shell
    for lv in range(1, len(splats.meta["levels"])):
        s = level_set(splats, lv)
        wider = cs.SplatSet(
            s.sphere_centers, s.sphere_radii * 1.3, s.sphere_values,
            s.ellipsoid_centers, s.ellipsoid_axes * 1.3, s.ellipsoid_values,
        )  # fmt: skip
        assert wider.coverage(grid, n=20_000) >= 0.995


def test_the_order_is_a_seeded_permutation(shell):
    grid, splats = shell
    order = splats.prefix_order()
    np.testing.assert_array_equal(np.sort(order), np.arange(splats.n_points))
    again = cs.resample(grid, "density", lam=1.2)
    np.testing.assert_array_equal(again.prefix_order(), order)
    other = hierarchical_order(splats, seed=5).prefix_order()
    assert not np.array_equal(other, order)
    sizes = splats.meta["levels"]  # the levels do not depend on the seed
    np.testing.assert_array_equal(np.sort(other[: sizes[1]]), np.sort(order[: sizes[1]]))


def test_a_prefix_is_a_set_with_grown_kernels(shell, tmp_path):
    _, splats = shell
    n = splats.n_points // 5
    p = splats.prefix(n)
    assert p.n_points == n
    grow = (splats.n_points / n) ** (1 / 3)
    first = np.sort(splats.prefix_order()[:n])
    radii = np.concatenate(
        [splats.sphere_radii, np.linalg.norm(splats.ellipsoid_axes[:, 0], axis=1)]
    )
    np.testing.assert_allclose(
        np.concatenate([p.sphere_radii, np.linalg.norm(p.ellipsoid_axes[:, 0], axis=1)]),
        radii[first] * grow, rtol=1e-6,
    )  # fmt: skip
    np.testing.assert_allclose(p.weights(), splats.weights()[first] * grow**3, rtol=1e-6)
    assert splats.prefix(splats.n_points) is splats
    for bad in (0, splats.n_points + 1, 2.5, True):
        with pytest.raises(cs.ParameterError):
            splats.prefix(bad)
    plain = cs.resample(shell[0], "density", lam=1.2, hierarchy=False)
    assert plain.prefix_order() is None
    with pytest.raises(cs.ParameterError, match="hierarchical order"):
        plain.prefix(10)
    splats.save(tmp_path / "s.npz")
    back = cs.SplatSet.load(tmp_path / "s.npz")
    np.testing.assert_array_equal(back.prefix_order(), splats.prefix_order())
    assert back.meta["levels"] == splats.meta["levels"]


VIEWS = [(-110, 55, False), (160, -25, True)]


@pytest.mark.parametrize("az, el, persp", VIEWS)
def test_an_eighth_of_the_points_stays_close_to_the_full_render(fin_splats, az, el, persp):
    """Measured at 512 x 512 (bench_budget.py): 48-52 dB over black, 44-48 over white."""
    r = SplatRenderer(fin_splats)
    cam = cs.Camera.orbit(
        fin_splats.meta["bounds"], 128, 128, azimuth=az, elevation=el, perspective=persp
    )
    full = r.render(cam)
    coarse = r.render(cam, budget=fin_splats.n_points // 8)
    assert r.timings.visible == fin_splats.n_points // 8
    mse = np.mean((full - coarse) ** 2, axis=(0, 1))
    assert 10 * np.log10(1 / mse[:3].mean()) >= 40
    white = np.mean(((full[..., :3] - full[..., 3:]) - (coarse[..., :3] - coarse[..., 3:])) ** 2)
    assert 10 * np.log10(1 / white) >= 38


def test_a_budget_at_or_above_the_size_is_the_full_render_and_a_bad_one_is_refused(fin_splats):
    r = SplatRenderer(fin_splats)
    cam = cs.Camera.orbit(fin_splats.meta["bounds"], 48, 40)
    np.testing.assert_array_equal(r.render(cam, budget=fin_splats.n_points), r.render(cam))
    for bad in (0, -3, 1.5, True):
        with pytest.raises(cs.ParameterError, match="budget"):
            r.render(cam, budget=bad)


def test_a_budget_renderer_follows_the_transfer_function(fin_splats):
    cam = cs.Camera.orbit(fin_splats.meta["bounds"], 48, 40)
    tf = cs.TransferFunction.from_colormap("viridis")
    r = SplatRenderer(fin_splats)
    r.render(cam, budget=5000)
    r.set_transfer_function(tf)
    np.testing.assert_array_equal(
        r.render(cam, budget=5000), SplatRenderer(fin_splats, tf).render(cam, budget=5000)
    )


def test_a_budget_frame_is_drawn_at_the_size_its_level_resolves(fin_splats):
    """At 1/8 of the points the kernels are twice as wide: the frame is the prefix drawn
    at half the size and scaled up; with budget_resolution="full", at the full size."""
    from curvisplat.splatting import RenderOptions
    from curvisplat.splatting._filter import upsample

    cam = cs.Camera.orbit(fin_splats.meta["bounds"], 96, 64)
    n = fin_splats.n_points // 8
    coarse = SplatRenderer(fin_splats.prefix(n))
    expect = np.empty((64, 96, 4), dtype=np.float32)
    shrink = (fin_splats.n_points / n) ** (1 / 3)
    small = coarse.render(cam.with_size(round(96 / shrink), round(64 / shrink)))
    assert small.shape == (32, 48, 4)
    upsample(small, expect)
    r = SplatRenderer(fin_splats)
    np.testing.assert_array_equal(r.render(cam, budget=n), expect)
    assert r.timings.upsample > 0
    full = SplatRenderer(fin_splats, options=RenderOptions(budget_resolution="full"))
    np.testing.assert_array_equal(full.render(cam, budget=n), coarse.render(cam))
    with pytest.raises(cs.ParameterError, match="budget_resolution"):
        RenderOptions(budget_resolution="half")


@pytest.mark.parametrize("shape, big", [((5, 7), (20, 21)), ((1, 3), (4, 9)), ((6, 6), (6, 6))])
def test_upsampling_reproduces_a_linear_image_between_pixel_centres(shape, big):
    """Bilinear scaling is exact for an image linear in x and y: each pixel centre gets
    the value at its place in the smaller image (clamped to the outer pixel centres)."""
    from curvisplat.splatting._filter import upsample

    h, w = shape
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    planes = [1.0 + 0.5 * x - 0.25 * y, 2.0 * y, 0.125 * x, np.full((h, w), 0.75)]
    src = np.stack(planes, axis=-1).astype(np.float32)
    dst = np.empty((*big, 4), dtype=np.float32)
    upsample(src, dst)
    sy = np.clip((np.arange(big[0]) + 0.5) * h / big[0] - 0.5, 0, h - 1)[:, None]
    sx = np.clip((np.arange(big[1]) + 0.5) * w / big[1] - 0.5, 0, w - 1)[None, :]
    sx, sy = np.broadcast_to(sx, big), np.broadcast_to(sy, big)
    want = np.stack([1.0 + 0.5 * sx - 0.25 * sy, 2.0 * sy, 0.125 * sx, np.full(big, 0.75)], -1)
    np.testing.assert_allclose(dst, want, atol=1e-5)


def test_the_sets_extents_a_piece_at_a_time_are_its_axes_own(fin_splats):
    """The hierarchical order reads a set's unit-ball maps, bounding radii and half widths
    a piece at a time (no whole (N, 3, 3) axes): the very rows the axes give, and the
    same levels."""
    from curvisplat.geometry.extents import bounding_radii, unit_ball_maps
    from curvisplat.sampling import levels

    splats = fin_splats
    assert splats.n_spheres > 1000 and splats.n_ellipsoids > 1000
    minv, rb, half = levels._set_extents(splats, step=999)  # pieces across both kinds
    axes = splats.axes()
    np.testing.assert_array_equal(minv, unit_ball_maps(axes))
    np.testing.assert_array_equal(rb, bounding_radii(axes))
    np.testing.assert_array_equal(half, np.sqrt(np.einsum("nab,nab->nb", axes, axes)))
    want = levels.point_levels(splats.centers(), axes, splats.order())
    got = levels._levels_of(splats.centers(), minv, rb, half, splats.order())
    np.testing.assert_array_equal(got, want)
    assert got.max() >= 2


def test_the_prefix_ranks_sort_by_level_then_by_the_seeded_key():
    """Coarsest level first, within a level by each point's seeded random key: the
    ranks of lexsort((key, -level)), made by a stable sort of the levels."""
    from curvisplat.sampling.levels import prefix_ranks

    rng = np.random.default_rng(3)
    for n in (0, 1, 2, 17, 5000):
        level = rng.integers(0, 6, n).astype(np.int8)
        for seed in (0, 9):
            key = np.random.default_rng([seed, 0x1E7E15]).permutation(n)
            order = np.lexsort((key, -level.astype(np.int64)))
            want = np.empty(n, dtype=np.int64)
            want[order] = np.arange(n)
            np.testing.assert_array_equal(prefix_ranks(level, seed), want)


@pytest.mark.parametrize(("chunks", "slabs"), [(1, False), (None, False), (1, True), (None, True)])
def test_a_level_is_the_greedy_selection_of_a_brute_force(chunks, slabs, monkeypatch):
    """The hashed selection keeps exactly the candidates a brute force over all pairs
    keeps: in order, each unless its centre lies in the grown extent of one kept before
    it. Extents of mixed sizes and shapes (thin, tilted, big) land on several hash
    levels; a pool of one chunk runs out and is grown again. In slabs (a big level's),
    the order is the even slabs' candidates, then the odd slabs' (each slab's in their
    own order), whatever the threads."""
    import numba

    from curvisplat.geometry.extents import bounding_radii, unit_ball_maps
    from curvisplat.sampling import _levels, levels

    if slabs:
        monkeypatch.setattr(levels, "SLABS_FROM", 100)
    rng = np.random.default_rng(5)
    n = 1500
    centers = rng.random((n, 3)) * [1.0, 3.0, 0.5] - 0.3
    q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    scale = np.exp(rng.uniform(np.log(0.004), np.log(0.15), (n, 3)))
    axes = q * scale[:, :, None]  # rows: the semi-axes
    minv, rb = unit_ball_maps(axes), bounding_radii(axes)
    half = np.sqrt(np.einsum("nab,nab->nb", axes, axes))
    candidates = rng.permutation(n).astype(np.int64)
    for factor in (1.0, LEVEL_FACTOR, LEVEL_FACTOR**3):
        grown = np.ascontiguousarray(half * factor)
        got = levels._select(candidates, centers, minv, rb, grown, factor, chunks)
        before = numba.get_num_threads()
        try:
            numba.set_num_threads(1)
            assert np.array_equal(levels._select(candidates, centers, minv, rb, grown, factor), got)
        finally:
            numba.set_num_threads(before)
        order = np.arange(n)  # the positions in the order the selection goes through them
        by_slab, starts = _levels.slab_order(candidates, centers, rb, factor, levels.MOST_SLABS)
        if slabs and factor < 2.0:
            assert starts.size - 1 >= 4  # (slabs indeed)
        if slabs and starts.size > 2:
            parts = [by_slab[starts[t] : starts[t + 1]] for t in range(starts.size - 1)]
            order = np.concatenate(parts[0::2] + parts[1::2])
        want = np.zeros(n, dtype=bool)
        kept: list[int] = []
        for i in order:
            p = candidates[i]
            if kept:
                u = np.einsum("kab,kb->ka", minv[kept], centers[p] - centers[kept])
                if (np.einsum("ka,ka->k", u, u) < factor**2).any():
                    continue
            want[i] = True
            kept.append(p)
        assert 50 < want.sum() < n
        np.testing.assert_array_equal(got, want)
