"""Orchestration of Poisson sphere/ellipsoid resampling.

Reading of the paper's sampling rate (ALGORITHM.md section 2). Per grid dimension d,
with grid size S_d and scalar variance sigma_d interpolated at the dart:

    r_d = lam / S_d * g(sigma_d / nu_bar),   nu_bar = nu * mean(sigma),
    g(x) = 1 for x <= 1, else sqrt(x) ("sqrt", the default) or x ("linear", the paper).

sigma is a squared difference, so the paper's linear ratio raises the rate with the
square of the local gradient and explodes at shocks; the square root raises it in
proportion to the gradient, the natural reading of "raised when the scalar varies
faster". The local radii are R_d = 1 / r_d; a sphere of radius min(R) when
max(R) / min(R) <= C, else an ellipsoid along the Jacobian's columns (section 3).

Where both lattice neighbours of a node coincide with it along a dimension (a collapsed
edge, as at the blunt fin's plate corner), S_d there is the smaller grid size of the
node's other dimensions, so that a degenerate edge does not shrink the extents to zero.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from .._sparse import trim_heap, with_small_pages
from .._take import take
from ..analysis import grid_size
from ..errors import FieldError, GridError, ParameterError, require
from ..geometry import cell_boxes
from ..geometry.cells import boxes_float32, cell_boxes_float32
from ..grid import CurvilinearGrid, union_bounds
from ..splatset import PACKING, SplatSet

FILL_MOST = 12  # gap filling throws at most this many darts along a cell direction
TARGET_TOLERANCE = 0.05  # target_points: the set holds the target within this share
#: darts must clear earlier extents by this factor (the extents' float32 storage: each
#: dart is tested at its float32 position, :func:`._darts.stored`)
SLACK = 1.0 + 1e-5
#: the lambda search's first guess predicts the count from about this many cells (every
#: s-th): the pilot's windows then say how far off it is (a pass over all of a 128^3
#: grid's cells took 0.21 s)
GUESS_CELLS = 250_000
#: a larger predicted set needs max_points (memory: about 0.3 kB a point while sampling)
MOST_POINTS = 20_000_000


@dataclass(frozen=True)
class SamplingParameters:
    """Everything that decides a resampling, recorded in the splat set's meta."""

    lam: float
    nu: float
    ratio_threshold: float
    variance_mode: str
    max_misses: int
    fill: float
    seed: int


def node_grid_size(points: np.ndarray) -> np.ndarray:
    """Per-dimension grid size S (I, J, K, 3), zero-length neighbours left out.

    S_d is the smaller non-zero distance to the two lattice neighbours along d; where
    both are zero, the smallest S of the node's other dimensions.
    """
    return fill_collapsed(grid_size(points, skip_zero=True))


def fill_collapsed(out: np.ndarray) -> np.ndarray:
    """Grid sizes (I, J, K, 3), NaN where both neighbours along a direction lie at zero
    distance, with those filled as :func:`node_grid_size` says."""
    if not np.isfinite(out).any():
        return np.where(np.isnan(out), 1.0, out)
    # fmin ignores NaN like nanmin, and leaves an all-NaN node NaN without a warning
    out = np.where(np.isnan(out), np.fmin.reduce(out, axis=-1, keepdims=True), out)
    if np.isnan(out).any():  # a node with every edge collapsed
        out = np.where(np.isnan(out), np.nanmin(out), out)
    return out


