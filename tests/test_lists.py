"""The sampler's per-cell extent lists against brute force: every extent that holds a
point is found from the point's cell, whatever the float32 rounding of the lists' balls
and of the cells' boxes far from the origin."""

from __future__ import annotations

import numpy as np
from helpers import box_grid
from hypothesis import given, settings
from hypothesis import strategies as st


def _extents(rng, n, cell, spheres):
    """(n, 3, 3) semi-axes (rows) of random extents about a cell's size."""
    lengths = rng.uniform(0.3, 1.5, size=(n, 3)) * cell
    if spheres:
        lengths[:] = lengths[:, :1]
    turns = np.linalg.qr(rng.normal(size=(n, 3, 3)))[0]
    return lengths[:, :, None] * turns


@settings(max_examples=25, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from([0.0, 1e3, -5e4]),
    st.booleans(),
    st.integers(1, 40),
)
def test_list_find_finds_an_extent_exactly_where_one_holds_the_point(seed, origin, spheres, n):
    """Also the gap filling's search (:func:`._lists.near_find`) over the extents of the
    point's brick's list that reach its cell's box (:func:`._lists.gather_near`)."""
    from curvisplat.geometry import bounding_radii, cell_boxes, unit_ball_maps
    from curvisplat.geometry.blocks import block_set
    from curvisplat.geometry.cells import boxes_float32
    from curvisplat.sampling import _lists

    rng = np.random.default_rng(seed)
    dims, size = np.array([6, 5, 4]), 0.05
    grid = box_grid(tuple(dims), lengths=tuple(size * (dims - 1)), origin=(origin,) * 3)
    cells = dims - 1
    blocks = block_set([grid])
    boxes = boxes_float32(cell_boxes(np.ascontiguousarray(grid.points)))
    block_boxes = np.array([[*grid.bounds[0::2], *grid.bounds[1::2]]])

    def place(count):
        at = rng.integers(0, cells, size=(count, 3))
        p = origin + (at + rng.random((count, 3))) * size
        return p, at[:, 0] + cells[0] * (at[:, 1] + cells[1] * at[:, 2])

    centers, start = place(n)
    axes = _extents(rng, n, size, spheres)
    minv = np.ascontiguousarray(unit_ball_maps(axes))
    rb = np.ascontiguousarray(bounding_radii(axes))
    half = np.ascontiguousarray(np.sqrt(np.einsum("nab,nab->nb", axes, axes)))
    lists = _lists.new_lists(blocks, 4 * int(cells.prod()) + 4 * n, n)
    # the spheres (rotated semi-axes of one length) by their radius alone, as sampled:
    # their maps' diagonal r / r^2, 0 for an ellipsoid
    unit = np.where(spheres, rb / rb**2, 0.0)
    _lists.build_lists(centers, minv, half, rb, unit, start.astype(np.int64), boxes, blocks,
                       block_boxes, lists)  # fmt: skip
    assert not lists.state[_lists.OVERFLOWED]
    # query points: uniform in the grid, and just inside and outside the extents' surfaces
    points, lids = place(300)
    k = rng.integers(0, n, size=300)
    u = rng.normal(size=(300, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    for scale in (1.0 - 1e-6, 1.0 + 1e-6):
        near = centers[k] + scale * np.einsum("na,nab->nb", u, axes[k])
        inside_grid = np.all((near > origin) & (near < origin + cells * size), axis=1)
        near = near[inside_grid]
        at = np.minimum(((near - origin) / size).astype(np.int64), cells - 1)
        points = np.concatenate([points, near])
        lids = np.concatenate([lids, at[:, 0] + cells[0] * (at[:, 1] + cells[1] * at[:, 2])])
    for p, lid in zip(points, lids, strict=True):
        d = p - centers
        holds = (np.einsum("nab,nb->na", minv, d) ** 2).sum(axis=1) < 1.0
        holds &= (d**2).sum(axis=1) < rb**2
        found = _lists.list_find(p, int(lists.of[lid]), centers, minv, rb, unit, lists.heads, lists.ids,
                                 lists.balls, lists.fill, lists.nxt, 1.0)  # fmt: skip
        assert (found >= 0) == holds.any()
        if found >= 0:
            assert holds[found]
        # the gap filling's search: the extents of the cell's brick that reach its box
        room = 4 * n + 2 * _lists.CHUNK
        near_ids, near_balls = np.empty(room, dtype=np.int64), np.empty((4, room))
        count = _lists.gather_near(lists.of[lid], boxes[lid], lists.heads, lists.ids,
                                   lists.balls, lists.fill, lists.nxt, 1.0, near_ids,
                                   near_balls, room - _lists.CHUNK)  # fmt: skip
        assert 0 <= count <= n
        got = _lists.near_find(p, count, near_ids, near_balls, centers, minv, rb, unit, 1.0)
        assert (got >= 0) == holds.any()
        if got >= 0:
            assert holds[got]


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans(), st.sampled_from([0.0, 3e4]))
def test_a_cell_that_shares_a_point_with_an_extent_meets_it(seed, spheres, origin):
    """The list walk's overlap test (:func:`._lists._meets`: the two boxes, the mapped
    corners' box, and a separating axis through the cell box's middle) never turns down
    a cell that shares a point with the extent: on a randomly warped grid, extents of
    random shape and size are placed so that a random point on a face of a random cell
    lies just inside them (at unit-ball radius 1 - 1e-6 or deeper), most with their
    centre beyond that point (grazing the cell), with the cell boxes in float32 as the
    sampler keeps them."""
    from curvisplat.geometry import bounding_radii, cell_boxes, unit_ball_maps
    from curvisplat.geometry._trilinear import map_point
    from curvisplat.geometry.cells import boxes_float32
    from curvisplat.sampling import _lists

    rng = np.random.default_rng(seed)
    dims, size = np.array([5, 5, 5]), 0.1
    grid = box_grid(tuple(dims), lengths=tuple(size * (dims - 1)), origin=(origin,) * 3)
    nodes = grid.points + rng.uniform(-0.3, 0.3, grid.points.shape) * size  # warped cells
    boxes = boxes_float32(cell_boxes(np.ascontiguousarray(nodes)))
    flat = np.ascontiguousarray(nodes.reshape(-1, 3))
    cells = dims - 1
    si, sj = int(dims[1] * dims[2]), int(dims[2])
    frame, p = np.empty((5, 3)), np.empty(3)
    for _ in range(60):
        i, j, k = (int(x) for x in rng.integers(0, cells))
        g = i + cells[0] * (j + cells[1] * k)  # lattice order: i fastest
        row = i * si + j * sj + k  # the corner (i, j, k) among the nodes (k fastest)
        uvw = rng.random(3)
        uvw[rng.integers(3)] = rng.integers(2)  # a point on a face of the cell
        map_point(flat, row, si, sj, *uvw, p)
        middle = np.empty(3)
        map_point(flat, row, si, sj, 0.5, 0.5, 0.5, middle)
        lengths = rng.uniform(0.2, 3.0, 3) * size
        if spheres:
            lengths[:] = lengths[0]
        axes = (lengths[:, None] * np.linalg.qr(rng.normal(size=(3, 3)))[0])[None]
        minv = np.ascontiguousarray(unit_ball_maps(axes))
        depth = 1.0 - 10.0 ** rng.uniform(-6, 0)  # the point's unit-ball radius
        # the extent's centre outside the cell, beyond the point (the extent only
        # grazes the cell there), or in a random direction from the point
        d = p - middle if rng.random() < 0.7 else rng.normal(size=3)
        centers = (p + depth * d / np.linalg.norm(minv[0] @ d))[None]
        rb = np.ascontiguousarray(bounding_radii(axes))
        half = np.ascontiguousarray(np.sqrt(np.einsum("nab,nab->nb", axes, axes)))
        unit = rb / rb**2 if spheres else np.zeros(1)
        _lists._frame(0, centers, minv, half, rb, unit, frame)
        assert _lists._meets(g, row, si, sj, frame, boxes, flat, spheres)
        assert _lists._meets(g, row, si, sj, frame, boxes, flat, False)  # the general way


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([0.0, 3e4]))
def test_the_walk_tests_a_sphere_as_the_ellipsoid_it_stands_for(seed, origin):
    """:func:`._lists._meets` of a sphere by its radius alone (the map's first entry)
    and by its whole stored map come out the same for every cell of a randomly warped
    grid, spheres of random size placed anywhere near it (most cells turned down, some
    by the boxes, some by the separating axis, some by the mapped corners' box)."""
    from curvisplat.geometry import cell_boxes
    from curvisplat.geometry.cells import boxes_float32
    from curvisplat.sampling import _lists

    rng = np.random.default_rng(seed)
    dims, size = np.array([5, 5, 5]), 0.1
    grid = box_grid(tuple(dims), lengths=tuple(size * (dims - 1)), origin=(origin,) * 3)
    nodes = grid.points + rng.uniform(-0.3, 0.3, grid.points.shape) * size
    boxes = boxes_float32(cell_boxes(np.ascontiguousarray(nodes)))
    flat = np.ascontiguousarray(nodes.reshape(-1, 3))
    cells = dims - 1
    si, sj = int(dims[1] * dims[2]), int(dims[2])
    frame = np.empty((5, 3))
    met = 0
    for _ in range(20):
        r = rng.uniform(0.1, 2.0) * size
        centers = origin + rng.uniform(-0.1, 0.5, size=(1, 3))
        rb, half = np.array([r]), np.full((1, 3), r)
        minv = (np.eye(3) / r)[None]
        _lists._frame(0, centers, minv, half, rb, rb / rb**2, frame)
        for k in range(cells[2]):
            for j in range(cells[1]):
                for i in range(cells[0]):
                    g = i + cells[0] * (j + cells[1] * k)
                    row = i * si + j * sj + k
                    alone = _lists._meets(g, row, si, sj, frame, boxes, flat, True)
                    assert alone == _lists._meets(g, row, si, sj, frame, boxes, flat, False)
                    met += alone
    assert 0 < met < 20 * cells.prod()  # both kinds of answer came up


