"""Sampling one block in parallel slabs (:mod:`curvisplat.sampling.slabs`): a valid
Poisson set, the same whatever the number of threads and the first guesses of room, the
sampler's lists equal to lists built afresh, and the serial fallback."""

from __future__ import annotations

import itertools

import numba
import numpy as np
import pytest
from helpers import box_grid

import curvisplat as cs
from curvisplat.sampling import poisson, slabs

ARRAYS = ("sphere_centers", "sphere_radii", "ellipsoid_centers", "ellipsoid_axes",
          "sphere_rank", "ellipsoid_rank", "sphere_cells", "sphere_uvw")  # fmt: skip


def _plans(monkeypatch) -> list:
    """Record the slab plans the sampler makes."""
    seen = []
    plan = slabs.plan_slabs

    def spy(*args, **kwargs):
        seen.append(plan(*args, **kwargs))
        return seen[-1]

    monkeypatch.setattr(slabs, "plan_slabs", spy)
    return seen


def _same(a: cs.SplatSet, b: cs.SplatSet) -> bool:
    return a.meta["darts"] == b.meta["darts"] and all(
        np.array_equal(getattr(a, k), getattr(b, k)) for k in ARRAYS
    )


@pytest.fixture(scope="module")
def fin_slabbed(blunt_fin):
    seen = []
    plan = slabs.plan_slabs
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(slabs, "plan_slabs", lambda *a, **k: seen.append(plan(*a, **k)) or seen[-1])
        s = cs.resample(blunt_fin, "density", lam=0.6, hierarchy=False)
    return s, seen


def test_the_blunt_fin_is_sampled_in_slabs_into_a_valid_set(blunt_fin, fin_slabbed):
    s, seen = fin_slabbed
    assert seen and seen[0] is not None and seen[0].n_slabs >= slabs.LEAST_SLABS
    assert s.poisson_violations() == 0
    assert s.coverage(blunt_fin, n=40_000) >= 0.999
    # as many points as the serial sampling makes, to a few per cent
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(slabs, "plan_slabs", lambda *a, **k: None)
        serial = cs.resample(blunt_fin, "density", lam=0.6, weights=False, hierarchy=False)
    assert s.n_points == pytest.approx(serial.n_points, rel=0.03)


def test_the_same_set_at_one_and_two_threads(blunt_fin, fin_slabbed):
    s, _ = fin_slabbed
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = cs.resample(blunt_fin, "density", lam=0.6, hierarchy=False)
    finally:
        numba.set_num_threads(before)
    assert _same(s, one)
    np.testing.assert_array_equal(s.sphere_weights, one.sphere_weights)


def test_first_guesses_of_room_do_not_change_the_set(blunt_fin, fin_slabbed, monkeypatch):
    """Slabs that run out of ids, chunks and deferred entries at once grow and start
    again: the same set."""
    s, _ = fin_slabbed
    monkeypatch.setattr(slabs, "IDS_PER_POINT", 0.2)
    monkeypatch.setattr(slabs, "ENTRIES_PER_ID", 0.01)
    small = cs.resample(blunt_fin, "density", lam=0.6, hierarchy=False, weights=False)
    assert _same(s, small)


def test_the_sampler_lists_weigh_as_lists_built_afresh(blunt_fin, fin_slabbed):
    """The weights from the lists the slabs built (entries deferred across slabs, ids
    renumbered) equal those from lists built again from the finished set."""
    s, _ = fin_slabbed
    again = cs.kernel_weights(s, blunt_fin)
    np.testing.assert_array_equal(again.sphere_weights, s.sphere_weights)
    np.testing.assert_array_equal(again.ellipsoid_weights, s.ellipsoid_weights)
    np.testing.assert_array_equal(again.sphere_inside, s.sphere_inside)


