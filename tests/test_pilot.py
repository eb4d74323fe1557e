"""The pilot sampling that corrects the target search's first guess
(:mod:`curvisplat.sampling.pilot`): its window arithmetic against brute force, and on a
wall-clustered grid, where the predicted count is 15 % off, an estimate within a few
per cent of a full sampling's, the same at one and two threads, so that
``target_points`` samples the grid once."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from helpers import wall_grid
from hypothesis import given, settings
from hypothesis import strategies as st

import curvisplat as cs
from curvisplat.sampling import pilot, poisson


@settings(max_examples=60, deadline=None)
@given(
    st.tuples(*[st.integers(1, 6)] * 3).flatmap(
        lambda shape: st.tuples(
            st.just(shape),
            st.lists(st.integers(0, 9), min_size=int(np.prod(shape)), max_size=int(np.prod(shape))),
            st.tuples(*[st.integers(0, n) for n in shape]),
            st.tuples(*[st.integers(0, n) for n in shape]),
        )
    )
)
def test_box_sums_are_the_sums_of_the_cells_in_the_box(case):
    shape, values, a, b = case
    cells = np.array(values, dtype=np.float64).reshape(shape)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    got = pilot.box_sums(pilot.summed_area(cells), lo[None], hi[None])[0]
    assert got == cells[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]].sum()


def test_windows_go_where_the_points_are_and_keep_to_their_share():
    cells = np.ones((40, 40, 40))
    cells[30:34, 2:6, 10:14] = 5_000.0  # most of the points in one core-sized box
    table = pilot.summed_area(cells)
    lo, hi, picked = pilot.pick_windows(table, np.array([1, 1, 1]), 0.5, share=0.9)
    heavy = [
        b
        for b in range(lo.shape[0])
        if (lo[b] <= [30, 2, 10]).all() and (hi[b] > [33, 5, 13]).all()
    ]
    assert np.count_nonzero(np.isin(picked, heavy)) >= 14  # 80 % of the mass: 13 of 16 picks
    boxes = np.unique(picked)
    grown = pilot.box_sums(table, np.maximum(lo[boxes] - 1, 0), np.minimum(hi[boxes] + 1, 40))
    assert grown.sum() <= 0.9 * table[-1, -1, -1]
    # an even table: sixteen different boxes, spread along the lattice order
    lo, hi, picked = pilot.pick_windows(
        pilot.summed_area(np.ones((40, 40, 40))), np.array([2, 2, 2]), 0.25
    )
    assert np.unique(picked).size == 16 and (hi - lo >= pilot.LEAST_CORE).all()
    # too small a lattice for cores of LEAST_CORE cells within the share: no pilot
    assert (
        pilot.pick_windows(pilot.summed_area(np.ones((12, 12, 12))), np.array([2, 2, 2]), 0.5)
        is None
    )


def test_a_big_grids_windows_hold_a_bounded_number_of_points():
    assert pilot.window_share(10_000) == pilot.SHARE
    big = 2 * pilot.PILOT_POINTS / pilot.SHARE
    assert pilot.window_share(big) == pytest.approx(pilot.PILOT_POINTS / big)
    assert pilot.window_share(1e12) == pilot.LEAST_SHARE
    assert pilot.LEAST_SHARE < pilot.SHARE


@pytest.fixture(scope="module")
def clustered():
    g = wall_grid(64)
    return g, poisson._prepare([g], [g.fields["density"]], 4.0)


def _ratio(prep, lam: float, seed: int = 0) -> float | None:
    params = poisson.SamplingParameters(lam, 4.0, 10.0, "sqrt", 4, 3.0, seed)
    rate = poisson._rate(prep, lam, False, 10.0)
    return pilot.count_ratio(prep, rate, seed, poisson._window_sampler(prep, params))


def test_the_pilot_is_the_same_at_one_and_two_threads(clustered):
    _, prep = clustered
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = _ratio(prep, 0.46)
    finally:
        numba.set_num_threads(before)
    assert one is not None and one == _ratio(prep, 0.46)
    assert _ratio(prep, 0.46, seed=1) != one  # other windows, other streams


def test_target_points_samples_a_clustered_grid_once(clustered, monkeypatch):
    g, prep = clustered
    runs, ratios = [], []
    run, count_ratio = poisson._run, pilot.count_ratio
    monkeypatch.setattr(poisson, "_run", lambda *a, **k: runs.append(a[1]) or run(*a, **k))
    monkeypatch.setattr(
        pilot, "count_ratio", lambda *a: ratios.append(count_ratio(*a)) or ratios[-1]
    )
    target = 200_000
    s = cs.resample(g, "density", target_points=target, weights=False, hierarchy=False)
    assert len(runs) == 1 and len(ratios) == 1
    assert abs(s.n_points - target) <= 0.05 * target
    lam = s.meta["parameters"]["lam"]
    predicted = poisson._expected_points(prep, lam, False, 10.0)
    # the prediction alone is more than 5 % off here (a first guess from it would miss),
    # the pilot's estimate within 3 % of the sampled ratio
    assert s.n_points / predicted > 1.08
    assert ratios[0] == pytest.approx(s.n_points / predicted, rel=0.03)


@pytest.mark.parametrize("cap", [None, 0.1])
def test_the_windows_keep_to_their_share_of_the_grids_points(clustered, monkeypatch, cap):
    """The windows' predicted points (margins included) stay within the share, the
    default's or one a cap on the pilot's points makes smaller."""
    _, prep = clustered
    lam = 0.6
    params = poisson.SamplingParameters(lam, 4.0, 10.0, "sqrt", 4, 3.0, 0)
    rate = poisson._rate(prep, lam, False, 10.0)
    total = poisson._expected_points(prep, lam, False, 10.0)
    if cap is not None:
        monkeypatch.setattr(pilot, "PILOT_POINTS", cap * total)
    share = pilot.window_share(total)
    assert share == pytest.approx(pilot.SHARE if cap is None else max(cap, pilot.LEAST_SHARE))
    seen = []
    inner = poisson._window_sampler(prep, params)

    def sample(grid, scalar, variance, seed, expect):
        seen.append(expect)
        return inner(grid, scalar, variance, seed, expect)

    assert pilot.count_ratio(prep, rate, 0, sample) is not None
    assert 0.3 * share * total < sum(seen) <= share * total * (1 + 1e-9)


def test_windows_picked_from_a_share_of_the_cells_keep_exact_cores(clustered, monkeypatch):
    """On a big grid the windows are picked from every s-th cell's extent; their cores'
    predicted counts still come from all their cells (the summed table of every cell's
    count gives the same), and the estimate stays near the one from every cell."""
    _, prep = clustered
    lam = 0.46
    rate = poisson._rate(prep, lam, False, 10.0)
    exact = _ratio(prep, lam)
    g = prep.grid
    every = pilot._stats(prep, rate, slice(None))
    lattice = g.blocks.lattice[0].astype(np.int64)
    per_cell = np.zeros(int(np.prod(lattice)))
    per_cell[g.cells - g.blocks.offset[0]] = pilot.PACKING * every[:, 3]
    table = pilot.summed_area(per_cell.reshape(lattice[::-1]).transpose(2, 1, 0))
    lo = np.array([[0, 0, 0], [5, 9, 2], [30, 11, 40]])
    hi = np.array([[4, 7, 5], [13, 20, 9], [41, 25, 60]])
    got = pilot._core_counts(prep, rate, lo, hi, np.array([0, 2, 1, 2]))
    np.testing.assert_allclose(got, pilot.box_sums(table, lo, hi), rtol=1e-9)
    monkeypatch.setattr(pilot, "PICK_CELLS", g.cells.shape[0] // 5)
    coarse = _ratio(prep, lam)
    assert exact is not None and coarse is not None
    assert coarse == pytest.approx(exact, rel=0.03)
