"""Numba kernels of the local sampling rate and extent at a point (ALGORITHM.md sections
2-3): the node fields that decide it interpolated at the point, then a sphere or an
ellipsoid along the Jacobian's columns.

The node fields travel as one (I, J, K, NODE_FIELDS) float32 array per block (computed
in float64, stored rounded: half the bytes of the grid's largest array), flat like
the nodes (:data:`JAC`, :data:`SIZE`, :data:`SIGMA`, :data:`SCALAR` say where each lies),
so that one trilinear gather serves them all.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import prange

from .._jit import inline, kernel, parallel_kernel
from ..geometry._trilinear import cell_lerp, corners
from ._lists import sphere_map

#: the node fields' columns: Jacobian (9, row-major), grid size (3), scalar variance (3),
#: the scalar (1)
JAC, SIZE, SIGMA, SCALAR = 0, 9, 12, 15
NODE_FIELDS = 16
NODE_DTYPE = np.float32  #: the node fields' storage


class RateParams(NamedTuple):
    """What turns the node fields into a local extent (sections 2-3)."""

    lam: float  #: the paper's lambda
    nubar: float  #: nu times the grid's mean variance
    linear: bool  #: the paper's linear variance form (else its square root)
    ratio_threshold: float  #: the paper's C
    rmin: float  #: the smallest radius, world units
    slack: float  #: darts must clear earlier extents by this factor


@parallel_kernel
def node_fields(points, values, sigma, own, fields) -> None:
    """Fill ``fields`` (I, J, K, NODE_FIELDS) float32 with the node fields of the
    block of ``points`` (I, J, K, 3) and ``values`` (I, J, K), and ``sigma`` (I, J, K,
    3) with the scalar variance when ``own`` (else take it from there), bit for bit as
    :mod:`curvisplat.analysis` computes them (then rounded to float32 in ``fields``); a grid size whose two neighbours are both
    at zero distance is left NaN (:func:`curvisplat.sampling.poisson.block_fields`)."""
    ni, nj, nk = values.shape
    for i in prange(ni):
        at, lo, hi = np.empty(3, np.int64), np.empty(3, np.int64), np.empty(3, np.int64)
        at[0] = i
        for j in range(nj):
            at[1] = j
            for k in range(nk):
                at[2] = k
                for a in range(3):  # the lattice direction
                    n = values.shape[a]
                    c = at[a]
                    for b in range(3):
                        lo[b] = at[b]
                        hi[b] = at[b]
                    if c > 0:
                        lo[a] = c - 1
                    if c < n - 1:
                        hi[a] = c + 1
                    # np.gradient (edge_order 1): central inside, one-sided at the ends
                    step = 2.0 if 0 < c < n - 1 else 1.0
                    before, after = np.nan, np.nan
                    db, da = 0.0, 0.0
                    for x in range(3):
                        p = points[i, j, k, x]
                        pl = points[lo[0], lo[1], lo[2], x]
                        ph = points[hi[0], hi[1], hi[2], x]
                        fields[i, j, k, JAC + 3 * x + a] = (ph - pl) / step
                        db += (p - pl) * (p - pl)
                        da += (ph - p) * (ph - p)
                    if c > 0 and db > 0.0:
                        before = np.sqrt(db)
                    if c < n - 1 and da > 0.0:
                        after = np.sqrt(da)
                    # np.fmin: the smaller, or the one that is not NaN
                    if np.isnan(before):
                        size = after
                    elif np.isnan(after):
                        size = before
                    else:
                        size = min(before, after)
                    fields[i, j, k, SIZE + a] = size
                    if own:  # the mean of the available squared differences
                        v = values[i, j, k]
                        vb = (v - values[lo[0], lo[1], lo[2]]) ** 2
                        va = (values[hi[0], hi[1], hi[2]] - v) ** 2
                        if c == 0:
                            sigma[i, j, k, a] = va
                        elif c == n - 1:
                            sigma[i, j, k, a] = vb
                        else:
                            sigma[i, j, k, a] = (vb + va) / 2.0
                    fields[i, j, k, SIGMA + a] = sigma[i, j, k, a]
                fields[i, j, k, SCALAR] = values[i, j, k]


@kernel
def interpolate_fields(fields, n, si, sj, u, v, w, jp, sp, gp) -> float:
    """The node fields (flat rows, :mod:`curvisplat.geometry._trilinear`) at (u, v, w) of
    the cell at row ``n``: the Jacobian into ``jp`` (3, 3), the grid size into ``sp``
    (3,), the variance into ``gp`` (3,); returns the scalar."""
    for f in range(NODE_FIELDS):
        c000, c100, c010, c110, c001, c101, c011, c111 = corners(fields, n, si, sj, f)
        val = cell_lerp(c000, c100, c010, c110, c001, c101, c011, c111, u, v, w)
        if f < SIZE:
            jp[f // 3, f % 3] = val
        elif f < SIGMA:
            sp[f - SIZE] = val
        elif f < SCALAR:
            gp[f - SIGMA] = val
        else:
            return val
    return 0.0


@inline
def _rate_factor(sig: float, nubar: float, linear: bool) -> float:
    """How much a fast-varying scalar raises the sampling rate (section 2)."""
    if nubar <= 0.0 or sig <= nubar:
        return 1.0
    x = sig / nubar
    return x if linear else np.sqrt(x)


@inline
def _unit_row(m: np.ndarray, r: int) -> float:
    """Normalise row ``r`` of ``m`` (a 3-vector) in place (unless zero); returns its
    length."""
    n = np.sqrt(m[r, 0] * m[r, 0] + m[r, 1] * m[r, 1] + m[r, 2] * m[r, 2])
    if n > 0.0:
        for c in range(3):
            m[r, c] = m[r, c] / n
    return n


@inline
def _of(b0: float, b1: float, b2: float, d: int) -> float:
    """The ``d``-th of three numbers."""
    return b0 if d == 0 else (b1 if d == 1 else b2)


@inline
def _radius(jp, sp, gp, rate: RateParams, d: int) -> float:
    """The extent's radius along lattice direction ``d`` (section 2)."""
    r = rate.lam * _rate_factor(gp[d], rate.nubar, rate.linear) / max(sp[d], rate.rmin)
    return max(1.0 / r, rate.rmin)


