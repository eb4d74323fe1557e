"""Numba kernels of the reference ray caster on the trilinear (isoparametric) interpolant.

Samples along a ray are located in the union of the grid's blocks with
:func:`curvisplat.geometry._blocks.locate` (the previous sample's cell tried first), so
that where blocks overlap the finest cell's data is integrated, once.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import prange

from .._jit import inline, parallel_kernel
from ..geometry._blocks import locate
from ..geometry._trilinear import map_value, node_base, world_gradient


class TFTables(NamedTuple):
    """The transfer function tabulated at even steps of the scalar."""

    x_lo: float  #: the table's first scalar
    inv_dx: float  #: table steps per scalar unit
    dx: float  #: the scalar step
    rgb: np.ndarray  #: (n, 3) float64 colour at each step
    tau: np.ndarray  #: (n,) float64 extinction at each step, 1 / world units
    integrals: np.ndarray  #: (n, 4) float64 integrals of tau and of r, g, b times tau
    # from the table's start to each step (exact for the linear interpolants)


@inline
def _sample(blocks, scalars, where, uvw) -> float:
    """The scalar at offsets ``uvw`` (clamped to the cell) of ``where`` = (block, i, j, k),
    ``scalars`` the flat node values of every block (rows,)."""
    n, si, sj = node_base(blocks.node_offset, blocks.dims, where[0], where[1], where[2], where[3])
    return map_value(
        scalars, n, si, sj,
        min(max(uvw[0], 0.0), 1.0), min(max(uvw[1], 0.0), 1.0), min(max(uvw[2], 0.0), 1.0),
    )  # fmt: skip


@inline
def _inside_at(blocks, o, d, t, p, where, uvw, q, jac, scratch) -> bool:
    """Is the ray point at ``t`` inside the union of the blocks' valid cells? Leaves its
    (block, i, j, k) in ``where`` and (u, v, w) in ``uvw``; ``q``, ``jac``, ``scratch``
    are scratch."""
    for a in range(3):
        p[a] = o[a] + t * d[a]
    return locate(blocks, p, where, uvw, 6, q, jac, scratch, 0.0) >= 0


@inline
def _tf_cell(sv, tf: TFTables):
    """The table interval holding scalar ``sv`` (clamped to the table) and the fraction
    of the way through it."""
    n = tf.tau.size
    pos = min(max((sv - tf.x_lo) * tf.inv_dx, 0.0), n - 1.0)
    i0 = min(int(pos), n - 2)
    return i0, pos - i0


@inline
def _tf_at(sv, tf: TFTables):
    """Extinction and colour (linear in the table) at scalar ``sv``."""
    rgb, tau = tf.rgb, tf.tau
    i0, f = _tf_cell(sv, tf)
    return (
        tau[i0] * (1 - f) + tau[i0 + 1] * f,
        rgb[i0, 0] * (1 - f) + rgb[i0 + 1, 0] * f,
        rgb[i0, 1] * (1 - f) + rgb[i0 + 1, 1] * f,
        rgb[i0, 2] * (1 - f) + rgb[i0 + 1, 2] * f,
    )


@inline
def _tf_integrals(sv, tf: TFTables, out) -> None:
    """``out`` = the integrals from the table's start to ``sv`` of tau and of r, g, b
    times tau, exact for the table's linear interpolants (values beyond the table
    count as its ends)."""
    dx, rgb, tau, cum = tf.dx, tf.rgb, tf.tau, tf.integrals
    i0, f = _tf_cell(sv, tf)
    t0 = tau[i0]
    dt = tau[i0 + 1] - t0
    out[0] = cum[i0, 0] + dx * f * (t0 + 0.5 * dt * f)
    for ch in range(3):
        c0 = rgb[i0, ch]
        dc = rgb[i0 + 1, ch] - c0
        out[1 + ch] = cum[i0, 1 + ch] + dx * f * (
            c0 * t0 + 0.5 * f * (c0 * dt + t0 * dc) + f * f * dc * dt / 3.0
        )


@inline
def _shade_at(blocks, scalars, where, uvw, d, q, jac, grad, shading):
    """The shading of :mod:`curvisplat.shading` at a located point: (colour factor,
    highlight, extinction factor) for ray direction ``d``; ``shading`` (5,) holds
    ambient, diffuse, specular, shininess and gradient_opacity."""
    n, si, sj = node_base(blocks.node_offset, blocks.dims, where[0], where[1], where[2], where[3])
    u = min(max(uvw[0], 0.0), 1.0)
    v = min(max(uvw[1], 0.0), 1.0)
    w = min(max(uvw[2], 0.0), 1.0)
    world_gradient(scalars, blocks.nodes, n, si, sj, u, v, w, q, jac, grad)
    mag = math.sqrt(grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2])
    c = abs(grad[0] * d[0] + grad[1] * d[1] + grad[2] * d[2]) / mag if mag > 0.0 else 1.0
    fade = 1.0 if shading[4] <= 0.0 else min(1.0, mag / shading[4])
    return shading[0] + shading[1] * c, shading[2] * c ** shading[3], fade


@parallel_kernel
def cast(blocks, scalars, origins, ends, box, step, tf: TFTables, t_min, image, shade,
         shading) -> None:  # fmt: skip
    """Integrate every pixel's ray (CONTRACT.md) over segments of length ``step``; where
    the ray enters or leaves the grid (or blanked cells) within a segment, the crossing
    is bisected to 1e-12 of the segment. Over each segment's part inside the grid the
    scalar is taken linear between its values at the two ends, and the transfer function
    integrated exactly over that range (pre-integration: optical depth ``L * mean tau``,
    colour the tau-weighted mean colour), so narrow features of the transfer function
    between samples are not missed. ``blocks``: the grid's
    :class:`~curvisplat.geometry.BlockSet`, ``scalars`` its nodes' values, flat like its
    nodes (rows,). ``shade``: each part's colour and extinction are shaded at its middle
    (:func:`_shade_at`, ``shading`` its (5,) parameters)."""
    h, w = origins.shape[0], origins.shape[1]
    for row in prange(h):
        where = np.full(4, -1, dtype=np.int64)
        uvw = np.full(3, 0.5)
        p = np.empty(3)
        q = np.empty(3)
        jac = np.empty((3, 3))
        scratch = np.empty(3)
        ia = np.empty(4)
        ib = np.empty(4)
        grad = np.empty(3)
        for col in range(w):
            o = origins[row, col]
            d = ends[row, col] - o
            length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            d = d / length
            # clip to the grid's bounding box
            t0, t1 = 0.0, length
            for a in range(3):
                if abs(d[a]) < 1e-300:
                    if o[a] < box[a] or o[a] > box[3 + a]:
                        t0, t1 = 1.0, 0.0
                    continue
                ta = (box[a] - o[a]) / d[a]
                tb = (box[3 + a] - o[a]) / d[a]
                if ta > tb:
                    ta, tb = tb, ta
                t0 = max(t0, ta)
                t1 = min(t1, tb)
            trans = 1.0
            cr = cg = cb = 0.0
            where[0] = -1
            if t1 > t0:
                nseg = math.ceil((t1 - t0) / step)
                seg = (t1 - t0) / nseg
                prev_in = _inside_at(blocks, o, d, t0, p, where, uvw, q, jac, scratch)
                for s_i in range(nseg):
                    ta = t0 + s_i * seg
                    tb = ta + seg
                    next_in = _inside_at(blocks, o, d, tb, p, where, uvw, q, jac, scratch)
                    lo_t, hi_t = ta, tb
                    if prev_in != next_in:
                        # a boundary of the grid (or of blanked cells) inside the
                        # segment: bisect it to 1e-12 of the segment
                        a_t, b_t = ta, tb
                        for _ in range(40):
                            m_t = 0.5 * (a_t + b_t)
                            if (
                                _inside_at(blocks, o, d, m_t, p, where, uvw, q, jac, scratch)
                                == prev_in
                            ):
                                a_t = m_t
                            else:
                                b_t = m_t
                        if prev_in:
                            hi_t = a_t
                        else:
                            lo_t = b_t
                    elif not prev_in:
                        continue
                    prev_in = next_in
                    length_in = hi_t - lo_t
                    if length_in <= 0.0:
                        continue
                    # the scalar just inside both ends of the part (the ends may lie on
                    # the grid's boundary)
                    nudge = 1e-7 * length_in
                    if not _inside_at(blocks, o, d, lo_t + nudge, p, where, uvw, q, jac, scratch):
                        continue
                    s_a = _sample(blocks, scalars, where, uvw)
                    if not _inside_at(blocks, o, d, hi_t - nudge, p, where, uvw, q, jac, scratch):
                        continue
                    s_b = _sample(blocks, scalars, where, uvw)
                    _tf_integrals(s_a, tf, ia)
                    _tf_integrals(s_b, tf, ib)
                    dtau = ib[0] - ia[0]
                    if abs(s_b - s_a) * tf.inv_dx > 1e-9 and dtau != 0.0:
                        tau = dtau / (s_b - s_a)  # mean extinction over [s_a, s_b]
                        col_r = (ib[1] - ia[1]) / dtau
                        col_g = (ib[2] - ia[2]) / dtau
                        col_b = (ib[3] - ia[3]) / dtau
                    else:  # (nearly) constant scalar: the transfer function at it
                        tau, col_r, col_g, col_b = _tf_at(0.5 * (s_a + s_b), tf)
                    if tau <= 0.0:
                        continue
                    if shade and _inside_at(
                        blocks, o, d, 0.5 * (lo_t + hi_t), p, where, uvw, q, jac, scratch
                    ):
                        factor, highlight, fade = _shade_at(
                            blocks, scalars, where, uvw, d, q, jac, grad, shading
                        )
                        col_r = col_r * factor + highlight
                        col_g = col_g * factor + highlight
                        col_b = col_b * factor + highlight
                        tau *= fade
                        if tau <= 0.0:
                            continue
                    alpha = 1.0 - math.exp(-tau * length_in)
                    wgt = trans * alpha
                    cr += wgt * col_r
                    cg += wgt * col_g
                    cb += wgt * col_b
                    trans *= 1.0 - alpha
                    if trans < t_min:
                        break
            image[row, col, 0] = cr
            image[row, col, 1] = cg
            image[row, col, 2] = cb
            image[row, col, 3] = 1.0 - trans
