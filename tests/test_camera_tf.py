from __future__ import annotations

import json

import numpy as np
import pytest

import curvisplat as cs

BOX = (-1.0, 3.0, 0.0, 2.0, -0.5, 0.5)


@pytest.mark.parametrize("az, el", [(0, 0), (30, 20), (-120, 45), (200, -30)])
def test_orbit_eye_direction_and_up(az, el):
    cam = cs.Camera.orbit(BOX, 64, 48, azimuth=az, elevation=el)
    centre = np.array([1.0, 1.0, 0.0])
    d = np.array(
        [
            np.cos(np.radians(el)) * np.cos(np.radians(az)),
            np.cos(np.radians(el)) * np.sin(np.radians(az)),
            np.sin(np.radians(el)),
        ]
    )
    view = cam.view_matrix
    # the eye looks along -z of eye space, i.e. world direction -d
    np.testing.assert_allclose(-view[2, :3], -d, atol=1e-12)
    # the box centre projects to the image centre
    clip = cam.projection_matrix @ view @ np.append(centre, 1)
    np.testing.assert_allclose(clip[:2] / clip[3], 0, atol=1e-12)
    # up is +z projected on the image plane
    up = view[1, :3]
    assert up[2] >= -1e-12


def test_orbit_looking_along_z_uses_the_limit_of_up():
    cam = cs.Camera.orbit(BOX, 32, 32, azimuth=30, elevation=90)
    up = cam.view_matrix[1, :3]
    np.testing.assert_allclose(
        up, [-np.cos(np.radians(30)), -np.sin(np.radians(30)), 0], atol=1e-12
    )


def test_ortho_half_height_and_zoom():
    half_diag = 0.5 * np.linalg.norm([4, 2, 1])
    cam = cs.Camera.orbit(BOX, 100, 50, zoom=2.0)
    assert cam.projection_matrix[1, 1] == pytest.approx(1 / (half_diag / 2))
    tall = cs.Camera.orbit(BOX, 50, 100)
    assert tall.projection_matrix[1, 1] == pytest.approx(1 / (half_diag * 2))


def test_perspective_flag_and_rays():
    cam = cs.Camera.orbit(BOX, 8, 6, perspective=True, view_angle=40)
    assert cam.perspective
    o, e = cam.rays()
    assert o.shape == (6, 8, 3)
    # all rays start near the eye side and diverge
    dirs = (e - o) / np.linalg.norm(e - o, axis=-1, keepdims=True)
    assert np.ptp(dirs[..., 0]) > 0.1
    assert not cs.Camera.orbit(BOX, 8, 6).perspective


def test_camera_file_round_trip(tmp_path):
    cam = cs.Camera.orbit(
        BOX, 320, 200, azimuth=12, elevation=34, roll=10, zoom=1.5, perspective=True
    )
    cam.save(tmp_path / "c.json")
    doc = json.loads((tmp_path / "c.json").read_text())
    assert set(doc) == {"width", "height", "view_matrix", "projection_matrix"}
    back = cs.Camera.load(tmp_path / "c.json")
    assert (back.width, back.height) == (320, 200)
    np.testing.assert_array_equal(back.view_matrix, cam.view_matrix)
    np.testing.assert_array_equal(back.projection_matrix, cam.projection_matrix)


@pytest.mark.parametrize(
    "text, message",
    [
        ("not json", "not JSON"),
        ("[1, 2]", "one JSON object"),
        ('{"width": 10}', "lacks height"),
        (
            '{"width": 0, "height": 5, "view_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]], "projection_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}',
            "width",
        ),
        (
            '{"width": 4, "height": 5, "view_matrix": [[1,0],[0,1]], "projection_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}',
            "4 x 4",
        ),
    ],
)
def test_bad_camera_files(tmp_path, text, message):
    (tmp_path / "c.json").write_text(text)
    with pytest.raises(cs.CameraError, match=message) as info:
        cs.Camera.load(tmp_path / "c.json")
    assert "c.json" in str(info.value)


# ------------------------------------------------------------------ transfer functions