def test_slabs_too_thin_for_the_extents_fall_back(monkeypatch):
    """Where an extent reaches past the neighbouring slab, the sampler plans thicker
    slabs, each plan's thicker than the last's, until none does (or it samples
    serially): still a valid set."""
    g = box_grid((41, 9, 9), (4.0, 1.0, 1.0))  # cells 0.1 x 0.125 x 0.125
    values = np.ones(g.dims)
    seen = _plans(monkeypatch)
    monkeypatch.setattr(slabs, "MARGIN", 0.05)  # slabs of 1-2 cells: extents reach past
    s = cs.resample(g, values, lam=0.4, weights=False, hierarchy=False)
    assert seen[0] is not None and seen[0].n_slabs >= 8
    assert len(seen) >= 2 and (seen[-1] is None or seen[-1].n_slabs < seen[0].n_slabs)
    widths = [plan.width for plan in seen if plan is not None]
    assert all(b > a for a, b in itertools.pairwise(widths))
    assert s.poisson_violations() == 0
    assert s.coverage(g, n=20_000) >= 0.999
    # a phase stops at the first slab that reaches too far, the next plan twice as
    # thick whatever the other slabs got to: the same plans and set at any threads
    before = numba.get_num_threads()
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            seen.clear()
            again = cs.resample(g, values, lam=0.4, weights=False, hierarchy=False)
            assert [p.width for p in seen if p is not None] == widths
            assert _same(again, s)
    finally:
        numba.set_num_threads(before)


def test_cuts_balance_the_predicted_count_and_keep_the_width():
    share = np.r_[np.full(50, 10.0), np.full(50, 1.0)]  # the first half holds 10/11
    cuts = slabs._cuts(share, 4, 5)
    assert np.all(np.diff(np.r_[0, cuts, 100]) >= 5)
    assert cuts[0] <= 20 and cuts[-1] <= 50  # three slabs in the dense half
    cuts = slabs._cuts(np.ones(20), 4, 5)
    np.testing.assert_array_equal(cuts, [5, 10, 15])


def test_max_points_samples_serially(blunt_fin, monkeypatch):
    seen = _plans(monkeypatch)
    s = cs.resample(blunt_fin, "density", lam=0.6, max_points=500, weights=False,
                    hierarchy=False)  # fmt: skip
    assert s.n_points == 500 and not seen
    assert poisson.MOST_POINTS > 500


def test_a_plan_from_given_stats_is_the_plan_and_their_count_the_prediction(blunt_fin):
    """The sampler computes the cells' extents once for the predicted count and the
    slabs: the plan from them is the plan made afresh, their count the prediction."""
    from curvisplat.sampling import _darts
    from curvisplat.splatset import PACKING

    prep = poisson._prepare([blunt_fin], [blunt_fin.fields["density"]], 4.0)
    rate = poisson._rate(prep, 0.6, False, 10.0)
    g = prep.grid
    stats = _darts.cell_stats(g.fields, g.rows, g.strides, rate, prep.cell_volume, 3.0,
                              poisson.FILL_MOST)  # fmt: skip
    want = poisson._expected_points(prep, 0.6, False, 10.0)
    assert PACKING * stats[:, 3].sum() == pytest.approx(want, rel=1e-12)
    a = slabs.plan_slabs(prep, rate, 3.0, poisson.FILL_MOST, stats=stats)
    b = slabs.plan_slabs(prep, rate, 3.0, poisson.FILL_MOST)
    assert a is not None and a.n_slabs >= 2
    for name in vars(b):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_a_thicker_plan_from_a_thinner_one_is_the_plan_made_afresh(blunt_fin):
    """A run that reached past its slabs plans again from the first plan's reach and
    profile, without a pass over the cells: the very plan a pass would make."""
    prep = poisson._prepare([blunt_fin], [blunt_fin.fields["density"]], 4.0)
    rate = poisson._rate(prep, 0.6, False, 10.0)
    first = slabs.plan_slabs(prep, rate, 3.0, poisson.FILL_MOST)
    assert first is not None
    np.testing.assert_allclose(first.profile.sum() * slabs.PACKING, first.expect.sum())
    least = first.width + 1
    again = slabs.plan_slabs(prep, rate, 3.0, poisson.FILL_MOST, axis=first.axis, least=least,
                             thinner=first)  # fmt: skip
    fresh = slabs.plan_slabs(prep, rate, 3.0, poisson.FILL_MOST, axis=first.axis, least=least)
    assert again is not None and again.width == least and again.n_slabs < first.n_slabs
    for name in vars(fresh):
        np.testing.assert_array_equal(getattr(again, name), getattr(fresh, name))


