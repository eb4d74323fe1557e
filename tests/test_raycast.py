"""The reference ray caster against analytic integrals, and the compare tool."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import box_grid, curved_grid
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import curvisplat as cs
from curvisplat.cli import main


def _const_tf(a=0.4, unit=0.5):
    return cs.TransferFunction(
        np.array([[-10.0, 1.0, 0.5, 0.25], [10.0, 1.0, 0.5, 0.25]]),
        np.array([[-10.0, a], [10.0, a]]),
        opacity_unit_distance=unit,
    )


def test_affine_box_constant_field_gives_the_chord_formula():
    # an affine (sheared, stretched) box
    g = box_grid((5, 4, 6), (2.0, 1.0, 1.5), (-1.0, -0.5, -0.75))
    m = np.array([[1.0, 0.3, 0.0], [0.0, 1.0, 0.2], [0.1, 0.0, 1.0]])
    g = cs.CurvilinearGrid(g.points @ m.T)
    cam = cs.Camera.orbit(g.bounds, 40, 30, azimuth=30, elevation=20)
    img = cs.raycast(g, np.ones(g.dims), cam, _const_tf())
    # chord of each pixel's ray through the parallelepiped: clip against its 6 planes
    o, e = cam.rays()
    d = e - o
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    inv = np.linalg.inv(m)
    lo, hi = np.array([-1.0, -0.5, -0.75]), np.array([1.0, 0.5, 0.75])
    ol, dl = o @ inv.T, d @ inv.T  # in the box's own frame the ray is still a line
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - ol) / dl, (hi - ol) / dl
    tn = np.nanmax(np.minimum(t1, t2), axis=-1)
    tf_ = np.nanmin(np.maximum(t1, t2), axis=-1)
    chord = np.clip(tf_ - tn, 0, None)
    tau = -np.log(1 - 0.4) / 0.5
    expected = 1 - np.exp(-tau * chord)
    np.testing.assert_allclose(img[..., 3], expected, atol=1e-5)
    np.testing.assert_allclose(img[..., 0], img[..., 3], atol=1e-5)
    assert (chord > 0).sum() > 200


def _invert_all_cells(g: cs.CurvilinearGrid, p: np.ndarray):
    """(cell, uvw) holding p, by Newton's method in every cell at once (numpy), or None."""
    ni, nj, nk = (d - 1 for d in g.dims)
    cells = np.stack(
        np.meshgrid(np.arange(ni), np.arange(nj), np.arange(nk), indexing="ij"), -1
    ).reshape(-1, 3)
    corners = np.stack(
        [
            g.points[
                cells[:, 0] + (c & 1), cells[:, 1] + ((c >> 1) & 1), cells[:, 2] + ((c >> 2) & 1)
            ]
            for c in range(8)
        ],
        1,
    )
    uvw = np.full((cells.shape[0], 3), 0.5)
    sign = np.array([[(c & 1), (c >> 1) & 1, (c >> 2) & 1] for c in range(8)], float)
    for _ in range(20):
        f = np.where(sign[None], uvw[:, None, :], 1 - uvw[:, None, :])  # (n, 8, 3)
        w = f.prod(axis=2)
        pos = np.einsum("nc,ncx->nx", w, corners)
        jac = np.empty((cells.shape[0], 3, 3))
        for a in range(3):
            g_ = np.where(sign[None, :, a] > 0, 1.0, -1.0) * np.prod(
                np.delete(f, a, axis=2), axis=2
            )
            jac[:, :, a] = np.einsum("nc,ncx->nx", g_, corners)
        uvw = np.clip(uvw + np.linalg.solve(jac, (p - pos)[..., None])[..., 0], -1, 2)
    ok = np.all((uvw >= -1e-9) & (uvw <= 1 + 1e-9), axis=1)
    if not ok.any():
        return None
    i = int(np.argmax(ok))
    return cells[i], uvw[i]


