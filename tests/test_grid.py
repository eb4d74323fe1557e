from __future__ import annotations

import numpy as np
import pytest
from helpers import box_grid, curved_grid
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import curvisplat as cs


def affine_grid(matrix: np.ndarray, dims=(4, 5, 3)) -> cs.CurvilinearGrid:
    ijk = np.stack(np.meshgrid(*[np.arange(n, dtype=float) for n in dims], indexing="ij"), -1)
    return cs.CurvilinearGrid(ijk @ matrix.T + np.array([0.5, -1.0, 2.0]))


def test_dims_bounds_counts():
    g = box_grid((5, 4, 3), (2.0, 3.0, 4.0), (1.0, 0.0, -1.0))
    assert g.dims == (5, 4, 3)
    assert g.n_points == 60 and g.n_cells == 4 * 3 * 2
    assert g.bounds == (1.0, 3.0, 0.0, 3.0, -1.0, 3.0)


@pytest.mark.parametrize(
    "points, message",
    [
        (np.zeros((3, 3, 3)), "shape"),
        (np.zeros((3, 3, 1, 3)), ">= 2"),
        (np.full((2, 2, 2, 3), np.nan), "NaN"),
        (np.full((2, 2, 2, 3), np.inf), "infinite"),
    ],
)
def test_invalid_points_raise(points, message):
    with pytest.raises(cs.GridError, match=message):
        cs.CurvilinearGrid(points)


def test_field_shape_checked():
    g = box_grid()
    with pytest.raises(cs.GridError, match="field 'd'"):
        cs.CurvilinearGrid(g.points, {"d": np.zeros((2, 2, 2))})
    with pytest.raises(cs.GridError, match="iblank"):
        cs.CurvilinearGrid(g.points, iblank=np.zeros((2, 2, 2)))


def test_unknown_field_is_typed():
    with pytest.raises(cs.FieldError, match="unknown field 'nope'"):
        box_grid().field("nope")


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.floats(-3, 3), min_size=9, max_size=9),
    st.lists(st.floats(0, 1), min_size=3, max_size=3),
)
def test_trilinear_map_reproduces_affine_maps(entries, uvw):
    m = np.array(entries).reshape(3, 3)
    g = affine_grid(m)
    cells = np.array([[1, 2, 0]])
    expected = (np.array([1, 2, 0]) + np.array(uvw)) @ m.T + np.array([0.5, -1.0, 2.0])
    np.testing.assert_allclose(g.map(cells, np.array([uvw]))[0], expected, atol=1e-12)


def test_interpolation_of_a_trilinear_field_is_exact():
    g = curved_grid()
    i, j, k = np.meshgrid(*[np.arange(n, dtype=float) for n in g.dims], indexing="ij")
    g = g.with_fields(s=1 + 2 * i - j + 0.5 * k + 0.25 * i * j * k)
    rng = np.random.default_rng(1)
    cells = rng.integers(0, np.array(g.dims) - 1, size=(50, 3))
    uvw = rng.random((50, 3))
    c = cells + uvw
    expected = 1 + 2 * c[:, 0] - c[:, 1] + 0.5 * c[:, 2] + 0.25 * c[:, 0] * c[:, 1] * c[:, 2]
    np.testing.assert_allclose(g.interpolate("s", cells, uvw), expected, rtol=1e-12)


def test_corner_offsets_give_nodes():
    g = curved_grid()
    cells = np.array([[2, 3, 1]] * 8)
    uvw = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)], dtype=float)
    expected = [g.points[2 + a, 3 + b, 1 + d] for a, b, d in uvw.astype(int)]
    np.testing.assert_allclose(g.map(cells, uvw), expected, atol=1e-14)


def test_cell_blanked_marks_cells_touching_a_zero():
    g = box_grid((4, 4, 4))
    ib = np.ones(g.dims, int)
    ib[0, 0, 0] = 0
    g = cs.CurvilinearGrid(g.points, iblank=ib)
    blanked = g.cell_blanked()
    assert blanked.shape == (3, 3, 3)
    assert blanked[0, 0, 0] and blanked.sum() == 1


