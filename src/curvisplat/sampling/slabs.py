"""Sampling one block in parallel: slabs of cells in two phases.

The block's cells are cut across one lattice direction into slabs at least as thick as
the extents reach (in cells), so that an extent accepted in one slab can reach only its
two neighbours; the cuts share the predicted count out evenly. The even slabs and the
odd slabs then take turns, one random pass over their active cells at a time (which of
the two goes first alternates), each slab a serial sampling of its own cells side by
side with the others of its parity; then each parity's gap filling. Each slab enters its
extents in its own cells' lists and defers the entries for its neighbours' cells until
the phase ends (:func:`._lists.apply_pending`), so no two threads write one list, and
the slabs of the next phase see all they must.

Each slab has its own random stream and its own range of point ids, so the result
depends on the seed and the grid only, not on the number of threads. The points are
numbered at the end phase after phase: an order in which each point was accepted
outside the extents of all before it. Where an extent reaches past a neighbouring slab
(the walk of :func:`._lists.register` finds it), the run starts again with slabs as
thick as the farthest reach it saw; with fewer than :data:`LEAST_SLABS` slabs, the
block is sampled serially.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._sparse import release, sparse_zeros, trim_heap
from .._take import take
from ..splatset import PACKING

#: at most this many slabs (enough to balance many threads; fixed, not the thread count)
MOST_SLABS = 32
#: fewer slabs than this gain nothing over a serial sampling
LEAST_SLABS = 4
#: slabs are this many times thicker than the extents' reach (its 99.9th percentile)
MARGIN = 1.25
#: the gap filling runs in this many phases (every FILL_COLOURS-th slab in one), for
#: blocks of at least twice as many slabs (else two)
FILL_COLOURS = 4
#: on a big grid the slab plan comes from about this many cells' extents (every s-th
#: cell's: a pass over all of a 128^3 grid's cells took 0.26 s)
PLAN_CELLS = 250_000
#: the work of a gap filling's dart against a point's (sampled, found and entered in
#: its cells' lists, the passes' darts that missed it): about 50 ns against 3 us (128^3
#: warped grid, one thread)
DART_WORK = 1.0 / 60.0
#: first guesses of a slab's room: ids per predicted point (plus one per cell), and
#: deferred list entries per id; a slab that runs out gets more and the run starts again
#: (the result does not depend on them)
IDS_PER_POINT = 1.6
ENTRIES_PER_ID = 4
#: a run given a ``check`` (:func:`sample_slabs`) estimates its count after its first
#: gap filling phase, and again once the filled slabs hold at least this share of the
#: predicted points (each time only with a phase still to come)
CHECK_SHARE = 0.5
#: a run given a ``check`` fills the first colour's slabs in two halves (every other
#: slab), and is first asked after the first half, where the colour has at least this
#: many slabs (two a half: a half of one slab would leave a thread of two idle)
SPLIT_SLABS = 4


@dataclass
class SlabPlan:
    """Slabs of a single block's cells across one lattice direction."""

    axis: int  #: the lattice direction cut (0, 1, 2: i, j, k)
    n_slabs: int
    width: int  #: the least thickness of a slab, in cells
    slab_of: np.ndarray  #: (cells,) uint8 each cell's slab (every cell, blanked ones too)
    rows: np.ndarray  #: (C,) the rows of ``grid.cells`` slab after slab (its dtype)
    first: np.ndarray  #: (S + 1,) int64 where each slab's rows start in ``rows``
    expect: np.ndarray  #: (S,) float64 each slab's predicted count
    cells: np.ndarray  #: (S,) int64 each slab's cells, blanked ones too
    #: (3,) float64 the extents' reach in cells along i, j, k (its 99.9th percentile)
    reach: np.ndarray
    #: (length,) float64 the predicted count (before the packing factor) per lattice
    #: index along ``axis``: with ``reach`` and ``work``, what a thicker plan is made from
    profile: np.ndarray
    #: (length,) float64 the predicted work per lattice index along ``axis``, in points
    #: (:data:`DART_WORK`): what the slabs share out evenly
    work: np.ndarray


