"""Numba kernel of a transfer function applied to every splat's value: colour and
optical-depth scale in one pass (what a transfer function change re-prepares)."""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._jit import inline, parallel_kernel


@inline
def _interp(x, xp, fp, column) -> float:
    """``numpy.interp(x, xp, fp[:, column])`` (clamped to the end values outside ``xp``,
    the same formula between its points)."""
    n = xp.size
    if x <= xp[0]:
        return fp[0, column]
    if x >= xp[n - 1]:
        return fp[n - 1, column]
    lo, hi = 0, n - 1  # xp[lo] <= x < xp[hi]
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    slope = (fp[hi, column] - fp[lo, column]) / (xp[hi] - xp[lo])
    return slope * (x - xp[lo]) + fp[lo, column]


@parallel_kernel
def shade(values, rgb_x, rgb, op_x, op, max_opacity, unit, amplitude, colour, scale,
          visible) -> int:  # fmt: skip
    """Per splat value (N,): colour (N, 3) float32 from the control points ``rgb_x``
    (K,), ``rgb`` (K, 3); extinction ``tau = -ln(1 - min(a, max_opacity)) / unit`` from
    opacity points ``op_x`` (L,), ``op`` (L, 1); optical-depth scale ``tau *
    amplitude`` (N,) float32; ``visible`` (N,) bool: ``tau > 0``. Returns how many are
    visible."""
    n = values.size
    count = np.zeros(n, dtype=np.int64)
    for i in prange(n):
        v = values[i]
        for c in range(3):
            colour[i, c] = _interp(v, rgb_x, rgb, c)
        a = min(_interp(v, op_x, op, 0), max_opacity)
        tau = -math.log1p(-a) / unit
        scale[i] = tau * amplitude[i]
        visible[i] = tau > 0.0
        count[i] = visible[i]
    return int(count.sum())
