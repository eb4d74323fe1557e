"""Bad input across the public API raises CurvisplatError (a ValueError too), nothing else:
no TypeError, ZeroDivisionError, numba typing error or bare ValueError from deep inside."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import box_grid
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import curvisplat as cs

GRID = box_grid((4, 4, 3)).with_fields(density=np.linspace(0, 1, 48).reshape(4, 4, 3))
CAMERA = cs.Camera.orbit(GRID.bounds, 16, 16)

not_a_number = st.one_of(
    st.none(), st.text(max_size=5), st.lists(st.integers(), max_size=2), st.just(object())
)
bad_positive = st.one_of(
    st.floats(max_value=0.0),
    st.just(math.nan),
    st.just(math.inf),
    st.just(-math.inf),
    not_a_number,
)
bad_count = st.one_of(st.integers(max_value=0), st.floats(), st.booleans(), not_a_number)
bad_size = st.one_of(
    st.integers(max_value=0), st.integers(min_value=32769), st.floats(), not_a_number
)
bad_name = st.one_of(
    st.text(min_size=1, max_size=12).filter(
        lambda s: GRID.field_name(s) not in GRID.field_names()  # "DENSITY" names density
    ),
    st.integers(),
    st.none(),
)


def _valid_rgb_points(v: list[float]) -> bool:
    """Would these RGBPoints make a valid transfer function?"""
    if not v or len(v) % 4 or not all(math.isfinite(x) for x in v):
        return False
    rows = np.reshape(v, (-1, 4))
    return bool(
        np.all(np.diff(rows[:, 0]) >= 0) and np.all((rows[:, 1:] >= 0) & (rows[:, 1:] <= 1))
    )


bad_tf_doc = st.one_of(
    st.none(),
    st.integers(),
    st.text(max_size=8),
    st.just([]),
    st.just({}),
    st.fixed_dictionaries(
        {"RGBPoints": st.lists(st.floats(), max_size=7).filter(lambda v: not _valid_rgb_points(v))}
    ),
    st.fixed_dictionaries(
        {
            "RGBPoints": st.just([0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0]),
            "Points": st.one_of(st.lists(st.floats(), max_size=3), st.text(max_size=3)),
        }
    ),
    st.fixed_dictionaries({"RGBPoints": st.lists(st.text(max_size=2), min_size=4, max_size=4)}),
)


def raises_typed(call) -> None:
    with pytest.raises(cs.CurvisplatError) as info:
        call()
    assert isinstance(info.value, ValueError)  # `except ValueError` keeps working
    assert "\n" not in str(info.value)


fast = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@fast
@given(
    st.sampled_from(["lam", "nu", "ratio_threshold", "fill"]),
    bad_positive,
)
def test_resample_rejects_bad_rate_parameters(name, value):
    raises_typed(lambda: cs.resample(GRID, "density", **{name: value}))


@fast
@given(st.sampled_from(["max_misses", "target_points", "max_points"]), bad_count)
def test_resample_rejects_bad_counts(name, value):
    if value is None and name != "max_misses":
        return  # None: no target, no limit
    raises_typed(lambda: cs.resample(GRID, "density", **{name: value}))


@fast
@given(
    st.one_of(
        st.tuples(st.just("variance_mode"), st.one_of(st.text(max_size=6), st.integers())),
        st.tuples(st.just("seed"), st.one_of(st.integers(max_value=-1), st.floats(), not_a_number)),
        st.tuples(st.just("weights"), st.one_of(st.integers(), not_a_number)),
    )
)
def test_resample_rejects_bad_options(item):
    name, value = item
    if name == "variance_mode" and value in ("sqrt", "linear"):
        return
    raises_typed(lambda: cs.resample(GRID, "density", **{name: value}))


@fast
@given(bad_name)
def test_an_unknown_field_is_a_field_error(name):
    with pytest.raises(cs.FieldError):
        cs.resample(GRID, name)
    with pytest.raises(cs.FieldError):
        cs.raycast(GRID, name, CAMERA)


@fast
@given(
    st.one_of(st.text(max_size=5), st.integers(), st.just(None), st.just([]), st.just([GRID, 3]))
)
def test_a_grid_argument_that_is_no_grid_is_a_grid_error(thing):
    with pytest.raises(cs.GridError):
        cs.resample(thing, "density")
    with pytest.raises(cs.GridError):
        cs.raycast(thing, "density", CAMERA)


@fast
@given(bad_size, st.integers(1, 64))
def test_bad_image_sizes_are_camera_errors(bad, good):
    with pytest.raises(cs.CameraError):
        cs.Camera.orbit(GRID.bounds, bad, good)
    with pytest.raises(cs.CameraError):
        cs.Camera.default_view(GRID.bounds, good, bad)


@fast
@given(bad_tf_doc)
@example({"RGBPoints": ["0", "0", "0", "0"]})  # numbers as JSON strings (a CI run found it)
def test_malformed_transfer_function_documents_are_typed(doc):
    with pytest.raises(cs.TransferFunctionError):
        cs.TransferFunction.from_dict(doc)


@fast
@given(st.one_of(st.text(max_size=10).filter(lambda s: s not in _colormaps()), st.integers()))
def test_unknown_colormaps_are_typed(name):
    with pytest.raises(cs.TransferFunctionError):
        cs.TransferFunction.from_colormap(name)


def _colormaps() -> set[str]:
    import matplotlib

    return {*matplotlib.colormaps, "blue-red"}


@fast
@given(
    st.one_of(
        st.tuples(st.just("kernel"), st.one_of(st.text(max_size=6), st.integers())),
        st.tuples(st.just("order"), st.text(max_size=6)),
        st.tuples(st.just("normalisation"), st.text(max_size=6)),
        st.tuples(st.just("lowpass"), st.one_of(st.floats(max_value=-1e-9), not_a_number)),
        st.tuples(st.just("postfilter"), st.one_of(st.floats(min_value=8.01), not_a_number)),
        st.tuples(st.just("t_min"), st.one_of(st.floats(min_value=1.0), st.just(math.nan))),
        st.tuples(st.just("threads"), st.one_of(st.integers(max_value=0), st.floats())),
    )
)
def test_bad_render_options_are_typed(item):
    name, value = item
    if name == "kernel" and value in cs.kernels.KERNELS:
        return
    if name in ("order", "normalisation") and value in (
        "depth",
        "axis",
        "mass",
        "paper",
        "weights",
    ):
        return
    raises_typed(lambda: cs.RenderOptions(**{name: value}))


@fast
@given(st.one_of(st.text(max_size=6), st.integers(), st.none()))
def test_unknown_kernels_are_typed(kernel):
    if kernel in cs.kernels.KERNELS:
        return
    raises_typed(lambda: cs.kernels.footprint(kernel, np.zeros(1)))
    raises_typed(lambda: cs.kernels.mass(kernel))


@fast
@given(
    st.sampled_from(["splats", "camera", "tf", "options"]),
    st.one_of(st.integers(), st.text(max_size=4), st.just(GRID)),
)
def test_render_rejects_arguments_of_the_wrong_kind(name, value):
    args = {"splats": _small_splats(), "camera": CAMERA, "tf": None, "options": None}
    args[name] = value
    raises_typed(lambda: cs.render(**args))


_SPLATS: list[cs.SplatSet] = []


def _small_splats() -> cs.SplatSet:
    if not _SPLATS:
        _SPLATS.append(cs.resample(GRID, "density", lam=0.6))
    return _SPLATS[0]


@fast
@given(st.text(min_size=1, max_size=12, alphabet="abcdefgh_.-"))
def test_missing_files_are_typed(name):
    missing = f"/nonexistent-folder/{name}"
    for call in (
        lambda: cs.read(missing),
        lambda: cs.read_blocks(missing),
        lambda: cs.SplatSet.load(missing),
        lambda: cs.Camera.load(missing),
        lambda: cs.TransferFunction.load(missing),
    ):
        raises_typed(call)


@pytest.mark.parametrize(
    "points",
    [
        np.zeros((3, 3, 3)),  # no coordinate axis
        np.zeros((3, 1, 3, 3)),  # a flat dimension
        np.full((2, 2, 2, 3), np.nan),
        "points",
    ],
)
def test_degenerate_grids_are_grid_errors(points):
    with pytest.raises(cs.GridError):
        cs.CurvilinearGrid(points)


def test_a_grid_whose_every_cell_is_blanked_is_a_grid_error():
    g = cs.CurvilinearGrid(GRID.points, GRID.fields, iblank=np.zeros(GRID.dims, dtype=int))
    raises_typed(lambda: cs.resample(g, "density"))


@pytest.mark.parametrize(
    "options",
    [{"byte_order": "middle"}, {"precision": 2}, {"marker_bytes": 3}, {"format": "hdf4"}],
)
def test_bad_reader_options_are_typed(options):
    xyz, q = cs.datasets.blunt_fin_paths()
    raises_typed(lambda: cs.read(xyz, q, **options))


@pytest.mark.parametrize("step", [0.0, -1.0, math.nan, math.inf, "x", True])
def test_bad_ray_steps_are_typed(step):
    raises_typed(lambda: cs.raycast(GRID, "density", CAMERA, step=step))
