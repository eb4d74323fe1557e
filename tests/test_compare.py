"""`curvisplat compare` over black, over white and of alpha, with known answers."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from curvisplat.cli import main
from curvisplat.compare import compare_images, load_rgba


def _pair(tmp_path):
    """Nothing, and a black fog of alpha 0.1: equal over black, 0.1 apart over white."""
    a = np.zeros((16, 16, 4), np.float32)
    b = a.copy()
    b[..., 3] = 0.1
    np.save(tmp_path / "a.npy", a)
    np.save(tmp_path / "b.npy", b)
    return str(tmp_path / "a.npy"), str(tmp_path / "b.npy")


@pytest.mark.parametrize(
    "background, psnr", [("black", np.inf), ("white", 20.0), ("both", 20.0), (None, 20.0)]
)
def test_the_background_picks_the_composite(tmp_path, capsys, background, psnr):
    a, b = _pair(tmp_path)
    extra = [] if background is None else ["--background", background]
    assert main(["compare", a, b, "--json", *extra]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["psnr"] == pytest.approx(psnr, rel=1e-6)
    assert doc["psnr_black"] == np.inf and doc["ssim_black"] == 1.0
    assert doc["psnr_white"] == pytest.approx(20.0, rel=1e-6)
    assert doc["psnr_alpha"] == pytest.approx(20.0, rel=1e-6)
    assert doc["rmse"] == pytest.approx(0.0 if background == "black" else 0.1, abs=1e-7)
    assert 0 < doc["ssim_white"] <= 1 and doc["ssim"] == (
        1.0 if psnr == np.inf else doc["ssim_white"]
    )


def test_the_text_report_names_all_three(tmp_path, capsys):
    a, b = _pair(tmp_path)
    assert main(["compare", a, b]) == 0
    out = capsys.readouterr().out
    assert "PSNR 20.00 dB" in out and "white 20.00 dB" in out and "alpha 20.00 dB" in out


def test_a_bad_background_is_a_usage_error(tmp_path, capsys):
    a, b = _pair(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(["compare", a, b, "--background", "grey"])
    assert exc.value.code == 2


def test_a_png_with_alpha_is_premultiplied_and_one_without_is_opaque(tmp_path):
    rgba8 = np.zeros((4, 4, 4), np.uint8)
    rgba8[...] = (255, 128, 0, 51)  # straight alpha 0.2
    Image.fromarray(rgba8, "RGBA").save(tmp_path / "a.png")
    Image.fromarray(rgba8[..., :3], "RGB").save(tmp_path / "b.png")
    a, b = load_rgba(tmp_path / "a.png"), load_rgba(tmp_path / "b.png")
    np.testing.assert_allclose(a[0, 0], [0.2, 0.2 * 128 / 255, 0.0, 0.2])
    np.testing.assert_allclose(b[0, 0], [1.0, 128 / 255, 0.0, 1.0])
    m = compare_images(a, b)
    assert m["psnr_alpha"] == pytest.approx(10 * np.log10(1 / 0.8**2))


def test_premultiplied_composites_are_exact():
    rng = np.random.default_rng(0)
    alpha = rng.random((8, 8, 1))
    a = np.concatenate([rng.random((8, 8, 3)) * alpha, alpha], axis=-1)
    b = a.copy()
    b[..., 3] *= 0.5  # half the alpha, the same colour: off by (a/2) over white only
    m = compare_images(a, b, "both")
    mse = np.mean((alpha / 2) ** 2)
    assert m["psnr_white"] == pytest.approx(10 * np.log10(1 / mse))
    assert m["psnr_black"] == np.inf and m["psnr"] == m["psnr_white"]
