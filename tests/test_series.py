"""Time series: reading (PLOT3D solution files written by our writer, .vts and .pvd
written by VTK), one resampling for the series, revaluing per step, and animate over
the steps against the ray caster of each step alone."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import curvisplat as cs
from curvisplat.cli import main
from curvisplat.io.series import expand, natural_key, series_variance

STEPS = 4


def bubble_density(grid: cs.CurvilinearGrid, k: int, steps: int = STEPS) -> np.ndarray:
    """The grid's density plus a Gaussian bubble that moves along x with the step."""
    b = np.asarray(grid.bounds)
    lo, hi = b[0::2], b[1::2]
    span = hi - lo
    centre = (lo + hi) / 2 + np.array(
        [0.3 * (k - (steps - 1) / 2) / ((steps - 1) / 2), 0, 0]
    ) * span
    r2 = (((grid.points - centre) / (0.18 * span)) ** 2).sum(axis=-1)
    return grid.field("density") + 4.0 * np.exp(-r2)


@pytest.fixture(scope="module")
def fin_series(tmp_path_factory, blunt_fin):
    """The blunt fin grid and four Q files whose density carries a moving bubble."""
    folder = tmp_path_factory.mktemp("series")
    qs = []
    for k in range(STEPS):
        fields = {**blunt_fin.fields, "density": bubble_density(blunt_fin, k)}
        q = folder / f"sol_{k + 1}.q"
        cs.write_plot3d(folder / "fin.xyz", replace(blunt_fin, fields=fields), q=q)
        qs.append(q)
    return folder / "fin.xyz", qs


@given(st.lists(st.integers(0, 10_000), min_size=1, max_size=20, unique=True))
def test_natural_order_sorts_numbers_as_numbers(numbers):
    names = [f"sol_{n}.q" for n in numbers]
    assert sorted(names, key=natural_key) == [f"sol_{n}.q" for n in sorted(numbers)]


def test_globs_expand_in_natural_order(tmp_path):
    for n in (10, 2, 1):
        (tmp_path / f"s{n}.q").write_text("")
    assert expand([str(tmp_path / "s*.q")]) == [str(tmp_path / f"s{n}.q") for n in (1, 2, 10)]
    with pytest.raises(cs.FileFormatError, match="no file matches"):
        expand([str(tmp_path / "none*.q")])


def test_read_series_is_lazy_and_gives_each_steps_fields(fin_series, monkeypatch, blunt_fin):
    from curvisplat.io import plot3d

    xyz, qs = fin_series
    calls = []
    real = plot3d.read_plot3d
    monkeypatch.setattr(plot3d, "read_plot3d", lambda *a, **k: calls.append(a) or real(*a, **k))
    _, series = cs.read_series(xyz, [str(q) for q in reversed(qs)])
    assert len(series) == STEPS and len(calls) == 1  # the grid (step 0) only
    assert series.files[0].endswith("sol_4.q")  # given order kept; globs are sorted
    d2 = series[2][0].field("density")
    assert len(calls) == 2
    assert np.allclose(d2, bubble_density(blunt_fin, 1), atol=1e-5)  # sol_2
    series[2]
    assert len(calls) == 2  # the last step read is kept


def test_a_step_of_other_dims_is_an_error_naming_it(fin_series, tmp_path, blunt_fin):
    xyz, qs = fin_series
    small = cs.CurvilinearGrid(blunt_fin.points[:-1], fields={
        k: v[:-1] for k, v in blunt_fin.fields.items()})  # fmt: skip
    cs.write_plot3d(tmp_path / "small.xyz", small, q=tmp_path / "small.q")
    _, series = cs.read_series(xyz, [qs[0], tmp_path / "small.q"])
    with pytest.raises(cs.FileFormatError, match="small.q"):
        series[1]
    assert main(["animate", str(xyz), "--q", str(qs[0]), str(tmp_path / "small.q"),
                 "-o", str(tmp_path / "x.gif"), "--quiet"]) == 2  # fmt: skip


def test_pvd_and_several_vts_files_written_by_vtk(tmp_path, blunt_fin):
    pv = pytest.importorskip("pyvista")
    p = blunt_fin.points
    sg = pv.StructuredGrid(p[..., 0], p[..., 1], p[..., 2])
    names = []
    for k in range(3):
        sg.point_data["density"] = (blunt_fin.field("density") + k).ravel(order="F")
        sg.save(tmp_path / f"step_{k}.vts")
        names.append(f"step_{k}.vts")
    rows = "".join(f'<DataSet timestep="{2 - k}" file="{n}"/>' for k, n in enumerate(names))
    (tmp_path / "run.pvd").write_text(
        f'<?xml version="1.0"?><VTKFile type="Collection"><Collection>{rows}</Collection></VTKFile>'
    )
    _, series = cs.read_series(tmp_path / "run.pvd")
    means = [float(s[0].field("density").mean()) for s in series]
    assert np.allclose(np.diff(means), -1.0, atol=1e-5)  # by timestep: step_2 first
    _, vts = cs.read_series(tmp_path / "step_0.vts", [tmp_path / "step_1.vts"])
    assert len(vts) == 2
    sg.points = sg.points * 1.01  # a moving grid is refused
    sg.save(tmp_path / "moved.vts")
    _, moved = cs.read_series(tmp_path / "step_0.vts", [tmp_path / "moved.vts"])
    with pytest.raises(cs.FileFormatError, match="moves"):
        moved[1]