@settings(max_examples=30, deadline=None)
@given(
    st.tuples(st.integers(2, 5), st.integers(2, 5), st.integers(2, 5)),
    st.integers(0, 2**32 - 1),
)
def test_lattice_volumes_equal_the_gathered_cell_volumes(dims, seed):
    from curvisplat.geometry.cells import (
        all_cells,
        cell_boxes,
        cell_boxes_numpy,
        cell_volumes,
        lattice_volumes,
        lattice_volumes_numpy,
    )

    rng = np.random.default_rng(seed)
    pts = curved_grid(dims).points + rng.normal(scale=0.02, size=(*dims, 3))
    fast = lattice_volumes(pts)
    assert fast.shape == (int(np.prod(np.array(dims) - 1)),)
    # the same sums in the same order: bit for bit
    np.testing.assert_array_equal(fast, cell_volumes(pts, all_cells(dims)))
    np.testing.assert_array_equal(fast, lattice_volumes_numpy(pts))
    np.testing.assert_array_equal(cell_boxes(pts), cell_boxes_numpy(pts))
    # the float32 boxes from the nodes in one pass: the float64 boxes rounded outward
    from curvisplat.geometry.blocks import _nodes_box, block_set
    from curvisplat.geometry.cells import boxes_float32, cell_boxes_float32

    np.testing.assert_array_equal(cell_boxes_float32(pts), boxes_float32(cell_boxes(pts)))
    # and one unblanked block's box is its nodes' (no cell boxes made for it)
    box = block_set([cs.CurvilinearGrid(pts)], tree=False).box
    np.testing.assert_array_equal(box, _nodes_box(cell_boxes(pts)))


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.floats(allow_nan=False, allow_infinity=False, width=64)
        | st.floats(allow_nan=False, width=32).map(float)
        | st.sampled_from([0.0, -0.0, 1e-50, -1e-50, 1e-45, -1e-45, 3.5e38, -3.5e38]),
        min_size=6,
        max_size=60,
    ).filter(lambda v: len(v) % 6 == 0)
)
def test_float32_rounding_outward_is_numpys_nextafter_bit_for_bit(values):
    # the kernels step to a float32's neighbour from its bits (no library call): the
    # same float32 as numpy's rounding and nextafter, for zeros of either sign,
    # subnormals, values a float32 holds exactly, and values past its range
    from curvisplat.geometry.cells import boxes_float32

    boxes = np.array(values).reshape(-1, 6)
    with np.errstate(over="ignore"):
        low, high = boxes[:, :3].astype(np.float32), boxes[:, 3:].astype(np.float32)
        low = np.where(low > boxes[:, :3], np.nextafter(low, np.float32(-np.inf)), low)
        high = np.where(high < boxes[:, 3:], np.nextafter(high, np.float32(np.inf)), high)
    got = boxes_float32(boxes)
    np.testing.assert_array_equal(got.view(np.int32), np.hstack([low, high]).view(np.int32))


@given(
    st.lists(
        st.floats(-1e30, 1e30, allow_nan=False, allow_subnormal=False), min_size=6, max_size=60
    ).filter(lambda v: len(v) % 6 == 0)
)
def test_float32_boxes_hold_the_float64_boxes_one_ulp_out(values):
    from curvisplat.geometry.cells import boxes_float32

    boxes = np.sort(np.array(values).reshape(-1, 2, 3), axis=1).reshape(-1, 6)
    small = boxes_float32(boxes)
    assert small.dtype == np.float32 and small.shape == boxes.shape
    lo, hi = small[:, :3].astype(np.float64), small[:, 3:].astype(np.float64)
    assert np.all(lo <= boxes[:, :3]) and np.all(hi >= boxes[:, 3:])
    # no looser than the nearest float32 outward
    assert np.all(np.nextafter(small[:, :3], np.float32(np.inf)) > boxes[:, :3])
    assert np.all(np.nextafter(small[:, 3:], np.float32(-np.inf)) < boxes[:, 3:])


