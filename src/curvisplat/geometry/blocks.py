"""The union of a multi-block (or overset) grid's valid cells, as every stage sees it.

Blocks may abut (shared node layers) or overlap (overset grids, holes cut with IBLANK).
Their valid cells (no corner with IBLANK 0, VTK's rule) make one volume; where valid
cells of several blocks overlap, a point belongs to the block whose cell holding it is
finest (smallest volume; on a tie, the lower block number), so the volume is covered
once, by the best resolved data. :class:`BlockSet` is that union for the numba kernels
(:mod:`._blocks`): every block's nodes, a global numbering of all cells (block ``b``'s
lattice id ``l`` is ``offset[b] + l``), their volumes, which of them a finer cell of
another block may overlap, and a bounding-volume hierarchy over all valid cells.

A single grid is a one-block set: nothing overlaps, and every query costs what it did.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .._columns import column_max, column_min
from .cells import cell_boxes, lattice_volumes


class BlockSet(NamedTuple):
    """The blocks' arrays for the kernels (see the module docstring). Node arrays are
    flat (:mod:`._trilinear`): block ``b``'s node (i, j, k) is row
    ``node_offset[b] + (i J + j) K + k``."""

    nodes: np.ndarray  #: (nodes, 3) float64 every block's node positions
    node_offset: np.ndarray  #: (B + 1,) int64 each block's first node row
    dims: np.ndarray  #: (B, 3) int64 nodes along each lattice direction per block
    lattice: np.ndarray  #: (B, 3) int64 cells along each lattice direction per block
    offset: np.ndarray  #: (B + 1,) int64 the global id of each block's first cell
    cell_block: np.ndarray  #: (N,) int32 the block of each global cell
    blanked: np.ndarray  #: (N,) bool the cells that are not part of the grid
    volume: np.ndarray  #: (N,) float64 each cell's volume
    overlap: np.ndarray  #: (N,) bool a valid cell whose box meets a finer one of another block
    # a bounding-volume hierarchy over every valid cell's box (:mod:`._bvh`)
    tree_cells: np.ndarray  #: (M,) int64 the valid cells' global ids, in the tree's order
    #: (M, 6) float32 their boxes, widened by 1e-6 of their size and rounded outward (a
    #: box only rules cells out: float32 halves the hierarchy's memory, 37 bytes a cell)
    tree_boxes: np.ndarray
    tree_nodes: np.ndarray  #: (nodes, 6) float32 each tree node's box
    box: np.ndarray  #: (6,) float64 the valid cells' nodes' box (nothing lies outside it)


def flat_nodes(arrays: Sequence[np.ndarray], dtype: type = np.float64) -> np.ndarray:
    """Per-block node arrays (I, J, K, ...) as one flat array of rows of ``dtype``,
    block after block (a single C-ordered block of that type is a view, not a copy)."""
    rows = [np.ascontiguousarray(a, dtype=dtype) for a in arrays]
    tail = rows[0].shape[3:]
    flat = [a.reshape(-1, *tail) for a in rows]
    return flat[0] if len(flat) == 1 else np.ascontiguousarray(np.concatenate(flat))


def _nodes_box(boxes: np.ndarray) -> np.ndarray:
    """(6,) the box of the given cell boxes (xmin, ymin, zmin, xmax, ymax, zmax)."""
    if boxes.shape[0] == 0:
        return np.array([np.inf, np.inf, np.inf, -np.inf, -np.inf, -np.inf])
    return np.concatenate([column_min(boxes[:, :3]), column_max(boxes[:, 3:])])


def valid_cells(blanked: np.ndarray, dtype: type = np.int64) -> np.ndarray:
    """(M,) ``dtype`` the ids of the cells ``blanked`` (N,) bool leaves valid, in order:
    ``np.flatnonzero(~blanked)``, an ``arange`` where none is blanked (at 10 M cells
    the search took 0.2 s)."""
    if not blanked.any():
        return np.arange(blanked.size, dtype=dtype)
    return np.flatnonzero(~blanked).astype(dtype, copy=False)


def block_set(grids: Sequence, boxes: np.ndarray | None = None, tree: bool = True) -> BlockSet:
    """The :class:`BlockSet` of a list of :class:`~curvisplat.CurvilinearGrid` blocks;
    ``boxes``: their cells' :func:`cell_boxes`, concatenated, when already at hand.
    ``tree=False`` (one block only: a multi-block set finds its overlaps through the
    tree) leaves the tree out, empty: only the kernels that never search it may read such
    a set, and :func:`with_tree` adds it where a search follows."""
    from . import _blocks

    if not tree and len(grids) > 1:
        from ..errors import ParameterError

        raise ParameterError("a multi-block set needs its tree (it finds its overlaps by it)")
    points = [np.ascontiguousarray(g.points, dtype=np.float64) for g in grids]
    dims = np.array([g.dims for g in grids], dtype=np.int64)
    lattice = dims - 1
    counts = lattice.prod(axis=1)
    offset = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    node_offset = np.concatenate([[0], np.cumsum(dims.prod(axis=1))]).astype(np.int64)
    if len(grids) == 1:  # (zeros: no pass to write them)
        cell_block = np.zeros(int(counts[0]), dtype=np.int32)
    else:
        cell_block = np.repeat(np.arange(len(grids), dtype=np.int32), counts)
    blanked = np.concatenate([g.cell_blanked().transpose(2, 1, 0).ravel() for g in grids])
    volume = np.concatenate([lattice_volumes(p) for p in points])
    ids = valid_cells(blanked)
    nodes = flat_nodes(points)
    if boxes is None and len(grids) == 1 and ids.size == blanked.size:
        # every node is a corner of a valid cell: their box is the nodes' (no cell boxes)
        box = np.concatenate([column_min(nodes), column_max(nodes)])
    else:
        if boxes is None:
            boxes = np.concatenate([cell_boxes(p) for p in points])
        box = _nodes_box(boxes if ids.size == boxes.shape[0] else boxes[ids])  # (no copy)
    none = np.zeros(0, dtype=np.int64), np.zeros((0, 6), np.float32), np.zeros((0, 6), np.float32)
    blocks = BlockSet(
        nodes, node_offset, dims, lattice, offset, cell_block, blanked, volume,
        np.zeros(int(offset[-1]), dtype=bool), *none, box,
    )  # fmt: skip
    if tree:
        blocks = with_tree(blocks)
    if len(grids) > 1:
        _blocks.mark_overlaps(blocks, boxes, blocks.overlap, _apart(boxes, offset))
    return blocks


def _tree(blocks: BlockSet, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tree's arrays (:class:`BlockSet` ``tree_cells``, ``tree_boxes``,
    ``tree_nodes``) over the valid cells ``ids`` (M,) of ``blocks``: their boxes widened
    by 1e-6 of their longest side and rounded outward to float32, sorted along a Morton
    curve. Across several blocks, that of the widened boxes' centres
    (:func:`._blocks.tree_entries`, from the nodes: no (M, 6) float64 boxes on the way);
    in one block, that of the cells' lattice indices (:func:`._blocks.lattice_keys`:
    neighbours in the lattice are neighbours in space), the boxes then made in the
    tree's order (no gather of them after the sort, the slowest step at 10 M cells)."""
    from . import _blocks, _bvh

    if ids.size >= 1 << 33:
        raise ValueError("more than 2^33 boxes")
    ids = ids.astype(np.int64)
    if blocks.lattice.shape[0] == 1:
        keys = _blocks.lattice_keys(blocks.lattice[0], ids)
        keys.sort()  # (a stable order: the index below the code)
        cells = ids[keys & ((1 << 33) - 1)]
        del keys
        tree_boxes = np.empty((ids.size, 6), dtype=np.float32)
        _blocks.widened_boxes(blocks, cells, 1e-6, tree_boxes)
    else:
        boxes = np.empty((ids.size, 6), dtype=np.float32)
        keys = _blocks.tree_entries(blocks, ids, 1e-6, boxes)
        keys.sort()  # (a stable order: the index below the code)
        order = keys & ((1 << 33) - 1)
        del keys
        tree_boxes = boxes[order]
        del boxes
        cells = ids[order]
    tree_nodes = np.empty((_bvh.n_nodes(ids.size), 6), dtype=np.float32)
    _bvh.build_node_boxes(tree_boxes, tree_nodes)
    return cells, tree_boxes, tree_nodes


