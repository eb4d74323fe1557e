"""Numba twins of :mod:`.cells`: the trilinear map of one cell, its Jacobian, the
interpolation of node values, and the map's inversion (Newton).

Node arrays are flat: a block's node (i, j, k) is row ``base + i si + j sj + k`` with
``si = J K`` and ``sj = K`` (a C-ordered (I, J, K, ...) array seen as rows, every block of
a multi-block grid one after the other; :func:`node_base`). A cell is given by the row
of its corner (i, j, k) and those strides. Corner values come in the order ``c000,
c100, c010, c110, c001, c101, c011, c111`` (``c_{di dj dk}``, corner ``di + 2 dj + 4 dk``
of :mod:`.cells`). Scalars in, scalars or small tuples out, so that the callers' loops
keep everything in registers.
"""

from __future__ import annotations

from .._jit import inline, kernel


@kernel
def lerp2(a00, a10, a01, a11, s, t):
    """Bilinear interpolation in (s, t) of the values at (0, 0), (1, 0), (0, 1), (1, 1)."""
    return (1.0 - t) * ((1.0 - s) * a00 + s * a10) + t * ((1.0 - s) * a01 + s * a11)


@kernel
def cell_lerp(c000, c100, c010, c110, c001, c101, c011, c111, u, v, w):
    """The trilinear interpolant of 8 corner values at (u, v, w)."""
    return lerp2(
        (1.0 - u) * c000 + u * c100,
        (1.0 - u) * c010 + u * c110,
        (1.0 - u) * c001 + u * c101,
        (1.0 - u) * c011 + u * c111,
        v,
        w,
    )


@kernel
def cell_gradient(c000, c100, c010, c110, c001, c101, c011, c111, u, v, w):
    """Derivatives of :func:`cell_lerp` by u, v and w."""
    du = lerp2(c100 - c000, c110 - c010, c101 - c001, c111 - c011, v, w)
    dv = lerp2(c010 - c000, c110 - c100, c011 - c001, c111 - c101, u, w)
    dw = lerp2(c001 - c000, c101 - c100, c011 - c010, c111 - c110, u, v)
    return du, dv, dw


@kernel
def node_base(node_offset, dims, b, i, j, k):
    """Row of node (i, j, k) of block ``b`` and the strides (si, sj) of its lattice."""
    sj = dims[b, 2]
    si = dims[b, 1] * sj
    return node_offset[b] + i * si + j * sj + k, si, sj


@kernel
def value_corners(values, n, si, sj):
    """The 8 corner values of the cell whose corner (i, j, k) is row ``n`` of a flat node
    array (rows,)."""
    return (
        values[n],
        values[n + si],
        values[n + sj],
        values[n + si + sj],
        values[n + 1],
        values[n + si + 1],
        values[n + sj + 1],
        values[n + si + sj + 1],
    )


@kernel
def corners(rows, n, si, sj, a):
    """Column ``a`` of the 8 corner rows of the cell whose corner (i, j, k) is row ``n`` of
    a flat node array (rows, columns): a coordinate of its corners, or a node field."""
    return (
        rows[n, a],
        rows[n + si, a],
        rows[n + sj, a],
        rows[n + si + sj, a],
        rows[n + 1, a],
        rows[n + si + 1, a],
        rows[n + sj + 1, a],
        rows[n + si + sj + 1, a],
    )


@kernel
def map_value(values, n, si, sj, u, v, w):
    """A flat node array (rows,) interpolated at (u, v, w) of the cell at row ``n``."""
    c000, c100, c010, c110, c001, c101, c011, c111 = value_corners(values, n, si, sj)
    return cell_lerp(c000, c100, c010, c110, c001, c101, c011, c111, u, v, w)


@kernel
def map_point(nodes, n, si, sj, u, v, w, p) -> None:
    """The trilinear map: world position of (u, v, w) in the cell at row ``n`` of the
    flat nodes (rows, 3), into ``p`` (3,)."""
    for a in range(3):
        c000, c100, c010, c110, c001, c101, c011, c111 = corners(nodes, n, si, sj, a)
        p[a] = cell_lerp(c000, c100, c010, c110, c001, c101, c011, c111, u, v, w)


@kernel
def map_frame(nodes, n, si, sj, u, v, w, p, jac) -> None:
    """The trilinear map and its Jacobian at (u, v, w) of the cell at row ``n``: the
    position into ``p`` (3,), ``jac[a, b]`` = d position_a / d offset_b into ``jac``."""
    for a in range(3):
        c000, c100, c010, c110, c001, c101, c011, c111 = corners(nodes, n, si, sj, a)
        p[a] = cell_lerp(c000, c100, c010, c110, c001, c101, c011, c111, u, v, w)
        jac[a, 0], jac[a, 1], jac[a, 2] = cell_gradient(
            c000, c100, c010, c110, c001, c101, c011, c111, u, v, w
        )


@kernel
def det3(m) -> float:
    """Determinant of a 3 x 3 array."""
    return (
        m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
        - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
        + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0])
    )


