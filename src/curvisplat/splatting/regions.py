"""Space split into k-d tree regions of the splats' centres, composited front to back.

A frame can be drawn region by region: each region's splats composited alone (depth
order within it), and the regions' images composited with "over" in the tree's
front-to-back order for the camera, which exists for every view because the regions
are convex boxes. One process does this in its tiles (``RenderOptions(regions=R)``); a
cluster renders each region on a worker and composites the images on the client
(:mod:`.distributed`). Both use this tree and this order, so they give the same image.

The tree is a deterministic function of the centres and the set's bounds, computed from
integer histograms, so that parts of a set held on several machines give the tree of
the whole set: each level splits every node's box across its longest side, at the edge
of ``BINS`` equal bins of that side closest below the node's median centre.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..errors import ParameterError

BINS = 4096  #: histogram bins across a node's box


def check_regions(regions: int) -> int:
    """``regions`` as an int: a power of two from 1 to 256, else a ParameterError."""
    if (
        isinstance(regions, bool)
        or not isinstance(regions, int | np.integer)
        or not 1 <= regions <= 256
        or regions & (regions - 1)
    ):
        raise ParameterError(f"regions must be a power of two from 1 to 256, got {regions!r}")
    return int(regions)


@dataclass(frozen=True)
class KdRegions:
    """A complete k-d tree of ``2^depth`` leaf regions; node ``i`` (heap numbering from
    1) splits its box across ``axis[i]`` at bin ``split[i]`` of ``BINS`` over ``[lo[i],
    hi[i]]``; leaf ``j`` is node ``2^depth + j``.

    Attributes
    ----------
    depth : int
    axis : (2^depth,) int64, entry 0 unused
    lo, hi : (2^depth,) float64 world coordinates of each node's box along its axis
    split : (2^depth,) int64 the first bin of each node's upper child
    """

    depth: int
    axis: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    split: np.ndarray

    @property
    def n_regions(self) -> int:
        return 1 << self.depth

    @classmethod
    def build(
        cls,
        bounds: np.ndarray,
        regions: int,
        histograms: Callable[[KdRegions, int], np.ndarray],
    ) -> KdRegions:
        """The tree of ``regions`` leaves over the box ``bounds`` (3, 2).

        ``histograms(tree, level)``: (2^level, BINS) int64, for every node of that level
        (the tree's upper levels already set), the counts of its centres in each bin of
        its axis (:meth:`node_histograms` of all the centres, or their sum over parts).
        """
        depth = check_regions(regions).bit_length() - 1
        size = 1 << depth
        axis = np.zeros(size, dtype=np.int64)
        lo = np.zeros(size)
        hi = np.zeros(size)
        split = np.full(size, BINS // 2, dtype=np.int64)
        boxes = {1: np.asarray(bounds, dtype=np.float64).reshape(3, 2).copy()}
        tree = cls(depth, axis, lo, hi, split)
        for level in range(depth):
            first = 1 << level
            for i in range(first, 2 * first):
                box = boxes[i]
                a = int(np.argmax(box[:, 1] - box[:, 0]))
                axis[i], lo[i], hi[i] = a, box[a, 0], box[a, 1]
            counts = np.asarray(histograms(tree, level), dtype=np.int64)
            for k, i in enumerate(range(first, 2 * first)):
                total = int(counts[k].sum())
                if total > 0:
                    below = np.cumsum(counts[k])  # below[j - 1]: centres in bins < j
                    j = int(np.searchsorted(below, total / 2.0))
                    split[i] = min(max(j, 1), BINS - 1)
                a, box = int(axis[i]), boxes[i]
                at = lo[i] + (hi[i] - lo[i]) * (split[i] / BINS)
                low, high = box.copy(), box.copy()
                low[a, 1] = at
                high[a, 0] = at
                boxes[2 * i], boxes[2 * i + 1] = low, high
        return tree

    def _bins(self, node: np.ndarray, centers: np.ndarray) -> np.ndarray:
        """Each centre's bin along its node's axis (clamped to the box)."""
        a = self.axis[node]
        x = centers[np.arange(centers.shape[0]), a]
        lo, hi = self.lo[node], self.hi[node]
        width = np.where(hi > lo, hi - lo, 1.0)
        b = np.floor((x - lo) * (BINS / width))
        return np.clip(b, 0, BINS - 1).astype(np.int64)

    def nodes(self, centers: np.ndarray, level: int) -> np.ndarray:
        """(N,) int64 the node of ``level`` (heap numbering) holding each centre, (N, 3)
        float32 (compared as float64, so every machine places a point alike)."""
        c = np.asarray(centers, dtype=np.float32).astype(np.float64)
        node = np.ones(c.shape[0], dtype=np.int64)
        for _ in range(level):
            node = 2 * node + (self._bins(node, c) >= self.split[node])
        return node

    def node_histograms(self, centers: np.ndarray, level: int) -> np.ndarray:
        """(2^level, BINS) int64 the counts :meth:`build` takes, of these centres."""
        c = np.asarray(centers, dtype=np.float32).astype(np.float64)
        node = self.nodes(c, level)
        first = 1 << level
        flat = (node - first) * BINS + self._bins(node, c)
        return np.bincount(flat, minlength=first * BINS).reshape(first, BINS)

    def leaf_of(self, centers: np.ndarray) -> np.ndarray:
        """(N,) int32 the leaf region (0 .. n_regions - 1) of each centre (N, 3)."""
        return (self.nodes(centers, self.depth) - self.n_regions).astype(np.int32)

    def front_to_back(self, camera: Camera) -> np.ndarray:
        """(n_regions,) int32 the leaves in front-to-back order for ``camera``: at every
        node the child on the eye's side first (orthographic: against the view
        direction)."""
        forward = -np.asarray(camera.view_matrix, dtype=np.float64)[2, :3]
        eye = np.asarray(camera.eye, dtype=np.float64)
        order = [1]
        for _ in range(self.depth):
            nxt = []
            for i in order:
                a = int(self.axis[i])
                at = self.lo[i] + (self.hi[i] - self.lo[i]) * (self.split[i] / BINS)
                low_first = eye[a] < at if camera.perspective else forward[a] > 0
                nxt += [2 * i, 2 * i + 1] if low_first else [2 * i + 1, 2 * i]
            order = nxt
        return (np.asarray(order, dtype=np.int64) - self.n_regions).astype(np.int32)

    def ranks(self, camera: Camera) -> np.ndarray:
        """(n_regions,) int32 each leaf's place in :meth:`front_to_back`."""
        rank = np.empty(self.n_regions, dtype=np.int32)
        rank[self.front_to_back(camera)] = np.arange(self.n_regions, dtype=np.int32)
        return rank


def regions_of(centers: np.ndarray, bounds: np.ndarray, regions: int) -> KdRegions:
    """The :class:`KdRegions` of one array of centres (N, 3)."""
    return KdRegions.build(
        bounds, regions, lambda tree, level: tree.node_histograms(centers, level)
    )
