"""The boundary of the union of a grid's valid cells, and points uniform in that union.

A face of a valid cell may bound the union only where the cell has no valid neighbour
across it in its own block (the block's outer faces, and faces beside blanked cells). It
does bound it where the point just across its centre lies in no valid cell of any block:
faces shared by abutting blocks, and hole surfaces that another block fills, are inside.
Holes nothing fills are part of the boundary (a ray may enter and leave several times).
"""

from __future__ import annotations

import numpy as np

from .blocks import BlockSet, block_set
from .cells import CORNERS, uniform_points
from .locate import locate_points

#: how far across a face its test point lies, as a share of the way from the cell's
#: centre to the face's (far beyond the point location's tolerance, far inside a cell)
ACROSS = 1e-3
# per face (axis, side): the 4 corners of the face, in order around it
_FACE_CORNERS = {
    (0, 0): (0, 4, 6, 2),
    (0, 1): (1, 3, 7, 5),
    (1, 0): (0, 1, 5, 4),
    (1, 1): (2, 6, 7, 3),
    (2, 0): (0, 2, 3, 1),
    (2, 1): (4, 5, 7, 6),
}


def union_boundary(blocks: BlockSet) -> tuple[np.ndarray, np.ndarray]:
    """The boundary surface of the union of the blocks' valid cells as a quad mesh.

    Returns
    -------
    points : (P, 3) float64
        The nodes the quads use.
    quads : (Q, 4) int64
        Indices into ``points`` of each boundary face's corners, in order around it.
    """
    rows, tests = [], []
    for b in range(blocks.lattice.shape[0]):
        ni, nj, nk = (int(v) for v in blocks.lattice[b])
        first = int(blocks.offset[b])
        valid = ~blocks.blanked[first : first + ni * nj * nk].reshape(nk, nj, ni).transpose(2, 1, 0)
        padded = np.zeros((ni + 2, nj + 2, nk + 2), dtype=bool)
        padded[1:-1, 1:-1, 1:-1] = valid
        si, sj = int(blocks.dims[b, 1] * blocks.dims[b, 2]), int(blocks.dims[b, 2])
        base = int(blocks.node_offset[b])
        for (axis, side), corners in _FACE_CORNERS.items():
            step = [0, 0, 0]
            step[axis] = 1 if side else -1
            neighbour = padded[
                1 + step[0] : ni + 1 + step[0],
                1 + step[1] : nj + 1 + step[1],
                1 + step[2] : nk + 1 + step[2],
            ]
            ci, cj, ck = np.nonzero(valid & ~neighbour)
            if ci.size == 0:
                continue
            corner_rows = np.stack(
                [
                    base
                    + (ci + CORNERS[c, 0]) * si
                    + (cj + CORNERS[c, 1]) * sj
                    + ck
                    + CORNERS[c, 2]
                    for c in range(8)
                ],
                axis=1,
            )  # (F, 8)
            centre = blocks.nodes[corner_rows].mean(axis=1)
            face = corner_rows[:, list(corners)]
            face_centre = blocks.nodes[face].mean(axis=1)
            rows.append(face)
            tests.append(face_centre + ACROSS * (face_centre - centre))
    if not rows:
        return np.zeros((0, 3)), np.zeros((0, 4), dtype=np.int64)
    faces = np.concatenate(rows)
    owner, _, _ = locate_points(blocks, np.concatenate(tests))
    faces = faces[owner < 0]
    used, quads = np.unique(faces, return_inverse=True)
    return blocks.nodes[used].copy(), quads.reshape(-1, 4).astype(np.int64)


def union_uniform_points(grids, n: int, seed: int = 0) -> np.ndarray:
    """``n`` points uniform in the union of the blocks' valid cells (points uniform in
    each block, as many as its volume asks, less those another block owns).

    Returns
    -------
    (n, 3) float64
    """
    if len(grids) == 1:
        return uniform_points(grids[0].points, grids[0].cells(), n, seed)
    blocks = block_set(grids)
    rng = np.random.default_rng(seed)
    volumes = np.array(
        [
            blocks.volume[blocks.offset[b] : blocks.offset[b + 1]][
                ~blocks.blanked[blocks.offset[b] : blocks.offset[b + 1]]
            ].sum()
            for b in range(len(grids))
        ]
    )
    out, have, round_ = [], 0, 0
    while have < n:
        need = n - have
        for b, g in enumerate(grids):
            m = int(np.ceil(1.2 * need * volumes[b] / volumes.sum())) + 16
            pts = uniform_points(g.points, g.cells(), m, int(rng.integers(2**31)))
            owner, _, _ = locate_points(blocks, pts)
            out.append(pts[owner == b])
        have = sum(len(p) for p in out)
        round_ += 1
    pts = np.concatenate(out)
    return pts[rng.permutation(len(pts))[:n]]