@kernel
def world_gradient(values, nodes, n, si, sj, u, v, w, q, jac, out) -> None:
    """World-space gradient of a flat node scalar (rows,) at (u, v, w) of the cell at row
    ``n``, into ``out`` (3,): the computational gradient through the inverse transposed
    Jacobian (zero where the map is singular); ``q`` (3,), ``jac`` (3, 3) are scratch.
    The numba twin of :func:`curvisplat.geometry.trilinear_gradient`."""
    c000, c100, c010, c110, c001, c101, c011, c111 = value_corners(values, n, si, sj)
    g0, g1, g2 = cell_gradient(c000, c100, c010, c110, c001, c101, c011, c111, u, v, w)
    map_frame(nodes, n, si, sj, u, v, w, q, jac)
    det = det3(jac)
    big = 0.0
    for a in range(3):
        for b in range(3):
            big = max(big, abs(jac[a, b]))
    if abs(det) <= 1e-12 * big * big * big:
        out[0] = out[1] = out[2] = 0.0
        return
    # grad = C g / det, C the cofactor matrix of the Jacobian
    for r in range(3):
        r1, r2 = (r + 1) % 3, (r + 2) % 3
        acc = 0.0
        for c in range(3):
            c1, c2 = (c + 1) % 3, (c + 2) % 3
            cof = jac[r1, c1] * jac[r2, c2] - jac[r1, c2] * jac[r2, c1]
            acc += cof * (g0 if c == 0 else g1 if c == 1 else g2)
        out[r] = acc / det


@inline
def invert_in(nodes, n, si, sj, p, uvw, q, jac, margin) -> bool:
    """Newton inversion of the trilinear map of the cell at row ``n`` at world point
    ``p``: ``uvw`` (3,) holds the start and receives the result; ``q`` (3,) and ``jac``
    (3, 3) are scratch. True when it converged (the result may lie outside [0, 1]^3: the
    point is then outside the cell, in the direction it points to).

    With ``margin`` > 0, for a caller that needs only the cell: stop as soon as a step
    is below a tenth of the step before (convergence is fast: what is left of the error
    is then less than a ninth of the step) with the offsets at least ``margin`` plus the
    step inside [0, 1]^3, where the converged offsets lie too; ``uvw`` is then that
    iterate. (Stopping only below a step of 1e-4 took 2.1 iterations a point for the
    kernel weights at 128^3 where this takes 1.3, and found the same cells.)"""
    u, v, w = uvw[0], uvw[1], uvw[2]
    step = 1.0
    for _ in range(12):
        map_frame(nodes, n, si, sj, u, v, w, q, jac)
        r0, r1, r2 = p[0] - q[0], p[1] - q[1], p[2] - q[2]
        det = det3(jac)
        if det == 0.0:
            return False
        # Cramer's rule for jac [du dv dw]^T = r
        ddu = (
            r0 * (jac[1, 1] * jac[2, 2] - jac[1, 2] * jac[2, 1])
            - jac[0, 1] * (r1 * jac[2, 2] - jac[1, 2] * r2)
            + jac[0, 2] * (r1 * jac[2, 1] - jac[1, 1] * r2)
        ) / det
        ddv = (
            jac[0, 0] * (r1 * jac[2, 2] - jac[1, 2] * r2)
            - r0 * (jac[1, 0] * jac[2, 2] - jac[1, 2] * jac[2, 0])
            + jac[0, 2] * (jac[1, 0] * r2 - r1 * jac[2, 0])
        ) / det
        ddw = (
            jac[0, 0] * (jac[1, 1] * r2 - r1 * jac[2, 1])
            - jac[0, 1] * (jac[1, 0] * r2 - r1 * jac[2, 0])
            + r0 * (jac[1, 0] * jac[2, 1] - jac[1, 1] * jac[2, 0])
        ) / det
        # damp steps far outside the cell
        u = min(max(u + ddu, -1.0), 2.0)
        v = min(max(v + ddv, -1.0), 2.0)
        w = min(max(w + ddw, -1.0), 2.0)
        last = step
        step = abs(ddu) + abs(ddv) + abs(ddw)
        if step < 1e-10:
            break
        edge = margin + step
        if (
            margin > 0.0
            and step < 0.1 * last
            and edge <= u <= 1.0 - edge
            and edge <= v <= 1.0 - edge
            and edge <= w <= 1.0 - edge
        ):
            step = 0.0  # settled inside the cell
            break
    uvw[0], uvw[1], uvw[2] = u, v, w
    return step < 1e-6


@kernel
def invert(nodes, n, si, sj, p, uvw, q, jac, margin=0.0) -> bool:
    """:func:`invert_in` as a function: inlined where a loop calls it many times with
    arrays its threads share (the point location of the kernel weights: a call takes
    an atomic reference to each array), called elsewhere (inlined into the ray caster's
    many calls it doubled that kernel's compilation)."""
    return invert_in(nodes, n, si, sj, p, uvw, q, jac, margin)