def test_the_predicted_fill_darts_are_the_darts_the_gap_filling_throws(blunt_fin):
    """The slabs share out the gap filling's darts as ``cell_stats`` predicts them: a gap
    filling of every cell, none known covered, throws exactly that many."""
    from curvisplat.sampling import _darts, _lists

    prep = poisson._prepare([blunt_fin], [blunt_fin.fields["density"]], 4.0)
    rate = poisson._rate(prep, 0.6, False, 10.0)
    g = prep.grid
    for fill in (3.0, 1.7):
        stats = _darts.cell_stats(g.fields, g.rows, g.strides, rate, prep.cell_volume, fill,
                                  poisson.FILL_MOST)  # fmt: skip
        cap = 200_000
        out = _lists.new_extents(cap)
        lists = _lists.new_lists(g.blocks, 4 * cap, cap)
        scratch = _darts.new_scratch(prep.n_cells, 1)
        covered = np.zeros(g.cells.shape[0], dtype=np.bool_)
        state = np.zeros(4, dtype=np.int64)
        order = np.arange(g.cells.shape[0], dtype=np.int64)
        _darts.gap_fill(g, rate, out, lists, scratch, covered, state, fill, poisson.FILL_MOST,
                        order, 0, order.size, cap)  # fmt: skip
        assert not lists.state[_lists.OVERFLOWED] and 0 < state[_darts.N_POINTS] < cap
        assert state[_darts.N_DARTS] == int(stats[:, 4].sum())
        assert stats[:, 4].min() >= 1 and stats[:, 4].max() <= poisson.FILL_MOST**3


def test_the_gap_fillings_darts_are_the_streams_numbers_on_a_jittered_lattice(blunt_fin):
    """A cell's gap filling takes 3 numbers of its stream a dart of its lattice, in
    lattice order, as :func:`._darts.uniform` gives them one by one: with no extent yet,
    the first dart (lattice corner 0) is taken, at (u, v, w) = the first three numbers
    over the counts (stored as float32), and the stream ends 3 darts' numbers further
    on."""
    from curvisplat.sampling import _darts, _lists

    prep = poisson._prepare([blunt_fin], [blunt_fin.fields["density"]], 4.0)
    rate = poisson._rate(prep, 0.6, False, 10.0)
    g = prep.grid
    rng = np.random.default_rng(3)
    jp, sp, gp, axes = np.empty((3, 3)), np.empty(3), np.empty(3), np.empty((3, 3))
    counts = np.empty(3, dtype=np.int64)
    seen = set()
    for c in rng.choice(g.cells.shape[0], 40, replace=False):
        _darts._fill_counts(c, g.fields, g.rows, g.strides, rate, 3.0, poisson.FILL_MOST,
                            counts, jp, sp, gp, axes)  # fmt: skip
        seen.add(tuple(counts))
        out = _lists.new_extents(4096)
        lists = _lists.new_lists(g.blocks, 4 * 4096, 4096)
        scratch = _darts.new_scratch(prep.n_cells, int(c))
        stream = scratch.rng.copy()
        first = [_darts.uniform(stream) for _ in range(3)]
        darts = int(np.prod(counts))
        for _ in range(3 * darts - 3):
            _darts.uniform(stream)
        state = np.zeros(4, dtype=np.int64)
        order = np.array([c], dtype=np.int64)
        covered = np.zeros(g.cells.shape[0], dtype=np.bool_)
        _darts.gap_fill(g, rate, out, lists, scratch, covered, state, 3.0, poisson.FILL_MOST,
                        order, 0, 1, 4096)  # fmt: skip
        assert state[_darts.N_DARTS] == darts and state[_darts.N_POINTS] >= 1
        np.testing.assert_array_equal(out.uvw[0], (np.array(first) / counts).astype(out.uvw.dtype))
        assert scratch.rng[0] == stream[0]
    assert len(seen) > 1  # (cells of more than one lattice)


