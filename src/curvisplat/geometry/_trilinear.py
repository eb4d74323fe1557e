"""Numba twins of :mod:`.cells`: the trilinear map of one cell, its Jacobian, the
interpolation of node values, and the map's inversion (Newton).

Corner values come in the order ``c000, c100, c010, c110, c001, c101, c011, c111``
(``c_{di dj dk}``, corner ``di + 2 dj + 4 dk`` of :mod:`.cells`). Scalars in, scalars or
small tuples out, so that the callers' loops keep everything in registers.
"""

from __future__ import annotations

from .._jit import kernel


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
def value_corners(values, i, j, k):
    """The 8 corner values of cell (i, j, k) of a node array (I, J, K)."""
    return (
        values[i, j, k],
        values[i + 1, j, k],
        values[i, j + 1, k],
        values[i + 1, j + 1, k],
        values[i, j, k + 1],
        values[i + 1, j, k + 1],
        values[i, j + 1, k + 1],
        values[i + 1, j + 1, k + 1],
    )


@kernel
def point_corners(points, i, j, k, a):
    """Component ``a`` of the 8 corner positions of cell (i, j, k), points (I, J, K, 3)."""
    return (
        points[i, j, k, a],
        points[i + 1, j, k, a],
        points[i, j + 1, k, a],
        points[i + 1, j + 1, k, a],
        points[i, j, k + 1, a],
        points[i + 1, j, k + 1, a],
        points[i, j + 1, k + 1, a],
        points[i + 1, j + 1, k + 1, a],
    )


@kernel
def map_value(values, i, j, k, u, v, w):
    """A node array (I, J, K) interpolated at (u, v, w) of cell (i, j, k)."""
    c000, c100, c010, c110, c001, c101, c011, c111 = value_corners(values, i, j, k)
    return cell_lerp(c000, c100, c010, c110, c001, c101, c011, c111, u, v, w)


@kernel
def map_point(points, i, j, k, u, v, w, p) -> None:
    """The trilinear map: world position of (u, v, w) in cell (i, j, k), into ``p`` (3,)."""
    for a in range(3):
        c000, c100, c010, c110, c001, c101, c011, c111 = point_corners(points, i, j, k, a)
        p[a] = cell_lerp(c000, c100, c010, c110, c001, c101, c011, c111, u, v, w)


@kernel
def map_frame(points, i, j, k, u, v, w, p, jac) -> None:
    """The trilinear map and its Jacobian at (u, v, w) of cell (i, j, k): the position
    into ``p`` (3,), ``jac[a, b]`` = d position_a / d offset_b into ``jac`` (3, 3)."""
    for a in range(3):
        c000, c100, c010, c110, c001, c101, c011, c111 = point_corners(points, i, j, k, a)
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
def invert(points, i, j, k, p, uvw, q, jac) -> bool:
    """Newton inversion of the trilinear map of cell (i, j, k) at world point ``p``:
    ``uvw`` (3,) holds the start and receives the result; ``q`` (3,) and ``jac`` (3, 3)
    are scratch. True when it converged (the result may lie outside [0, 1]^3: the
    point is then outside the cell, in the direction it points to)."""
    u, v, w = uvw[0], uvw[1], uvw[2]
    step = 1.0
    for _ in range(12):
        map_frame(points, i, j, k, u, v, w, q, jac)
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
        step = abs(ddu) + abs(ddv) + abs(ddw)
        if step < 1e-10:
            break
    uvw[0], uvw[1], uvw[2] = u, v, w
    return step < 1e-6
