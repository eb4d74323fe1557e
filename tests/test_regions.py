"""Compositing in k-d tree regions: the tree, its front-to-back order (checked against
the rays themselves), and one process's regions against the regions' raw frames
composited apart, as a cluster does."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import curved_grid
from hypothesis import given, settings
from hypothesis import strategies as st

import curvisplat as cs
from curvisplat.splatting.regions import BINS, KdRegions, regions_of

BOUNDS = np.array([[0.0, 4.0], [-1.0, 1.0], [0.0, 2.5]])


def cloud(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = BOUNDS[:, 0], BOUNDS[:, 1]
    return (lo + (hi - lo) * rng.random((n, 3)) ** 2).astype(np.float32)  # uneven


def test_the_tree_halves_the_points_and_its_parts_give_the_same_tree():
    c = cloud(20_000, 1)
    tree = regions_of(c, BOUNDS, 8)
    sizes = np.bincount(tree.leaf_of(c), minlength=8)
    assert sizes.sum() == c.shape[0]
    # each split at a bin edge next to the median: leaves within a few bins' worth
    assert sizes.min() > 0.8 * c.shape[0] / 8 and sizes.max() < 1.2 * c.shape[0] / 8
    parts = np.array_split(c, 5)
    summed = KdRegions.build(BOUNDS, 8, lambda t, level: sum(t.node_histograms(p, level)
                                                             for p in parts))  # fmt: skip
    assert np.array_equal(summed.split, tree.split)
    assert np.array_equal(summed.axis, tree.axis)
    assert tree.axis[1] == 0  # the root splits the longest side
    assert 0 < tree.split[1] < BINS


@settings(max_examples=40, deadline=None)
@given(
    st.floats(0, 360), st.floats(-80, 80), st.booleans(), st.sampled_from([2, 4, 8, 16]),
    st.integers(0, 2**31 - 1),
)  # fmt: skip
def test_front_to_back_order_follows_every_ray(azimuth, elevation, perspective, n, seed):
    """Any two points on one ray inside the box: the nearer one's region comes first."""
    tree = regions_of(cloud(5000, 2), BOUNDS, n)
    cam = cs.Camera.orbit(BOUNDS.ravel(), 64, 64, azimuth=azimuth, elevation=elevation,
                          perspective=perspective)  # fmt: skip
    rank = tree.ranks(cam)
    assert np.array_equal(np.sort(tree.front_to_back(cam)), np.arange(n))
    rng = np.random.default_rng(seed)
    a = BOUNDS[:, 0] + np.ptp(BOUNDS, axis=1) * rng.random((4000, 3))
    forward = -cam.view_matrix[2, :3]
    ray = (a - cam.eye) if perspective else np.broadcast_to(forward, a.shape)
    ray = ray / np.linalg.norm(ray, axis=1)[:, None]
    b = a + rng.random((4000, 1)) * 3.0 * ray  # further along the same ray
    inside = np.all((b >= BOUNDS[:, 0]) & (b <= BOUNDS[:, 1]), axis=1)
    la, lb = tree.leaf_of(a[inside]), tree.leaf_of(b[inside])
    differ = la != lb
    assert np.all(rank[la[differ]] < rank[lb[differ]])


@pytest.fixture(scope="module")
def splats():
    g = curved_grid((14, 11, 9))
    x = g.points[..., 0]
    return cs.resample(g, (x - x.min()) / np.ptp(x) + 0.2 * g.points[..., 2], lam=0.6)


