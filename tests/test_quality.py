"""Image quality regression: the splatter against the ray caster on the blunt fin, 64 x 64.

Thresholds sit a little under what is measured here (default 42.7 and 47.9 dB, SSIM
0.994 and 0.998; without weights and clipping at the grid 33.0-33.7 dB; the paper's
method 27.6-28.7 dB), so a regression fails.
"""

from __future__ import annotations

import pytest

import curvisplat as cs
from curvisplat.compare import metrics


@pytest.fixture(scope="module")
def fin_and_splats(blunt_fin, fin_splats):
    return blunt_fin, fin_splats


VIEWS = [(-110, 55, False), (30, 20, True)]


def _truth_and_ours(grid, splats, az, el, persp, options=None):
    cam = cs.Camera.orbit(grid.bounds, 64, 64, azimuth=az, elevation=el, perspective=persp)
    truth = cs.raycast(grid, "density", cam)[..., :3].astype(float)
    return truth, cam, metrics(truth, cs.render(splats, cam)[..., :3].astype(float))


@pytest.mark.parametrize("az, el, persp", VIEWS)
def test_splatter_against_the_ray_caster(fin_and_splats, az, el, persp):
    grid, splats = fin_and_splats
    truth, cam, ours = _truth_and_ours(grid, splats, az, el, persp)
    plain = cs.RenderOptions(normalisation="mass", clip_to_grid=False)
    unweighted = metrics(truth, cs.render(splats, cam, options=plain)[..., :3].astype(float))
    assert ours["psnr"] >= 42.5 and ours["ssim"] >= 0.992
    assert ours["psnr"] >= unweighted["psnr"] + 9.0  # weights and clipping pay


@pytest.mark.slow
@pytest.mark.parametrize("az, el, persp", VIEWS)
def test_the_default_beats_the_papers_method(fin_and_splats, az, el, persp):
    grid, splats = fin_and_splats
    truth, cam, ours = _truth_and_ours(grid, splats, az, el, persp)
    paper = metrics(
        truth, cs.render(splats, cam, options=cs.RenderOptions.paper())[..., :3].astype(float)
    )
    assert paper["psnr"] >= 26.5
    assert ours["psnr"] >= paper["psnr"] + 14.0


def test_the_image_filter_brings_a_larger_unnormalised_image_closer(fin_and_splats):
    # at 128 x 128 the grid spans enough pixels for the filter to act (at 64 x 64 it is
    # all but off); measured: 44.01 -> 44.10 dB, SSIM 0.9909 -> 0.9913
    grid, splats = fin_and_splats
    cam = cs.Camera.orbit(grid.bounds, 128, 128, azimuth=-110, elevation=55)
    truth = cs.raycast(grid, "density", cam)[..., :3].astype(float)
    plain = cs.RenderOptions(ray_normalise=False)
    filtered = cs.RenderOptions(ray_normalise=False, postfilter=0.6)
    off = metrics(truth, cs.render(splats, cam, options=plain)[..., :3].astype(float))
    on = metrics(truth, cs.render(splats, cam, options=filtered)[..., :3].astype(float))
    assert on["psnr"] > off["psnr"] + 0.03 and on["ssim"] > off["ssim"]
    assert on["psnr"] >= 43.5 and on["ssim"] >= 0.99
    # ray normalisation takes out far more of the ripple than the filter did
    ours = metrics(truth, cs.render(splats, cam)[..., :3].astype(float))
    assert ours["psnr"] >= on["psnr"] + 8.0 and ours["ssim"] >= 0.999