@kernel
def local_extent(jp, sp, gp, rate: RateParams, axes) -> bool:
    """Sphere or ellipsoid at a point (sections 2-3) from the interpolated Jacobian
    ``jp``, grid size ``sp`` and variance ``gp``. Writes ``axes`` (3, 3), row a the a-th
    semi-axis vector; returns True for a sphere (then all rows have the radius).

    Nothing allocated (the unit axes are made in ``axes``' rows, the radii are scalars):
    the sampler calls this for every point it accepts, and four small arrays made each
    time cost allocations and atomic reference counts."""
    b0, b1, b2 = (
        _radius(jp, sp, gp, rate, 0),
        _radius(jp, sp, gp, rate, 1),
        _radius(jp, sp, gp, rate, 2),
    )
    if np.isnan(b0) or np.isnan(b1) or np.isnan(b2):  # (as an array's max and min)
        rmax_ = rmin_ = np.nan
    else:
        rmax_, rmin_ = max(b0, max(b1, b2)), min(b0, min(b1, b2))
    if rmax_ <= rate.ratio_threshold * rmin_:
        axes[:, :] = 0.0
        for d in range(3):
            axes[d, d] = rmin_
        return True
    # the dimensions by decreasing radius (three elements: sort by hand)
    o0, o1, o2 = 0, 1, 2
    if _of(b0, b1, b2, o1) > _of(b0, b1, b2, o0):
        o0, o1 = o1, o0
    if _of(b0, b1, b2, o2) > _of(b0, b1, b2, o1):
        o1, o2 = o2, o1
        if _of(b0, b1, b2, o1) > _of(b0, b1, b2, o0):
            o0, o1 = o1, o0
    for r in range(3):  # the unit axes in the rows: a1, a2, a3
        axes[0, r] = jp[r, o0]
        axes[1, r] = jp[r, o1]
    if _unit_row(axes, 0) == 0.0:
        for r in range(3):
            axes[0, r] = 0.0
        axes[0, o0] = 1.0
    dot = axes[1, 0] * axes[0, 0] + axes[1, 1] * axes[0, 1] + axes[1, 2] * axes[0, 2]
    for r in range(3):
        axes[1, r] -= dot * axes[0, r]
    if _unit_row(axes, 1) == 0.0:  # any unit vector perpendicular to a1: a1 x t
        t0, t1, t2 = 0.0, 0.0, 0.0
        if abs(axes[0, 0]) < 0.9:
            t0 = 1.0
        else:
            t1 = 1.0
        axes[1, 0] = axes[0, 1] * t2 - axes[0, 2] * t1
        axes[1, 1] = axes[0, 2] * t0 - axes[0, 0] * t2
        axes[1, 2] = axes[0, 0] * t1 - axes[0, 1] * t0
        _unit_row(axes, 1)
    axes[2, 0] = axes[0, 1] * axes[1, 2] - axes[0, 2] * axes[1, 1]
    axes[2, 1] = axes[0, 2] * axes[1, 0] - axes[0, 0] * axes[1, 2]
    axes[2, 2] = axes[0, 0] * axes[1, 1] - axes[0, 1] * axes[1, 0]
    _unit_row(axes, 2)
    r0, r1, r2 = _of(b0, b1, b2, o0), _of(b0, b1, b2, o1), _of(b0, b1, b2, o2)
    for c in range(3):  # loops, not array expressions: much quicker to compile
        axes[0, c] = r0 * axes[0, c]
        axes[1, c] = r1 * axes[1, c]
        axes[2, c] = r2 * axes[2, c]
    return False


@inline
def store_extent(n, p, axes, sphere, out) -> None:
    """Store extent ``n`` of :class:`._lists.Extents` ``out``: centre ``p``, bounding
    radius, and for an ellipsoid its semi-axes ``axes``, unit-ball map and the half
    widths of its axis-aligned bounding box. A sphere keeps its radius (the bounding
    radius: sqrt(r^2) is r exactly) and its map's diagonal r / r^2 (``unit``) alone, its
    other rows left untouched, so that they cost no memory (:func:`._lists.inside`)."""
    for a in range(3):
        out.centers[n, a] = p[a]
    out.is_sphere[n] = sphere
    big = 0.0
    for a in range(3):
        big = max(big, axes[a, 0] ** 2 + axes[a, 1] ** 2 + axes[a, 2] ** 2)
    out.rb[n] = np.sqrt(big)
    if sphere:
        out.unit[n] = sphere_map(n, out.rb)
        return
    for a in range(3):
        l2 = axes[a, 0] ** 2 + axes[a, 1] ** 2 + axes[a, 2] ** 2
        for b in range(3):
            out.axes[n, a, b] = axes[a, b]
            out.minv[n, a, b] = axes[a, b] / l2
    for b in range(3):
        out.half[n, b] = np.sqrt(axes[0, b] ** 2 + axes[1, b] ** 2 + axes[2, b] ** 2)