@pytest.mark.parametrize(
    ("postfilter", "unit"),
    [(0.0, None), (0.8, None), (0.0, 0.02)],
    ids=["thin", "filtered", "opaque"],
)
def test_regions_in_one_process_are_the_regions_composited_apart(splats, postfilter, unit):
    """The brute-force twin of a cluster's frame: each region's subset rendered raw on
    its own, composited front to back here; equal to one process's regions. With an
    opaque transfer function above all, the regions behind a pixel made opaque are left
    out of it in both (composited without that rule, the image differs)."""
    from curvisplat.splatting import _composite, _filter
    from curvisplat.splatting.renderer import filter_sigma, grid_hull, post_filter, ray_scale

    tf = cs.TransferFunction.from_colormap("magma", opacity=[(0.0, 0.05), (1.0, 0.95)],
                                           opacity_unit_distance=unit)  # fmt: skip
    options = cs.RenderOptions(regions=4, postfilter=postfilter)
    alone = cs.RenderOptions(regions=1)
    one = cs.SplatRenderer(splats, tf, options)
    hidden = 0
    for cam in (
        cs.Camera.orbit(splats.bounds.ravel(), 96, 80, azimuth=40, elevation=30),
        cs.Camera.orbit(splats.bounds.ravel(), 90, 90, azimuth=250, elevation=-35,
                        perspective=True),
    ):  # fmt: skip
        want = one.render(cam)
        assert np.any(want[..., 3] > 0.3)
        leaf = one.regions.leaf_of(splats.centers())  # each point of the set
        planes, boxes, offset = [], [], 0
        for r in one.regions.front_to_back(cam):
            raw = cs.SplatRenderer(splats.subset(np.nonzero(leaf == r)[0]), tf,
                                   alone).render_raw(cam)  # fmt: skip
            planes.append(raw.ravel())
            boxes.append((0, 0, raw.shape[0], raw.shape[1], offset))
            offset += raw.size
        hull, cut = grid_hull(one._boundary, cam)
        got, every = np.empty_like(want), np.empty_like(want)
        flat, boxes = np.concatenate(planes), np.array(boxes, dtype=np.int64)
        _composite.composite(flat, boxes, hull, ray_scale(cam, cut), np.float32(options.t_min),
                             got)  # fmt: skip
        _composite.composite(flat, boxes, hull, ray_scale(cam, cut), np.float32(-1), every)
        hidden += int(np.sum(np.abs(every - got).max(axis=-1) > 1e-5))
        sigma = filter_sigma(postfilter, _filter.live_pixels(hull.near, hull.far))
        if sigma > 0:
            got = post_filter(got, hull, sigma)
        assert np.abs(got - want).max() <= 1e-5
    assert hidden > (100 if unit is not None else 0)


def test_one_region_is_the_plain_frame_and_regions_stay_faithful(splats):
    cam = cs.Camera.orbit(splats.bounds.ravel(), 80, 64, azimuth=60, elevation=20)
    plain = cs.render(splats, cam, options=cs.RenderOptions(regions=1))
    eight = cs.render(splats, cam)
    assert np.array_equal(eight, cs.render(splats, cam, options=cs.RenderOptions(regions=8)))
    # the order changes near split planes, for a few pixels of a small opaque set (by
    # 1-3 %, depending on the sampling)
    assert 0 < np.abs(eight - plain).max() < 0.05
    assert np.abs(eight - plain).mean() < 1e-3
    assert cs.SplatRenderer(splats, options=cs.RenderOptions(order="axis")).regions is None
    with pytest.raises(cs.ParameterError, match="ascending"):
        splats.subset(np.array([3, 1]))


@pytest.mark.parametrize("pass_splats", [1, 60])
def test_a_frame_drawn_in_passes_is_the_frame_drawn_in_one(splats, pass_splats, monkeypatch):
    """A big set's frame is drawn a few regions a pass, the passes composited in a state
    image (:data:`renderer.PASS_SPLATS`): the same image as one pass of all the regions,
    with a transfer function that hides some splats, an opaque one, and the eye inside
    the grid (nothing cut at its boundary)."""
    from curvisplat.splatting import renderer

    assert splats.n_points > 4 * pass_splats
    half = cs.TransferFunction.from_colormap(
        "viridis", opacity=[(0.0, 0.0), (0.4, 0.0), (1.0, 0.9)], opacity_unit_distance=0.05
    )
    box = splats.bounds
    mid, size = box.mean(axis=1), np.ptp(box, axis=1)
    small = np.stack([mid - 0.02 * size, mid + 0.02 * size], axis=1)  # inside the grid
    inside = cs.Camera.orbit(small.ravel(), 48, 40, azimuth=20, perspective=True)
    cams = [
        cs.Camera.orbit(box.ravel(), 72, 60, azimuth=40, elevation=30),
        cs.Camera.orbit(box.ravel(), 64, 64, azimuth=230, elevation=-25, perspective=True),
        inside,
    ]
    one = cs.SplatRenderer(splats, half, cs.RenderOptions(regions=8))
    assert not renderer.grid_hull(one._boundary, inside)[1]  # nothing is cut
    want = [one.render(cam) for cam in cams]
    one.set_transfer_function(cs.TransferFunction.default())
    want += [one.render(cam) for cam in cams]
    monkeypatch.setattr(renderer, "PASS_SPLATS", pass_splats)
    many = cs.SplatRenderer(splats, half, cs.RenderOptions(regions=8))
    assert len(many._passes(cams[0], False)) > 1
    got = [many.render(cam) for cam in cams]
    many.set_transfer_function(cs.TransferFunction.default())
    got += [many.render(cam) for cam in cams]
    assert min(w[..., 3].max() for w in want) > 0.2
    for a, b in zip(want, got, strict=True):
        np.testing.assert_allclose(b, a, atol=2e-6)
