"""A pilot sampling of a few windows of a grid: how far the predicted count is off.

The predicted count of a sampling (the extents' volume integral times the packing
factor, :func:`curvisplat.sampling.poisson._expected_points`) is off by some percent on
a real grid, by how much depending on the grid and the parameters (a sampling holds
1.15-1.19 times the predicted count on the benchmarks' warped grids clustered toward a
wall, 0.98-1.01 times on the blunt fin at the paper's parameters, 0.88-0.94 with
``ratio_threshold=15`` and 0.76-0.84 with linear variance), and also on lambda, so
that a sampling at a coarser lambda does not say it. :func:`count_ratio` samples, at
the lambda asked,
``WINDOWS`` small boxes of the lattice picked with probability in proportion to their
predicted counts (systematic sampling along the lattice order, so that they spread
over the grid), each grown by a margin of cells that stands in for the rest of the
grid around it and sampled on its own, serially, the windows side by side in threads.
The mean over the windows of (points in its core / its core's predicted count) is then
an estimate of (points of the whole sampling / its predicted count), as in
probability-proportional-to-size sampling.

Each window has its own seed (from the run's), so the estimate depends on the grid, the
parameters and the seed only, not on the number of threads. The windows together hold
at most ``SHARE`` of the predicted points, margins included: the pilot costs some
tenth of a sampling. On a big grid they hold at most ``PILOT_POINTS`` (but at least
``LEAST_SHARE`` of the points): the estimate's error comes from how the ratio varies
from window to window, not from the windows' size (at 128^3, six seeds missed the
ratio by at most 1.5 % with 3 %, 7 % or 15 % of the points in the windows; by at most
2.0 % with 150 k points in them and 2.2 % with 100 k, the pilot 0.50 against 0.33 s).
Where windows that large have cores under ``LEAST_CORE`` cells a side (a small grid, or
extents many cells across), there is no pilot.
"""

from __future__ import annotations

import numpy as np

from ..splatset import PACKING

#: on a big grid the windows are picked from about this many cells' extents (every s-th
#: cell's: a pass over all of a 128^3 grid's took 0.27 s)
PICK_CELLS = 250_000
#: windows sampled
WINDOWS = 16
#: the windows, margins included, hold at most this share of the predicted points
SHARE = 0.15
#: on a big grid the windows hold at most this many predicted points ...
PILOT_POINTS = 100_000
#: ... but at least this share of them
LEAST_SHARE = 0.05
#: a window's core is at least this many cells along each lattice direction
LEAST_CORE = 4