def test_tau_follows_the_contract():
    tf = cs.TransferFunction(
        np.array([[0, 0, 0, 1], [1, 1, 0, 0]]),
        np.array([[0, 0.0], [1, 0.5]]),
        opacity_unit_distance=0.25,
    )
    s = np.array([-1.0, 0.0, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(tf.opacity(s), [0, 0, 0.25, 0.5, 0.5])
    np.testing.assert_allclose(
        tf.extinction(s), -np.log(1 - np.array([0, 0, 0.25, 0.5, 0.5])) / 0.25
    )
    np.testing.assert_allclose(tf.colour([0.25]), [[0.25, 0, 0.75]])
    full = cs.TransferFunction(
        np.array([[0, 1, 1, 1]]), np.array([[0, 1.0]]), opacity_unit_distance=1.0
    )
    assert full.extinction([0.0])[0] == pytest.approx(-np.log(1e-4))


def test_paraview_preset_round_trip(tmp_path):
    preset = [
        {
            "ColorSpace": "Diverging",
            "Name": "Cool to Warm",
            "RGBPoints": [
                0.2,
                0.23,
                0.299,
                0.754,
                2.0,
                0.865,
                0.865,
                0.865,
                5.0,
                0.706,
                0.016,
                0.150,
            ],
            "Points": [0.2, 0.0, 0.5, 0.0, 5.0, 0.8, 0.5, 0.0],
            "opacity_unit_distance": 0.49,
        }
    ]
    (tmp_path / "p.json").write_text(json.dumps(preset))
    tf = cs.TransferFunction.load(tmp_path / "p.json")
    assert tf.opacity_unit_distance == 0.49 and not tf.relative
    tf.save(tmp_path / "q.json")
    back = cs.TransferFunction.load(tmp_path / "q.json")
    np.testing.assert_array_equal(back.rgb_points, tf.rgb_points)
    np.testing.assert_array_equal(back.opacity_points, tf.opacity_points)
    doc = json.loads((tmp_path / "q.json").read_text())
    assert doc["RGBPoints"] == preset[0]["RGBPoints"]
    assert doc["Points"] == preset[0]["Points"]


def test_default_and_colormap_resolve_to_the_data_range():
    tf = cs.TransferFunction.default().resolve(2.0, 4.0, diagonal=10.0)
    assert tf.opacity_unit_distance == pytest.approx(0.2)
    np.testing.assert_allclose(tf.colour([2.0, 4.0]), [[0, 0, 1], [1, 0, 0]])
    np.testing.assert_allclose(tf.opacity([3.0]), [0.25])
    vir = cs.TransferFunction.from_colormap("viridis", [(0, 0), (1, 1)], range=(0, 10))
    assert not vir.relative and vir.rgb_points[-1, 0] == 10
    with pytest.raises(cs.TransferFunctionError, match="unknown colormap"):
        cs.TransferFunction.from_colormap("no-such-map")


@pytest.mark.parametrize(
    "doc, message",
    [
        ({"Points": [0, 0, 0.5, 0]}, "RGBPoints"),
        ({"RGBPoints": [0, 1, 1]}, "multiple of 4"),
        ({"RGBPoints": [1, 0, 0, 0, 0, 1, 1, 1]}, "must not decrease"),
        ({"RGBPoints": [0, 2, 0, 0]}, r"\[0, 1\]"),
        ({"RGBPoints": [0, 1, 1, 1], "Points": [0, "x", 0.5, 0]}, "numbers"),
        ([{"RGBPoints": [0, 1, 1, 1]}, {"RGBPoints": [0, 1, 1, 1]}], "one preset"),
    ],
)
def test_bad_transfer_function_files(tmp_path, doc, message):
    (tmp_path / "t.json").write_text(json.dumps(doc))
    with pytest.raises(cs.TransferFunctionError, match=message) as info:
        cs.TransferFunction.load(tmp_path / "t.json")
    assert "t.json" in str(info.value)


def test_png_over_background(tmp_path):
    from PIL import Image

    rgba = np.zeros((2, 3, 4), np.float32)
    rgba[0, 0] = [0.5, 0.0, 0.0, 0.5]  # half-transparent red, premultiplied
    cs.save_png(rgba, tmp_path / "a.png", background="white")
    px = np.asarray(Image.open(tmp_path / "a.png"))
    assert px.shape == (2, 3, 3)
    assert tuple(px[0, 0]) == (255, 128, 128)
    assert tuple(px[1, 1]) == (255, 255, 255)
    cs.save_png(rgba, tmp_path / "b.png", background="0,0,255")
    assert tuple(np.asarray(Image.open(tmp_path / "b.png"))[0, 0]) == (128, 0, 128)
    with pytest.raises(cs.ImageError, match="background"):
        cs.save_png(rgba, tmp_path / "c.png", background="purple")
    assert not (tmp_path / "c.png").exists()
