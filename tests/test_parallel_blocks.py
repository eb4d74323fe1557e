"""Blocks that cannot meet are sampled in parallel threads: the set is the same whatever
the number of threads, one Poisson set, and each part covers its blocks."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from helpers import brute_force_violations, curved_grid

import curvisplat as cs
from curvisplat.sampling import poisson


def shifted(grid: cs.CurvilinearGrid, dx: float) -> cs.CurvilinearGrid:
    return cs.CurvilinearGrid(grid.points + np.array([dx, 0.0, 0.0]), dict(grid.fields))


@pytest.fixture(scope="module")
def shell():
    g = curved_grid((13, 11, 7))
    return g.with_fields(density=g.points[..., 0] + 0.3 * g.points[..., 2] ** 2)


def _parts(blocks) -> list[list[int]]:
    values = [b.scalar_values("density")[0] for b in blocks]
    prep = poisson._prepare(blocks, values, 4.0)
    return poisson._components(prep, poisson._rate(prep, 1.0, False, 10.0))


def test_blocks_apart_are_independent_and_blocks_that_touch_are_not(shell):
    far, near = shifted(shell, 6.0), shifted(shell, 0.5)  # the shell spans about 2 in x
    assert _parts([shell, far]) == [[0], [1]]
    assert len(_parts([shell, near])) == 1
    # three blocks: two that overlap (sampled as one group), one far away
    assert len(_parts([shell, near, shifted(shell, 9.0)])) == 2


def test_the_set_is_the_same_whatever_the_threads(shell):
    blocks = [shell, shifted(shell, 6.0), shifted(shell, 12.0)]
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = cs.resample(blocks, "density", lam=1.0)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = cs.resample(blocks, "density", lam=1.0)
    finally:
        numba.set_num_threads(threads)
    for key in ("sphere_centers", "ellipsoid_centers", "sphere_weights", "sphere_prefix_rank"):
        np.testing.assert_array_equal(getattr(one, key), getattr(two, key))


def test_each_part_is_a_poisson_set_covering_its_block(shell):
    blocks = [shell, shifted(shell, 6.0)]
    splats = cs.resample(blocks, "density", lam=1.0)
    assert brute_force_violations(splats) == 0
    owner = splats.blocks()
    counts = np.bincount(owner, minlength=2)
    # the same block twice, sampled with different seeds: about the same count
    assert abs(counts[0] - counts[1]) <= 0.05 * counts.mean()
    assert splats.coverage(blocks, n=40_000) >= 0.9985
    # the parts' seeds differ: the second block is not the first one shifted
    n0 = counts[0]
    c = splats.centers()[splats.order()]
    assert not np.allclose(c[:n0][:50], c[n0:][:50] - [6.0, 0.0, 0.0])


def test_the_dart_arrays_let_go_during_parallel_parts_come_back_the_same(shell):
    """While parts sample apart the whole grid's node fields, cell boxes, rows and
    strides go (the parts make their own); a later run (the target search's next try)
    makes them again: the very arrays."""
    blocks = [shell, shifted(shell, 10.0)]
    values = [b.scalar_values("density")[0] for b in blocks]
    prep = poisson._prepare(blocks, values, 4.0)
    before = {k: getattr(prep.grid, k).copy() for k in ("fields", "rows", "strides", "cell_boxes")}
    poisson._drop_dart_arrays(prep)
    assert all(getattr(prep.grid, k).shape[0] == 0 for k in before)
    again = poisson._with_dart_arrays(prep)
    assert again is prep and poisson._with_dart_arrays(prep) is prep
    for k, want in before.items():
        got = getattr(prep.grid, k)
        assert got.dtype == want.dtype
        np.testing.assert_array_equal(got, want, err_msg=k)