def block_fields(
    points: np.ndarray, values: np.ndarray, given: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The node fields of a block: its Jacobian, grid size and scalar variance as
    :func:`curvisplat.analysis.jacobian`, :func:`curvisplat.sampling.node_grid_size`
    and :func:`curvisplat.analysis.scalar_variance` compute them, bit for bit, in one
    parallel pass (those are plain numpy, some twenty passes over the grid).

    Parameters
    ----------
    points : (I, J, K, 3) float64
        Node positions, world units; at least two nodes along each direction.
    values : (I, J, K) float64
        The scalar.
    given : (I, J, K, 3) float64, optional
        The variance to use instead of the scalar's own.

    Returns
    -------
    fields : (I, J, K, NODE_FIELDS) float32
        Computed in float64, rounded once.
    sigma : (I, J, K, 3) float64
        The variance (``given`` where it was).
    """
    from ._rate import NODE_DTYPE, NODE_FIELDS, SIGMA, SIZE, node_fields

    dims = values.shape
    fields = np.empty((*dims, NODE_FIELDS), dtype=NODE_DTYPE)
    own = given is None
    sigma = np.empty((*dims, 3)) if own else np.ascontiguousarray(given, dtype=np.float64)
    node_fields(np.ascontiguousarray(points, dtype=np.float64),
                 np.ascontiguousarray(values, dtype=np.float64), sigma, own, fields)  # fmt: skip
    size = fields[..., SIZE:SIGMA]
    if np.isnan(size).any():  # collapsed edges: the fallbacks of node_grid_size (minima
        size[...] = fill_collapsed(size.copy())  # and 1: the same rounded or not)
    return fields, sigma


@dataclass
class _Prepared:
    """A grid made ready for the dart kernels, with what the parameters derive from it."""

    grid: object  # _darts.SamplingGrid
    n_cells: int  # every block's cells
    cell_volume: np.ndarray  # (C,) of the cells to sample
    nubar: float
    rmin: float
    block_order: list[list[tuple[int, int]]]  # groups of blocks' rows of grid.cells, in order
    source: tuple = ()  # (grids, values, variances) the structures were made from
    #: (C,) the part of each cell's volume that is its own in the union (where blocks
    #: overlap, :func:`owned_volume`): what the predicted counts integrate over (the
    #: cell volumes themselves where no cells overlap, or None: likewise)
    owned_volume: np.ndarray | None = None


def _prepare(
    grids: list[CurvilinearGrid],
    values: list[np.ndarray],
    nu: float,
    variances: list[np.ndarray] | None = None,
    nubar: float | None = None,
    rmin: float | None = None,
) -> _Prepared:
    """Per block, the node fields the rate needs (in parallel: numpy releases the
    interpreter), then the kernels' view of them all. ``nubar`` and ``rmin``: the whole
    grid's, when these blocks are a part of it (else their own)."""
    from concurrent.futures import ThreadPoolExecutor

    from ..geometry.blocks import block_set, centre_rivals, flat_nodes, valid_cells
    from ._darts import SamplingGrid
    from ._lists import LOW
    from ._rate import NODE_DTYPE

    for grid in grids:
        if max(grid.points.shape[:3]) > LOW:
            raise GridError(
                f"a block of {grid.points.shape[:3]} nodes: the sampler takes at most {LOW:,}"
                " along a lattice direction"
            )

    def fields_of(block: tuple) -> tuple[np.ndarray, np.ndarray]:
        grid, v, given = block
        return block_fields(grid.points, v, given)

    given = variances if variances is not None else [None] * len(grids)
    if len(grids) > 1:
        with ThreadPoolExecutor(max_workers=min(len(grids), 8)) as pool:
            per_block = list(pool.map(fields_of, zip(grids, values, given, strict=True)))
    else:
        per_block = [fields_of((grids[0], values[0], given[0]))]
    if len(grids) == 1:
        # one block's darts never search the tree (no cell of another block overlaps):
        # it is built for the weights (:func:`.weights.kernel_weights`), after the
        # sampling; and its float32 cell boxes come from the nodes in one pass
        blocks = block_set(grids, tree=False)
        boxes = cell_boxes_float32(grids[0].points)
    else:
        boxes = np.concatenate([cell_boxes(np.ascontiguousarray(g.points)) for g in grids])
        blocks = block_set(grids, boxes)
    cells = valid_cells(blocks.blanked, _index_dtype(int(blocks.offset[-1])))
    if cells.shape[0] == 0:
        raise GridError("every cell of the grid is blanked: nothing to resample")
    per = np.array([g.bounds for g in grids], dtype=np.float64)  # (a pass over the nodes each)
    bounds = np.array([per[:, 0].min(), per[:, 1].max(), per[:, 2].min(), per[:, 3].max(),
                       per[:, 4].min(), per[:, 5].max()])  # fmt: skip
    diag = float(np.linalg.norm(bounds[1::2] - bounds[0::2])) or 1.0
    block_boxes = np.ascontiguousarray(per[:, [0, 2, 4, 1, 3, 5]])
    sigma_mean = float(
        sum(sig.sum() for _, sig in per_block) / sum(sig.size for _, sig in per_block)
    )
    rows, strides = _cell_rows(blocks, cells)
    if boxes.dtype != np.float32:
        boxes = boxes_float32(boxes)  # (the walks of register read them: half the bytes)
    volume = blocks.volume if cells.shape[0] == blocks.volume.shape[0] else blocks.volume[cells]
    # where cells of several blocks may overlap: the finest cell of another block at each
    # one's centre (which block goes first, and what each cell owns)
    rivals = centre_rivals(blocks) if len(grids) > 1 else None
    return _Prepared(
        grid=SamplingGrid(
            blocks,
            flat_nodes([f for f, _ in per_block], dtype=NODE_DTYPE),
            cells,
            rows,
            strides,
            boxes,
            block_boxes,
        ),
        n_cells=int(blocks.offset[-1]),
        # (every cell sampled: the blocks' own array, not a copy of it)
        cell_volume=volume,
        nubar=float(nu * sigma_mean) if nubar is None else float(nubar),
        rmin=1e-7 * diag if rmin is None else float(rmin),
        block_order=_finest_first(blocks, cells, rivals),
        source=(grids, values, variances),
        owned_volume=owned_volume(blocks, cells, volume, rivals),
    )


def owned_volume(blocks, cells: np.ndarray, volume: np.ndarray,
                 rivals: np.ndarray) -> np.ndarray:  # fmt: skip
    """(C,) float64: the volume of each cell of ``cells`` (global ids) that the union
    gives it: the cell's volume where its block owns its centre (no cell of another block
    holding it is finer, or as fine in a lower block: :func:`.geometry.blocks.centre_owners`
    from ``rivals``, :func:`.geometry.blocks.centre_rivals`), else 0; ``volume`` (the
    cells' volumes) itself where no cell may overlap another. Added up: the union's
    volume (the set's ``meta["volume"]``).

    Exact where the blocks' cells align (a shared layer of cells, a refined block over a
    hole). Elsewhere a cell that another block's edge cuts counts whole or not at all: on
    a box with a finer box turned askew inside it the sum misses the union's volume by
    0.4 %; enough for a predicted count, and for the volume a set records, which scales
    its kernels only where it has no weights."""
    from ..geometry.blocks import centre_owners

    if not blocks.overlap[cells].any():
        return volume
    return np.where(centre_owners(blocks, rivals)[cells], volume, 0.0)


#: blocks whose cells, where they overlap, differ less than this in volume are sampled
#: together (like one grid); a block this much finer than a neighbour goes before it
SIMILAR = 2.0


def _cell_rows(blocks, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per global cell id in ``cells``: the node row of its corner (i, j, k) and its
    block's node strides (si, sj), as the dart kernels read them (:func:`_index_dtype`
    of the nodes)."""
    index = _index_dtype(int(blocks.node_offset[-1]))
    # every cell's row block by block as sums of the lattice directions' strides (in
    # lattice id order, i fastest: no integer division), then the given cells'
    every = np.empty(int(blocks.offset[-1]), dtype=index)
    stride = np.empty((blocks.lattice.shape[0], 2), dtype=index)
    for b in range(blocks.lattice.shape[0]):
        ni, nj, nk = (int(n) for n in blocks.lattice[b])
        sj = int(blocks.dims[b, 2])
        si = int(blocks.dims[b, 1]) * sj
        stride[b] = si, sj
        part = every[int(blocks.offset[b]) : int(blocks.offset[b + 1])].reshape(nk, nj, ni)
        part[...] = int(blocks.node_offset[b])
        part += np.arange(nk, dtype=index)[:, None, None]
        part += (np.arange(nj, dtype=index) * sj)[None, :, None]
        part += (np.arange(ni, dtype=index) * si)[None, None, :]
    if cells.shape[0] == every.shape[0]:  # every cell (in order): no copy of the rows
        if stride.shape[0] == 1:  # (one block: its strides copied, not gathered)
            return every, np.tile(stride, (every.shape[0], 1))
        return every, stride[blocks.cell_block]
    return every[cells], stride[blocks.cell_block[cells]]


def _index_dtype(n: int) -> type:
    """int32 for indices below ``n`` where they fit (half the bytes of the per-cell arrays
    the darts read), else int64."""
    return np.int32 if n < 2**31 else np.int64


def _finest_first(blocks, cells: np.ndarray,
                  rivals: np.ndarray | None) -> list[list[tuple[int, int]]]:  # fmt: skip
    """The order of sampling: groups of blocks, each group's blocks (as ranges of rows of
    ``cells``) sampled together, the groups one after the other (``rivals``:
    :func:`.geometry.blocks.centre_rivals` of ``blocks``, None for one block).

    Where two blocks overlap, the median ratio of their cells' volumes there decides:
    within :data:`SIMILAR` they join one group (abutting blocks that share node layers:
    sampled as one grid, the shared cells once); else the finer block's group goes first,
    so that its points fill the overlap up to its edge before the coarser block's larger
    extents could shut them out there (the ownership rule keeps the coarser block's darts
    out of the finer cells either way)."""
    from ..geometry.blocks import pair_ratios

    n_blocks = blocks.lattice.shape[0]
    if n_blocks == 1:
        return [[(0, cells.shape[0])]]
    owner = blocks.cell_block[cells]
    rows = {}
    for b in range(n_blocks):
        where = np.nonzero(owner == b)[0]
        if where.size:
            rows[b] = (int(where[0]), int(where[-1]) + 1)
    ratios = pair_ratios(blocks, rivals)  # (B, B): b's cells' volume over a's, where they meet
    group = list(range(n_blocks))

    def root(b: int) -> int:
        while group[b] != b:
            b = group[b]
        return b

    for a in range(n_blocks):
        for b in range(n_blocks):
            r = ratios[a, b]
            if np.isfinite(r) and 1.0 / SIMILAR <= r <= SIMILAR:
                group[root(a)] = root(b)
    members: dict[int, list[int]] = {}
    for b in rows:
        members.setdefault(root(b), []).append(b)

    # a group before another when one of its blocks is finer than one of the other's
    # where they overlap; then by their median cell volume
    def fineness(g: int) -> float:
        return float(np.median(np.concatenate(
            [blocks.volume[cells[rows[b][0] : rows[b][1]]] for b in members[g]]
        )))  # fmt: skip

    order = sorted(members, key=fineness)
    ordered: list[int] = []
    pending = list(order)
    while pending:
        for g in pending:
            blocked = any(
                ratios[a, b] > SIMILAR  # a block of another pending group is finer than b
                for h in pending
                if h != g
                for a in members[h]
                for b in members[g]
                if np.isfinite(ratios[a, b])
            )
            if not blocked:
                break
        else:
            g = pending[0]  # a cycle of finer-than: by median volume
        ordered.append(g)
        pending.remove(g)
    return [[rows[b] for b in sorted(members[g])] for g in ordered]


def _rate(prep: _Prepared, lam: float, linear: bool, ratio: float):
    from ._rate import RateParams

    return RateParams(float(lam), prep.nubar, bool(linear), float(ratio), prep.rmin, SLACK)


def _owned(prep: _Prepared) -> np.ndarray:
    """(C,) the cells' volumes in the union (:func:`owned_volume`)."""
    return prep.cell_volume if prep.owned_volume is None else prep.owned_volume


