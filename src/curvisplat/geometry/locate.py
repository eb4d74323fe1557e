"""Point location: which cell of a (multi-block) curvilinear grid holds a world point,
and where in it (:mod:`._blocks`: a walk from a nearby cell, else the cells whose boxes
hold the point, by Newton inversion of the trilinear map). The numba kernels are imported
on first use.
"""

from __future__ import annotations

import numpy as np


def locate_points(blocks, queries: np.ndarray, hints: np.ndarray | None = None):
    """Where each world point lies in the union of the blocks' valid cells.

    Parameters
    ----------
    blocks : BlockSet
        :func:`curvisplat.geometry.blocks.block_set` of the grids.
    queries : (Q, 3) float
        World points.
    hints : (Q, 4) int, optional
        A nearby (block, i, j, k) for each point (block -1: none): the search is then a
        short walk.

    Returns
    -------
    block : (Q,) int64
        The block that owns each point (the finest cell holding it), -1 outside.
    lid : (Q,) int64
        The lattice id ``i + (I-1) (j + (J-1) k)`` of its cell in that block.
    uvw : (Q, 3) float64
        The point's offsets in that cell (meaningless where ``block`` is -1).
    """
    from . import _blocks
    from .blocks import with_tree

    blocks = with_tree(blocks)  # (a search may need the tree)
    q = np.ascontiguousarray(np.asarray(queries, dtype=np.float64).reshape(-1, 3))
    where = (
        np.full((q.shape[0], 4), -1, dtype=np.int64)
        if hints is None
        else np.array(hints, dtype=np.int64, copy=True).reshape(-1, 4)
    )
    uvw = np.empty((q.shape[0], 3))
    lid = np.empty(q.shape[0], dtype=np.int64)
    _blocks.locate_all(blocks, q, where, uvw, lid)
    return where[:, 0].copy(), lid, uvw
