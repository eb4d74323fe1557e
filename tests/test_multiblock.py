"""Multi-block and overset grids: the union of the blocks' valid cells, sampled once.

Both cases are cut from the blunt fin, so the ideal answer is the single grid's: four
abutting blocks sharing a cell layer at each cut, and a background with a hole cut plus a
2-fold refined block over it (midpoint subdivision reproduces the trilinear interpolant
exactly)."""

from __future__ import annotations

import numpy as np
import pytest

import curvisplat as cs
from curvisplat.geometry import all_cells, block_set, cell_volumes, locate_points
from curvisplat.splatting.renderer import grid_mask

VIEWS = [(-110, 55, False), (30, 20, False), (-60, 35, True), (160, -25, True)]


@pytest.fixture(scope="module")
def split(blunt_fin):
    blocks = cs.datasets.blunt_fin_blocks(blunt_fin)
    return blocks, cs.resample(blocks)


@pytest.fixture(scope="module")
def overset(blunt_fin):
    blocks = cs.datasets.blunt_fin_overset(blunt_fin)
    return blocks, cs.resample(blocks)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a - b) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(1.0 / mse)


def over(img: np.ndarray, background: float) -> np.ndarray:
    return img[..., :3] + (1.0 - img[..., 3:4]) * background


def test_the_split_blocks_hold_the_single_grid(blunt_fin):
    blocks = cs.datasets.blunt_fin_blocks(blunt_fin)
    assert [b.dims for b in blocks] == [(22, 18, 32), (22, 16, 32), (20, 18, 32), (20, 16, 32)]
    np.testing.assert_array_equal(blocks[3].points, blunt_fin.points[20:, 16:])
    np.testing.assert_array_equal(blocks[1].field("density"), blunt_fin.field("density")[:22, 16:])


def test_refinement_reproduces_the_interpolant(blunt_fin):
    fine = cs.datasets.refine(blunt_fin, (9, 3, 2), (27, 17, 17))
    rng = np.random.default_rng(0)
    cells = np.stack([rng.integers(0, d - 1, 500) for d in fine.dims], axis=1)
    uvw = rng.random((500, 3))
    at = (cells + uvw) / 2.0 + np.array([9, 3, 2])  # the same points in coarse lattice units
    coarse_cells = np.minimum(np.floor(at).astype(int), np.array(blunt_fin.dims) - 2)
    for name in ("points", "density"):
        mine = fine.points if name == "points" else fine.field(name)
        theirs = blunt_fin.points if name == "points" else blunt_fin.field(name)
        np.testing.assert_allclose(
            cs.geometry.trilinear(mine, cells, uvw),
            cs.geometry.trilinear(theirs, coarse_cells, at - coarse_cells),
            rtol=1e-12,
            atol=1e-12,
        )