def test_lattice_volumes_of_a_box_are_its_cells():
    g = box_grid((4, 3, 5), lengths=(3.0, 1.0, 2.0))
    from curvisplat.geometry.cells import lattice_volumes

    np.testing.assert_allclose(lattice_volumes(g.points), 3.0 / 3 * 1.0 / 2 * 2.0 / 4, rtol=1e-12)


def test_uniform_points_fill_a_shell_by_its_area_and_do_not_depend_on_the_chunk(monkeypatch):
    """Points uniform in a cylindrical-shell sector (radius 1 to 2): the share within
    radius 1.5 is its share of the area, (1.5^2 - 1) / (2^2 - 1) = 5/12 (the cells'
    chords cut the arcs by under 1 %); and the per-cell bounds made a chunk of cells at
    a time give the same points for any chunk."""
    from curvisplat.geometry import cells as cell_module
    from curvisplat.geometry import uniform_points

    g = curved_grid((9, 13, 5))
    pts = uniform_points(g.points, g.cells(), 20_000, seed=4)
    r = np.hypot(pts[:, 0], pts[:, 1])
    assert np.mean(r < 1.5) == pytest.approx(5 / 12, abs=0.015)
    monkeypatch.setattr(cell_module, "BOUND_CHUNK", 7)
    np.testing.assert_array_equal(uniform_points(g.points, g.cells(), 20_000, seed=4), pts)


def _reference_tree_entries(grids, blanked):
    """The tree's entries by plain numpy: the valid cells' corner boxes, widened by
    1e-6 of their longest side (+1e-300), their ids stably sorted by the 30-bit Morton
    code of the widened boxes' centres (of the cells' lattice indices in a single block),
    and the boxes rounded outward to float32."""
    from curvisplat.geometry.cells import cell_boxes_numpy

    wide = np.concatenate([cell_boxes_numpy(g.points) for g in grids])
    ids = np.nonzero(~blanked)[0]
    wide = wide[ids]
    if ids.size == 0:
        return ids, np.zeros((0, 6), dtype=np.float32)
    pad = 1e-6 * (wide[:, 3:] - wide[:, :3]).max(axis=1) + 1e-300
    wide[:, :3] -= pad[:, None]
    wide[:, 3:] += pad[:, None]
    centre = 0.5 * (wide[:, :3] + wide[:, 3:])
    lo, span = centre.min(axis=0), np.ptp(centre, axis=0)
    q = np.where(span > 0, (1023.0 * (centre - lo) / np.where(span > 0, span, 1)), 0)
    q = q.astype(np.int64)
    if len(grids) == 1:
        lattice = np.array(grids[0].dims) - 1
        q = np.stack(np.unravel_index(ids, lattice[::-1])[::-1], axis=1).astype(np.int64)
        shift = 0
        while (lattice.max() - 1) >> shift >= 1024:
            shift += 1
        q >>= shift
    code = np.zeros(ids.size, dtype=np.int64)
    for bit in range(10):
        for a in range(3):
            code |= ((q[:, a] >> bit) & 1) << (3 * bit + a)
    order = np.argsort(code, kind="stable")
    boxes = wide.astype(np.float32)
    low, high = boxes[:, :3], boxes[:, 3:]
    low[low > wide[:, :3]] = np.nextafter(low, -np.inf)[low > wide[:, :3]]
    high[high < wide[:, 3:]] = np.nextafter(high, np.inf)[high < wide[:, 3:]]
    return ids[order], boxes[order]


