"""The viewer in a real browser: ``curvisplat view`` started on a free loopback port,
driven by Playwright in Debian's Chromium. Skipped, with the reason, where either is
missing; CI installs both."""

from __future__ import annotations

import json
from pathlib import Path

import browser
import numpy as np
import pytest

pytestmark = [pytest.mark.slow, pytest.mark.skipif(browser.skip_reason() is not None,
                                                   reason=str(browser.skip_reason()))]  # fmt: skip


@pytest.fixture(scope="module")
def viewer(tmp_path_factory):
    proc = browser.ViewerProcess([], cache_dir=tmp_path_factory.mktemp("viewcache"))
    yield proc
    proc.stop()


@pytest.fixture
def page(viewer):
    """A page on the viewer, its view and transfer function back at their defaults (the
    server keeps what earlier tests changed)."""
    with browser.chromium() as page:
        page.goto(viewer.url)
        browser.wait_frames(page, 0, timeout_ms=60_000)
        _set(page, "field", "density")
        _set(page, "shade", False)
        page.wait_for_timeout(200)
        lo, hi = _state(page, "scalar_range")
        _set(page, "opacity_nodes", [[lo, 0.0], [hi, 0.5]])
        page.evaluate("window.trame.trigger('view', ['reset'])")
        page.wait_for_timeout(200)
        browser.wait_still(page)
        yield page


def _state(page, key):
    return page.evaluate(f"window.trame.state.get({json.dumps(key)})")


def _set(page, key, value):
    page.evaluate(f"window.trame.state.set({json.dumps(key)}, {json.dumps(value)})")


def test_listens_on_loopback_only(viewer):
    # /proc/net/tcp lists listening sockets (state 0A) with their local address in hex
    port = f"{viewer.port:04X}"
    addresses = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            local, state = row.split()[1], row.split()[3]
            if state == "0A" and local.endswith(":" + port):
                addresses.append(local.split(":")[0])
    if not addresses:
        pytest.skip("cannot read the listening sockets (/proc/net/tcp)")
    loopback = {"0100007F", "00000000000000000000000001000000"}
    assert set(addresses) <= loopback, addresses


def test_page_shows_a_frame_of_the_data(page, tmp_path):
    import os

    # the README's picture of the viewer is this page (CURVISPLAT_VIEWER_SHOT=docs/viewer.png)
    page.screenshot(path=os.environ.get("CURVISPLAT_VIEWER_SHOT") or tmp_path / "viewer.png")
    pixels = browser.view_pixels(page)
    assert pixels.shape[0] > 100 and pixels.shape[1] > 100
    lit = (pixels.max(axis=2) > 30).mean()
    assert 0.05 < lit < 0.95  # the fin over a black background, not a blank or full image
    assert _state(page, "frame_kind") == "still"


def test_drag_changes_the_image_and_the_camera(page):
    before = browser.view_pixels(page).astype(int)
    camera = _state(page, "camera")
    frames = _state(page, "frames")
    box = browser.area_box(page)
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    for i in range(1, 16):
        page.mouse.move(x + 6 * i, y + 2 * i)
        page.wait_for_timeout(20)
    page.mouse.up()
    browser.wait_frames(page, frames + 1)
    browser.wait_still(page)
    after = browser.view_pixels(page).astype(int)
    assert _state(page, "camera")["view_matrix"] != camera["view_matrix"]
    assert np.abs(after - before).mean() > 2.0


def test_wheel_zooms_and_axis_views_work(page):
    camera = _state(page, "camera")
    box = browser.area_box(page)
    page.mouse.move(box["x"] + 50, box["y"] + 50)
    page.mouse.wheel(0, -300)
    page.wait_for_timeout(400)
    browser.wait_still(page)
    zoomed = _state(page, "camera")
    assert zoomed["projection_matrix"][0][0] > camera["projection_matrix"][0][0]  # closer
    page.locator(".view-pz").click()
    page.wait_for_timeout(300)
    browser.wait_still(page)
    top = np.array(_state(page, "camera")["view_matrix"])
    assert np.allclose(top[2, :3], [0, 0, 1], atol=1e-9)  # looking down -z


