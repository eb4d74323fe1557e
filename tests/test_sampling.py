"""Poisson sphere/ellipsoid resampling on analytic grids and the blunt fin."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import box_grid
from hypothesis import example, given, settings
from hypothesis import strategies as st

import curvisplat as cs
from curvisplat.analysis import jacobian, scalar_variance
from curvisplat.geometry import trilinear


def _const(g: cs.CurvilinearGrid) -> np.ndarray:
    return np.ones(g.dims)


def test_uniform_box_gives_spheres_of_the_expected_radius():
    g = box_grid((7, 7, 7), (1.0, 1.0, 1.0))  # spacing 1/6
    s = cs.resample(g, _const(g), lam=0.8)
    assert s.n_ellipsoids == 0 and s.n_spheres > 50
    np.testing.assert_allclose(s.sphere_radii, (1 / 6) / 0.8, rtol=1e-6)
    assert s.poisson_violations() == 0
    assert s.coverage(g, n=20_000) >= 0.999


@pytest.mark.parametrize("origin", [3e3, -7e4])
def test_a_grid_far_from_the_origin_keeps_no_centre_inside_an_earlier_extent(origin):
    """The set stores its centres in float32: 1e-7 of their distance from the origin
    is up to a hundredth of a radius here, far past the sampler's slack. Each dart is
    tested where it will be stored, so the stored set holds no centre inside an earlier
    extent (darts rounded only after their test left 1 and 67), and still covers the
    grid."""
    g = box_grid((9, 9, 9), (4.0, 1.0, 1.0), origin=(origin, origin, -origin))
    s = cs.resample(g, _const(g), lam=0.8, weights=False)
    assert s.n_points > 700
    assert s.poisson_violations() == 0
    assert s.coverage(g, n=20_000) >= 0.999


def test_box_stretched_50_fold_gives_ellipsoids_along_the_stretch():
    g = box_grid((6, 6, 6), (50.0, 1.0, 1.0))  # cells 10 x 0.2 x 0.2
    s = cs.resample(g, _const(g), lam=1.0)
    assert s.n_spheres == 0 and s.n_ellipsoids > 20
    ax = s.ellipsoid_axes.astype(float)
    lengths = np.linalg.norm(ax, axis=2)
    np.testing.assert_allclose(lengths[:, 0], 10.0, rtol=1e-5)
    np.testing.assert_allclose(lengths[:, 1:], 0.2, rtol=1e-5)
    cos = np.abs(ax[:, 0, 0]) / lengths[:, 0]
    assert cos.min() > 1 - 1e-6
    # the axes are orthogonal
    gram = np.einsum("mab,mcb->mac", ax, ax)
    off = gram - np.einsum("mab->ma", gram)[..., None] * np.eye(3)
    assert np.abs(off).max() < 1e-5
    assert s.poisson_violations() == 0


def thin_shell(dims=(12, 10, 6)) -> cs.CurvilinearGrid:
    """A sheared cylindrical shell, thin in the radial direction (i)."""
    i, j, k = np.meshgrid(*[np.linspace(0, 1, n) for n in dims], indexing="ij")
    r = 2.0 + 0.05 * i
    theta = 1.5 * j + 0.3 * k
    pts = np.stack([r * np.cos(theta), r * np.sin(theta), 1.0 * k + 0.4 * j], axis=-1)
    return cs.CurvilinearGrid(pts)


def test_curved_sheared_grid_axes_follow_the_jacobian():
    g = thin_shell()
    s = cs.resample(g, _const(g), lam=1.0)
    assert s.n_ellipsoids > 20
    jac = jacobian(g.points).reshape(*g.dims, 9)
    jp = trilinear(jac, s.ellipsoid_cells, s.ellipsoid_uvw).reshape(-1, 3, 3)
    ax = s.ellipsoid_axes.astype(float)
    lengths = np.linalg.norm(ax, axis=2)
    # the longest axis is along a Jacobian column, the shortest along the thin (i) one's
    # normal: the cross product of the two long axes is parallel to d/di's normal part
    long_dir = ax[:, 0] / lengths[:, 0, None]
    cols = jp / np.linalg.norm(jp, axis=1, keepdims=True)  # columns normalised
    best = np.max(np.abs(np.einsum("ma,mad->md", long_dir, cols)), axis=1)
    assert best.min() > 0.999
    normal = np.cross(cols[:, :, 1], cols[:, :, 2])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    short = ax[:, 2] / lengths[:, 2, None]
    assert np.abs(np.einsum("ma,ma->m", short, normal)).min() > 0.999
    assert s.poisson_violations() == 0


def test_determinism_and_seed():
    g = thin_shell((8, 6, 5))
    a = cs.resample(g, _const(g), lam=1.0, seed=3)
    b = cs.resample(g, _const(g), lam=1.0, seed=3)
    c = cs.resample(g, _const(g), lam=1.0, seed=4)
    np.testing.assert_array_equal(a.sphere_centers, b.sphere_centers)
    np.testing.assert_array_equal(a.ellipsoid_axes, b.ellipsoid_axes)
    assert a.n_points != c.n_points or not np.array_equal(a.ellipsoid_centers, c.ellipsoid_centers)


def test_values_and_computational_coordinates():
    g = box_grid((6, 5, 4), (2.0, 1.0, 1.0))
    x = g.points[..., 0]
    g = g.with_fields(s=1 + x, t=x * 3 - 2)
    s = cs.resample(g, "s", lam=0.9)
    np.testing.assert_allclose(s.values(), 1 + s.centers()[:, 0], atol=1e-5)
    mapped = g.map(
        np.concatenate([s.sphere_cells, s.ellipsoid_cells]),
        np.concatenate([s.sphere_uvw, s.ellipsoid_uvw]),
    )
    np.testing.assert_allclose(mapped, s.centers(), atol=1e-5)
    t = s.revalue(g, "t")
    np.testing.assert_allclose(t.values(), 3 * s.centers()[:, 0] - 2, atol=1e-4)
    assert t.meta["scalar"] == "t"
    np.testing.assert_array_equal(t.sphere_centers, s.sphere_centers)


def test_variance_raises_the_density_where_the_scalar_jumps():
    g = box_grid((12, 6, 6), (1.0, 0.5, 0.5))
    x = g.points[..., 0]
    step = np.tanh((x - 0.5) * 40)
    s = cs.resample(g, step, lam=0.8)
    near = np.abs(s.centers()[:, 0] - 0.5) < 0.1
    far = np.abs(s.centers()[:, 0] - 0.5) > 0.3
    # per unit length along x, more points near the jump
    assert near.sum() / 0.2 > 2 * far.sum() / 0.4
    lin = cs.resample(g, step, lam=0.8, variance_mode="linear")
    assert lin.n_points > s.n_points


def test_no_point_in_blanked_cells():
    g = box_grid((8, 6, 6))
    ib = np.ones(g.dims, int)
    ib[:4] = 0  # nodes i < 4 blanked: cells i < 4 touch a zero
    g = cs.CurvilinearGrid(g.points, iblank=ib)
    s = cs.resample(g, _const(g), lam=0.8)
    cells = np.concatenate([s.sphere_cells, s.ellipsoid_cells])
    assert s.n_points > 0 and cells[:, 0].min() >= 4


def test_target_points_within_five_percent():
    g = thin_shell((10, 8, 6))
    s = cs.resample(g, _const(g), target_points=3000)
    assert abs(s.n_points - 3000) <= 150
    assert s.meta["parameters"]["target_points"] == 3000


def test_bad_parameters_are_typed():
    g = box_grid()
    with pytest.raises(cs.CurvisplatError, match="variance_mode"):
        cs.resample(g, _const(g), variance_mode="cubic")
    with pytest.raises(cs.CurvisplatError, match="lam"):
        cs.resample(g, _const(g), lam=-1)
    with pytest.raises(cs.FieldError, match="unknown field"):
        cs.resample(g, "nope")
    with pytest.raises(cs.CurvisplatError, match="target_points must be in 1 .. 20,000,000"):
        cs.resample(g, _const(g), target_points=10**9)


def test_a_set_too_large_for_memory_is_refused_before_any_allocation():
    g = box_grid()  # radii about 0.25 / lam: lam 2000 predicts about 1e11 points
    with pytest.raises(cs.CurvisplatError, match=r"lam=2000 would make about .* points"):
        cs.resample(g, _const(g), lam=2000.0)
    s = cs.resample(g, _const(g), lam=2000.0, max_points=500, weights=False)
    assert s.n_points == 500  # max_points allows it, and sizes the arrays by itself


# ------------------------------------------------------------------ files


def test_save_load_round_trip_with_exact_keys(tmp_path):
    g = thin_shell((8, 6, 5))
    s = cs.resample(g, _const(g), lam=1.0)
    s.save(tmp_path / "s.npz")
    with np.load(tmp_path / "s.npz") as z:
        keys = set(z.files)
        for key in (
            "sphere_centers",
            "sphere_radii",
            "sphere_values",
            "ellipsoid_centers",
            "ellipsoid_axes",
            "ellipsoid_values",
        ):
            assert z[key].dtype == np.float32
        meta = json.loads(str(z["meta"]))
    assert {
        "sphere_centers",
        "sphere_radii",
        "sphere_values",
        "ellipsoid_centers",
        "ellipsoid_axes",
        "ellipsoid_values",
        "meta",
    } <= keys
    assert {"source", "scalar", "parameters", "seed", "version"} <= set(meta)
    back = cs.SplatSet.load(tmp_path / "s.npz")
    for key in ("sphere_centers", "ellipsoid_axes", "sphere_cells", "ellipsoid_uvw", "sphere_rank"):
        np.testing.assert_array_equal(getattr(back, key), getattr(s, key))
    assert back.meta == s.meta
    assert back.poisson_violations() == 0
    # the grid's boundary surface travels with the set
    pts, quads = g.boundary_surface()
    np.testing.assert_array_equal(back.boundary_quads, quads)
    np.testing.assert_allclose(back.boundary_points, pts, rtol=1e-6)


def _write(path, **arrays):
    base = {
        "sphere_centers": np.zeros((2, 3), np.float32),
        "sphere_radii": np.ones(2, np.float32),
        "sphere_values": np.zeros(2, np.float32),
        "ellipsoid_centers": np.zeros((1, 3), np.float32),
        "ellipsoid_axes": np.eye(3, dtype=np.float32)[None],
        "ellipsoid_values": np.zeros(1, np.float32),
    }
    base.update(arrays)
    base = {k: v for k, v in base.items() if v is not None}
    np.savez(path, **base)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"sphere_radii": None}, "missing sphere_radii"),
        ({"sphere_radii": np.ones(3, np.float32)}, "sphere_radii has 3 rows"),
        ({"ellipsoid_axes": np.ones((1, 3), np.float32)}, "ellipsoid_axes has shape"),
        ({"sphere_centers": np.full((2, 3), np.nan, np.float32)}, "NaN or infinite"),
        ({"sphere_radii": np.array([1.0, -1.0], np.float32)}, "positive"),
        ({"boundary_points": np.zeros((3, 3), np.float32)}, "come together"),
        (
            {
                "boundary_points": np.zeros((3, 3), np.float32),
                "boundary_quads": np.array([[0, 1, 2, 3]], np.int32),
            },
            r"must lie in \[0, 3\)",
        ),
    ],
)
def test_bad_splat_files_are_typed(tmp_path, change, message):
    _write(tmp_path / "bad.npz", **change)
    with pytest.raises(cs.SplatFileError, match=message) as info:
        cs.SplatSet.load(tmp_path / "bad.npz")
    assert "bad.npz" in str(info.value)


def test_not_an_npz_is_typed(tmp_path):
    (tmp_path / "x.npz").write_text("hello")
    with pytest.raises(cs.SplatFileError, match="not a readable"):
        cs.SplatSet.load(tmp_path / "x.npz")


# ------------------------------------------------------------------ the blunt fin


def test_blunt_fin_paper_parameters(blunt_fin, fin_splats):
    s = fin_splats
    assert 80_000 <= s.n_points <= 92_000
    assert s.n_ellipsoids / s.n_points < 0.15
    assert s.poisson_violations() == 0
    assert s.coverage(blunt_fin, n=100_000) >= 0.999


def test_blunt_fin_ellipsoids_only_in_thin_cells(blunt_fin, fin_splats):
    from curvisplat.sampling.poisson import node_grid_size

    size = node_grid_size(blunt_fin.points)
    ratio = size.max(axis=-1) / size.min(axis=-1)
    at = trilinear(ratio, fin_splats.ellipsoid_cells, fin_splats.ellipsoid_uvw)
    assert np.median(at) > 10
    sph = trilinear(ratio, fin_splats.sphere_cells, fin_splats.sphere_uvw)
    assert np.median(sph) < np.median(at)


def test_blunt_fin_walls_are_a_prism_fin_on_a_plane_plate(blunt_fin):
    from curvisplat.datasets import blunt_fin_wall_distance

    p = blunt_fin.points
    assert np.abs(p[:, 0, :, :2] - p[:, 0, :1, :2]).max() < 2e-3  # the fin: a prism along z
    assert np.abs(p[:, :, 0, 2]).max() == 0.0  # the plate: z = 0
    fin_nodes = p[:, 0, 1:, :].reshape(-1, 3)
    assert blunt_fin_wall_distance(fin_nodes, blunt_fin).max() < 0.01
    probes = np.array([[5.0, 2.501, 3.0], [-1.5, 0.0, 4.0], [3.0, 4.0, 0.25]])
    # beside the flat side, ahead of the nose (centre (0.5, 0), radius 0.5), above the plate
    np.testing.assert_allclose(blunt_fin_wall_distance(probes), [2.0, 1.5, 0.25], atol=0.01)


def test_blunt_fin_ellipsoids_lie_near_the_fin_and_the_plate(blunt_fin, fin_splats):
    from curvisplat.datasets import blunt_fin_wall_distance
    from curvisplat.geometry import uniform_points

    ell = blunt_fin_wall_distance(fin_splats.ellipsoid_centers, blunt_fin)
    sph = blunt_fin_wall_distance(fin_splats.sphere_centers, blunt_fin)
    uniform = uniform_points(blunt_fin.points, blunt_fin.cells(), 20_000, seed=1)
    vol = blunt_fin_wall_distance(uniform, blunt_fin)
    # within the fin's half-thickness (0.5) of a wall: most ellipsoids, a seventh of the volume
    assert np.mean(ell < 0.5) > 0.9
    assert np.mean(ell < 1.0) > 0.98
    assert np.mean(vol < 0.5) < 0.2
    assert np.median(ell) < 0.5 * np.median(sph)


def test_same_seed_gives_a_byte_identical_file(tmp_path):
    g = thin_shell((8, 6, 5))
    cs.resample(g, _const(g), lam=1.0, seed=7).save(tmp_path / "a.npz")
    cs.resample(g, _const(g), lam=1.0, seed=7).save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()


def _numpy_fields(points: np.ndarray, values: np.ndarray) -> np.ndarray:
    from curvisplat.sampling.poisson import node_grid_size

    dims = values.shape
    return np.concatenate(
        [
            jacobian(points).reshape(*dims, 9),
            node_grid_size(points),
            scalar_variance(values),
            values.reshape(*dims, 1),
        ],
        axis=-1,
    )


def test_node_fields_kernel_is_the_analysis_functions_bit_for_bit(blunt_fin):
    from curvisplat.sampling.poisson import block_fields

    points = np.ascontiguousarray(blunt_fin.points, dtype=np.float64)
    values = blunt_fin.scalar_values("density")[0]
    fields, sigma = block_fields(points, values)
    assert fields.dtype == np.float32  # computed in float64, rounded once
    np.testing.assert_array_equal(fields, _numpy_fields(points, values).astype(np.float32))
    np.testing.assert_array_equal(sigma, scalar_variance(values))  # the float64 variance
    np.testing.assert_array_equal(sigma.astype(np.float32), fields[..., 12:15])
    given = np.random.default_rng(1).random((*values.shape, 3))
    fields, sigma = block_fields(points, values, given)
    np.testing.assert_array_equal(fields[..., 12:15], given.astype(np.float32))
    assert sigma is given or np.array_equal(sigma, given)


@settings(max_examples=40, deadline=None)
@given(
    st.tuples(*(st.integers(2, 5) for _ in range(3))),
    st.integers(0, 2**32 - 1),
    st.lists(st.tuples(st.integers(0, 2), st.integers(0, 4)), max_size=3),
)
@example((2, 2, 3), 0, [(0, 0), (1, 0), (2, 0)])  # nodes with every edge collapsed
@example((2, 2, 2), 0, [(0, 0), (1, 0), (2, 0)])  # every node at one point
def test_node_fields_kernel_on_random_grids_with_collapsed_edges(dims, seed, collapse):
    """Random warped lattices, some node layers collapsed onto their neighbours (zero
    distances: the grid size's fallbacks), against the numpy functions."""
    from curvisplat.sampling.poisson import block_fields

    rng = np.random.default_rng(seed)
    axes = np.meshgrid(*(np.arange(n, dtype=np.float64) for n in dims), indexing="ij")
    points = np.stack(axes, axis=-1) + 0.3 * rng.standard_normal((*dims, 3))
    for axis, layer in collapse:
        if layer + 1 < dims[axis]:
            index = [slice(None)] * 3
            index[axis] = layer + 1
            source = list(index)
            source[axis] = layer
            points[tuple(index)] = points[tuple(source)]
    values = rng.standard_normal(dims)
    fields, _ = block_fields(np.ascontiguousarray(points), values)
    np.testing.assert_array_equal(fields, _numpy_fields(points, values).astype(np.float32))


def test_small_pages_turns_numpys_huge_pages_off_and_restores_them():
    import threading

    from curvisplat._sparse import _switch, small_pages

    switch = _switch()
    if switch is None:
        pytest.skip("this numpy has no switch of huge pages")
    before = switch(True)
    try:
        with small_pages():
            assert switch(False) is False  # off inside
            with small_pages():  # nested
                pass
            assert switch(False) is False  # still off after the inner block
            done = threading.Event()

            def other() -> None:  # a concurrent block ending first changes nothing
                with small_pages():
                    pass
                done.set()

            threading.Thread(target=other).start()
            assert done.wait(10)
            assert switch(False) is False
        assert switch(True) is True  # restored on the last exit
    finally:
        switch(before)


def test_trim_heap_hands_freed_heap_pages_back_on_glibc():
    """Arrays that glibc served from its heap (below its grown mmap threshold) stay
    resident when freed until trim_heap hands their pages back."""
    import os
    import sys

    from curvisplat._sparse import _malloc_trim, trim_heap

    if not sys.platform.startswith("linux") or _malloc_trim() is None:
        pytest.skip("glibc only")

    def rss() -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

    big = np.ones(8 << 20, dtype=np.uint8)  # freed: the threshold grows past 1 MiB
    del big
    held = [np.ones(1 << 20, dtype=np.uint8) for _ in range(96)]  # 96 MiB from the heap
    last = held.pop()  # keeps the heap's top in use: glibc cannot shrink it on its own
    del held
    before = rss()
    trim_heap()
    assert before - rss() > 48 << 20
    assert last[0] == 1


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(*(st.integers(0, 2**21 - 1) for _ in range(3))), min_size=1))
def test_the_weights_morton_codes_interleave_the_cells_bits(cells):
    """The weights visit the points along a Morton curve of their cells: bit b of i, j,
    k at bits 3 b, 3 b + 1, 3 b + 2 (against an interleaving bit by bit)."""
    from curvisplat.geometry.cells import morton_codes

    cells = np.array(cells, dtype=np.int64)
    want = [
        sum(((int(c[a]) >> b) & 1) << (3 * b + a) for b in range(21) for a in range(3))
        for c in cells
    ]
    assert morton_codes(cells).tolist() == want


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 2), *(st.integers(0, 2**21 - 1) for _ in range(3))), max_size=300
    ),
    st.sampled_from([3, 300, 2**21 - 1]),
)
def test_the_weights_cell_order_is_lexsorts(rows, side):
    """The weights' order of the points (by block, then by their cells' Morton codes,
    stably) is np.lexsort's, packed into one sort where it fits and not where it does
    not (cells up to 2^21 a side)."""
    from curvisplat.geometry.cells import morton_codes
    from curvisplat.sampling.weights import _cell_order

    a = np.array(rows, dtype=np.int64).reshape(-1, 4)
    blocks, cells = a[:, 0].astype(np.int32), a[:, 1:] % (side + 1)
    want = np.lexsort((morton_codes(cells), blocks))
    got = _cell_order(cells, blocks)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, want)


