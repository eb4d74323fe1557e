"""The viewer without a browser: camera navigation (geometry with known answers), the
session's checks of client messages, the frame stream's event handling and timing, and
the command line's errors before any server starts."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import curvisplat as cs
from curvisplat.cli import main
from curvisplat.viewer.navigation import AXIS_VIEWS, Navigator
from curvisplat.viewer.session import ViewerMessageError, ViewerSession, check_size

BOX = np.array([0.0, 2.0, -1.0, 1.0, 0.0, 4.0])


def _centre_pixel(camera: cs.Camera, point) -> np.ndarray:
    clip = camera.projection_matrix @ camera.view_matrix @ np.append(point, 1.0)
    ndc = clip[:3] / clip[3]
    return np.array([(ndc[0] + 1) / 2 * camera.width, (1 - ndc[1]) / 2 * camera.height])


def test_reset_is_the_render_commands_default_view():
    nav = Navigator(BOX)
    ours = nav.camera(300, 200)
    theirs = cs.Camera.default_view(BOX, 300, 200)
    assert np.allclose(ours.view_matrix[:3, :3], theirs.view_matrix[:3, :3])
    # same magnification: x and y scales of the projections agree
    assert np.allclose(np.diag(ours.projection_matrix)[:2], np.diag(theirs.projection_matrix)[:2])
    assert np.allclose(_centre_pixel(ours, [1, 0, 2]), [150, 100])


@settings(max_examples=60, deadline=None)
@given(st.floats(-500, 500), st.floats(-500, 500), st.floats(-500, 500), st.floats(-500, 500))
def test_orbit_keeps_the_centre_and_an_orthonormal_frame(dx, dy, px, py):
    nav = Navigator(BOX)
    nav.pan(px, py, 400, 300)
    centre = nav.centre.copy()
    nav.orbit(dx, dy, 300)
    assert np.allclose(nav.frame @ nav.frame.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(nav.frame) == pytest.approx(1.0)
    assert np.allclose(nav.centre, centre)
    # the centre stays at the middle of the image whatever the turn
    assert np.allclose(_centre_pixel(nav.camera(400, 300), centre), [200, 150], atol=1e-6)


def test_orbit_by_half_a_height_turns_ninety_degrees():
    nav = Navigator(BOX)
    back = nav.frame[2].copy()
    nav.orbit(150, 0, 300)  # ORBIT_DEGREES per height: 90 degrees for half of it
    assert nav.frame[2] @ back == pytest.approx(0.0, abs=1e-12)


def test_pan_moves_the_data_with_the_mouse():
    nav = Navigator(BOX)
    point = np.array([1.0, 0.0, 2.0])
    before = _centre_pixel(nav.camera(400, 300), point)
    nav.pan(37, 12, 400, 300)  # y up, as the events give it
    after = _centre_pixel(nav.camera(400, 300), point)
    assert np.allclose(after - before, [37, -12], atol=1e-6)  # rows grow downwards


def test_zoom_scales_the_image_about_its_centre():
    nav = Navigator(BOX)
    cam = nav.camera(200, 200)
    nav.wheel(-3)  # towards the user: closer
    closer = nav.camera(200, 200)
    assert closer.projection_matrix[0, 0] / cam.projection_matrix[0, 0] == pytest.approx(1.1**3)
    nav.drag_zoom(-1e9, 200)
    assert nav.zoom >= 1e-3


@pytest.mark.parametrize("name", list(AXIS_VIEWS))
def test_axis_views_look_along_their_axis(name):
    nav = Navigator(BOX)
    nav.axis_view(name)
    direction = np.array(AXIS_VIEWS[name][0]) / np.linalg.norm(AXIS_VIEWS[name][0])
    cam = nav.camera(100, 100)
    assert np.allclose(cam.view_matrix[2, :3], direction)  # the eye's back axis
    assert np.allclose(cam.eye, nav.centre + nav.distance * direction)


@pytest.mark.parametrize("perspective", [False, True])
def test_a_camera_file_round_trips_through_the_navigator(perspective):
    cam = cs.Camera.orbit(BOX, 320, 240, azimuth=40, elevation=-25, zoom=1.7,
                          perspective=perspective)  # fmt: skip
    nav = Navigator(BOX)
    nav.set_camera(cam)
    again = nav.camera(320, 240)
    assert np.allclose(again.view_matrix[:3, :3], cam.view_matrix[:3, :3], atol=1e-9)
    assert np.allclose(again.projection_matrix[:2, :2], cam.projection_matrix[:2, :2])
    point = np.array([1.5, 0.2, 3.0])
    assert np.allclose(_centre_pixel(again, point), _centre_pixel(cam, point), atol=1e-6)


def test_sizes_from_clients_are_checked():
    assert check_size(1, 8192) == (1, 8192)
    assert check_size(12.0, 3) == (12, 3)
    for bad in [(0, 10), (10, 8193), (float("nan"), 10), (10.5, 10), ("10", 10), (True, 10)]:
        with pytest.raises(ViewerMessageError):
            check_size(*bad)


@pytest.fixture(scope="module")
def session(blunt_fin, fin_splats):
    return ViewerSession(fin_splats, [blunt_fin])


def test_session_rejects_malformed_messages_and_keeps_its_state(session):
    tf, field, bg = session.tf, session.field, session.background
    nan_camera = {"width": 10, "height": 10, "view_matrix": [[float("nan")] * 4] * 4}
    nan_camera["projection_matrix"] = np.eye(4).tolist()
    bad = [
        (session.set_field, ("no-such-field",)),
        (session.set_field, (3,)),
        (session.set_transfer_function, ([[0, 0, 0, 0]], [[0, 1.5]])),
        (session.set_transfer_function, ("junk", [[0, 1]])),
        (session.set_transfer_function, ([[0, float("nan"), 0, 0]], [[0, 1]])),
        (session.set_transfer_function, ([[0, [0, "x", 0]]], [[0, 1]])),
        (session.set_transfer_function, ([], [[0, 1]])),
        (session.set_unit_distance, (-1.0,)),
        (session.set_unit_distance, (float("inf"),)),
        (session.set_background, ("purple",)),
        (session.set_visible_blocks, ([3],)),
        (session.set_visible_blocks, ([],)),
        (session.handle_view, ("sideways",)),
        (session.set_camera, ({"width": 10},)),
        (session.set_camera, (nan_camera,)),
        (session.screenshot, (0, 10)),
        (session.camera_file, (10, 9000)),
    ]
    for method, args in bad:
        with pytest.raises(ViewerMessageError):
            method(*args)
    assert session.tf is tf and session.field == field and session.background == bg


def test_editor_points_set_the_transfer_function(session):
    lo, hi = session.scalar_range
    session.set_transfer_function(
        [[hi, [1, 0, 0]], [lo, [0, 0, 1]]], [[lo, 0.0], [hi, 0.25]]
    )  # unsorted, the editor's (x, [r, g, b]) form
    assert np.allclose(session.tf.rgb_points[:, 0], [lo, hi])
    assert np.allclose(session.tf.colour([lo, hi]), [[0, 0, 1], [1, 0, 0]])
    doc = json.loads(session.tf_file())
    assert cs.TransferFunction.from_dict(doc).opacity([hi]) == pytest.approx([0.25])
    session.set_preset(cs.transfer.DEFAULT_COLORMAP)


def test_field_switch_revalues_the_same_points(session, blunt_fin):
    n = session.splats.n_points
    centres = session.splats.centers().copy()
    session.set_field("pressure")
    try:
        assert session.splats.n_points == n
        assert np.array_equal(session.splats.centers(), centres)
        p = blunt_fin.scalar("pressure")
        lo, hi = session.scalar_range
        assert (lo, hi) == (pytest.approx(p.min()), pytest.approx(p.max()))
        assert session.tf.rgb_points[0, 0] == pytest.approx(lo)
    finally:
        session.set_field("density")


def test_screenshot_is_rendered_at_its_size_and_equals_render(session, tmp_path):
    import io

    from PIL import Image

    session.navigator.reset()
    png = session.screenshot(64, 48)
    shot = np.asarray(Image.open(io.BytesIO(png)))
    assert shot.shape == (48, 64, 3)
    camera = cs.Camera.from_dict(json.loads(session.camera_file(64, 48)))
    tf = cs.TransferFunction.from_dict(json.loads(session.tf_file()))
    direct = cs.render(session.splats, camera, tf)
    assert np.array_equal(shot, cs.image.to_rgb8(direct, "black"))


def test_a_transfer_function_file_joins_the_presets(fin_splats, blunt_fin):
    lo, hi = fin_splats.meta["scalar_range"]
    tf = cs.TransferFunction(
        np.array([[lo, 1, 0, 0], [0.5 * (lo + hi), 0, 1, 0], [hi, 0, 0, 1]]),
        np.array([[lo, 0.0], [hi, 0.4]]),
    )
    s = ViewerSession(fin_splats, [blunt_fin], tf, tf_name="rgb")
    assert s.presets[-1] == "rgb" and s.preset == "rgb"
    assert np.allclose(s.tf.rgb_points, tf.rgb_points)
    s.set_preset("viridis")
    s.set_field("pressure")  # the file's colours spread over the new range
    s.set_preset("rgb")
    plo, phi = s.scalar_range
    assert np.allclose(s.tf.rgb_points[:, 0], [plo, 0.5 * (plo + phi), phi])
    assert np.allclose(s.tf.rgb_points[:, 1:], tf.rgb_points[:, 1:])
    with pytest.raises(ViewerMessageError):
        s.set_preset("no-such-map")


def test_shading_in_the_viewer(session, fin_splats):
    plain = session.render(64, 48).rgb.astype(int)
    session.set_shade(True)
    try:
        assert session.splats.gradients() is not None
        shaded = session.render(64, 48).rgb.astype(int)
        assert np.abs(shaded - plain).mean() > 0.5
        with pytest.raises(ViewerMessageError):
            session.set_shade("yes")
    finally:
        session.set_shade(False)
    assert np.array_equal(session.render(64, 48).rgb.astype(int), plain)
    bare = ViewerSession(fin_splats)  # a splat file alone: no grid for gradients
    with pytest.raises(ViewerMessageError, match="grid"):
        bare.set_shade(True)


def test_slow_frames_make_a_drag_coarser(session):
    session.full_ms, session.encode_ms = 1e3, 0.0
    plan = session.plan(100, 80, interactive=True)
    assert plan.budget == session.splats.n_points // 8 and plan.scale == 1.0
    session.full_ms = 1.0  # a fast frame mid-drag does not change the drag's level
    assert session.plan(100, 80, interactive=True).budget == plan.budget
    assert session.plan(100, 80).budget is None  # the still frame ends the drag
    assert session.plan(100, 80, interactive=True).budget is None
    session.plan(100, 80)
    session.full_ms, session.coarse_ms = 1e3, 1e3
    coarse = session.plan(100, 80, interactive=True)
    assert coarse.scale == 0.5 and (coarse.camera.width, coarse.camera.height) == (50, 40)
    session.plan(100, 80)
    session.full_ms = session.coarse_ms = None


class _Streamer:
    def __init__(self):
        self.pushed = []

    def push_content(self, name, meta, content):
        self.pushed.append((meta["type"], asyncio.get_running_loop().time(), content))


def test_stream_turns_a_drag_into_moving_frames_then_a_still_png(session):
    from curvisplat.viewer.stream import QUIET_S, FrameStream

    async def drag():
        stream = FrameStream(session, "area")
        streamer = _Streamer()
        stream.set_streamer(streamer)
        stream.update_size("page", {"w": 96, "h": 64})
        stream.start()
        await asyncio.sleep(0.5)
        first = len(streamer.pushed)
        frame0 = session.navigator.frame.copy()
        stream.on_interaction("page", {"type": "LeftButtonPress", "x": 10, "y": 10})
        for i in range(1, 6):
            stream.on_interaction("page", {"type": "MouseMove", "x": 10 + 8 * i, "y": 10})
            await asyncio.sleep(0.03)
        stream.on_interaction("page", {"type": "LeftButtonRelease", "x": 50, "y": 10})
        last_event = asyncio.get_running_loop().time()
        # malformed events are logged and dropped
        for bad in ({"type": "MouseMove"}, "junk", {"type": "MouseWheel", "spinY": "x"},
                    {"type": "LeftButtonPress", "x": float("nan"), "y": 0}):  # fmt: skip
            stream.on_interaction("page", bad)
        stream.update_size("page", {"w": -5, "h": 10})
        await asyncio.sleep(QUIET_S + 0.6)
        await stream.close()
        return streamer.pushed[first:], frame0, last_event, stream.size

    pushed, frame0, last_event, size = asyncio.run(drag())
    kinds = [kind for kind, _, _ in pushed]
    assert "image/jpeg" in kinds
    assert kinds[-1] == "image/png"
    still_at = pushed[-1][1]
    assert still_at - last_event < 0.3
    assert not np.allclose(session.navigator.frame, frame0)
    assert size == (96, 64)
    session.navigator.reset()


def test_view_command_fails_before_serving(tmp_path, capsys):
    bad = tmp_path / "bad.vts"
    bad.write_text("not a grid")
    assert main(["view", str(bad), "--no-browser"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.vts" in err
    assert main(["view", "--no-browser", "--port", "70000"]) == 2
    assert "--port" in capsys.readouterr().err
    assert main(["view", "--no-browser", "--scalar", "nope"]) == 2
    assert "nope" in capsys.readouterr().err


def test_hiding_a_block_draws_only_the_others_inside_their_outline():
    from dataclasses import replace

    from helpers import box_grid

    blocks = []
    for b, x0 in enumerate((0.0, 1.5)):
        g = box_grid((6, 6, 6), origin=(x0, 0.0, 0.0))
        x = g.points[..., 0]
        blocks.append(replace(g, fields={"density": 1.0 + x + b}))
    splats = cs.resample(blocks, "density", lam=0.6)
    session = ViewerSession(splats, blocks)
    assert session.blocks == [0, 1]
    both = session.render(64, 48).rgb.astype(int)
    session.set_visible_blocks([1])
    shown = session.splats
    assert set(np.unique(shown.blocks())) == {1}
    assert shown.n_points == int((splats.blocks() == 1).sum())
    assert shown.boundary_points[:, 0].min() == pytest.approx(1.5)  # block 1's outline only
    one = session.render(64, 48).rgb.astype(int)
    assert np.abs(one - both).mean() > 1.0
    session.set_visible_blocks([0, 1])
    assert session.splats is session._all