def test_the_shading_switch_changes_the_image(page):
    before = browser.view_pixels(page).astype(int)
    frames = _state(page, "frames")
    page.locator(".shade-switch input").check()
    browser.wait_frames(page, frames)  # the shaded frame, not the still one before it
    browser.wait_still(page)
    assert _state(page, "shade") is True
    assert np.abs(browser.view_pixels(page).astype(int) - before).mean() > 0.5
    _set(page, "shade", False)
    page.wait_for_timeout(300)
    browser.wait_still(page)


def test_opacity_edit_changes_the_image(page):
    before = browser.view_pixels(page).astype(int)
    frames = _state(page, "frames")
    lo, hi = _state(page, "scalar_range")
    _set(page, "opacity_nodes", [[lo, 0.0], [0.5 * (lo + hi), 0.0], [hi, 1.0]])
    browser.wait_frames(page, frames)
    browser.wait_still(page)
    after = browser.view_pixels(page).astype(int)
    assert np.abs(after - before).mean() > 2.0


def test_field_switch_revalues_without_resampling(page):
    fields = _state(page, "fields")
    assert "pressure" in fields and "density" in fields
    n = _state(page, "n_points")
    before = browser.view_pixels(page).astype(int)
    frames = _state(page, "frames")
    _set(page, "field", "pressure")
    browser.wait_frames(page, frames)
    browser.wait_still(page)
    assert _state(page, "n_points") == n
    assert _state(page, "field") == "pressure"
    lo, _ = _state(page, "scalar_range")
    assert _state(page, "color_nodes")[0][0] == pytest.approx(lo)
    assert np.abs(browser.view_pixels(page).astype(int) - before).mean() > 1.0


def test_saved_screenshot_matches_a_direct_render(page, viewer, tmp_path, monkeypatch):
    from curvisplat.cli import main
    from curvisplat.compare import compare_images, load_rgba

    # turn the view a little first, so the saved camera is not the default one
    box = browser.area_box(page)
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x - 60, y + 30, steps=6)
    page.mouse.up()
    browser.wait_still(page)
    _set(page, "shot_width", 384)
    _set(page, "shot_height", 288)
    files = {}
    for name, cls in (("png", "save-screenshot"), ("camera", "save-camera"), ("tf", "save-tf")):
        with page.expect_download() as info:
            page.locator(f".{cls}").click()
        path = tmp_path / info.value.suggested_filename
        info.value.save_as(path)
        files[name] = path
    camera = json.loads(files["camera"].read_text())
    assert (camera["width"], camera["height"]) == (384, 288)
    monkeypatch.setenv("CURVISPLAT_CACHE_DIR", str(viewer.cache_dir))
    direct = tmp_path / "direct.png"
    assert main(["render", "--camera", str(files["camera"]), "--tf", str(files["tf"]),
                 "-o", str(direct), "--quiet"]) == 0  # fmt: skip
    result = compare_images(load_rgba(files["png"]), load_rgba(direct), background="black")
    assert result["psnr"] >= 40.0, result