def _union_volume(prep: _Prepared) -> float:
    """The union's volume, world units cubed: the cells' owned volumes summed block by
    block (as a worker's summary of each block sums its own: the same float)."""
    owned, cells, offset = _owned(prep), prep.grid.cells, prep.grid.blocks.offset
    ends = np.searchsorted(cells, offset)
    total = 0.0
    for b in range(offset.shape[0] - 1):
        total += float(owned[ends[b] : ends[b + 1]].sum())
    return total


def _expected_points(prep: _Prepared, lam: float, linear: bool, ratio: float,
                     cells: int | None = None) -> float:  # fmt: skip
    """The predicted count at ``lam``: the packing factor times the number of extents
    that would tile the grid; from every s-th cell only (times s) where ``cells`` are
    given and the grid has more than twice as many (a first guess)."""
    from . import _darts

    rate = _rate(prep, lam, linear, ratio)
    scratch = _darts.new_scratch(1)
    grid, volume = prep.grid, _owned(prep)
    step = 1 if cells is None else max(1, grid.rows.shape[0] // cells)
    if step > 1:
        grid = grid._replace(rows=np.ascontiguousarray(grid.rows[::step]),
                             strides=np.ascontiguousarray(grid.strides[::step]))  # fmt: skip
        volume = np.ascontiguousarray(volume[::step])
    scale = prep.grid.rows.shape[0] / max(grid.rows.shape[0], 1)
    return scale * PACKING * _darts.extent_volume_integral(grid, rate, volume, scratch)


def _components(prep: _Prepared, rate) -> list[list[int]]:
    """The sampling groups (indices into ``prep.block_order``) split into components
    that cannot meet: no extent of one can reach a cell of another, because their
    blocks' boxes, grown by twice the largest local extent in each block, do not
    overlap. Each component keeps the groups' order; components are ordered by their
    first group."""
    from . import _darts

    groups = prep.block_order
    if len(groups) == 1:
        return [[0]]
    blocks = prep.grid.blocks
    radii = _darts.cell_extent_radii(prep.grid, rate, _darts.new_scratch(1))
    owner = blocks.cell_block[prep.grid.cells]
    n_blocks = blocks.lattice.shape[0]
    reach = np.zeros(n_blocks)
    np.maximum.at(reach, owner, radii)
    boxes = prep.grid.block_boxes.copy()  # (B, 6): lows then highs
    boxes[:, :3] -= 2.0 * reach[:, None]
    boxes[:, 3:] += 2.0 * reach[:, None]
    group_of = np.full(n_blocks, -1)
    for g, ranges in enumerate(groups):
        for lo, _ in ranges:
            group_of[owner[lo]] = g
    parent = list(range(len(groups)))

    def root(g: int) -> int:
        while parent[g] != g:
            g = parent[g]
        return g

    for a in range(n_blocks):
        for b in range(a + 1, n_blocks):
            if group_of[a] < 0 or group_of[b] < 0:
                continue
            if np.all(boxes[a, :3] <= boxes[b, 3:]) and np.all(boxes[b, :3] <= boxes[a, 3:]):
                parent[root(group_of[a])] = root(group_of[b])
    members: dict[int, list[int]] = {}
    for g in range(len(groups)):
        members.setdefault(root(g), []).append(g)
    return sorted(members.values())


def _component_seed(seed: int, k: int) -> int:
    """The seed of the k-th independent component: the run's own for the first, a
    derived one for each other (whatever the number of threads)."""
    if k == 0:
        return seed
    return int(np.random.SeedSequence([seed, k]).generate_state(1)[0])


def _run(
    prep: _Prepared,
    params: SamplingParameters,
    max_points: int | None,
    progress: bool,
    weigh: bool = True,
    check=None,
    done=None,
) -> tuple[dict[str, np.ndarray], int, object]:
    """One sampling at fixed lambda. Groups of blocks that cannot meet
    (:func:`_components`) are sampled in parallel threads, each with its own seed and
    structures of its own blocks only (:func:`sample_component`, weighed there when
    ``weigh``), and their points concatenated in order; the rest one group after the
    other. Returns the points' arrays, the number of darts thrown and the per-cell
    extent lists (None when sampled in parallel parts: their extents are numbered per
    part). ``check``: a single block's sampling in slabs (or one group of blocks
    sampled serially, :func:`_sample`) asks it midway whether the count it is heading
    for will do, and stops if not (:func:`.slabs.sample_slabs`);
    ``done``, where given, is told its count there once its points are in, before they
    are copied out (see there)."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    import numba

    from .slabs import cell_sample, plan_slabs

    prep = _with_dart_arrays(prep)  # (a run in parallel parts before let them go)
    linear = params.variance_mode == "linear"
    rate = _rate(prep, params.lam, linear, params.ratio_threshold)
    planned = []  # the slab plan made here, handed over (_sample empties the list)
    if _in_slabs(prep.block_order, max_points, False):
        # the cells' extents once, for the predicted count and the slabs alike (they
        # go before the sampling)
        stats, stride = cell_sample(prep, rate, params.fill, FILL_MOST)
        expect = stride * PACKING * float(stats[:, 3].sum())
        planned.append(plan_slabs(prep, rate, params.fill, FILL_MOST, stats=stats,
                                  stride=stride))  # fmt: skip
        del stats
    else:
        expect = _expected_points(prep, params.lam, linear, params.ratio_threshold)
    if max_points is None and expect > MOST_POINTS:
        raise ParameterError(
            f"lam={params.lam:g} would make about {expect:.3g} points, more than the"
            f" {MOST_POINTS:,} resample makes unless max_points allows it (each point needs"
            " about 0.3 kB while sampling); lower lam, or give target_points or max_points"
        )
    parts = _components(prep, rate) if max_points is None else [list(range(len(prep.block_order)))]
    bar = _bar(progress, int(expect))
    if len(parts) == 1:
        try:
            arrays, darts, lists = _sample(prep, params, rate, prep.block_order, params.seed,
                                           expect, max_points, bar, planned=planned,
                                           check=check, done=done)  # fmt: skip
        finally:
            bar.close()
        return arrays, darts, lists
    lock = threading.Lock()

    class _Shared:
        def update(self, n: int) -> None:
            with lock:
                bar.update(n)

    tasks = component_tasks(prep, parts, params, expect, weigh)
    _drop_dart_arrays(prep)  # the parts make their own while this one waits
    with ThreadPoolExecutor(max_workers=max(1, min(len(parts), numba.get_num_threads()))) as pool:
        results = list(pool.map(lambda t: sample_component(*t, bar=_Shared()), tasks))
    bar.close()
    return join_components(results)


def _drop_dart_arrays(prep: _Prepared) -> None:
    """Let go of ``prep``'s node fields, cell boxes, node rows and strides (what the
    darts read; some 100 bytes a node) while parts sampled apart hold their own;
    :func:`_with_dart_arrays` makes them again where a later run needs them."""
    from ._rate import NODE_DTYPE, NODE_FIELDS

    g = prep.grid
    prep.grid = g._replace(
        fields=np.zeros((0, NODE_FIELDS), dtype=NODE_DTYPE),
        rows=g.rows[:0].copy(),
        strides=g.strides[:0].copy(),
        cell_boxes=np.zeros((0, 6), dtype=np.float32),
    )


def _with_dart_arrays(prep: _Prepared) -> _Prepared:
    """``prep`` with the arrays :func:`_drop_dart_arrays` let go made again (the same
    arrays: :func:`_prepare` is a pure function of the blocks)."""
    if prep.grid.fields.shape[0] > 0 or prep.grid.cells.shape[0] == 0:
        return prep
    grids, values, variances = prep.source
    fresh = _prepare(grids, values, 1.0, variances, nubar=prep.nubar, rmin=prep.rmin).grid
    prep.grid = prep.grid._replace(fields=fresh.fields, rows=fresh.rows, strides=fresh.strides,
                                   cell_boxes=fresh.cell_boxes)  # fmt: skip
    return prep


@dataclass
class ComponentTask:
    """What one part of a grid that no other part can meet needs for its sampling: its
    blocks (the grid's block numbers ``block_ids``) and their scalar (and variance),
    the whole grid's rate constants, and its seed (:func:`_component_seed`)."""

    grids: list
    values: list
    variances: list | None
    block_ids: np.ndarray
    params: SamplingParameters
    nubar: float
    rmin: float
    seed: int
    expect: float
    weigh: bool = True


def component_tasks(prep: _Prepared, parts: list[list[int]], params: SamplingParameters,
                    expect: float, weigh: bool = True) -> list[tuple]:  # fmt: skip
    """The arguments of :func:`sample_component` for each part (``prep.source`` holds
    the blocks and their fields)."""
    grids, values, variances = prep.source
    owner = prep.grid.blocks.cell_block[prep.grid.cells]
    ncell = prep.grid.cells.shape[0]
    out = []
    for k, part in enumerate(parts):
        ids = sorted({int(owner[lo]) for g in part for lo, _ in prep.block_order[g]})
        cells = sum(hi - lo for g in part for lo, hi in prep.block_order[g])
        task = ComponentTask(
            [grids[b] for b in ids],
            [values[b] for b in ids],
            None if variances is None else [variances[b] for b in ids],
            np.array(ids, dtype=np.int64),
            params,
            prep.nubar,
            prep.rmin,
            _component_seed(params.seed, k),
            expect * cells / ncell,
            weigh,
        )
        out.append((task,))
    return out


def sample_component(task: ComponentTask, bar=None) -> tuple[dict[str, np.ndarray], int]:
    """Sample one part (:class:`ComponentTask`) with structures of its own blocks only,
    and weigh its points from the sampler's extent lists: the part's points in
    acceptance order, their block numbers in the whole grid, with ``weights`` and
    ``inside`` rows. The same arguments give the same arrays in any process."""
    from ..io.blockfile import BlockFile
    from .weights import kernel_weights

    grids, values = list(task.grids), list(task.values)
    for i, g in enumerate(grids):
        if isinstance(g, BlockFile):  # read here, on the worker
            grids[i], values[i], _ = g.load_scalar(values[i])
    task = replace(task, grids=grids, values=values)
    prep = _prepare(task.grids, task.values, task.params.nu, task.variances,
                    nubar=task.nubar, rmin=task.rmin)  # fmt: skip
    p = task.params
    rate = _rate(prep, p.lam, p.variance_mode == "linear", p.ratio_threshold)
    arrays, darts, lists = _sample(prep, p, rate, prep.block_order, task.seed, task.expect, None,
                                   bar or _NoBar())  # fmt: skip
    # the node fields, cell boxes and rows go before the weights allocate theirs
    blocks, prep = prep.grid.blocks, None
    # what the set keeps, in its own precision (the set's: a part weighed from these is
    # the same set), each sampler's array let go as its copy is made: less to hold
    # while weighing, less to carry back from a worker
    kept = {k: arrays.pop(k) for k in _KEPT if k in arrays}
    arrays.clear()
    for k in ("centers", "axes", "rb", "values", "uvw"):
        kept[k] = kept[k].astype(np.float32)
    kept["cells"] = kept["cells"].astype(np.int32)
    if task.weigh:
        part = _splat_set(kept, multi=len(task.grids) > 1, boundary=None, meta={})
        weighed = kernel_weights(part, task.grids, lists=lists, blocks=blocks)
        sph = kept["is_sphere"]
        for key in ("weights", "inside"):
            row = np.empty(sph.size, dtype=np.float32)
            row[sph] = getattr(weighed, f"sphere_{key}")
            row[~sph] = getattr(weighed, f"ellipsoid_{key}")
            kept[key] = row
        del part, weighed
    del lists  # (the weights' own by now)
    kept["blocks"] = task.block_ids[kept["blocks"]].astype(np.int32)
    return kept, darts


#: the sampler's arrays a splat set is made of (the rest serve the sampling only)
_KEPT = ("centers", "axes", "rb", "is_sphere", "values", "blocks", "cells", "uvw", "weights",
         "inside")  # fmt: skip


def join_components(results: list[tuple[dict[str, np.ndarray], int]]):
    """The parts' arrays concatenated in order (acceptance order part after part), the
    darts thrown, and no extent lists (each part's numbered its own extents)."""
    arrays = {name: np.concatenate([r[0][name] for r in results]) for name in results[0][0]}
    return arrays, int(sum(r[1] for r in results)), None


def _splat_set(result: dict[str, np.ndarray], multi: bool, boundary, meta: dict) -> SplatSet:
    """The SplatSet of the sampler's arrays (acceptance order), weights when present."""
    sph = np.flatnonzero(result["is_sphere"])  # the spheres' rows, then the ellipsoids'
    ell = np.flatnonzero(~result["is_sphere"])
    blocks_of = result["blocks"]
    more = {}
    if "weights" in result:
        for key in ("weights", "inside"):
            more[f"sphere_{key}"] = result[key][sph]
            more[f"ellipsoid_{key}"] = result[key][ell]
    return SplatSet(
        sphere_centers=take(result["centers"], sph),
        sphere_radii=result["rb"][sph],  # (a sphere keeps no axes: _lists.Extents)
        sphere_values=result["values"][sph],
        ellipsoid_centers=take(result["centers"], ell),
        ellipsoid_axes=take(result["axes"], ell),
        ellipsoid_values=result["values"][ell],
        sphere_cells=take(result["cells"], sph),
        sphere_uvw=take(result["uvw"], sph),
        sphere_rank=sph.astype(np.int64),
        ellipsoid_cells=take(result["cells"], ell),
        ellipsoid_uvw=take(result["uvw"], ell),
        ellipsoid_rank=ell.astype(np.int64),
        sphere_blocks=blocks_of[sph] if multi else None,
        ellipsoid_blocks=blocks_of[ell] if multi else None,
        boundary_points=None if boundary is None else boundary[0],
        boundary_quads=None if boundary is None else boundary[1],
        meta=meta,
        **more,
    )


def _predicted_shares(prep: _Prepared, rate, params: SamplingParameters,
                      order: np.ndarray) -> np.ndarray:  # fmt: skip
    """(C,) float64: the share of the predicted points in the cells ``order[: c + 1]``
    (rows of ``prep.grid.cells``), for each c: :func:`._darts.cell_stats`' cell volume
    over the local extent's, summed in order."""
    from . import _darts

    grid = prep.grid
    stats = _darts.cell_stats(
        grid.fields, np.ascontiguousarray(grid.rows[order]),
        np.ascontiguousarray(grid.strides[order]), rate,
        np.ascontiguousarray(_owned(prep)[order]), params.fill, FILL_MOST,
    )  # fmt: skip
    cum = np.cumsum(stats[:, 3])
    return cum / cum[-1] if cum.size and cum[-1] > 0 else np.ones(order.size)


def _in_slabs(groups: list, max_points: int | None, serial: bool) -> bool:
    """Is a sampling of ``groups`` one that :func:`_sample` makes in slabs (where
    :func:`.slabs.plan_slabs` finds them)?"""
    return max_points is None and not serial and len(groups) == 1 and len(groups[0]) == 1


def _sample(
    prep: _Prepared,
    params: SamplingParameters,
    rate,
    groups: list[list[tuple[int, int]]],
    seed: int,
    expect: float,
    max_points: int | None,
    bar,
    serial: bool = False,
    planned: list | None = None,
    check=None,
    done=None,
) -> tuple[dict[str, np.ndarray], int, object]:
    """Sample ``groups`` (ranges of rows of ``prep.grid.cells``) one after the other with
    one set of structures and one random stream (``seed``); a single block in slabs, in
    parallel, unless ``serial`` (in those of the :class:`.slabs.SlabPlan` or None in
    ``planned``, where the caller has planned them: a list this empties, so that a plan
    thrown away goes). Arrays are sized from the predicted count ``expect``
    and, if they or the per-cell lists fill up, grown and the run started again from the
    seed (so the result does not depend on the first guess). ``check`` and ``done``:
    see :func:`_run` (``done`` in slabs only; serially, where the blocks are sampled as
    one group, ``check`` is asked once the filled cells hold a quarter of the predicted
    points and again at :data:`.slabs.CHECK_SHARE`)."""
    from . import _darts, _lists
    from .slabs import (
        CHECK_SHARE,
        ReachedTooFar,
        StoppedEarly,
        brick_order,
        plan_slabs,
        sample_slabs,
    )

    if _in_slabs(groups, max_points, serial):
        # (a pure function of the grid and the parameters: the set does not depend on
        # what ran before, so a worker's equals this process's)
        plan = planned.pop() if planned else plan_slabs(prep, rate, params.fill, FILL_MOST)
        while plan is not None:  # a single block: in slabs, in parallel
            try:
                return sample_slabs(prep, params, rate, plan, seed, FILL_MOST, bar, check,
                                    done)  # fmt: skip
            except ReachedTooFar:  # slabs twice as thick (each plan's thicker: this ends)
                # (not by the reach seen: the phase stops at the first slab that reached
                # too far, so how far the others got depends on the threads' timing)
                plan = plan_slabs(prep, rate, params.fill, FILL_MOST, axis=plan.axis,
                                  least=2 * plan.width, thinner=plan)  # fmt: skip
    ncell = sum(hi - lo for ranges in groups for lo, hi in ranges)
    stop_at = max_points if max_points is not None else 2**62
    cap = int(min(max(4096, 1.6 * expect + ncell), 2**31 - 2, stop_at))
    chunks = int(max(4096, 2 * prep.n_cells + 2 * cap))
    while True:
        out = _lists.new_extents(cap)
        lists = _lists.new_lists(prep.grid.blocks, chunks, cap)
        scratch = _darts.new_scratch(prep.n_cells, seed)
        misses = np.zeros(prep.grid.cells.shape[0], dtype=np.int64)  # (_darts.dart_passes)
        covered = np.zeros(prep.grid.cells.shape[0], dtype=np.bool_)
        state = np.zeros(4, dtype=np.int64)  # points, darts, active cells, (limit)
        limit = min(cap, stop_at)

        def overflowed() -> bool:
            return bool(lists.state[_lists.OVERFLOWED])  # noqa: B023

        # block after block, the finest first: where blocks overlap, the finer block's
        # points are then in place before a coarser block's larger extents could shut
        # them out near its edge (the ownership rule keeps the coarser block's darts out
        # of the finer cells either way)
        for ranges in groups:
            active = np.concatenate([np.arange(lo, hi, dtype=np.int64) for lo, hi in ranges])
            active = brick_order(prep.grid, active)
            state[_darts.N_ACTIVE] = active.size
            while (
                state[_darts.N_ACTIVE] > 0 and state[_darts.N_POINTS] < limit and not overflowed()
            ):
                before = state[_darts.N_POINTS]
                _darts.dart_passes(
                    prep.grid, rate, out, lists, scratch, misses, active, covered, state,
                    params.max_misses, limit, 4, np.zeros(1, dtype=np.int64),
                )  # fmt: skip
                bar.update(int(state[_darts.N_POINTS] - before))
            order = np.concatenate([np.arange(lo, hi, dtype=np.int64) for lo, hi in ranges])
            step = max(1, order.size // 20)
            # a search's check (one group only): the count this run heads for, asked once
            # the filled cells hold a quarter of the predicted points, and again at
            # CHECK_SHARE (as the slabs' first gap filling phase and their later one)
            share = (
                _predicted_shares(prep, rate, params, order) if check and len(groups) == 1 else None
            )
            asks = [0.25, CHECK_SHARE]
            passed = int(state[_darts.N_POINTS])
            for first in range(0, order.size, step):
                if state[_darts.N_POINTS] >= limit or overflowed():
                    break
                before = state[_darts.N_POINTS]
                end = min(order.size, first + step)
                _darts.gap_fill(
                    prep.grid, rate, out, lists, scratch, covered, state, params.fill,
                    FILL_MOST, order, first, end, limit,
                )  # fmt: skip
                bar.update(int(state[_darts.N_POINTS] - before))
                if share is not None and asks and share[end - 1] >= asks[0] and end < order.size:
                    gained = int(state[_darts.N_POINTS]) - passed
                    estimate = passed + gained / share[end - 1]
                    if not check(estimate, float(share[end - 1])):
                        raise StoppedEarly(estimate)
                    asks = [a for a in asks if a > share[end - 1]]
        n = int(state[_darts.N_POINTS])
        if overflowed():
            chunks *= 2
        elif n >= cap and n < stop_at:
            cap = min(2 * cap, 2**31 - 2)
        else:
            break
    arrays = {name: a[:n] for name, a in zip(out._fields, out, strict=True)}
    return arrays, int(state[_darts.N_DARTS]), lists


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _bar(progress: bool, total: int):
    if not progress:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, unit="pt", desc="resampling", leave=False, dynamic_ncols=True)


def _lam_for_target(prep: _Prepared, target: int, base: SamplingParameters, run):
    """Find lambda whose sampling holds ``target`` points within 5 %: ``run(params)``
    samples (unweighed) and returns (count, what the caller keeps of the run); returns
    (params, that of the last run).

    The count grows like lambda cubed. The prediction from the extent volumes gives a
    first guess, a pilot sampling of a few windows of the grid at that lambda says how
    far the prediction is off there (:func:`.pilot.count_ratio`: a single block large
    enough for it), and the corrected guess is sampled; where its count misses, the
    measured counts correct it (secant steps in log-log). ``run(params, check)`` may
    stop a sampling during its gap filling, when ``check`` turns the count it is
    heading for down (:class:`.slabs.StoppedEarly`): that estimate then stands for its
    count, and the sampling it would have thrown away costs half as much or less. The
    check allows twice the tolerance while the filled slabs hold less than
    :data:`.slabs.CHECK_SHARE` of the predicted points (the estimate is rougher then).
    """
    from .pilot import count_ratio
    from .slabs import CHECK_SHARE, StoppedEarly

    linear = base.variance_mode == "linear"
    n1 = _expected_points(prep, 1.0, linear, base.ratio_threshold, GUESS_CELLS)
    lam = (target / max(n1, 1e-300)) ** (1.0 / 3.0)
    ratio = count_ratio(prep, _rate(prep, lam, linear, base.ratio_threshold), base.seed,
                        _window_sampler(prep, replace(base, lam=float(lam))))  # fmt: skip
    if ratio is not None and ratio > 0.0:
        lam /= ratio ** (1.0 / 3.0)

    def will_do(count: float, share: float = 1.0) -> bool:
        band = TARGET_TOLERANCE if share >= CHECK_SHARE else 2.0 * TARGET_TOLERANCE
        return abs(count - target) <= band * target

    history: list[tuple[float, float]] = []
    n = 0.0
    for _ in range(12):
        params = SamplingParameters(**{**asdict(base), "lam": float(lam)})
        kept = None  # the last run's arrays go before the next one allocates
        try:
            n, kept = run(params, will_do)
        except StoppedEarly as early:
            n = early.estimate
        else:
            if will_do(n):
                return params, kept
        history.append((np.log(lam), np.log(max(n, 1))))
        if len(history) >= 2 and history[-1][1] != history[-2][1]:
            (x0, y0), (x1, y1) = history[-2], history[-1]
            slope = (y1 - y0) / (x1 - x0)
            slope = min(max(slope, 1.0), 6.0)
        else:
            slope = 3.0
        lam = float(np.exp(np.log(lam) + (np.log(target) - np.log(max(n, 1))) / slope))
    raise ParameterError(f"could not reach {target} points within 5 % (last: {n:.0f} points)")


def _window_sampler(prep: _Prepared, params: SamplingParameters):
    """``sample(grid, scalar, variance, seed, expect)`` for :func:`.pilot.count_ratio`:
    a window of ``prep``'s grid sampled serially with ``params`` and the whole grid's
    rate constants; returns its points' cells ((N, 3) int32)."""
    linear = params.variance_mode == "linear"

    def sample(grid, scalar, variance, seed: int, expect: float) -> np.ndarray:
        given = None if variance is None else [variance]
        part = _prepare([grid], [scalar], params.nu, given, prep.nubar, prep.rmin)
        rate = _rate(part, params.lam, linear, params.ratio_threshold)
        arrays, _, _ = _sample(part, params, rate, part.block_order, seed, expect, None,
                               _NoBar(), serial=True)  # fmt: skip
        return arrays["cells"]

    return sample


def _check_parameters(
    lam: float,
    nu: float,
    ratio_threshold: float,
    variance_mode: str,
    max_misses: int,
    fill: float,
    target_points: int | None,
    max_points: int | None,
    seed: int,
    weights: bool,
) -> None:
    """Raise :class:`ParameterError` for a sampling parameter out of its range."""
    require(weights, bool | np.bool_, "weights", "True or False")
    if not isinstance(variance_mode, str) or variance_mode not in ("sqrt", "linear"):
        raise ParameterError(f"variance_mode must be 'sqrt' or 'linear', got {variance_mode!r}")
    for name, value in (
        ("lam", lam), ("nu", nu), ("ratio_threshold", ratio_threshold), ("fill", fill)
    ):  # fmt: skip
        if not isinstance(value, int | float | np.number) or not np.isfinite(value) or value <= 0:
            raise ParameterError(f"{name} must be a positive number, got {value!r}")
    if ratio_threshold < 1:
        raise ParameterError(f"ratio_threshold must be >= 1, got {ratio_threshold!r}")
    for name, value, least, most in (
        ("seed", seed, 0, 2**32 - 1),
        ("max_misses", max_misses, 1, 2**31),
        ("target_points", target_points, 1, MOST_POINTS),
        ("max_points", max_points, 1, 2**62),
    ):
        if value is None and name in ("target_points", "max_points"):
            continue
        if not isinstance(value, int | np.integer) or isinstance(value, bool):
            raise ParameterError(f"{name} must be an integer, got {value!r}")
        if not least <= value <= most:
            raise ParameterError(f"{name} must be in {least} .. {most:,}, got {value!r}")


@with_small_pages
def resample(
    grid,
    scalar: str | np.ndarray = "density",
    *,
    lam: float = 0.79,
    nu: float = 4.0,
    ratio_threshold: float = 10.0,
    variance_mode: str = "sqrt",
    max_misses: int = 2,
    fill: float = 3.0,
    target_points: int | None = None,
    max_points: int | None = None,
    seed: int = 0,
    weights: bool = True,
    hierarchy: bool = True,
    variance: np.ndarray | list[np.ndarray] | None = None,
    progress: bool = False,
    client=None,
) -> SplatSet:
    """Resample a grid with Poisson sphere/ellipsoid points.

    Parameters
    ----------
    grid : CurvilinearGrid, pyvista.StructuredGrid or vtkStructuredGrid
        VTK grids need the ``vtk`` extra; their arrays may be named as VTK spells them.
    scalar : str or (I, J, K) array, default: "density"
        The field whose values the points carry and whose variance raises the rate.
    lam : float, default: 0.79
        Overall density (the paper's lambda): radii are grid size / lam, the point count
        grows like lam cubed. Ignored when ``target_points`` is given.
    nu : float, default: 4.0
        Variance threshold as a multiple of the grid's mean variance (paper: 4).
    ratio_threshold : float, default: 10.0
        The paper's C: an ellipsoid when the local radii differ more than C-fold (the
        README says what C = 10 and C = 15 give on the blunt fin).
    variance_mode : {"sqrt", "linear"}, default: "sqrt"
        How variance above the threshold raises the rate (module docstring).
    max_misses : int, default: 2
        A cell stops receiving random darts after this many consecutive misses; the gap
        filling that follows makes the sampling (near) maximal. (With 2, not 4, the gap
        filling places about half the points, not two fifths: the 128^3 sampling 11 %
        quicker, 2.5-4 % more points at a lambda, the images against the ray caster as
        close or closer.)
    fill : float, default: 3.0
        Gap filling after the random phase: a jittered lattice of darts in each cell,
        ``fill`` darts per local extent radius along each grid direction.
    target_points : int, optional
        Find lam so that the set holds this many points within 5 %.
    max_points : int, optional
        Stop once this many points are accepted (the paper's "expected count").
        Without it, a ``lam`` whose predicted set exceeds :data:`MOST_POINTS` points
        raises :class:`~curvisplat.ParameterError` before allocating.
    seed : int, default: 0
        Same seed, same grid, same parameters: an identical set.
    weights : bool, default: True
        Also compute per-point kernel weights (:func:`curvisplat.sampling.kernel_weights`,
        from the sampler's own extent lists), with which the renderer makes overlapping
        kernels sum to about one.
    hierarchy : bool, default: True
        Also put the points in hierarchical order
        (:func:`curvisplat.sampling.hierarchical_order`): every prefix a coarser
        Poisson set, which ``SplatRenderer.render(camera, budget=n)`` draws.
    variance : (I, J, K, 3) array, or one per block, optional
        The per-dimension scalar variance that raises the rate, in place of the
        scalar's own (:func:`curvisplat.analysis.scalar_variance`): for a time series,
        the maximum over its steps (:func:`curvisplat.io.series.series_variance`), so
        that one set serves every step.
    progress : bool, default: False
        Show a progress bar on stderr.
    client : dask.distributed.Client, optional
        Sample on a Dask cluster (extra ``curvisplat[dask]``): each part of the grid that
        no other part can meet is one task, and the result is a
        :class:`~curvisplat.sampling.distributed.DistributedSplatSet` whose parts stay
        on the workers until gathered; it equals the set resampled here, whatever the
        number of workers.

    Returns
    -------
    SplatSet (DistributedSplatSet with ``client``)

    Raises
    ------
    ParameterError
        For a parameter out of its range.
    FieldError
        For an unknown field, or a scalar array of the wrong shape or not finite.
    """
    from ..io import as_blocks

    _check_parameters(
        lam, nu, ratio_threshold, variance_mode, max_misses, fill, target_points, max_points,
        seed, weights,
    )  # fmt: skip
    require(hierarchy, bool | np.bool_, "hierarchy", "True or False")
    grids = as_blocks(grid)
    per_block = scalar if isinstance(scalar, list | tuple) else [scalar] * len(grids)
    if len(per_block) != len(grids):
        raise FieldError(f"{len(per_block)} scalar arrays for {len(grids)} blocks")
    named = [g.scalar_values(v) for g, v in zip(grids, per_block, strict=True)]
    values = [v for v, _ in named]
    scalar_name = named[0][1]
    for v in values:
        if not np.all(np.isfinite(v)):
            raise FieldError(f"scalar {scalar_name!r} has NaN or infinite values")
    variances = None
    if variance is not None:
        variances = list(variance) if isinstance(variance, list | tuple) else [variance]
        if len(variances) != len(grids):
            raise FieldError(f"{len(variances)} variance arrays for {len(grids)} blocks")
        variances = [np.asarray(s, dtype=np.float64) for s in variances]
        for g, s in zip(grids, variances, strict=True):
            if s.shape != (*g.dims, 3) or not np.all(np.isfinite(s)) or np.any(s < 0):
                raise FieldError(
                    f"variance must be finite, >= 0 and of shape {(*g.dims, 3)}, got {s.shape}"
                )
    prep = _prepare(grids, values, nu, variances)
    params = SamplingParameters(lam, nu, ratio_threshold, variance_mode, max_misses, fill, seed)
    finish = _Finish(grids, values, prep.grid.blocks, _union_volume(prep), scalar_name,
                     target_points, max_points, weights, hierarchy)  # fmt: skip
    if client is not None:
        from .distributed import submit_parts

        if max_points is not None:
            raise ParameterError("max_points is not offered with client= yet")

        def submit(p: SamplingParameters, weigh: bool):
            linear = p.variance_mode == "linear"
            rate = _rate(prep, p.lam, linear, p.ratio_threshold)
            expect = _expected_points(prep, p.lam, linear, p.ratio_threshold)
            tasks = [t for (t,) in component_tasks(prep, _components(prep, rate), p, expect, weigh)]
            return submit_parts(client, sample_component, tasks,
                                lambda results: finish(p, *join_components(results)),
                                lambda: finish.header(p), weigh)  # fmt: skip

        if target_points is None:
            return submit(params, weights)

        def trial(p: SamplingParameters, check=None):
            dset = submit(p, False)
            return sum(dset.counts()), None

        params, _ = _lam_for_target(prep, int(target_points), params, trial)
        return submit(params, weights)  # the found lambda's set, weighed on the workers
    if target_points is not None:

        def trial(p: SamplingParameters, check=None):
            def done(count: int) -> None:  # the search ends with this run's set: the
                if check is None or check(count):  # darts' arrays go before its copy
                    _drop_dart_arrays(prep)

            result, darts, lists = _run(prep, p, None, progress, False, check, done)
            return result["is_sphere"].shape[0], (result, darts, lists)

        params, (result, darts, lists) = _lam_for_target(prep, int(target_points), params, trial)
    else:
        result, darts, lists = _run(prep, params, max_points, progress, weights,
                                    done=lambda count: _drop_dart_arrays(prep))  # fmt: skip
    # the node fields, cell boxes and rows the darts read go before the weights allocate
    # theirs (some 250 bytes a node): the weights need only the grid's block set
    prep = None
    held = [lists]  # handed over: they go once weighed, before the order allocates
    del lists
    return finish(params, result, darts, held)


@dataclass
class _Finish:
    """What makes the sampler's arrays a :class:`SplatSet`: the grid's boundary and
    meta, the weights where the parts did not bring them, the hierarchical order."""

    grids: list
    values: list
    blocks: object  # the grid's BlockSet
    #: the union's volume, world units cubed: the sampled cells' volumes, where cells of
    #: several blocks overlap the parts they own (:func:`owned_volume`)
    volume: float
    scalar_name: str
    target_points: int | None
    max_points: int | None
    weights: bool
    hierarchy: bool

    def header(self, params: SamplingParameters, darts: int = -1):
        """(multi, boundary, meta): what the set holds besides its points, for these
        parameters and ``darts`` thrown (-1: not known, for a part of the set)."""
        from ..geometry.boundary import union_boundary

        grids, values, blocks = self.grids, self.values, self.blocks
        multi = len(grids) > 1
        if multi or grids[0].iblank is not None:
            boundary = union_boundary(blocks)
        else:
            boundary = grids[0].boundary_surface()
        first = grids[0]
        meta = {
            "source": str(first.meta.get("source", "")),
            "block": [g.meta.get("block", b) for b, g in enumerate(grids)]
            if multi
            else first.meta.get("block", 0),
            "scalar": self.scalar_name,
            "parameters": {
                **asdict(params),
                "target_points": self.target_points,
                "max_points": self.max_points,
            },
            "seed": params.seed,
            "darts": darts,
            "grid_dims": [list(g.dims) for g in grids] if multi else list(first.dims),
            "volume": self.volume,
            "bounds": list(union_bounds(grids)),
            "scalar_range": [
                float(min(v.min() for v in values)),
                float(max(v.max() for v in values)),
            ],
            "version": _version(),
            "generator": "curvisplat",
        }
        return multi, boundary, meta

    def __call__(self, params: SamplingParameters, result, darts: int, lists) -> SplatSet:
        """The set of the sampler's arrays ``result`` (a dict, emptied on the way), with
        its weights (from ``lists``, the sampler's :class:`._lists.CellLists` or None, or
        a list holding them that this empties) and hierarchical order as asked."""
        lists = lists.pop() if isinstance(lists, list) else lists
        from .levels import hierarchical_order
        from .weights import kernel_weights

        grids = self.grids
        multi, boundary, meta = self.header(params, darts)
        splats = _splat_set(result, multi, boundary, meta)
        weighed = "weights" in result
        # the sampler's arrays (copied into the set) go before the weights allocate
        # theirs: the caller's dict is emptied, the peak memory lower by their size
        result.clear()
        trim_heap()  # (their freed pages back before the weights allocate theirs)
        # the sampler's per-cell extent lists serve the weights too (no second build);
        # parts sampled apart come weighed
        if self.weights and not weighed:
            splats = kernel_weights(splats, grids, lists=lists, blocks=self.blocks)
        elif not self.weights and weighed:
            splats = replace(splats, sphere_weights=None, ellipsoid_weights=None,
                             sphere_inside=None, ellipsoid_inside=None)  # fmt: skip
        # the lists (some 100 bytes a point) go before the order allocates its arrays:
        # kept to here they made the 128^3 resampling's peak 1.28 GB, not 1.02
        del lists
        trim_heap()
        return hierarchical_order(splats) if self.hierarchy else splats


def _version() -> str:
    from .. import __version__

    return __version__