@pytest.mark.parametrize("case", ["split", "overset"])
def test_the_union_locates_like_the_single_grid(blunt_fin, case):
    """Every point of the single grid lies in the union, in a cell whose interpolant gives
    the single grid's value; points outside are outside."""
    blocks = getattr(cs.datasets, f"blunt_fin_{'blocks' if case == 'split' else 'overset'}")(
        blunt_fin
    )
    pts = cs.geometry.uniform_points(blunt_fin.points, blunt_fin.cells(), 3000, seed=2)
    owner, lid, uvw = locate_points(block_set(blocks), pts)
    assert np.all(owner >= 0)
    values = np.empty(len(pts))
    for b, g in enumerate(blocks):
        mine = owner == b
        ni, nj = g.dims[0] - 1, g.dims[1] - 1
        cells = np.stack([lid[mine] % ni, (lid[mine] // ni) % nj, lid[mine] // (ni * nj)], axis=1)
        values[mine] = cs.geometry.trilinear(g.field("density"), cells, uvw[mine])
    _, l1, u1 = locate_points(block_set([blunt_fin]), pts)
    ni, nj = 39, 31
    cells = np.stack([l1 % ni, (l1 // ni) % nj, l1 // (ni * nj)], axis=1)
    truth = cs.geometry.trilinear(blunt_fin.field("density"), cells, u1)
    np.testing.assert_allclose(values, truth, rtol=1e-9)
    if case == "overset":  # the finer block owns every point of its cells
        fine = blocks[1]
        inner = cs.geometry.uniform_points(fine.points, fine.cells(), 2000, seed=3)
        assert np.all(locate_points(block_set(blocks), inner)[0] == 1)
    far = np.array([[0.0, -1.0, 1.0], [20.0, 4.0, 2.0], [0.0, 2.0, -0.5]])
    assert np.all(locate_points(block_set(blocks), far)[0] == -1)


@pytest.mark.parametrize("case", ["split", "overset"])
def test_the_union_boundary_is_the_single_grids(blunt_fin, case, request):
    _, splats = request.getfixturevalue(case)
    for az, el, persp in VIEWS[:2]:
        cam = cs.Camera.orbit(blunt_fin.bounds, 96, 80, azimuth=az, elevation=el, perspective=persp)
        union = grid_mask((splats.boundary_points, splats.boundary_quads), cam)
        single = grid_mask(blunt_fin.boundary_surface(), cam)
        assert np.mean(union != single) < 0.002  # a pixel or two on the silhouette's edge


@pytest.mark.parametrize("case", ["split", "overset"])
def test_one_poisson_set_covers_the_union(blunt_fin, case, request):
    blocks, splats = request.getfixturevalue(case)
    assert splats.poisson_violations() == 0
    assert splats.coverage(blocks, n=100_000) >= 0.9985
    assert splats.sphere_blocks.dtype == np.int32 and splats.ellipsoid_blocks.dtype == np.int32
    assert set(np.unique(splats.blocks())) == set(range(len(blocks)))
    # the union is the single grid: its volume (the owned volumes, exact where the
    # blocks' cells align, as here)
    assert splats.meta["volume"] == pytest.approx(
        cell_volumes(blunt_fin.points, all_cells(blunt_fin.dims)).sum(), rel=1e-3
    )


def test_no_point_lies_in_a_hidden_cell(overset):
    """IBLANK 0 hides every cell with such a corner; the fringe (-1) is valid."""
    blocks, splats = overset
    back = splats.blocks() == 0
    cells = np.concatenate([splats.sphere_cells, splats.ellipsoid_cells])[back]
    hidden = blocks[0].cell_blanked()
    assert not hidden[cells[:, 0], cells[:, 1], cells[:, 2]].any()
    assert hidden.sum() > 1000
    assert (blocks[1].iblank == -1).sum() > 0 and not blocks[1].cell_blanked().any()


def _lattice_cells(blunt_fin, centers):
    owner, lid, _ = locate_points(block_set([blunt_fin]), centers)
    lid = lid[owner >= 0]
    return np.stack([lid % 39, (lid // 39) % 31, lid // (39 * 31)], axis=1)


def _layer_density(blunt_fin, cells, axis, layer):
    volume = cell_volumes(blunt_fin.points, all_cells(blunt_fin.dims))
    volume = volume.reshape(31, 31, 39).transpose(2, 1, 0)
    counts = np.zeros((39, 31, 31))
    np.add.at(counts, tuple(cells.T), 1)
    return np.take(counts, layer, axis=axis).sum() / np.take(volume, layer, axis=axis).sum()


def test_the_shared_layers_are_sampled_once(blunt_fin, split, fin_splats):
    """The cell layers two blocks share hold as many points per volume as the single
    grid's sampling puts there (double counting would double it)."""
    _, splats = split
    mine = _lattice_cells(blunt_fin, splats.centers())
    single = _lattice_cells(blunt_fin, fin_splats.centers())
    for axis, layer in ((0, 20), (1, 16)):
        ours = _layer_density(blunt_fin, mine, axis, layer)
        theirs = _layer_density(blunt_fin, single, axis, layer)
        assert ours == pytest.approx(theirs, rel=0.1)


def test_the_overlap_shell_is_sampled_by_the_finer_block_alone(blunt_fin, overset):
    """Where both blocks are valid the refined block's points fill the shell at the
    density it gives on its own, and the background adds none."""
    blocks, splats = overset
    fine = blocks[1]
    alone = cs.resample(fine, weights=False)
    shell = ~blocks[0].cell_blanked()  # coarse cells valid in the background ...
    lo = [r[0] for r in cs.datasets.OVERSET_REFINED]
    hi = [r[1] for r in cs.datasets.OVERSET_REFINED]
    inside = np.zeros_like(shell)
    inside[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = True
    shell &= inside  # ... and covered by the refined block
    volume = cell_volumes(blunt_fin.points, all_cells(blunt_fin.dims)).reshape(31, 31, 39)
    volume = volume.transpose(2, 1, 0)
    assert shell.sum() > 500

    def density(centers, block_of=None):
        cells = _lattice_cells(blunt_fin, centers)
        ok = shell[cells[:, 0], cells[:, 1], cells[:, 2]]
        return ok.sum() / volume[shell].sum(), ok

    ours, ok = density(splats.centers())
    theirs, _ = density(alone.centers())
    assert ours == pytest.approx(theirs, rel=0.1)
    owner = splats.blocks()[_in_grid(blunt_fin, splats.centers())]
    assert np.mean(owner[ok] == 1) > 0.97  # the background left the shell to the finer block


def _in_grid(blunt_fin, centers):
    return locate_points(block_set([blunt_fin]), centers)[0] >= 0


@pytest.mark.parametrize("case", ["split", "overset"])
def test_the_ray_cast_of_the_union_is_the_single_grids(blunt_fin, case, request):
    blocks, _ = request.getfixturevalue(case)
    for az, el, persp in VIEWS[::3]:
        cam = cs.Camera.orbit(blunt_fin.bounds, 48, 40, azimuth=az, elevation=el, perspective=persp)
        a, b = cs.raycast(blunt_fin, "density", cam), cs.raycast(blocks, "density", cam)
        assert psnr(a[..., :3], b[..., :3]) >= 60 and psnr(over(a, 1), over(b, 1)) >= 60


@pytest.mark.parametrize("case", ["split", "overset"])
def test_the_splat_render_of_the_union_is_the_single_grids(blunt_fin, fin_splats, case, request):
    """Against the single grid's render: >= 40 dB over black and over white."""
    _, splats = request.getfixturevalue(case)
    for az, el, persp in VIEWS[::3]:
        cam = cs.Camera.orbit(blunt_fin.bounds, 64, 64, azimuth=az, elevation=el, perspective=persp)
        single, ours = cs.render(fin_splats, cam), cs.render(splats, cam)
        assert psnr(single[..., :3], ours[..., :3]) >= 40
        assert psnr(over(single, 1), over(ours, 1)) >= 40


def test_revalue_takes_each_point_from_its_block(blunt_fin, split):
    blocks, splats = split
    again = splats.revalue(blocks, "pressure")
    _, lid, uvw = locate_points(block_set([blunt_fin]), splats.centers())
    ni, nj = 39, 31
    cells = np.stack([lid % ni, (lid // ni) % nj, lid // (ni * nj)], axis=1)
    truth = cs.geometry.trilinear(blunt_fin.field("pressure"), cells, uvw)
    # (float32 offsets and centres: values agree to about 1e-5 where the shock is steep)
    np.testing.assert_allclose(again.values(), truth, rtol=1e-4, atol=1e-6)


def test_a_multi_block_set_saves_and_loads_its_blocks(split, tmp_path):
    _, splats = split
    splats.save(tmp_path / "s.npz")
    back = cs.SplatSet.load(tmp_path / "s.npz")
    np.testing.assert_array_equal(back.blocks(), splats.blocks())
    assert back.meta["grid_dims"] == splats.meta["grid_dims"]


@pytest.mark.parametrize("blanked", [False, True])
def test_a_tree_built_later_is_the_block_sets_own(blunt_fin, blanked):
    """One block's set without its tree (the sampler's: its darts never search it) gets,
    from with_tree, the very tree block_set builds, and locates points as it does."""
    import dataclasses

    from curvisplat.geometry.blocks import has_tree, with_tree

    grid = blunt_fin
    if blanked:
        iblank = np.ones(grid.dims, dtype=np.int32)
        iblank[10:20, 5:15, :8] = 0
        grid = dataclasses.replace(grid, iblank=iblank)
    full = block_set([grid])
    bare = block_set([grid], tree=False)
    assert has_tree(full) and not has_tree(bare) and bare.tree_cells.size == 0
    later = with_tree(bare)
    assert has_tree(later) and with_tree(later) is later
    for name in full._fields:
        np.testing.assert_array_equal(getattr(later, name), getattr(full, name), err_msg=name)
    rng = np.random.default_rng(4)
    lo, hi = np.array(grid.bounds[0::2]), np.array(grid.bounds[1::2])
    pts = lo + (hi - lo) * rng.random((3000, 3))
    (ob, lb, ub), (of, lf, uf) = locate_points(bare, pts), locate_points(full, pts)
    inside = of >= 0
    assert 0 < np.count_nonzero(inside) < pts.shape[0]
    np.testing.assert_array_equal(ob, of)
    np.testing.assert_array_equal(lb[inside], lf[inside])
    np.testing.assert_array_equal(ub[inside], uf[inside])
    if blanked:
        assert np.count_nonzero(full.blanked) > 0


def test_a_multi_block_set_without_its_tree_is_refused(split):
    with pytest.raises(cs.ParameterError, match="needs its tree"):
        block_set(split, tree=False)


def test_the_dart_kernels_rows_of_cells_are_their_corners_node_rows(blunt_fin):
    """The sampler's node row of each cell's corner (i, j, k), made block by block from
    the lattice strides, is the row the cell's global id gives by division."""
    from curvisplat.sampling import poisson

    grids = [*cs.datasets.blunt_fin_blocks(blunt_fin), blunt_fin]
    blocks = block_set(grids)
    rng = np.random.default_rng(3)
    cells = np.sort(rng.choice(int(blocks.offset[-1]), 5000, replace=False))
    rows, strides = poisson._cell_rows(blocks, cells)
    b = blocks.cell_block[cells].astype(np.int64)
    lid = cells - blocks.offset[b]
    ni, nj = blocks.lattice[b, 0], blocks.lattice[b, 1]
    i, j, k = lid % ni, (lid // ni) % nj, lid // (ni * nj)
    sj = blocks.dims[b, 2]
    si = blocks.dims[b, 1] * sj
    np.testing.assert_array_equal(rows, blocks.node_offset[b] + i * si + j * sj + k)
    np.testing.assert_array_equal(strides, np.stack([si, sj], axis=1))
    nodes = blocks.nodes[rows]  # the corner (i, j, k) of each cell, its block's node
    for c in (0, 1234, 4999):
        np.testing.assert_array_equal(nodes[c], grids[b[c]].points[i[c], j[c], k[c]])


#: the split blocks' node ranges in the single grid (i, j), as blunt_fin_blocks cuts it
SPLIT_NODES = [(slice(0, 22), slice(0, 18)), (slice(0, 22), slice(16, None)),
               (slice(20, None), slice(0, 18)), (slice(20, None), slice(16, None))]  # fmt: skip


def _volumes(grid) -> np.ndarray:
    """(I-1, J-1, K-1) the grid's cell volumes."""
    from curvisplat.geometry.cells import lattice_volumes

    shape = tuple(n - 1 for n in grid.dims)
    return lattice_volumes(grid.points).reshape(shape[::-1]).transpose(2, 1, 0)


def _prepared(blocks, variances=None, nubar=None):
    from curvisplat.sampling import poisson

    values = [b.scalar_values("density")[0] for b in blocks]
    return poisson._prepare(blocks, values, 4.0, variances, nubar=nubar)


def test_each_cell_of_the_split_fin_counts_once_where_blocks_share_it(blunt_fin):
    """Where two blocks share a layer of cells, one copy of each cell owns all of its
    volume and the other none: the owned volumes, added up per cell of the single grid,
    are its cell volumes (the blocks' own cell volumes count the layers twice)."""
    blocks = cs.datasets.blunt_fin_blocks(blunt_fin)
    prep = _prepared(blocks)
    single = _volumes(blunt_fin)
    per_cell = np.zeros_like(single)
    owned = prep.owned_volume
    offset = prep.grid.blocks.offset
    for b, (si, sj) in enumerate(SPLIT_NODES):
        shape = tuple(n - 1 for n in blocks[b].dims)
        mine = owned[offset[b] : offset[b + 1]].reshape(shape[::-1]).transpose(2, 1, 0)
        cells = (slice(si.start, None if si.stop is None else si.stop - 1),
                 slice(sj.start, None if sj.stop is None else sj.stop - 1))  # fmt: skip
        per_cell[cells] += mine
        assert set(np.unique(mine / _volumes(blocks[b])).round(12)) <= {0.0, 1.0}
    np.testing.assert_allclose(per_cell, single, rtol=1e-12)
    assert prep.cell_volume.sum() > 1.01 * single.sum()


def test_the_overset_fin_owns_the_single_grids_volume(blunt_fin):
    """The background (a hole cut) and the refined block over it own the single grid's
    volume between them: the shell where both are valid counts once."""
    prep = _prepared(cs.datasets.blunt_fin_overset(blunt_fin))
    single = float(_volumes(blunt_fin).sum())
    assert prep.owned_volume.sum() == pytest.approx(single, rel=2e-3)
    assert prep.cell_volume.sum() > prep.owned_volume.sum()


def test_the_split_fins_predicted_count_is_the_single_grids(blunt_fin):
    """With the single grid's variance and threshold the split fin's extents are the
    single grid's (but for the one-sided Jacobians at the cuts), and so is its predicted
    count: within 0.2 %, where counting the shared layers twice put it 5 % above."""
    from curvisplat.analysis import scalar_variance
    from curvisplat.sampling import poisson

    variance = scalar_variance(blunt_fin.scalar_values("density")[0])
    one = _prepared([blunt_fin], [variance])
    split = _prepared(cs.datasets.blunt_fin_blocks(blunt_fin),
                      [variance[i, j] for i, j in SPLIT_NODES], nubar=one.nubar)  # fmt: skip
    for linear in (False, True):
        for lam in (0.5, 0.79):
            a = poisson._expected_points(one, lam, linear, 10.0)
            b = poisson._expected_points(split, lam, linear, 10.0)
            assert b == pytest.approx(a, rel=2e-3)


def test_a_finer_box_askew_inside_a_box_owns_its_place(blunt_fin):
    """A box with a finer box turned 17 degrees inside it (cells that do not align):
    the union is the outer box, 1.0 cubed; the owned volumes add up to it within 1 %
    (each cell the inner box's edge cuts counts whole or not at all), the cells' own to
    the outer box plus the inner one, and the set records the owned sum."""
    from helpers import box_grid

    outer = box_grid((21, 21, 21))
    s = np.linspace(-0.185, 0.185, 17)
    x, y, z = np.meshgrid(s, s, s, indexing="ij")
    turn = np.deg2rad(17.0)
    inner = cs.CurvilinearGrid(np.stack([0.52 + np.cos(turn) * x - np.sin(turn) * y,
                                         0.47 + np.sin(turn) * x + np.cos(turn) * y,
                                         0.493 + z], axis=-1))  # fmt: skip
    blocks = [outer, inner]
    for b in blocks:
        b.fields["density"] = b.points[..., 0] + 2.0 * b.points[..., 2]
    prep = _prepared(blocks)
    assert prep.cell_volume.sum() == pytest.approx(1.0 + 0.37**3, rel=1e-9)
    assert prep.owned_volume.sum() == pytest.approx(1.0, rel=1e-2)
    # the inner box's cells own themselves; the outer box's cells inside it own nothing
    inner_cells = prep.grid.blocks.offset[1]
    assert np.all(prep.owned_volume[inner_cells:] == prep.cell_volume[inner_cells:])
    assert (prep.owned_volume[:inner_cells] == 0).sum() >= 0.9 * 0.37**3 / 0.05**3
    splats = cs.resample(blocks, lam=0.5, weights=False, hierarchy=False)
    assert splats.meta["volume"] == pytest.approx(float(prep.owned_volume.sum()), rel=1e-12)


def test_blocks_meet_where_they_overlap_at_the_ratio_of_their_cells(blunt_fin):
    """The split fin's neighbours share a layer of the same cells: their ratio is 1,
    and blocks 0 and 3 meet at 1 too, in the column of cells all four share (each of
    its cells' centres lies in block 0's copy, the finest by the lower block); the
    overset fin's refined block meets the background at about 1/8 (cells halved along
    each direction), the ratios reciprocal."""
    from curvisplat.geometry.blocks import centre_rivals, pair_ratios

    split = block_set(cs.datasets.blunt_fin_blocks(blunt_fin))
    r = pair_ratios(split, centre_rivals(split))
    assert np.all(np.isnan(np.diag(r)))
    for a, b in ((0, 1), (0, 2), (1, 3), (2, 3), (0, 3)):
        assert r[a, b] == pytest.approx(1.0, rel=1e-12) and r[b, a] == pytest.approx(1.0)
    overset = block_set(cs.datasets.blunt_fin_overset(blunt_fin))
    r = pair_ratios(overset, centre_rivals(overset))
    assert r[0, 1] == pytest.approx(1 / 8, rel=0.05)
    assert r[1, 0] == pytest.approx(1.0 / r[0, 1], rel=1e-12)