def test_malformed_messages_leave_the_server_up(page, viewer):
    frames = _state(page, "frames")
    bad = [
        "window.trame.trigger('set_camera', [{width: 10, height: 10, view_matrix: [[NaN]],"
        " projection_matrix: 3}])",
        "window.trame.trigger('set_camera', ['junk'])",
        "window.trame.trigger('view', ['sideways'])",
        "window.trame.trigger('screenshot', [0, 10])",
        "window.trame.trigger('screenshot', [100000, 10])",
        "window.trame.trigger('camera_file', [NaN, 10])",
    ]
    for js in bad:
        page.evaluate(f"(async () => {{ try {{ await {js} }} catch (e) {{}} }})()")
    _set(page, "field", "no-such-field")
    _set(page, "opacity_nodes", [[0, 2.0]])
    _set(page, "opacity_nodes", "junk")
    _set(page, "color_nodes", [[0, [0, "x", 0]]])
    _set(page, "unit_distance", "-1")
    _set(page, "visible_blocks", [7])
    _set(page, "background", "purple")
    page.wait_for_timeout(500)
    assert viewer.alive()
    assert "rejected" in viewer.output
    assert _state(page, "field") == "density" or _state(page, "field") in _state(page, "fields")
    # the view still answers the mouse
    box = browser.area_box(page)
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    frames = _state(page, "frames")
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 40, y, steps=4)
    page.mouse.up()
    browser.wait_frames(page, frames)


def test_view_in_a_running_event_loop_serves_the_page_inline(fin_splats):
    """What Jupyter does: with the kernel's event loop running, cs.view starts the server
    in the background and returns the layout, whose cell output is an iframe of it."""
    import asyncio
    import threading

    import curvisplat as cs

    ready, stop, out = threading.Event(), threading.Event(), {}

    def kernel():
        async def cell():
            layout = cs.view(fin_splats)
            await layout.ready
            out["url"] = f"http://127.0.0.1:{layout.server.port}/"
            out["html"] = layout._jupyter_content()
            ready.set()
            while not stop.is_set():
                await asyncio.sleep(0.05)
            await layout.server.stop()

        asyncio.run(cell())

    thread = threading.Thread(target=kernel, daemon=True)
    thread.start()
    try:
        assert ready.wait(60)
        assert "<iframe" in out["html"] and str(out["url"].split(":")[-1].strip("/")) in out["html"]
        with browser.chromium() as page:
            page.goto(out["url"])
            browser.wait_frames(page, 0, timeout_ms=30_000)
            browser.wait_still(page)
            assert (browser.view_pixels(page).max(axis=2) > 30).mean() > 0.05
    finally:
        stop.set()
        thread.join(20)
    assert not thread.is_alive()


def test_a_time_series_steps_and_plays(tmp_path_factory, blunt_fin):
    from dataclasses import replace

    from test_series import bubble_density

    import curvisplat as cs

    folder = tmp_path_factory.mktemp("viewseries")
    qs = []
    for k in range(4):
        fields = {**blunt_fin.fields, "density": bubble_density(blunt_fin, k)}
        cs.write_plot3d(folder / "fin.xyz", replace(blunt_fin, fields=fields),
                        q=folder / f"sol_{k + 1}.q")  # fmt: skip
        qs.append(str(folder / f"sol_{k + 1}.q"))
    proc = browser.ViewerProcess([str(folder / "fin.xyz"), "--q", *qs], cache_dir=folder / "c")
    try:
        with browser.chromium() as page:
            page.goto(proc.url)
            browser.wait_frames(page, 0, timeout_ms=60_000)
            browser.wait_still(page)
            assert _state(page, "n_steps") == 4 and _state(page, "step") == 0
            lo, hi = _state(page, "scalar_range")
            first = browser.view_pixels(page).astype(int)
            frames = _state(page, "frames")
            _set(page, "step", 3)
            browser.wait_frames(page, frames)  # the new step's frame, not the last still
            browser.wait_still(page)
            assert _state(page, "scalar_range") == [lo, hi]  # the series' range, fixed
            assert np.abs(browser.view_pixels(page).astype(int) - first).mean() > 0.5
            _set(page, "step", 9)  # out of range: refused
            page.wait_for_timeout(300)
            assert _state(page, "step") == 3
            page.locator(".play-button").click()
            seen = set()
            for _ in range(30):
                page.wait_for_timeout(100)
                seen.add(_state(page, "step"))
            page.locator(".play-button").click()
            assert len(seen) >= 3  # it played through the steps
            assert proc.alive()
    finally:
        proc.stop()