def box_sums(table: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Sums over boxes of cells from a summed-area table.

    Parameters
    ----------
    table : (I + 1, J + 1, K + 1) float64
        ``table[i, j, k]`` the sum over cells ``[:i, :j, :k]`` (zero on the low faces).
    lo, hi : (N, 3) int
        Each box's first cell and one past its last, along i, j and k.

    Returns
    -------
    (N,) float64
    """
    (a0, a1, a2), (b0, b1, b2) = lo.T, hi.T
    return (
        table[b0, b1, b2]
        - table[a0, b1, b2]
        - table[b0, a1, b2]
        - table[b0, b1, a2]
        + table[a0, a1, b2]
        + table[a0, b1, a2]
        + table[b0, a1, a2]
        - table[a0, a1, a2]
    )


def summed_area(cells: np.ndarray) -> np.ndarray:
    """The summed-area table of an (I, J, K) array of per-cell values (see
    :func:`box_sums`), float64, shape (I + 1, J + 1, K + 1)."""
    table = np.zeros(tuple(np.array(cells.shape) + 1))
    table[1:, 1:, 1:] = cells.cumsum(0).cumsum(1).cumsum(2)
    return table


def pick_windows(
    table: np.ndarray, margin: np.ndarray, u: float, windows: int = WINDOWS, share: float = SHARE
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Cores for a pilot: the largest cube side ``c`` (down to :data:`LEAST_CORE`) at
    which ``windows`` picks among the lattice's ``c``-cell boxes, each grown by
    ``margin``, hold at most ``share`` of the table's total (each box picked once).

    The boxes (the last along each direction cut short by the lattice's end) are picked
    by systematic sampling in proportion to their sums: the box holding each of the
    cumulative positions ``(u + n) / windows`` of the total, ``n = 0 .. windows-1``; a
    box larger than a step of that may be picked more than once.

    Parameters
    ----------
    table : (I + 1, J + 1, K + 1) float64
        The summed-area table of the predicted points per cell (:func:`summed_area`).
    margin : (3,) int
        Cells added to a core on each side along i, j, k (within the lattice).
    u : float
        The systematic sampling's offset, in [0, 1).

    Returns
    -------
    (lo, hi, picked) or None
        Every box's first cell and one past its last ((N, 3) int64 each) and the picked
        boxes' rows ((windows,) int64, with repeats); None where no side fits.
    """
    lattice = np.array(table.shape) - 1
    total = float(table[-1, -1, -1])
    if total <= 0.0:
        return None
    for side in range(int(lattice.min()) // 2, LEAST_CORE - 1, -1):
        counts = -(-lattice // side)
        index = np.indices(counts).reshape(3, -1).T  # i slowest: any fixed order serves
        lo = index * side
        hi = np.minimum(lo + side, lattice)
        sums = box_sums(table, lo, hi)
        at = (u + np.arange(windows)) / windows * total
        picked = np.minimum(np.searchsorted(np.cumsum(sums), at, side="right"), sums.size - 1)
        boxes = np.unique(picked)  # (a box picked twice is sampled once)
        grown_lo = np.maximum(lo[boxes] - margin, 0)
        grown_hi = np.minimum(hi[boxes] + margin, lattice)
        if box_sums(table, grown_lo, grown_hi).sum() <= share * total:
            return lo, hi, picked
    return None


def _stats(prep, rate, rows) -> np.ndarray:
    """:func:`._darts.cell_stats` of the cells ``rows`` (an index of ``prep.grid``'s rows;
    the gap filling's darts, the last column, are not needed here: one a cell)."""
    from . import _darts

    grid = prep.grid
    return _darts.cell_stats(
        grid.fields, np.ascontiguousarray(grid.rows[rows]),
        np.ascontiguousarray(grid.strides[rows]), rate,
        np.ascontiguousarray(prep.cell_volume[rows]), 1.0, 1,
    )  # fmt: skip


def _core_counts(prep, rate, lo: np.ndarray, hi: np.ndarray, picked: np.ndarray) -> np.ndarray:
    """(W,) the predicted counts of the boxes ``lo`` .. ``hi`` (W, 3) cells of a single
    block from all their valid cells (0 for a box not in ``picked``)."""
    grid = prep.grid
    lattice = grid.blocks.lattice[0].astype(np.int64)
    row_of = np.full(int(np.prod(lattice)), -1, dtype=np.int64)
    row_of[grid.cells - grid.blocks.offset[0]] = np.arange(grid.cells.shape[0])
    out = np.zeros(lo.shape[0])
    for box in np.unique(picked).tolist():
        i, j, k = (np.arange(lo[box, a], hi[box, a], dtype=np.int64) for a in range(3))
        ids = i[None, None, :] + lattice[0] * (j[None, :, None] + lattice[1] * k[:, None, None])
        rows = row_of[ids.ravel()]
        rows = rows[rows >= 0]
        out[box] = PACKING * float(_stats(prep, rate, rows)[:, 3].sum()) if rows.size else 0.0
    return out


def window_share(total: float) -> float:
    """The share of a grid's ``total`` predicted points its pilot's windows may hold:
    :data:`SHARE`, at most :data:`PILOT_POINTS` of them, at least :data:`LEAST_SHARE`."""
    return min(SHARE, max(LEAST_SHARE, PILOT_POINTS / max(total, 1.0)))


def count_ratio(prep, rate, seed: int, sample) -> float | None:
    """An estimate of (the count of sampling ``prep`` at ``rate`` / its predicted count)
    from a pilot sampling of a few windows (the module docstring); None where there is
    no pilot (several blocks, or windows too small to say).

    Parameters
    ----------
    prep : curvisplat.sampling.poisson._Prepared
        The grid made ready for sampling (one block).
    rate : curvisplat.sampling._rate.RateParams
        The rate constants of the sampling.
    seed : int
        The sampling's seed; the windows' seeds derive from it.
    sample : callable
        ``sample(grid, scalar, variance, seed, expect)`` samples a window
        (:class:`~curvisplat.CurvilinearGrid`, its (I, J, K) scalar and
        (I, J, K, 3) variance or None, a seed, its predicted count) serially with the
        whole grid's rate constants and returns its points' cells ((N, 3) int, the
        window's lattice).
    """
    from concurrent.futures import ThreadPoolExecutor

    import numba

    from ..grid import CurvilinearGrid

    grids, values, variances = prep.source
    if len(grids) != 1:
        return None
    grid = prep.grid
    # the windows are picked, and the margin found, from every step-th cell's extent
    # (times step); their cores' predicted counts come from all their cells
    step = max(1, grid.rows.shape[0] // PICK_CELLS)
    stats = _stats(prep, rate, slice(None, None, step))
    # the margin: the median reach of the extents, in cells, and one more
    margin = np.ceil(np.minimum(np.median(stats[:, :3], axis=0), 1e6)).astype(np.int64) + 1
    lattice = grid.blocks.lattice[0].astype(np.int64)
    per_cell = np.zeros(int(np.prod(lattice)))
    per_cell[grid.cells[::step] - grid.blocks.offset[0]] = step * PACKING * stats[:, 3]
    del stats
    table = summed_area(per_cell.reshape(lattice[::-1]).transpose(2, 1, 0))  # (i, j, k)
    seeds = np.random.SeedSequence([seed, 0x9170]).generate_state(WINDOWS + 1)
    share = window_share(float(table[-1, -1, -1]))
    picks = pick_windows(
        table, margin, float(np.random.default_rng(seeds[0]).random()), WINDOWS, share
    )
    if picks is None:
        return None
    lo, hi, picked = picks
    cores = box_sums(table, lo, hi) if step == 1 else _core_counts(prep, rate, lo, hi, picked)
    source, scalar = grids[0], values[0]

    def window(box: int) -> float:
        first = np.maximum(lo[box] - margin, 0)
        last = np.minimum(hi[box] + margin, lattice)  # cells: nodes first .. last
        nodes = tuple(slice(int(a), int(b) + 1) for a, b in zip(first, last, strict=True))
        sub = CurvilinearGrid(
            source.points[nodes], iblank=None if source.iblank is None else source.iblank[nodes]
        )
        variance = None if variances is None else variances[0][nodes]
        stream = int(seeds[1 + int(np.nonzero(picked == box)[0][0])])
        expect = float(box_sums(table, first[None], last[None])[0])
        cells = sample(sub, scalar[nodes], variance, stream, expect) + first
        inside = np.all((cells >= lo[box]) & (cells < hi[box]), axis=1)
        return float(np.count_nonzero(inside)) / float(cores[box])

    boxes = np.unique(picked).tolist()
    with ThreadPoolExecutor(max_workers=max(1, min(len(boxes), numba.get_num_threads()))) as pool:
        ratio = dict(zip(boxes, pool.map(window, boxes), strict=True))
    return float(np.mean([ratio[b] for b in picked.tolist()]))
