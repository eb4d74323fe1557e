"""The resample, samples, render and animate commands."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

import curvisplat as cs
from curvisplat.cli import main


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    d = tmp_path_factory.mktemp("cache")
    mp = pytest.MonkeyPatch()
    mp.setenv("CURVISPLAT_CACHE_DIR", str(d))
    yield d
    mp.undo()


@pytest.fixture(scope="module")
def small_grid(tmp_path_factory):
    """A small PLOT3D grid with a Q file, quick to resample."""
    d = tmp_path_factory.mktemp("grid")
    g = cs.datasets.blunt_fin()
    sub = g.points[::4, ::4, ::4]
    dims = sub.shape[:3]
    x = sub[..., 0]
    small = cs.CurvilinearGrid(
        sub,
        {"density": 1 + 0.1 * x, "momentum": np.ones((*dims, 3)), "stagnation_energy": 3 + 0 * x},
    )
    cs.write_plot3d(d / "g.xyz", small, q=d / "g.q")
    return d / "g.xyz", d / "g.q"


def test_resample_then_render_a_splat_file(tmp_path, small_grid, capsys, cache):
    xyz, q = small_grid
    assert (
        main(
            [
                "resample",
                str(xyz),
                "--q",
                str(q),
                "-o",
                str(tmp_path / "s.npz"),
                "--quiet",
                "--lam",
                "0.8",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "spheres" in out and "coverage" in out
    splats = cs.SplatSet.load(tmp_path / "s.npz")
    assert splats.meta["scalar"] == "density"
    code = main(
        [
            "render",
            str(tmp_path / "s.npz"),
            "-o",
            str(tmp_path / "r.png"),
            "--width",
            "64",
            "--height",
            "40",
            "--raw",
            str(tmp_path / "r.npy"),
            "--save-camera",
            str(tmp_path / "cam.json"),
            "--background",
            "white",
        ]
    )
    assert code == 0
    raw = np.load(tmp_path / "r.npy")
    assert raw.shape == (40, 64, 4) and raw.dtype == np.float32
    assert raw[..., 3].max() > 0.05
    with Image.open(tmp_path / "r.png") as im:
        assert im.size == (64, 40)
    cam = json.loads((tmp_path / "cam.json").read_text())
    assert (cam["width"], cam["height"]) == (64, 40)
    # a camera file sets the view and the size
    assert (
        main(
            [
                "render",
                str(tmp_path / "s.npz"),
                "-o",
                str(tmp_path / "c.png"),
                "--camera",
                str(tmp_path / "cam.json"),
                "--raw",
                str(tmp_path / "c.npy"),
            ]
        )
        == 0
    )
    np.testing.assert_array_equal(np.load(tmp_path / "c.npy"), raw)
    # the render is the library's, with its options: ray normalisation by default
    camera = cs.Camera.load(tmp_path / "cam.json")
    np.testing.assert_array_equal(raw, cs.render(splats, camera))
    argv = ["render", str(tmp_path / "s.npz"), "-o", str(tmp_path / "p.png")]
    argv += ["--camera", str(tmp_path / "cam.json"), "--raw", str(tmp_path / "p.npy")]
    assert main([*argv, "--no-ray-normalise", "--postfilter", "0.6"]) == 0
    plain = cs.RenderOptions(ray_normalise=False, postfilter=0.6)
    np.testing.assert_array_equal(
        np.load(tmp_path / "p.npy"), cs.render(splats, camera, options=plain)
    )
    assert np.abs(np.load(tmp_path / "p.npy") - raw).max() > 1e-3
    assert main([*argv, "--regions", "1"]) == 0  # one depth order
    one = cs.render(splats, camera, options=cs.RenderOptions(regions=1))
    np.testing.assert_array_equal(np.load(tmp_path / "p.npy"), one)


def test_render_a_grid_uses_the_cache(tmp_path, small_grid, capsys, cache):
    xyz, q = small_grid
    argv = [
        "render",
        str(xyz),
        "--q",
        str(q),
        "-o",
        str(tmp_path / "a.png"),
        "--size",
        "48",
        "--lam",
        "0.7",
    ]
    assert main(argv) == 0
    assert "(resampled)" in capsys.readouterr().out
    assert main(argv) == 0
    assert "(cached splats)" in capsys.readouterr().out
    assert main([*argv[:-2], "--lam", "0.75"]) == 0
    assert "(resampled)" in capsys.readouterr().out
    assert main([*argv, "--colorbar", "--tf", "/dev/null"]) == 2  # not JSON
    argv_cb = [*argv, "--colorbar", "--cmap", "viridis", "--opacity", "0:0,0.5:0.1,1:0.8"]
    assert main(argv_cb) == 0
    with Image.open(tmp_path / "a.png") as im:
        assert im.size[0] > 48


def test_samples_and_animate(tmp_path, small_grid, cache):
    xyz, q = small_grid
    assert (
        main(["resample", str(xyz), "--q", str(q), "-o", str(tmp_path / "s.npz"), "--quiet"]) == 0
    )
    assert (
        main(["samples", str(tmp_path / "s.npz"), "-o", str(tmp_path / "p.png"), "--size", "100"])
        == 0
    )
    with Image.open(tmp_path / "p.png") as im:
        assert im.size == (204, 100)
    assert (
        main(
            [
                "animate",
                str(tmp_path / "s.npz"),
                "-o",
                str(tmp_path / "t.gif"),
                "--frames",
                "4",
                "--size",
                "32",
                "--quiet",
            ]
        )
        == 0
    )
    with Image.open(tmp_path / "t.gif") as gif:
        assert gif.n_frames == 4


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--scalar", "nope"], "unknown field 'nope'"),
        (["--camera", "/no/such/cam.json"], "cam.json: cannot read"),
        (["--background", "purple"], "background"),
        (["--opacity", "0-1"], "--opacity"),
        (["--size", "64", "--width", "10", "--height", "10"], "not both"),
        (["--cmap", "not-a-map"], "unknown colormap"),
        (["--postfilter", "-1"], "postfilter"),
        (["--regions", "6"], "regions must be a power of two"),
        (["--size", "0"], "--size must be at least 1 pixel"),
        (["--raw", "/no/such/folder/x.npy"], "x.npy: cannot write: no folder /no/such/folder"),
    ],
)
def test_render_bad_input_is_one_line_exit_2_and_no_output(
    tmp_path, small_grid, capsys, cache, extra, needle
):
    xyz, q = small_grid
    code = main(["render", str(xyz), "--q", str(q), "-o", str(tmp_path / "x.png"), *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err
    assert not (tmp_path / "x.png").exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["render", "samples", "resample", "raycast"])
def test_an_output_that_cannot_be_written_fails_at_once(tmp_path, capsys, command):
    for target, needle in (
        (tmp_path / "missing" / "x.png", "cannot write: no folder"),
        (tmp_path, "cannot write: is a folder"),
    ):
        code = main([command, "-o", str(target)])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and needle in err and str(target) in err
    assert list(tmp_path.iterdir()) == []


def test_a_splat_file_renders_only_the_field_it_carries(tmp_path, small_grid, capsys, cache):
    xyz, q = small_grid
    out = tmp_path / "s.npz"
    assert main(["resample", str(xyz), "--q", str(q), "-o", str(out), "--quiet"]) == 0
    capsys.readouterr()
    code = main(["render", str(out), "--scalar", "pressure", "-o", str(tmp_path / "x.png")])
    err = capsys.readouterr().err
    assert code == 2 and "carry 'density', not 'pressure'" in err
    assert not (tmp_path / "x.png").exists()
    assert main(["render", str(out), "--scalar", "density", "-o", str(tmp_path / "x.png")]) == 0


def test_bad_splat_file_on_the_command_line(tmp_path, capsys):
    np.savez(tmp_path / "bad.npz", sphere_centers=np.zeros((2, 3)))
    code = main(["render", str(tmp_path / "bad.npz"), "-o", str(tmp_path / "x.png")])
    err = capsys.readouterr().err
    assert code == 2 and "bad.npz" in err and "missing" in err


def test_resample_with_weights(tmp_path, small_grid, cache):
    xyz, q = small_grid
    assert (
        main(
            [
                "resample",
                str(xyz),
                "--q",
                str(q),
                "-o",
                str(tmp_path / "w.npz"),
                "--quiet",
                "--weights",
            ]
        )
        == 0
    )
    splats = cs.SplatSet.load(tmp_path / "w.npz")
    w = splats.weights()
    assert w is not None and w.shape == (splats.n_points,) and np.all(w >= 0) and w.sum() > 0
    out = tmp_path / "nw.npz"
    assert (
        main(["resample", str(xyz), "--q", str(q), "-o", str(out), "--quiet", "--no-weights"]) == 0
    )
    assert cs.SplatSet.load(out).weights() is None