def _pattern_weights(centers, axes, lengths, which, samples=16, seed=0):
    """Brute force of the weights over each extent's own pattern points (those
    kernel_weights draws for ``seed``), for the extents ``which`` of a set in the box
    [0, ``lengths``]: every extent near each pattern point tested (no cell lists, no point
    location: in a box, a point is in the grid when it is in the box). Returns the
    weights and the inside fractions (N,) (zero and one for the others)."""
    from curvisplat.geometry import unit_ball_maps
    from curvisplat.geometry.extents import extent_volumes
    from curvisplat.kernels import SIGMA

    n = centers.shape[0]
    minv = unit_ball_maps(axes)
    rb = np.sqrt(np.einsum("nab,nab->na", axes, axes)).max(axis=1)
    rng = np.random.default_rng(seed)
    radius = ((np.arange(samples) + rng.random(samples)) / samples) ** (1.0 / 3.0)
    direction = rng.normal(size=(samples, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    pattern = radius[:, None] * direction
    h = np.exp(-(radius**2) / (2.0 * SIGMA**2))
    by_x = np.argsort(centers[:, 0])
    xs = centers[by_x, 0]
    reach = rb.max()
    frac, inside = np.zeros(n), np.ones(n)
    for i in which:
        p = centers[i] + pattern @ axes[i]  # (S, 3)
        keep = np.all((p >= 0.0) & (p <= lengths), axis=1)
        lo, hi = np.searchsorted(xs, [p[:, 0].min() - reach, p[:, 0].max() + reach])
        near = by_x[lo:hi]
        box = (centers[near] > p.min(axis=0) - reach) & (centers[near] < p.max(axis=0) + reach)
        near = near[np.all(box, axis=1)]
        d = p[:, None, :] - centers[near][None, :, :]  # (S, M, 3)
        u = np.einsum("mab,smb->sma", minv[near], d)
        r2 = np.einsum("sma,sma->sm", u, u)
        v = np.where(r2 < 1.0, np.exp(-r2 / (2.0 * SIGMA**2)), 0.0)
        own = v[:, near == i][:, 0]
        share = own / v.sum(axis=1)
        frac[i] = share[keep].sum() / samples
        inside[i] = h[keep].sum() / h.sum()
    return frac * extent_volumes(axes), inside


def test_the_weights_near_the_boundary_equal_a_brute_force_sum():
    """A point whose extent crosses the grid's boundary gets its extent's volume times
    its mean Shepard share over its 16 pattern points (:func:`_pattern_weights`), on a
    set big enough that the ring of lists the weights keep gathered wraps (this fails
    when a kept list is not dropped once the ring writes over it, or when a kept list
    loses its last chunk). Every inside fraction is checked: all of an extent is inside
    when it does not reach a face."""
    lengths = np.array([1.0, 0.8, 0.6])
    g = box_grid((17, 14, 11), tuple(lengths))
    x = g.points[..., 0]
    s = cs.resample(g, np.sin(6.0 * x) + 2.0 * x, lam=1.4, hierarchy=False)
    assert s.n_points > 3000
    centers = s.centers().astype(np.float64)
    axes = s.axes().astype(np.float64)
    rb = np.sqrt(np.einsum("nab,nab->na", axes, axes)).max(axis=1)
    gap = np.minimum(centers, lengths - centers).min(axis=1)
    crossing = np.flatnonzero(gap < rb)  # (an extent's bounding ball reaches a face)
    assert crossing.size > 1000
    want, inside = _pattern_weights(centers, axes, lengths, crossing)
    # (the set keeps them in float32: 6e-8 of rounding; an extent missed from a list moves
    # a share by about its kernel's value there over the sum, 1e-3 and more)
    np.testing.assert_allclose(s.weights()[crossing], want[crossing], rtol=1e-6, atol=0)
    np.testing.assert_allclose(s.inside_fractions(), inside, rtol=1e-6, atol=0)


def test_the_weights_inside_equal_a_brute_force_sum_over_the_cells_points():
    """A point whose extent lies inside the grid gets its extent's volume times the
    ratio of the sums of its Shepard share and of its kernel's value over the cells'
    points, times the kernel's mean over the unit ball: recomputed here by testing every
    extent at every point of every cell, on a box whose extents are all alike (so that
    every cell gets the same number of points). The estimate is also checked against a
    fine Monte Carlo sum of the share over each extent."""
    from curvisplat.geometry import unit_ball_maps
    from curvisplat.geometry.extents import extent_volumes
    from curvisplat.kernels import SIGMA
    from curvisplat.sampling import _weights
    from curvisplat.sampling.weights import CELL_SHARE, _ball_mean, _cell_seed

    lengths = np.array([1.0, 0.9, 0.8])
    dims = (16, 15, 13)
    g = box_grid(dims, tuple(lengths))
    s = cs.resample(g, np.ones(dims), lam=1.2, hierarchy=False)
    n = s.n_points
    centers = s.centers().astype(np.float64)
    axes = s.axes().astype(np.float64)
    volumes = extent_volumes(axes)
    assert n > 2000 and np.ptp(volumes) < 1e-6 * volumes.max()  # alike
    minv = unit_ball_maps(axes)
    rb = np.sqrt(np.einsum("nab,nab->na", axes, axes)).max(axis=1)
    gap = np.minimum(centers, lengths - centers).min(axis=1)
    inner = np.flatnonzero(gap > 1.01 * rb)
    assert inner.size > 500
    cells = np.array(dims) - 1
    size = lengths / cells
    cell_volume = float(np.prod(size))
    count = int(np.ceil(16 * CELL_SHARE * cell_volume / volumes.max()))
    offsets = np.empty((count, 3))
    points = []
    for gid in range(int(np.prod(cells))):
        ijk = np.array([gid % cells[0], (gid // cells[0]) % cells[1], gid // (cells[0] * cells[1])])
        corner = np.ascontiguousarray(g.points[ijk[0], ijk[1], ijk[2]][None, :])
        key = np.uint64(_weights.cell_key(corner.view(np.uint64), 0, _cell_seed(0)))
        _weights.cell_points(key, count, offsets)
        points.append((ijk + offsets) * size)  # (count, 3)
    points = np.concatenate(points)
    shares, kernels = np.zeros(n), np.zeros(n)
    reach = rb.max()
    for lo in range(0, points.shape[0], 256):
        p = points[lo : lo + 256]
        box = (centers > p.min(axis=0) - reach) & (centers < p.max(axis=0) + reach)
        close = np.flatnonzero(np.all(box, axis=1))
        d = p[:, None, :] - centers[None, close, :]
        u = np.einsum("nab,snb->sna", minv[close], d)
        r2 = np.einsum("sna,sna->sn", u, u)
        v = np.where(r2 < 1.0, np.exp(-r2 / (2.0 * SIGMA**2)), 0.0)
        total = v.sum(axis=1, keepdims=True)
        shares[close] += (v / np.where(total > 0, total, 1.0)).sum(axis=0)
        kernels[close] += v.sum(axis=0)
    ratio = np.divide(shares, kernels, out=np.zeros(n), where=kernels > 0)
    want = volumes * _ball_mean("gaussian") * ratio
    np.testing.assert_allclose(s.weights()[inner], want[inner], rtol=1e-6, atol=0)
    assert np.all(s.inside_fractions()[inner] == 1.0)
    # closer to the extents' mean shares (a fine sum: 256 pattern points of their own) than
    # their own 16 pattern points come
    fine = _pattern_weights(centers, axes, lengths, inner, samples=256)[0][inner]
    pattern = _pattern_weights(centers, axes, lengths, inner)[0][inner]
    cells_error = np.sqrt(np.mean((want[inner] / fine - 1.0) ** 2))
    pattern_error = np.sqrt(np.mean((pattern / fine - 1.0) ** 2))
    assert cells_error < pattern_error


def test_sparse_pools_cost_no_memory_to_read_and_release_their_pages():
    """The sampler's pools (:func:`curvisplat._sparse.sparse_zeros`): pages never written
    read as zeros without taking memory (private maps: the system's zero page), written
    pages count, and :func:`~curvisplat._sparse.release` hands them back (the array
    still usable, zeros again on Linux)."""
    import os
    import sys

    from curvisplat._sparse import release, sparse_zeros

    if not sys.platform.startswith("linux"):
        pytest.skip("Linux's resident set only")

    def rss() -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

    pool = sparse_zeros((64 << 20) // 4, np.int32)  # 64 MiB
    before = rss()
    assert int(pool.sum()) == 0  # every page read
    assert rss() - before < 8 << 20
    pool[:] = 7
    assert rss() - before > 56 << 20
    release(pool)
    assert rss() - before < 8 << 20
    assert int(pool.sum()) == 0
    pool[::1024] = 1  # written again: one int a page
    assert int(pool.sum()) == pool.size // 1024
    release(np.ones(10))  # not a pool: nothing happens