@settings(max_examples=300, deadline=None)
@given(
    st.floats(1e-9, 1e6),
    st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3),
    st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3),
)
def test_a_sphere_kept_by_its_radius_alone_is_bit_for_bit_its_stored_map(r, centre, offset):
    """The sampler keeps a sphere's radius only (its unit-ball map, axes and half widths
    never written): the radius, the map's diagonal and the half widths it stands for are
    exactly what storing the sphere as an ellipsoid gives, and the map's other terms add
    exact zeros, so every test of a point against the sphere comes out the same."""
    from curvisplat.sampling import _lists, _rate

    axes = r * np.eye(3)
    kept, whole = _lists.new_extents(1), _lists.new_extents(1)
    p = np.array(centre)
    _rate.store_extent(0, p, axes, True, kept)
    _rate.store_extent(0, p, axes, False, whole)
    assert kept.rb[0] == whole.rb[0] == r
    assert not kept.minv.any() and not kept.axes.any() and not kept.half.any()
    m = _lists.sphere_map(0, kept.rb)
    assert kept.unit[0] == m and whole.unit[0] == 0.0  # what tells a sphere
    assert np.array_equal(whole.minv[0], m * np.eye(3))
    assert np.array_equal(whole.half[0], [r, r, r])
    d = np.array(offset)
    mapped = whole.minv[0] @ d  # numpy's sums of the three products, as the kernels'
    rows = [whole.minv[0, a, 0] * d[0] + whole.minv[0, a, 1] * d[1] + whole.minv[0, a, 2] * d[2]
            for a in range(3)]  # fmt: skip
    assert np.array_equal(np.square(rows), np.square(m * d))
    assert np.allclose(mapped, m * d, rtol=1e-15, atol=0)
    for slack in (0.5, 1.0, 1.01):
        q = p + d * (r / max(np.linalg.norm(d), 1e-300)) * slack  # on the grown surface
        for point in (q, p + d):
            assert _lists.inside(point, 0, kept.centers, kept.minv, kept.rb, kept.unit,
                                 slack) == _lists.inside(point, 0, whole.centers, whole.minv,
                                                         whole.rb, whole.unit, slack)  # fmt: skip


def _lowest_bits():
    from numba import njit

    from curvisplat._bits import lowest_bit, lowest_bit_table

    @njit
    def both(m):
        return lowest_bit(m), lowest_bit_table(m)

    return both


_both = _lowest_bits()


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 2**62))
def test_the_lowest_set_bit_is_the_masks_trailing_zeros(mask):
    """The kernels visit a chunk's hits by their lowest set bit: the intrinsic and the
    de Bruijn table both give the count of trailing zeros."""
    want = (mask & -mask).bit_length() - 1
    assert _both(np.int64(mask)) == (want, want)
