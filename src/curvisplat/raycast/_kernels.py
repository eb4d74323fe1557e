"""Numba kernels of the reference ray caster on the trilinear (isoparametric) interpolant.

Point location: a uniform bin grid lists the cells whose bounding boxes meet each bin;
inside a cell, Newton's method inverts the trilinear map; along a ray the previous cell
is tried first and a failed inversion walks to the neighbour its (u, v, w) points to.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

EPS = 1e-7


@njit(cache=True, inline="always")
def _invert(points, i, j, k, p, uvw) -> bool:
    """Newton inversion of the trilinear map of cell (i, j, k) at world point ``p``;
    ``uvw`` holds the start and receives the result. True when it converged."""
    u, v, w = uvw[0], uvw[1], uvw[2]
    for _ in range(12):
        # position and derivatives at (u, v, w)
        px = py = pz = 0.0
        du0 = du1 = du2 = dv0 = dv1 = dv2 = dw0 = dw1 = dw2 = 0.0
        for c in range(8):
            a, b, d = c & 1, (c >> 1) & 1, (c >> 2) & 1
            fu = u if a else 1.0 - u
            fv = v if b else 1.0 - v
            fw = w if d else 1.0 - w
            su = 1.0 if a else -1.0
            sv = 1.0 if b else -1.0
            sw = 1.0 if d else -1.0
            x0 = points[i + a, j + b, k + d, 0]
            x1 = points[i + a, j + b, k + d, 1]
            x2 = points[i + a, j + b, k + d, 2]
            wt = fu * fv * fw
            px += wt * x0
            py += wt * x1
            pz += wt * x2
            gu = su * fv * fw
            gv = fu * sv * fw
            gw = fu * fv * sw
            du0 += gu * x0
            du1 += gu * x1
            du2 += gu * x2
            dv0 += gv * x0
            dv1 += gv * x1
            dv2 += gv * x2
            dw0 += gw * x0
            dw1 += gw * x1
            dw2 += gw * x2
        r0, r1, r2 = p[0] - px, p[1] - py, p[2] - pz
        det = (
            du0 * (dv1 * dw2 - dv2 * dw1)
            - dv0 * (du1 * dw2 - du2 * dw1)
            + dw0 * (du1 * dv2 - du2 * dv1)
        )
        if det == 0.0:
            return False
        # Cramer's rule for J [du dv dw]^T = r, J columns d/du, d/dv, d/dw
        ddu = (
            r0 * (dv1 * dw2 - dv2 * dw1) - dv0 * (r1 * dw2 - r2 * dw1) + dw0 * (r1 * dv2 - r2 * dv1)
        ) / det
        ddv = (
            du0 * (r1 * dw2 - r2 * dw1) - r0 * (du1 * dw2 - du2 * dw1) + dw0 * (du1 * r2 - du2 * r1)
        ) / det
        ddw = (
            du0 * (dv1 * r2 - dv2 * r1) - dv0 * (du1 * r2 - du2 * r1) + r0 * (du1 * dv2 - du2 * dv1)
        ) / det
        # damp steps far outside the cell
        u = min(max(u + ddu, -1.0), 2.0)
        v = min(max(v + ddv, -1.0), 2.0)
        w = min(max(w + ddw, -1.0), 2.0)
        if abs(ddu) + abs(ddv) + abs(ddw) < 1e-10:
            uvw[0], uvw[1], uvw[2] = u, v, w
            return True
    uvw[0], uvw[1], uvw[2] = u, v, w
    return abs(ddu) + abs(ddv) + abs(ddw) < 1e-6


@njit(cache=True, inline="always")
def _inside(uvw) -> bool:
    return (
        -EPS <= uvw[0] <= 1.0 + EPS and -EPS <= uvw[1] <= 1.0 + EPS and -EPS <= uvw[2] <= 1.0 + EPS
    )


@njit(cache=True)
def locate(points, p, cell, uvw, bins, walk_steps) -> bool:
    """Find the cell holding ``p``: first ``cell`` (the previous one) and a walk from it,
    then the cells listed in p's bin whose (slightly widened) bounding box holds it.
    ``cell`` (3,) int64 and ``uvw`` are updated; ``bins`` as made by
    :func:`curvisplat.raycast._bins` (lo, inv, dims, start, cells, boxes)."""
    bin_lo, bin_inv, bin_dims, bin_start, bin_cells, bin_boxes = bins
    ni, nj, nk = points.shape[0] - 1, points.shape[1] - 1, points.shape[2] - 1
    if cell[0] >= 0:
        for _ in range(walk_steps):
            if _invert(points, cell[0], cell[1], cell[2], p, uvw) and _inside(uvw):
                return True
            moved = False
            for a, n in ((0, ni), (1, nj), (2, nk)):
                if uvw[a] < -EPS and cell[a] > 0:
                    cell[a] -= 1
                    uvw[a] += 1.0
                    moved = True
                elif uvw[a] > 1.0 + EPS and cell[a] < n - 1:
                    cell[a] += 1
                    uvw[a] -= 1.0
                    moved = True
            if not moved:
                break
            for a in range(3):
                uvw[a] = min(max(uvw[a], 0.0), 1.0)
    # bin lookup
    b = 0
    for a in range(3):
        ia = math.floor((p[a] - bin_lo[a]) * bin_inv[a])
        if ia < 0 or ia >= bin_dims[a]:
            cell[0] = -1
            return False
        b = b * bin_dims[a] + ia
    for e in range(bin_start[b], bin_start[b + 1]):
        if not (
            bin_boxes[e, 0] <= p[0] <= bin_boxes[e, 3]
            and bin_boxes[e, 1] <= p[1] <= bin_boxes[e, 4]
            and bin_boxes[e, 2] <= p[2] <= bin_boxes[e, 5]
        ):
            continue  # a cell lies in its nodes' box: no Newton solve needed to rule it out
        c = bin_cells[e]
        ci = c % ni
        cj = (c // ni) % nj
        ck = c // (ni * nj)
        uvw[0] = uvw[1] = uvw[2] = 0.5
        if _invert(points, ci, cj, ck, p, uvw) and _inside(uvw):
            cell[0], cell[1], cell[2] = ci, cj, ck
            return True
    cell[0] = -1
    return False


@njit(cache=True, inline="always")
def _sample(scalar, cell, uvw) -> float:
    i, j, k = cell[0], cell[1], cell[2]
    u = min(max(uvw[0], 0.0), 1.0)
    v = min(max(uvw[1], 0.0), 1.0)
    w = min(max(uvw[2], 0.0), 1.0)
    s = 0.0
    for c in range(8):
        a, b, d = c & 1, (c >> 1) & 1, (c >> 2) & 1
        s += (
            (u if a else 1.0 - u)
            * (v if b else 1.0 - v)
            * (w if d else 1.0 - w)
            * scalar[i + a, j + b, k + d]
        )
    return s


@njit(cache=True, inline="always")
def _inside_at(points, blanked, o, d, t, p, cell, uvw, bins) -> bool:
    """Is the ray point at ``t`` inside the grid and in an unblanked cell? Leaves its cell
    and (u, v, w) in ``cell``, ``uvw``."""
    for a in range(3):
        p[a] = o[a] + t * d[a]
    if not locate(points, p, cell, uvw, bins, 6):
        return False
    return not blanked[cell[0], cell[1], cell[2]]


@njit(cache=True, inline="always")
def _tf_cell(sv, tf):
    """The table interval holding scalar ``sv`` (clamped to the table) and the fraction
    of the way through it."""
    x_lo, inv_dx, _, _, tau, _ = tf
    n = tau.size
    pos = min(max((sv - x_lo) * inv_dx, 0.0), n - 1.0)
    i0 = min(int(pos), n - 2)
    return i0, pos - i0


@njit(cache=True, inline="always")
def _tf_at(sv, tf):
    """Extinction and colour (linear in the table) at scalar ``sv``."""
    rgb, tau = tf[3], tf[4]
    i0, f = _tf_cell(sv, tf)
    return (
        tau[i0] * (1 - f) + tau[i0 + 1] * f,
        rgb[i0, 0] * (1 - f) + rgb[i0 + 1, 0] * f,
        rgb[i0, 1] * (1 - f) + rgb[i0 + 1, 1] * f,
        rgb[i0, 2] * (1 - f) + rgb[i0 + 1, 2] * f,
    )


@njit(cache=True, inline="always")
def _tf_integrals(sv, tf, out) -> None:
    """``out`` = the integrals from the table's start to ``sv`` of tau and of r, g, b
    times tau, exact for the table's linear interpolants (values beyond the table
    count as its ends)."""
    dx, rgb, tau, cum = tf[2], tf[3], tf[4], tf[5]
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


@njit(cache=True, parallel=True)
def cast(
    points,
    scalar,
    blanked,
    origins,
    ends,
    box,
    step,
    tf_x,
    tf_rgb,
    tf_tau,
    bins,
    tf_int,
    t_min,
    image,
) -> None:
    """Integrate every pixel's ray (CONTRACT.md) over segments of length ``step``; where
    the ray enters or leaves the grid (or blanked cells) within a segment, the crossing
    is bisected to 1e-12 of the segment. Over each segment's part inside the grid the
    scalar is taken linear between its values at the two ends, and the transfer function
    integrated exactly over that range (pre-integration: optical depth ``L * mean tau``,
    colour the tau-weighted mean colour), so narrow features of the transfer function
    between samples are not missed. ``tf_*`` tabulate colour and extinction at ``tf_x``
    (even steps), ``tf_int`` (n, 4) the integrals of tau and of r, g, b times tau from
    ``tf_x[0]`` to each node."""
    h, w = origins.shape[0], origins.shape[1]
    n_tf = tf_x.size
    x_lo, x_hi = tf_x[0], tf_x[n_tf - 1]
    inv_dx = (n_tf - 1) / (x_hi - x_lo) if x_hi > x_lo else 0.0
    tf = (x_lo, inv_dx, (x_hi - x_lo) / (n_tf - 1), tf_rgb, tf_tau, tf_int)
    for row in prange(h):
        cell = np.full(3, -1, dtype=np.int64)
        uvw = np.full(3, 0.5)
        p = np.empty(3)
        ia = np.empty(4)
        ib = np.empty(4)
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
            cell[0] = -1
            if t1 > t0:
                nseg = math.ceil((t1 - t0) / step)
                seg = (t1 - t0) / nseg
                prev_in = _inside_at(points, blanked, o, d, t0, p, cell, uvw, bins)
                for s_i in range(nseg):
                    ta = t0 + s_i * seg
                    tb = ta + seg
                    next_in = _inside_at(points, blanked, o, d, tb, p, cell, uvw, bins)
                    lo_t, hi_t = ta, tb
                    if prev_in != next_in:
                        # a boundary of the grid (or of blanked cells) inside the
                        # segment: bisect it to 1e-12 of the segment
                        a_t, b_t = ta, tb
                        for _ in range(40):
                            m_t = 0.5 * (a_t + b_t)
                            if (
                                _inside_at(points, blanked, o, d, m_t, p, cell, uvw, bins)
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
                    if not _inside_at(points, blanked, o, d, lo_t + nudge, p, cell, uvw, bins):
                        continue
                    s_a = _sample(scalar, cell, uvw)
                    if not _inside_at(points, blanked, o, d, hi_t - nudge, p, cell, uvw, bins):
                        continue
                    s_b = _sample(scalar, cell, uvw)
                    _tf_integrals(s_a, tf, ia)
                    _tf_integrals(s_b, tf, ib)
                    dtau = ib[0] - ia[0]
                    if abs(s_b - s_a) * tf[1] > 1e-9 and dtau != 0.0:
                        tau = dtau / (s_b - s_a)  # mean extinction over [s_a, s_b]
                        col_r = (ib[1] - ia[1]) / dtau
                        col_g = (ib[2] - ia[2]) / dtau
                        col_b = (ib[3] - ia[3]) / dtau
                    else:  # (nearly) constant scalar: the transfer function at it
                        tau, col_r, col_g, col_b = _tf_at(0.5 * (s_a + s_b), tf)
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


@njit(cache=True, parallel=True)
def inside_grid(points, blanked, queries, start, bins) -> np.ndarray:
    """Per query point (Q, 3): the lattice id (i + I' (j + J' k), I', J' the cell counts)
    of the unblanked cell holding it, or -1. The search walks from cell ``start[q]``
    (or -1: none) before using the bins."""
    nq = queries.shape[0]
    out = np.full(nq, -1, dtype=np.int64)
    ni, nj = points.shape[0] - 1, points.shape[1] - 1
    chunks = 64  # the walk's scratch arrays are made once per chunk, not per point
    size = (nq + chunks - 1) // chunks
    for c in prange(chunks):
        cell = np.empty(3, dtype=np.int64)
        uvw = np.empty(3)
        for q in range(c * size, min(nq, (c + 1) * size)):
            for a in range(3):
                cell[a] = start[q, a]
                uvw[a] = 0.5
            if (
                locate(points, queries[q], cell, uvw, bins, 8)
                and not blanked[cell[0], cell[1], cell[2]]
            ):
                out[q] = cell[0] + ni * (cell[1] + nj * cell[2])
    return out