def has_tree(blocks: BlockSet) -> bool:
    """Does ``blocks`` hold its tree (not a ``tree=False`` set of :func:`block_set`)?"""
    return blocks.tree_cells.size == np.count_nonzero(~blocks.blanked)


def with_tree(blocks: BlockSet) -> BlockSet:
    """``blocks`` with its tree (:func:`block_set`): itself where it has one, else with the
    tree built from its nodes (:func:`_tree`), the same as :func:`block_set` builds."""
    if has_tree(blocks):
        return blocks
    cells, tree_boxes, tree_nodes = _tree(blocks, valid_cells(blocks.blanked))
    return blocks._replace(tree_cells=cells, tree_boxes=tree_boxes, tree_nodes=tree_nodes)


def _apart(boxes: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """(B,) bool: blocks whose cells' box (``boxes`` (N, 6) by global id, block b's at
    ``offset[b]:offset[b + 1]``), grown by 1e-5 of its diagonal (more than the tree's
    widening of its cells' boxes), meets no other block's."""
    n_blocks = offset.size - 1
    lo = np.array([column_min(boxes[offset[b] : offset[b + 1], :3]) for b in range(n_blocks)])
    hi = np.array([column_max(boxes[offset[b] : offset[b + 1], 3:]) for b in range(n_blocks)])
    grow = 1e-5 * np.linalg.norm(hi - lo, axis=1, keepdims=True) + 1e-300
    lo, hi = lo - grow, hi + grow
    meet = np.all((lo[:, None] <= hi[None]) & (lo[None] <= hi[:, None]), axis=2)
    np.fill_diagonal(meet, False)
    return ~meet.any(axis=1)


def pair_ratios(blocks: BlockSet, rivals: np.ndarray) -> np.ndarray:
    """(B, B) float64: for blocks ``a`` and ``b`` that overlap, the geometric mean, over
    the cells of either whose centre lies in a cell of the other, of the volume of
    ``b``'s cell over ``a``'s (so ``r[b, a] = 1 / r[a, b]``); NaN where they do not
    overlap. ``rivals``: :func:`._blocks.centre_rivals` of ``blocks`` (only cells a
    finer cell of another block may overlap are looked at)."""
    nb = blocks.lattice.shape[0]
    cell = np.flatnonzero(rivals >= 0)
    other = rivals[cell]
    keep = blocks.volume[other] > 0.0
    cell, other = cell[keep], other[keep]
    a = blocks.cell_block[cell].astype(np.int64)
    b = blocks.cell_block[other].astype(np.int64)
    ratio = np.log(blocks.volume[other] / blocks.volume[cell])
    # each cell adds to (a, b) and takes from (b, a), cell after cell
    index = np.stack([a * nb + b, b * nb + a], axis=1).ravel()
    total = np.zeros(nb * nb)
    np.add.at(total, index, np.stack([ratio, -ratio], axis=1).ravel())
    count = np.bincount(index, minlength=nb * nb)
    out = np.full(nb * nb, np.nan)
    met = count > 0
    out[met] = np.exp(total[met] / count[met])
    return out.reshape(nb, nb)


def centre_owners(blocks: BlockSet, rivals: np.ndarray) -> np.ndarray:
    """(N,) bool: does each cell's block own the cell's centre (no cell of another block
    holding it is finer: smaller, or as small in a lower block)? ``rivals``:
    :func:`._blocks.centre_rivals` of ``blocks``."""
    out = np.ones(rivals.size, dtype=np.bool_)
    cell = np.flatnonzero(rivals >= 0)
    other = rivals[cell]
    mine, theirs = blocks.volume[cell], blocks.volume[other]
    outdone = (theirs < mine) | (
        (theirs == mine) & (blocks.cell_block[other] < blocks.cell_block[cell])
    )
    out[cell[outdone]] = False
    return out


def centre_rivals(blocks: BlockSet) -> np.ndarray:
    """(N,) int64: for each cell a finer cell of another block may overlap, the finest
    cell of another block holding its centre, -1 where none does and for every other
    cell (:func:`._blocks.centre_rivals`)."""
    from . import _blocks

    if not blocks.overlap.any():
        return np.full(blocks.overlap.size, -1, dtype=np.int64)
    return _blocks.centre_rivals(with_tree(blocks))