def cell_sample(prep, rate, fill: float, most: int) -> tuple[np.ndarray, int]:
    """:func:`._darts.cell_stats` of every s-th cell to sample (all of them on a grid
    of at most twice :data:`PLAN_CELLS`), and s: what the slab plan and the predicted
    count are made from (each such cell standing for s)."""
    from . import _darts

    grid = prep.grid
    stride = max(1, grid.rows.shape[0] // PLAN_CELLS)
    pick = slice(None, None, stride)
    stats = _darts.cell_stats(
        grid.fields, np.ascontiguousarray(grid.rows[pick]),
        np.ascontiguousarray(grid.strides[pick]), rate,
        np.ascontiguousarray(prep.cell_volume[pick]), fill, most,
    )  # fmt: skip
    return stats, stride


def plan_slabs(prep, rate, fill: float, most: int, axis: int | None = None, least: int = 0,
               stats: np.ndarray | None = None, thinner: SlabPlan | None = None,
               stride: int = 1) -> SlabPlan | None:  # fmt: skip
    """The slabs for sampling ``prep`` (a single block) in parallel, the gap filling
    throwing ``fill`` darts per extent radius and at most ``most`` along a cell
    direction; None when the block is better sampled serially: several blocks, or too
    few cells for :data:`LEAST_SLABS` slabs as thick as the extents reach.

    The slabs share out the predicted work as evenly as their least thickness allows:
    the points (the random passes' work goes with them) and the gap filling's darts
    (:data:`DART_WORK`; on a grid whose cells crowd toward a wall a cell there takes
    several times the darts of one far from it).

    The extents' reach in cells is first taken from the local extents at the cells'
    middles; where the grid's layers lie askew to its lattice an extent reaches more
    cells than that, and a run that found one reaching past a neighbouring slab plans
    again along the same ``axis`` with slabs at least ``least`` cells thick, from the
    reach and profile of that ``thinner`` plan (no second pass over the cells).
    ``stats``: :func:`cell_sample`'s at ``rate`` (of every ``stride``-th cell), where
    the caller has them."""
    grid = prep.grid
    blocks = grid.blocks
    if blocks.lattice.shape[0] != 1:
        return None
    lattice = blocks.lattice[0].astype(np.int64)
    if thinner is not None:
        local = thinner.reach
    else:
        if stats is None:
            stats, stride = cell_sample(prep, rate, fill, most)
        local = np.quantile(stats[:, :3], 0.999, axis=0)
    width = np.ceil(MARGIN * np.minimum(local, 1e9)) + 1
    if least > 0 and axis is not None:  # thicker than slabs an extent reached past
        width[axis] = max(width[axis], least)
    possible = np.minimum(MOST_SLABS, lattice // width).astype(np.int64)

    def along(a: int):
        """The profiles along direction ``a`` (from the sampled cells' indices along
        it) and the cuts."""
        if thinner is not None and thinner.axis == a:
            profile, work = thinner.profile, thinner.work
        else:
            at = (grid.cells[::stride] // np.prod(lattice[:a]).astype(np.int64)) % lattice[a]
            profile = stride * np.bincount(at, weights=stats[:, 3], minlength=int(lattice[a]))
            work = PACKING * profile + stride * DART_WORK * np.bincount(
                at, weights=stats[:, 4], minlength=int(lattice[a])
            )
        return profile, work, _cuts(work, int(possible[a]), int(width[a]))

    if axis is None:
        # the direction whose slabs share the work most evenly, counted as the slabs of
        # equal work they amount to (their work over the largest one's); the slower
        # directions (k, then j) where nearly as good: their slabs' cells lie together
        # in memory, so that no two threads write one cache line of the per-cell arrays.
        # (Where the cells crowd toward a wall across k, the slabs of k by the wall
        # held several times the work of the others; 128^3 warped grid: 12 slabs' worth
        # of 31 across k, 30 across j, the sampling 9.4 s against 7.7 s.)
        tried = {a: along(a) for a in (2, 1, 0) if possible[a] >= LEAST_SLABS}
        if not tried:
            return None
        worth = {}
        for a, (_, work, cuts) in tried.items():
            shares = np.add.reduceat(work, np.r_[0, cuts])
            worth[a] = float(shares.sum() / shares.max()) if shares.max() > 0 else 0.0
        best = max(worth.values())
        axis = next(a for a in tried if worth[a] >= 0.7 * best)
        profile, work, cuts = tried[axis]
    else:
        if possible[axis] < LEAST_SLABS:
            return None
        profile, work, cuts = along(axis)
    count = int(possible[axis])
    # each cell's slab: that of its index along the axis, spread over the lattice (k
    # slowest; no per-cell index or search made)
    at_index = np.searchsorted(cuts, np.arange(lattice[axis]), side="right").astype(np.uint8)
    shape = [1, 1, 1]
    shape[2 - axis] = int(lattice[axis])
    slab_of = np.broadcast_to(at_index.reshape(shape), tuple(lattice[::-1])).ravel()
    of_rows = slab_of[grid.cells]
    # (a stable sort of 16-bit keys is a radix sort: 2 M rows of int32 took 0.1 s)
    rows = np.argsort(of_rows.astype(np.int16), kind="stable").astype(grid.cells.dtype)
    first = np.searchsorted(of_rows[rows], np.arange(count + 1)).astype(np.int64)
    expect = PACKING * np.add.reduceat(profile, np.r_[0, cuts])
    cells = np.bincount(slab_of, minlength=count).astype(np.int64)
    return SlabPlan(axis, count, int(width[axis]), slab_of, rows, first, expect, cells,
                    np.asarray(local, dtype=np.float64), profile, work)  # fmt: skip


def _cuts(profile: np.ndarray, count: int, width: int) -> np.ndarray:
    """(count - 1,) the lattice indices where slabs 1 .. count - 1 start: near equal
    shares of the predicted work (``profile`` (length,): its share per lattice index
    along the cut direction), each slab at least ``width`` thick."""
    length = profile.size
    cum = np.cumsum(profile)
    cum /= cum[-1] if cum[-1] > 0 else 1.0
    cuts = np.empty(count - 1, dtype=np.int64)
    prev = 0
    for m in range(1, count):
        want = int(np.searchsorted(cum, m / count)) + 1
        prev = min(max(want, prev + width), length - (count - m) * width)
        cuts[m - 1] = prev
    return cuts


def brick_order(grid, rows: np.ndarray, groups: np.ndarray | None = None) -> np.ndarray:
    """``rows`` (rows of ``grid.cells``) grouped by ``groups`` (a slab's, the same shape)
    and within a group by brick (:func:`._darts.brick_key`), in their order within a
    brick: the order the dart passes start from."""
    from ._darts import brick_keys

    none = np.empty(0, dtype=np.int64)
    keys = brick_keys(grid.blocks, grid.cells, rows, none if groups is None else groups)
    return rows[np.argsort(keys, kind="stable")]


class Retry(Exception):
    """A slab ran out of room, or (with the reach as argument) an extent reached past
    its neighbours."""


class StoppedEarly(Exception):
    """A run's ``check`` turned down the count it was heading for, ``estimate``
    (:meth:`_SlabRun.estimate`); the run stopped there."""

    def __init__(self, estimate: float):
        super().__init__(f"the run was heading for about {estimate:.0f} points")
        self.estimate = estimate


class ReachedTooFar(Exception):
    """An extent reached past a neighbouring slab: ``reach`` cells along the cut."""

    def __init__(self, reach: int):
        super().__init__(f"an extent reached {reach} cells along the cut")
        self.reach = reach


def sample_slabs(prep, params, rate, plan: SlabPlan, seed: int, most: int, bar, check=None,
                 done=None):  # fmt: skip
    """Sample the block of ``prep`` in the slabs of ``plan`` (module docstring), the gap
    filling throwing at most ``most`` darts along a cell direction. ``check``, where
    given, is asked during the gap filling (:meth:`_SlabRun.sample`) whether the count
    the run is heading for will do: ``check(estimate, share)`` with the estimate
    (:meth:`_SlabRun.estimate`) and the share of the predicted points in the slabs
    filled so far; on False the run stops (:class:`StoppedEarly`), so that a search
    for lambda need not finish a sampling it will throw away. ``done``, where given, is
    called with the run's count once its points are in, after its work arrays went and
    before its points are copied out in order (the sampling's peak at half a point a
    node): a caller that samples this grid no more lets the darts' node fields and cell
    boxes go there.

    Returns
    -------
    arrays : dict of the sampler's arrays (:class:`._lists.Extents` fields), the points
        in an order they were accepted in (phase after phase)
    darts : int
    lists : :class:`._lists.CellLists`, ids renumbered likewise

    Raises
    ------
    ReachedTooFar
        When an extent reached past a neighbouring slab.
    StoppedEarly
        When ``check`` turned the run's estimate down.
    """
    from . import _lists

    caps = np.maximum(64, IDS_PER_POINT * plan.expect + np.diff(plan.first)).astype(np.int64)
    chunks = (2 * plan.cells + 2 * caps + 64).astype(np.int64)
    room = np.maximum(64, ENTRIES_PER_ID * caps).astype(np.int64)
    while True:  # a slab out of room gets more (_check), and the run starts again
        try:
            run = _SlabRun(prep, params, rate, plan, seed, most, caps, chunks, room)
            run.sample(bar, check)
        except Retry as why:
            if why.args:  # an extent reached past a neighbouring slab, this far
                raise ReachedTooFar(why.args[0]) from None
            continue
        break
    # the passes' work arrays go before the copies below (the sampling's peak)
    run.active = run.stamps = run.queues = run.misses = run.covered = run.pending = None
    if done is not None:
        done(int(run.counts().sum()))
    trim_heap()
    # the points in the order of the phases, each phase's slabs one after the other
    spans = np.array(run.spans, dtype=np.int64).reshape(-1, 2)
    lengths = spans[:, 1] - spans[:, 0]
    perm = np.repeat(spans[:, 0] - np.cumsum(lengths) + lengths, lengths) + np.arange(
        int(lengths.sum())
    )
    n = perm.size
    new_id = np.full(run.capacity, -1, dtype=np.int32)
    new_id[perm] = np.arange(n, dtype=np.int32)
    used = np.stack([run.pool[:-1], run.list_states[:, _lists.USED]], axis=1)
    _lists.renumber(run.lists.ids, run.lists.fill, used.astype(np.int64), new_id)
    arrays = {}
    fields = dict(zip(run.out._fields, run.out, strict=True))
    run.out = None
    sphere = fields["is_sphere"][perm]
    ellipsoids = np.flatnonzero(~sphere)
    for name in list(fields):
        a = fields.pop(name)  # each capacity array let go once copied
        if name in ("minv", "half", "unit"):
            continue  # the tests' own: nothing after the sampling reads them
        if name == "axes":  # the ellipsoids' rows alone (_lists.Extents)
            arrays[name] = sparse_zeros((n, *a.shape[1:]), a.dtype)
            arrays[name][ellipsoids] = a[perm[ellipsoids]]
        else:
            arrays[name] = take(a, perm)
    whole = np.array([0, 0, int(run.pool[-1])], dtype=np.int64)
    balls = take(run.lists.balls, perm)  # by the new ids
    return arrays, run.darts(), run.lists._replace(balls=balls, state=whole)


class _SlabRun:
    """The structures of one try at sampling in slabs, and its phases."""

    def __init__(self, prep, params, rate, plan: SlabPlan, seed: int, most: int, caps, chunks,
                 room):  # fmt: skip
        from . import _darts, _lists

        n_slabs = plan.n_slabs
        self.prep, self.params, self.rate, self.plan, self.most = prep, params, rate, plan, most
        self.caps, self.chunks, self.room = caps, chunks, room
        base = np.concatenate([[0], np.cumsum(caps)])
        self.capacity = int(base[-1])
        self.pool = np.concatenate([[0], np.cumsum(chunks)])
        self.out = _lists.new_extents(self.capacity)
        self.lists = _lists.new_lists(prep.grid.blocks, int(self.pool[-1]), self.capacity)
        # each slab's counters on a cache line of their own (8 int64): threads that share
        # one slow each other down on every update
        self.list_states = np.zeros((n_slabs, 8), dtype=np.int64)
        self.list_states[:, _lists.USED] = self.pool[:-1]
        self.list_states[:, _lists.END] = self.pool[1:]
        self.states = np.zeros((n_slabs, 8), dtype=np.int64)
        self.first_id = base[:-1]  # each slab's first point id
        self.states[:, _darts.N_POINTS] = base[:-1]
        self.states[:, _darts.N_ACTIVE] = np.diff(plan.first)
        self.states[:, _darts.LIMIT] = base[1:]
        self.links = np.zeros((n_slabs, 8), dtype=np.int64)
        self.links[:, _lists.SLAB] = np.arange(n_slabs)
        lattice = prep.grid.blocks.lattice[0]
        self.links[:, _lists.DIVISOR] = int(np.prod(lattice[: plan.axis]))
        self.links[:, _lists.LENGTH] = int(lattice[plan.axis])
        self.pending = sparse_zeros((n_slabs, int(room.max()), 2), np.int32)
        self.rngs = np.zeros((n_slabs, 8), dtype=np.uint64)  # a state a cache line
        self.rngs[:, :1] = _darts.stream_states(seed, n_slabs)
        slab = np.repeat(np.arange(n_slabs, dtype=np.int64), np.diff(plan.first))
        self.active = brick_order(prep.grid, plan.rows, slab)
        threads = _threads()
        self.stamps = np.zeros((threads, prep.n_cells // 8 + 1), dtype=np.uint8)
        self.queues = sparse_zeros((threads, 2 * prep.n_cells), np.int64)
        ncell = prep.grid.cells.shape[0]
        self.misses = np.zeros(ncell, dtype=np.int64)  # (:func:`._darts.dart_passes`)
        self.covered = np.zeros(ncell, dtype=np.bool_)
        self.spans: list[tuple[int, int]] = []  # (first id, end) per slab per phase, in order

    def darts(self) -> int:
        from . import _darts

        return int(self.states[:, _darts.N_DARTS].sum())

    def sample(self, bar, check=None) -> None:
        """Rounds of one random pass per slab, the even slabs' phase and the odd slabs'
        taking turns to go first, until no cell is active; then the gap filling, in
        phases of every :data:`FILL_COLOURS`-th slab. ``check``: as in
        :func:`sample_slabs`, asked after the first gap filling phase (the first half of
        the first colour's slabs, where it has :data:`SPLIT_SLABS` or more) and after
        the first that brings the filled slabs to :data:`CHECK_SHARE` of the predicted
        points, each time only if another phase follows."""
        from . import _darts

        states = self.states
        parity = np.arange(self.plan.n_slabs) % 2
        first = 0
        while (states[:, _darts.N_ACTIVE] > 0).any():
            for side in (first, 1 - first):
                members = np.nonzero((parity == side) & (states[:, _darts.N_ACTIVE] > 0))[0]
                if members.size:
                    self.phase(members, 1, bar)
            first = 1 - first
        # the passes' arrays go before the gap filling (its end is the sampling's peak)
        self.active = np.empty(0, dtype=self.active.dtype)
        self.misses = np.empty(0, dtype=self.misses.dtype)
        # the gap filling in FILL_COLOURS phases, slab s in phase s mod FILL_COLOURS:
        # each fills its cells in lattice order, as the serial sampler does, so a seam
        # is filled from its lower side first, as everywhere else, except where the
        # colours wrap around (with two phases that was every other seam)
        colours = FILL_COLOURS if self.plan.n_slabs >= 2 * FILL_COLOURS else 2
        colour = np.arange(self.plan.n_slabs) % colours
        passed = self.counts()  # each slab's points from the random passes
        expect = self.plan.expect
        # the phases: each colour's slabs, the first colour's in two halves for a search
        # (slabs of one colour never meet, so the halves give the same points and lists)
        steps = [np.nonzero(colour == side)[0] for side in range(colours)]
        split = check is not None and steps[0].size >= SPLIT_SLABS
        if split:
            steps[:1] = [steps[0][0::2], steps[0][1::2]]
        filled = np.zeros(self.plan.n_slabs, dtype=np.bool_)
        asked = False
        mark = len(self.spans)
        for step, members in enumerate(steps):
            self.phase(members, 0, bar)
            if split and step == 1:  # the halves' points numbered as one phase's
                self.spans[mark:] = sorted(self.spans[mark:])
            filled[members] = True
            if check is None or step == len(steps) - 1:
                continue
            share = float(expect[filled].sum() / expect.sum()) if expect.sum() > 0 else 1.0
            if share >= CHECK_SHARE or not asked:
                asked = True
                estimate = self.estimate(passed, filled)
                if not check(estimate, share):
                    raise StoppedEarly(estimate)
                if share >= CHECK_SHARE:
                    check = None

    def counts(self) -> np.ndarray:
        """(S,) int64: each slab's points so far."""
        from . import _darts

        return self.states[:, _darts.N_POINTS] - self.first_id

    def estimate(self, passed: np.ndarray, filled: np.ndarray) -> float:
        """The count this run is heading for, midway through its gap filling: the
        points of the random passes (``passed`` (S,), every slab's), and the gap
        filling's points per predicted point in the ``filled`` slabs ((S,) bool) for
        the rest (the random passes' share of a slab's points varies with the grid
        more than the gap filling's points per predicted point do)."""
        expect = self.plan.expect
        gained = float((self.counts() - passed)[filled].sum())
        share = float(expect[filled].sum())
        return float(passed.sum()) + gained / share * float(expect.sum()) if share > 0 else 0.0

    def phase(self, members: np.ndarray, passes: int, bar) -> None:
        """One phase (:func:`._darts.sample_phase`), then the deferred entries entered."""
        import numba

        from . import _darts, _lists

        grid, lists, states = self.prep.grid, self.lists, self.states
        before = states[members, _darts.N_POINTS].copy()
        chunk = numba.set_parallel_chunksize(1)  # slabs go to threads as they come free
        try:
            _darts.sample_phase(
                *grid, self.rate, self.out, lists.heads, lists.ids, lists.balls, lists.fill,
                lists.nxt, self.list_states, lists.of, self.plan.slab_of, members.astype(np.int64),
                self.plan.rows, self.plan.first, self.active, self.pending, self.links,
                self.rngs, states, self.stamps, self.queues, self.misses, self.covered,
                self.params.max_misses, passes, self.params.fill, self.most,
            )  # fmt: skip
        finally:
            numba.set_parallel_chunksize(chunk)
        _check(states, self.list_states, self.links, self.pending, self.caps, self.chunks,
               self.room)  # fmt: skip
        _lists.apply_pending(
            lists.heads, lists.ids, lists.balls, lists.fill, lists.nxt, self.list_states,
            lists.of, self.plan.slab_of, self.pending, self.links,
        )  # fmt: skip
        if self.list_states[:, _lists.OVERFLOWED].any():
            _grow_chunks(self.list_states, self.chunks)
            raise Retry()
        self.links[:, _lists.PENDING] = 0
        # the deferred entries are in the lists now: their pages go back (they are
        # written again in the next phase's slabs only, some 6 MB at 128^3)
        release(self.pending)
        after = states[members, _darts.N_POINTS]
        self.spans.extend((int(a), int(b)) for a, b in zip(before, after, strict=True) if b > a)
        # the passes' per-slab work arrays (the size of a slab's cells: below glibc's grown
        # mmap threshold, so from its heap) are freed by now, their pages handed back:
        # else they stay resident, scattered among the live ones (128^3: a sampling peak
        # of 1230 MB without, 1075 with; a trim takes a few milliseconds)
        trim_heap()
        bar.update(int((after - before).sum()))


def _threads() -> int:
    import numba

    return int(numba.get_num_threads())


def _check(states, list_states, links, pending, caps, chunks, room) -> None:
    """Raise :class:`Retry` (with the room grown) when a slab ran out of ids, chunks or
    room for deferred entries, or ``Retry(reach)`` when an extent reached past a
    neighbouring slab, ``reach`` cells along the cut."""
    from . import _darts, _lists

    if links[:, _lists.CONFLICT].any():
        raise Retry(int(links[:, _lists.REACH].max()))
    grow = False
    full = states[:, _darts.N_POINTS] >= states[:, _darts.LIMIT]
    if full.any():
        caps[full] *= 2
        chunks[full] += 2 * caps[full]
        grow = True
    if list_states[:, _lists.OVERFLOWED].any():
        _grow_chunks(list_states, chunks)
        grow = True
    over = links[:, _lists.PENDING] > pending.shape[1]
    if over.any():
        room[:] = np.maximum(room, (1.25 * links[:, _lists.PENDING]).astype(np.int64))
        grow = True
    if grow:
        raise Retry()


def _grow_chunks(list_states, chunks) -> None:
    """Double the part of the pool of each slab that ran out of chunks."""
    from . import _lists

    chunks[list_states[:, _lists.OVERFLOWED] > 0] *= 2