@settings(max_examples=30, deadline=None)  # (the first example may compile the kernel)
@given(st.integers(0, 2**32 - 1), st.booleans(), st.booleans())
def test_the_tree_entries_are_the_sorted_widened_boxes(seed, two, clustered):
    """The hierarchy's entries made from the nodes in one kernel (no float64 boxes on the
    way) are what the plain numpy pipeline gives, bit for bit: random warped blocks
    (cells clustered a thousand-fold, so that many centres share a Morton code: ties in
    index order), one or two of them, some cells blanked."""
    from curvisplat.geometry.blocks import block_set

    rng = np.random.default_rng(seed)
    grids = []
    for b in range(1 + two):
        dims = tuple(int(d) for d in rng.integers(2, 9, 3))
        axes = [np.linspace(0.0, 1.0, d) for d in dims]
        if clustered:
            axes[2] = np.geomspace(1e-3, 1.0, dims[2]) - 1e-3
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
        pts += rng.uniform(-0.2, 0.2, pts.shape) / max(dims) + 0.5 * b
        iblank = (rng.random(dims) > 0.1).astype(np.int32)
        grids.append(cs.CurvilinearGrid(pts, iblank=iblank))
    blocks = block_set(grids)
    cells, boxes = _reference_tree_entries(grids, blocks.blanked)
    np.testing.assert_array_equal(blocks.tree_cells, cells)
    np.testing.assert_array_equal(blocks.tree_boxes, boxes)


@pytest.mark.parametrize("dims", [(1500, 3, 2), (2, 2100, 4)])
def test_a_long_blocks_tree_follows_its_lattice_coarsened_to_ten_bits(dims):
    """A single block's tree orders its cells by the Morton code of their lattice
    indices, each shifted down alike until the longest fits 10 bits (ties in index
    order), as the numpy reference does; and it locates every cell's centre in that
    cell."""
    from curvisplat.geometry import block_set, locate_points

    rng = np.random.default_rng(7)
    axes = [np.linspace(0.0, 1.0, d) for d in dims]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    pts += rng.uniform(-0.2, 0.2, pts.shape) / max(dims)
    grid = cs.CurvilinearGrid(pts)
    blocks = block_set([grid])
    cells, boxes = _reference_tree_entries([grid], blocks.blanked)
    np.testing.assert_array_equal(blocks.tree_cells, cells)
    np.testing.assert_array_equal(blocks.tree_boxes, boxes)
    assert not np.array_equal(cells, np.sort(cells))  # (the order is not the lattice's)
    centres = np.concatenate([grid.points[i : i + 2, j : j + 2, k : k + 2].reshape(-1, 3).mean(0)[None]
                              for k in range(dims[2] - 1) for j in range(dims[1] - 1)
                              for i in range(dims[0] - 1)])  # fmt: skip
    found, lids, _ = locate_points(blocks, centres)
    np.testing.assert_array_equal(found, 0)
    np.testing.assert_array_equal(lids, np.arange(centres.shape[0]))


@settings(max_examples=60, deadline=None)
@given(
    arrays(
        np.float64,
        st.tuples(st.integers(1, 40), st.integers(1, 6)),
        elements=st.floats(allow_nan=True, allow_infinity=True, width=64),
    )
)
def test_column_extremes_are_numpys_reductions_along_the_rows(a):
    """The boxes' per-column reductions (quicker for tall arrays) give what numpy's
    reduction along axis 0 gives, NaN and infinities included."""
    from curvisplat._columns import column_max, column_min

    np.testing.assert_array_equal(column_min(a), a.min(axis=0))
    np.testing.assert_array_equal(column_max(a), a.max(axis=0))
    strided = a[::2]
    np.testing.assert_array_equal(column_min(strided), strided.min(axis=0))


@pytest.mark.parametrize("dtype", [np.int32, np.int64])
def test_valid_cells_are_the_unblanked_ids_in_order(dtype):
    """:func:`..geometry.blocks.valid_cells` (an ``arange`` where nothing is blanked) is
    ``np.flatnonzero`` of the unblanked cells, in the dtype asked for."""
    from curvisplat.geometry.blocks import valid_cells

    rng = np.random.default_rng(5)
    for blanked in (np.zeros(1000, bool), rng.random(1000) < 0.3, np.ones(7, bool),
                    np.zeros(0, bool)):  # fmt: skip
        got = valid_cells(blanked, dtype)
        assert got.dtype == dtype
        np.testing.assert_array_equal(got, np.flatnonzero(~blanked))