def test_a_streams_nth_number_is_that_many_calls_on():
    """:func:`._darts.nth` (the gap filling's numbers, many at once) is what as many
    calls of :func:`._darts.uniform` give, for states across the 64-bit range."""
    from curvisplat.sampling import _darts

    for z0 in (0, 1, 2**63 + 12345, 2**64 - 1, *_darts.stream_states(7, 5).ravel()):
        stream = np.array([z0], dtype=np.uint64)
        calls = [_darts.uniform(stream) for _ in range(50)]
        nths = [_darts.nth(np.uint64(z0), e) for e in range(50)]
        assert calls == nths
        assert all(0.0 <= x < 1.0 for x in calls) and len(set(calls)) == 50


def test_a_plan_from_every_sth_cell_is_near_the_plan_from_all(blunt_fin, monkeypatch):
    """On a big grid the plan and the predicted count come from every s-th cell's
    extent: the same slabs' count and thickness, the predictions within a few per cent."""
    prep = poisson._prepare([blunt_fin], [blunt_fin.fields["density"]], 4.0)
    rate = poisson._rate(prep, 0.6, False, 10.0)
    full = slabs.plan_slabs(prep, rate, 3.0, poisson.FILL_MOST)
    stats, stride = slabs.cell_sample(prep, rate, 3.0, poisson.FILL_MOST)
    assert stride == 1 and stats.shape[0] == prep.grid.cells.shape[0]
    monkeypatch.setattr(slabs, "PLAN_CELLS", prep.grid.cells.shape[0] // 7)
    stats, stride = slabs.cell_sample(prep, rate, 3.0, poisson.FILL_MOST)
    assert stride == 7 and stats.shape[0] == -(-prep.grid.cells.shape[0] // 7)
    part = slabs.plan_slabs(prep, rate, 3.0, poisson.FILL_MOST, stats=stats, stride=stride)
    assert full is not None and part is not None
    assert (part.axis, part.n_slabs, part.width) == (full.axis, full.n_slabs, full.width)
    assert part.expect.sum() == pytest.approx(full.expect.sum(), rel=0.02)
    np.testing.assert_allclose(part.expect, full.expect, rtol=0.15)
    assert np.abs(part.first - full.first).max() <= 0.1 * prep.grid.cells.shape[0] / full.n_slabs


def test_the_slabs_go_across_the_direction_that_shares_the_work_evenly():
    """A grid whose cells crowd toward the wall z = 0 (k) has most of its work by the
    wall: its slabs go across another direction, each with a near equal share of the
    predicted work; a uniform box's go across k, the preferred one."""
    from helpers import box_grid, wall_grid

    from curvisplat.sampling import _darts

    for grid, crowded in ((wall_grid(48), True), (box_grid((40, 40, 40)), False)):
        prep = poisson._prepare([grid], [np.ones(grid.points.shape[:3])], 4.0)
        rate = poisson._rate(prep, 0.5, False, 10.0)
        plan = slabs.plan_slabs(prep, rate, 3.0, poisson.FILL_MOST)
        assert plan is not None and plan.n_slabs >= slabs.LEAST_SLABS
        assert (plan.axis != 2) if crowded else (plan.axis == 2)
        g = prep.grid
        stats = _darts.cell_stats(g.fields, g.rows, g.strides, rate, prep.cell_volume, 3.0,
                                  poisson.FILL_MOST)  # fmt: skip
        work = slabs.PACKING * stats[:, 3] + slabs.DART_WORK * stats[:, 4]
        shares = np.bincount(plan.slab_of[g.cells], weights=work, minlength=plan.n_slabs)
        assert shares.max() <= 1.5 * shares.mean()
        if crowded:  # across k the slab by the wall would hold far more
            k = (g.cells // (47 * 47)) % 47
            across_k = np.bincount(np.minimum(k * plan.n_slabs // 47, plan.n_slabs - 1),
                                   weights=work, minlength=plan.n_slabs)  # fmt: skip
            assert across_k.max() > 2.0 * across_k.mean()


def _estimates(grid, monkeypatch, **options) -> tuple[list[tuple[float, float]], int]:
    """The estimates a sampling in slabs gives its ``check`` (every one accepted), and
    the count it then makes."""
    seen = []
    sample = slabs.sample_slabs

    def spy(*args):
        return sample(*args[:7], lambda estimate, share: seen.append((estimate, share)) or True)

    monkeypatch.setattr(slabs, "sample_slabs", spy)
    s = cs.resample(grid, "density", weights=False, hierarchy=False, **options)
    return seen, s.n_points


EARLY = [
    {},
    {"variance_mode": "linear", "lam": 0.69},
    {"ratio_threshold": 15.0, "lam": 0.63},
]


@pytest.mark.parametrize("options", EARLY)
def test_the_early_estimates_are_near_the_count_the_run_makes(blunt_fin, monkeypatch, options):
    """Midway through the gap filling the estimate is within 6 % of the count the run
    ends with, and within 5 % once half the predicted points are in filled slabs (a
    search stops a sampling on them: :func:`.poisson._lam_for_target`)."""
    seen, count = _estimates(blunt_fin, monkeypatch, **options)
    assert 1 <= len(seen) <= 2 and seen[0][1] < 1.0
    for estimate, share in seen:
        assert abs(estimate / count - 1) <= (0.05 if share >= slabs.CHECK_SHARE else 0.06)


def test_the_early_estimates_of_a_small_set_stay_in_the_searchs_band_over_seeds(
    blunt_fin, monkeypatch
):
    """At lam 0.5 (some 20 k points) the fin's first estimate runs high by about 5 %, by
    3-6.6 % over 16 seeds (a single seed at a 6 % bound passed or failed by chance): over
    8 seeds every estimate lies within the band the search grants it (twice its
    tolerance before :data:`.slabs.CHECK_SHARE`, its tolerance after: no run is stopped
    for nothing), and the first estimates' mean error within 6 %."""
    first = []
    for seed in range(8):
        seen, count = _estimates(blunt_fin, monkeypatch, lam=0.5, seed=seed)
        monkeypatch.undo()
        assert 1 <= len(seen) <= 2 and seen[0][1] < 1.0
        for estimate, share in seen:
            band = poisson.TARGET_TOLERANCE * (1.0 if share >= slabs.CHECK_SHARE else 2.0)
            assert abs(estimate / count - 1) <= band
        first.append(seen[0][0] / count - 1)
    assert abs(np.mean(first)) <= 0.06


def test_a_search_asks_after_half_the_first_colour_and_keeps_the_fixed_runs_set(
    blunt_fin, monkeypatch
):
    """With linear variance the fin's plan has a first fill colour of 4 slabs: a run
    with a check fills it in two halves and is first asked after the first (a smaller
    share than the whole colour holds), and, every estimate accepted, makes the set
    (points, order and darts) a run without a check makes."""
    plans = _plans(monkeypatch)
    seen, _ = _estimates(blunt_fin, monkeypatch, variance_mode="linear", lam=0.69)
    plan = plans[-1]
    colours = slabs.FILL_COLOURS if plan.n_slabs >= 2 * slabs.FILL_COLOURS else 2
    first = np.arange(plan.n_slabs)[::colours]
    assert first.size >= slabs.SPLIT_SLABS
    half = plan.expect[first[0::2]].sum() / plan.expect.sum()
    assert seen[0][1] == pytest.approx(half)
    monkeypatch.undo()
    options = dict(variance_mode="linear", lam=0.69, hierarchy=False)
    checked = []
    sample = slabs.sample_slabs

    def spy(*args):
        return sample(*args[:7], lambda estimate, share: checked.append(share) or True)

    with monkeypatch.context() as mp:
        mp.setattr(slabs, "sample_slabs", spy)
        asked = cs.resample(blunt_fin, "density", **options)
    assert checked
    plain = cs.resample(blunt_fin, "density", **options)
    assert _same(asked, plain) and np.array_equal(asked.sphere_weights, plain.sphere_weights)


def test_the_early_estimate_on_a_clustered_grid(monkeypatch):
    from helpers import wall_grid

    seen, count = _estimates(wall_grid(40), monkeypatch, lam=0.5)
    assert len(seen) == 2
    assert all(abs(estimate / count - 1) <= 0.04 for estimate, _ in seen)


def test_a_check_that_turns_the_estimate_down_stops_the_run(blunt_fin):
    prep = poisson._prepare([blunt_fin], [blunt_fin.fields["density"]], 4.0)
    params = poisson.SamplingParameters(0.6, 4.0, 10.0, "sqrt", 2, 3.0, 0)
    asked = []
    with pytest.raises(slabs.StoppedEarly) as stopped:
        poisson._run(prep, params, None, False, False, lambda e, s: asked.append(s) or False)
    assert len(asked) == 1 and asked[0] < 1.0
    full = poisson._run(prep, params, None, False, False)[0]["is_sphere"].shape[0]
    assert stopped.value.estimate == pytest.approx(full, rel=0.06)


def test_a_search_stops_a_serial_sampling_it_will_throw_away(blunt_fin, monkeypatch):
    """The blunt fin cut into 4 blocks is sampled serially, as one group: with linear
    variance the search's first sampling stops during its gap filling, the second holds
    the target, and the set is the one a fixed run at the lambda found makes."""
    grid = cs.datasets.blunt_fin_blocks(blunt_fin)
    outcomes = []
    run = poisson._run

    def spy(*args, **kwargs):
        try:
            out = run(*args, **kwargs)
        except slabs.StoppedEarly as early:
            outcomes.append(("stopped", early.estimate))
            raise
        outcomes.append(("full", out[0]["is_sphere"].shape[0]))
        return out

    monkeypatch.setattr(poisson, "_run", spy)
    s = cs.resample(grid, "density", variance_mode="linear", target_points=85_000,
                    hierarchy=False)  # fmt: skip
    assert [kind for kind, _ in outcomes] == ["stopped", "full"]
    assert abs(s.n_points - 85_000) <= 0.05 * 85_000
    monkeypatch.setattr(poisson, "_run", run)
    fixed = cs.resample(grid, "density", variance_mode="linear", hierarchy=False,
                        lam=s.meta["parameters"]["lam"])  # fmt: skip
    assert _same(s, fixed) and np.array_equal(s.sphere_weights, fixed.sphere_weights)


def test_a_search_stops_the_sampling_it_will_throw_away(blunt_fin, monkeypatch):
    """With linear variance the prediction is 12 % high on the fin: the first sampling
    stops midway, the second holds the target, and the set is the one a fixed run at the
    lambda found makes."""
    outcomes = []
    run = poisson._run

    def spy(*args, **kwargs):
        try:
            out = run(*args, **kwargs)
        except slabs.StoppedEarly:
            outcomes.append("stopped")
            raise
        outcomes.append("full")
        return out

    monkeypatch.setattr(poisson, "_run", spy)
    s = cs.resample(blunt_fin, "density", variance_mode="linear", target_points=85_000,
                    hierarchy=False)  # fmt: skip
    assert outcomes == ["stopped", "full"]
    assert abs(s.n_points - 85_000) <= 0.05 * 85_000
    monkeypatch.setattr(poisson, "_run", run)
    fixed = cs.resample(blunt_fin, "density", variance_mode="linear", hierarchy=False,
                        lam=s.meta["parameters"]["lam"])  # fmt: skip
    assert _same(s, fixed) and np.array_equal(s.sphere_weights, fixed.sphere_weights)


def test_a_run_told_it_is_done_lets_the_darts_arrays_go_and_a_later_run_remakes_them(
    blunt_fin, monkeypatch
):
    """``done`` hears the run's count before its points are copied out; the node fields
    and cell boxes let go there are made again, the same, by a later run on the same
    preparation, whose set is the first's; and the search lets them go in the run it
    keeps only (its stopped run kept them: the next one samples at once)."""
    prep = poisson._prepare([blunt_fin], [blunt_fin.fields["density"]], 4.0)
    fields, boxes = prep.grid.fields.copy(), prep.grid.cell_boxes.copy()
    params = poisson.SamplingParameters(0.6, 4.0, 10.0, "sqrt", 2, 3.0, 0)
    heard = []

    def done(count: int) -> None:
        heard.append(count)
        poisson._drop_dart_arrays(prep)

    first = poisson._run(prep, params, None, False, False, None, done)[0]
    assert heard == [first["is_sphere"].shape[0]]
    assert prep.grid.fields.shape[0] == 0 and prep.grid.cell_boxes.shape[0] == 0
    again = poisson._run(prep, params, None, False, False)[0]
    assert np.array_equal(prep.grid.fields, fields)
    assert np.array_equal(prep.grid.cell_boxes, boxes)
    assert all(np.array_equal(first[k], again[k]) for k in first)
    dropped = []
    drop = poisson._drop_dart_arrays
    monkeypatch.setattr(poisson, "_drop_dart_arrays", lambda p: dropped.append(1) or drop(p))
    cs.resample(blunt_fin, "density", variance_mode="linear", target_points=85_000,
                hierarchy=False, weights=False)  # fmt: skip
    assert dropped == [1]  # the kept run's, not the stopped one's


def test_a_slab_sampling_enters_each_extent_once_in_each_brick_that_it_can_reach(
    blunt_fin, monkeypatch
):
    """A list serves a brick of 2 x 2 x 2 cells. The slabs write the bricks a cut runs
    through directly and defer entries for their neighbours' other bricks: after a
    sampling in slabs no list holds an extent twice (the weights would count it twice),
    each extent is in its own cell's list, and each entry's box meets its brick's."""
    from curvisplat.sampling import _darts, _lists

    checked = []
    sample = slabs._SlabRun.sample

    def spy(self, bar, check=None):
        sample(self, bar, check)
        lists, out, lattice = self.lists, self.out, self.prep.grid.blocks.lattice[0]
        ni, nj = int(lattice[0]), int(lattice[1])
        n_lists = lists.heads.size
        assert n_lists == int(np.prod(-(-lattice // 2)))
        boxes = self.prep.grid.cell_boxes.astype(np.float64)
        lo = np.full((n_lists, 3), np.inf)
        hi = np.full((n_lists, 3), -np.inf)
        np.minimum.at(lo, lists.of, boxes[:, :3])
        np.maximum.at(hi, lists.of, boxes[:, 3:])
        entries = 0
        own = np.zeros(self.capacity, dtype=bool)
        half = np.where((out.unit > 0)[:, None], out.rb[:, None], out.half)
        for lid in range(n_lists):
            held = []
            h = lists.heads[lid]
            while h != _lists.EMPTY:
                held.extend(lists.ids[h, : lists.fill[h]].tolist())
                h = lists.nxt[h]
            held = np.array(held, dtype=np.int64)
            assert np.unique(held).size == held.size  # no extent twice
            entries += held.size
            if held.size:
                reach_lo = out.centers[held] - half[held]
                reach_hi = out.centers[held] + half[held]
                assert np.all((reach_hi >= lo[lid] - 1e-9) & (reach_lo <= hi[lid] + 1e-9))
            c = out.cells[held]
            own[held[lists.of[c[:, 0] + ni * (c[:, 1] + nj * c[:, 2])] == lid]] = True
        for s in range(self.plan.n_slabs):
            ids = np.arange(self.first_id[s], self.states[s, _darts.N_POINTS])
            assert own[ids].all()  # each in its own cell's brick's list
        checked.append((self.plan.n_slabs, entries))

    monkeypatch.setattr(slabs._SlabRun, "sample", spy)
    cs.resample(blunt_fin, "density", lam=0.79, weights=False, hierarchy=False)
    assert checked and checked[-1][0] >= 4 and checked[-1][1] > 0
