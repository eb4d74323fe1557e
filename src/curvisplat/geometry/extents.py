"""Sphere and ellipsoid extents: a point set's unit-ball maps, and an index of which
extents hold a point (:class:`ExtentIndex`).

An extent is given by its centre ``c`` (3,) and its semi-axis vectors, the rows of
``axes`` (3, 3), mutually orthogonal: a point ``p`` is inside iff
``|minv @ (p - c)|^2 < 1`` with ``minv = axes / |row|^2`` row by row (the unit-ball
map), and never further from ``c`` than the longest semi-axis ``rb``.
"""

from __future__ import annotations

import numpy as np


def unit_ball_maps(axes: np.ndarray) -> np.ndarray:
    """(N, 3, 3) float64 maps of world offsets to unit-ball coordinates of extents whose
    semi-axes are the rows of ``axes`` (N, 3, 3) (orthogonal rows: the inverse, transposed,
    is each row over its squared length)."""
    ax = np.asarray(axes, dtype=np.float64)
    return ax / np.einsum("nab,nab->na", ax, ax)[:, :, None]


def bounding_radii(axes: np.ndarray) -> np.ndarray:
    """(N,) float64 longest semi-axis of each extent."""
    ax = np.asarray(axes, dtype=np.float64)
    return np.sqrt(np.einsum("nab,nab->na", ax, ax).max(axis=1))


def extent_volumes(axes: np.ndarray) -> np.ndarray:
    """(N,) float64 volume of each extent, 4/3 pi times the product of its semi-axes."""
    ax = np.asarray(axes, dtype=np.float64)
    return 4.0 / 3.0 * np.pi * np.sqrt(np.einsum("nab,nab->na", ax, ax).prod(axis=1))


def _hash_base(centers: np.ndarray, rb: np.ndarray) -> float:
    """Finest hash cell size: below the smallest extent, a power of two below the box."""
    if centers.shape[0] == 0:
        return 1.0
    span = float(np.ptp(centers, axis=0).max()) if centers.shape[0] > 1 else 1.0
    small = float(rb.min())
    return max(min(small, span if span > 0 else 1.0), 1e-300)


class ExtentIndex:
    """A multi-level spatial hash over extents in a given order (acceptance order for a
    Poisson set): which extents hold a point. Independent of the sampler's own per-cell
    lists, so it checks their result.

    Parameters
    ----------
    centers : (N, 3) float
    axes : (N, 3, 3) float
        Semi-axis vectors (rows), as :class:`~curvisplat.SplatSet` stores them.
    """

    def __init__(self, centers: np.ndarray, axes: np.ndarray) -> None:
        from . import _extents as k

        self.centers = np.ascontiguousarray(centers, dtype=np.float64)
        self.minv = np.ascontiguousarray(unit_ball_maps(axes))
        self.rb = np.ascontiguousarray(bounding_radii(axes))
        self.index = k.new_index(self.centers.shape[0], _hash_base(self.centers, self.rb))
        k.fill_index(self.centers, self.rb, self.index)

    def __len__(self) -> int:
        return int(self.centers.shape[0])

    def contains(self, queries: np.ndarray) -> np.ndarray:
        """(Q,) bool: which query points (Q, 3) lie inside at least one extent."""
        from . import _extents as k

        q = np.ascontiguousarray(np.asarray(queries, dtype=np.float64).reshape(-1, 3))
        return k.count_covered(q, self.centers, self.minv, self.rb, self.index)

    def violations(self) -> int:
        """How many extents have their centre inside an extent earlier in the order."""
        from . import _extents as k

        return int(k.count_violations(self.centers, self.minv, self.rb, self.index))