def test_series_variance_is_the_maximum_over_steps(fin_series):
    from curvisplat.analysis import scalar_variance

    xyz, qs = fin_series
    _, series = cs.read_series(xyz, qs)
    got = series_variance(series, "density")[0]
    each = [scalar_variance(series[k][0].field("density")) for k in range(STEPS)]
    assert np.array_equal(got, np.max(each, axis=0))


def test_sampling_for_the_series_follows_every_steps_bubble(fin_series):
    xyz, qs = fin_series
    grids, series = cs.read_series(xyz, qs)
    grid = grids[0]  # step 0's fields
    own = cs.resample(grid, "density", weights=False, hierarchy=False)
    for_all = cs.resample(grid, "density", weights=False, hierarchy=False,
                          variance=series_variance(series, "density"))  # fmt: skip
    # around the last step's bubble (step 0's is elsewhere) the series set is denser
    last = bubble_density(grid, STEPS - 1) - grid.field("density")
    where = grid.points[last > 2.0]
    lo, hi = where.min(axis=0), where.max(axis=0)

    def inside(s):
        c = s.centers()
        return int(np.all((c >= lo) & (c <= hi), axis=1).sum())

    assert inside(for_all) > 1.3 * inside(own)
    with pytest.raises(cs.FieldError, match="variance"):
        cs.resample(grid, "density", variance=np.zeros((2, 2, 2, 3)))


def test_set_values_renders_as_a_fresh_renderer_does(fin_splats, blunt_fin):
    camera = cs.Camera.orbit(blunt_fin.bounds, 96, 80, azimuth=20, elevation=30)
    other = fin_splats.revalue(blunt_fin, "pressure")
    renderer = cs.SplatRenderer(fin_splats)
    renderer.render(camera)
    renderer.set_values(other, cs.TransferFunction.default())  # spread over the new range
    assert np.array_equal(renderer.render(camera), cs.SplatRenderer(other).render(camera))
    with pytest.raises(cs.ParameterError, match="same points"):
        renderer.set_values(fin_splats.prefix(100))


@pytest.mark.slow
def test_animate_series_frames_match_the_ray_cast_of_each_step(fin_series, tmp_path, monkeypatch):
    from curvisplat.compare import compare_images

    monkeypatch.setenv("CURVISPLAT_CACHE_DIR", str(tmp_path / "cache"))
    xyz, qs = fin_series
    size = "192"
    assert main(["animate", str(xyz), "--q", *map(str, qs), "-o", str(tmp_path / "flow.gif"),
                 "--raw-dir", str(tmp_path / "raw"), "--frames-dir", str(tmp_path / "png"),
                 "--range", "step", "--size", size, "--quiet"]) == 0  # fmt: skip
    assert sorted(p.name for p in (tmp_path / "png").iterdir()) == [
        f"frame_{k:04d}.png" for k in range(STEPS)
    ]
    for k, q in enumerate(qs):
        ray = tmp_path / f"ray_{k}.npy"
        assert main(["raycast", str(xyz), "--q", str(q), "--size", size, "--raw", str(ray),
                     "-o", str(tmp_path / "ray.png")]) == 0  # fmt: skip
        frame = np.load(tmp_path / "raw" / f"frame_{k:04d}.npy")
        result = compare_images(frame, np.load(ray), background="both")
        assert result["psnr_black"] >= 40.0 and result["psnr_white"] >= 40.0, (k, result)
    # the frames differ: the bubble moves
    first, last = (np.load(tmp_path / "raw" / f"frame_{k:04d}.npy") for k in (0, STEPS - 1))
    assert np.abs(first - last).max() > 0.05
    # one cached set for the whole series, found again; another series, another entry
    assert len(list((tmp_path / "cache").iterdir())) == 1
    assert main(["animate", str(xyz), "--q", *map(str, qs), "-o", str(tmp_path / "again.gif"),
                 "--size", "32", "--quiet"]) == 0  # fmt: skip
    assert len(list((tmp_path / "cache").iterdir())) == 1
    assert main(["animate", str(xyz), "--q", *map(str, qs[:2]), "-o", str(tmp_path / "two.gif"),
                 "--size", "32", "--quiet"]) == 0  # fmt: skip
    assert len(list((tmp_path / "cache").iterdir())) == 2


def test_animate_series_ranges_and_errors(fin_series, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CURVISPLAT_CACHE_DIR", str(tmp_path / "cache"))
    xyz, qs = fin_series
    base = ["animate", str(xyz), "--q", *map(str, qs), "--size", "24", "--quiet"]
    for rng in ("series", "step", "0.2,5"):
        raw = tmp_path / rng.replace(",", "_")
        assert main([*base, "-o", str(tmp_path / "a.gif"), "--range", rng,
                     "--raw-dir", str(raw)]) == 0  # fmt: skip
    series = [np.load(tmp_path / "series" / f"frame_{k:04d}.npy") for k in range(STEPS)]
    step = [np.load(tmp_path / "step" / f"frame_{k:04d}.npy") for k in range(STEPS)]
    assert not np.allclose(series[0], step[0])  # step 0's own range is narrower
    capsys.readouterr()
    for bad, words in (
        (["--range", "5,1"], "--range"),
        (["--range", "all"], "--range"),
        (["--adapt-step", "9"], "--adapt-step"),
    ):
        assert main([*base, "-o", str(tmp_path / "b.gif"), *bad]) == 2
        assert words in capsys.readouterr().err
    assert main([*base, "-o", str(tmp_path / "c.gif"), "--adapt-step", "3", "--turn", "10"]) == 0
    files = list((tmp_path / "cache").iterdir())
    assert len(files) == 2  # adapting to step 3 is another sampling
    json.dumps([str(f) for f in files])