@pytest.mark.slow
def test_linear_field_on_a_curved_grid_matches_quadrature():
    g = curved_grid((6, 5, 4))
    field = 0.5 + 0.4 * g.points[..., 0]
    tf = cs.TransferFunction(
        np.array([[0.0, 0.0, 0.0, 1.0], [2.0, 1.0, 0.0, 0.0]]),
        np.array([[0.0, 0.0], [2.0, 1.0]]),
        opacity_unit_distance=1.0,
    )
    cam = cs.Camera.orbit(g.bounds, 12, 10, azimuth=40, elevation=60)
    img = cs.raycast(g, field, cam, tf, step=1e-3)
    o, e = cam.rays()
    pixels = np.argwhere(img[..., 3] > 0.05)
    assert len(pixels) > 10
    for r, c in pixels[:: max(1, len(pixels) // 2)][:2]:
        # independent quadrature: a fine midpoint sum, each point located by Newton's
        # method in every cell (numpy)
        length = np.linalg.norm(e[r, c] - o[r, c])
        d = (e[r, c] - o[r, c]) / length
        n = 1500
        seg = length / n
        trans = 1.0
        for t in (np.arange(n) + 0.5) * seg:
            hit = _invert_all_cells(g, o[r, c] + t * d)
            if hit is None:
                continue
            s = g.interpolate(field, hit[0][None], hit[1][None])[0]
            tau = -np.log1p(-min(tf.opacity([s])[0], 0.9999))
            trans *= np.exp(-tau * seg)
        assert img[r, c, 3] == pytest.approx(1 - trans, abs=2e-3)


def test_blanked_cells_hold_nothing():
    g = box_grid((6, 5, 5))
    ib = np.ones(g.dims, int)
    ib[:3] = 0
    g = cs.CurvilinearGrid(g.points, iblank=ib)
    cam = cs.Camera.orbit(g.bounds, 20, 20, azimuth=0, elevation=90)
    img = cs.raycast(g, np.ones(g.dims), cam, _const_tf())
    o, _ = cam.rays()
    in_y = (o[..., 1] > 0.05) & (o[..., 1] < 0.95)
    # nodes i < 3 blanked: cells 0..2 touch one, so x < 0.6 holds nothing
    assert img[(o[..., 0] < 0.58) & in_y, 3].max() < 1e-6
    assert img[(o[..., 0] > 0.62) & (o[..., 0] < 0.98) & in_y, 3].min() > 0.1


def test_compare_command(tmp_path, capsys):
    a = np.zeros((16, 16, 4), np.float32)
    b = a.copy()
    b[..., 0] = 0.1
    np.save(tmp_path / "a.npy", a)
    np.save(tmp_path / "b.npy", b)
    assert (
        main(
            [
                "compare",
                str(tmp_path / "a.npy"),
                str(tmp_path / "b.npy"),
                "--json",
                "--diff",
                str(tmp_path / "d.png"),
            ]
        )
        == 0
    )
    doc = json.loads(capsys.readouterr().out)
    assert doc["rmse"] == pytest.approx(0.1 / np.sqrt(3), rel=1e-5)
    assert doc["psnr"] == pytest.approx(10 * np.log10(3 / 0.01), rel=1e-5)
    assert 0 < doc["ssim"] < 1
    assert (tmp_path / "d.png").exists()
    (tmp_path / "bad.npy").write_text("x")
    assert main(["compare", str(tmp_path / "a.npy"), str(tmp_path / "bad.npy")]) == 2
    np.save(tmp_path / "c.npy", np.zeros((8, 8, 4), np.float32))
    assert main(["compare", str(tmp_path / "a.npy"), str(tmp_path / "c.npy")]) == 2


def test_a_narrow_transfer_function_spike_between_samples_is_integrated():
    # s = x on a unit box; the opacity is a spike 0.01 wide at s = 0.5, where two
    # segments of length 0.1 meet, so no segment's midpoint sees it
    g = box_grid((3, 3, 3), (1.0, 1.0, 1.0), (0.0, -0.5, -0.5))
    s = g.points[..., 0]
    tf = cs.TransferFunction(
        np.array([[0.0, 0.2, 0.4, 1.0], [1.0, 0.2, 0.4, 1.0]]),
        np.array([[0.0, 0.0], [0.495, 0.0], [0.5, 0.6], [0.505, 0.0], [1.0, 0.0]]),
        opacity_unit_distance=0.01,
    )
    cam = cs.Camera.orbit((0.0, 1.0, -0.5, 0.5, -0.5, 0.5), 9, 9, azimuth=0.0, elevation=0.0)
    img = cs.raycast(g, s, cam, tf, step=0.1)
    # rays run along x through the whole box: optical depth = integral of tau over s
    x = np.linspace(0.0, 1.0, 2_000_001)
    od = np.trapezoid(tf.extinction(x), x)
    assert od > 0.3
    centre = img[4, 4]
    assert centre[3] == pytest.approx(1 - np.exp(-od), rel=2e-3)
    np.testing.assert_allclose(centre[:3], centre[3] * np.array([0.2, 0.4, 1.0]), rtol=1e-6)


def _png_bytes() -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.full((6, 5, 3), 90, np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    data=st.one_of(
        st.binary(max_size=200),
        st.integers(1, len(_png_bytes()) - 1).map(lambda n: _png_bytes()[:n]),
        st.sampled_from([b"P5\n", b"P6\n3 3\n255\n", b"GIF89a", b"BM" + b"\0" * 60]),
    )
)
def test_an_unreadable_image_is_an_image_error(tmp_path, data):
    from curvisplat.compare import load_image

    path = tmp_path / "x.png"
    path.write_bytes(data)
    try:
        img = load_image(path)
    except cs.ImageError as exc:
        assert str(exc).startswith(str(path))
    else:  # Pillow may decode a prefix of a file; then it is an image
        assert img.ndim == 3 and img.shape[2] == 3
