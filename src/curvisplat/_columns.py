"""The minimum and maximum of each column of a tall array (N, m), m small.

numpy reduces such an array along its rows with a strided inner loop over the m
columns: for (2 M, 3) float64 that took 43 ms, a reduction of each column on its own
3.7 ms. The boxes of grids, cells and sets are such reductions."""

from __future__ import annotations

import numpy as np


def column_min(a: np.ndarray) -> np.ndarray:
    """(m,) the minimum of each column of ``a`` (N, m), N >= 1 (NaN where one holds NaN,
    as ``a.min(axis=0)``)."""
    return np.array([a[:, c].min() for c in range(a.shape[1])], dtype=a.dtype)


def column_max(a: np.ndarray) -> np.ndarray:
    """(m,) the maximum of each column of ``a`` (N, m), N >= 1 (likewise)."""
    return np.array([a[:, c].max() for c in range(a.shape[1])], dtype=a.dtype)
