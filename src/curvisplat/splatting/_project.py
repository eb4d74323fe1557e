"""Numba kernel of the projection stage: every splat to its pixel-space record
(:mod:`._layout`), by the affine approximation of the camera at its centre (exact for
an orthographic camera)."""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._jit import fast_inline, fast_parallel_kernel
from ..kernels import SIGMA
from ._camera import eye_clip, jacobian_row, pixel
from ._layout import (
    NOT_DRAWN,
    R_AMP,
    R_B,
    R_BOX_X,
    R_BOX_Y,
    R_DEPTH,
    R_DGX,
    R_DGY,
    R_DSI,
    R_G,
    R_GEO,
    R_QA,
    R_QB,
    R_QC,
    R_R,
    R_X,
    R_Y,
)


@fast_inline
def _write_record(out, words, n, sx, sy, s00, s01, s11, half_chord, dgx, dgy, cz, depth, scale,
                  geo, rgb, lowpass, width, height):  # fmt: skip
    """Record ``n`` (see ``RECORD``) of a splat centred at pixel (sx, sy) whose projected
    extent has second moments s00, s01, s11 (pixels^2) before the low-pass filter.
    Branch-free (a degenerate extent or an empty box is marked not drawn), so that the
    orthographic spheres' loop vectorises."""
    det0 = s00 * s11 - s01 * s01
    s00 += lowpass
    s11 += lowpass
    det = s00 * s11 - s01 * s01
    inv = 1.0 / det
    out[n, R_DGX] = dgx
    out[n, R_DGY] = dgy
    spread_z = math.sqrt(2.0) * SIGMA * half_chord * cz  # sqrt(2) sigma, eye depth
    out[n, R_DSI] = 1.0 / spread_z
    out[n, R_X] = sx
    out[n, R_Y] = sy
    out[n, R_QA] = s11 * inv
    out[n, R_QB] = -s01 * inv
    out[n, R_QC] = s00 * inv
    keep = half_chord * math.sqrt(max(det0, 0.0) * inv)  # the low-pass keeps the integral
    out[n, R_AMP] = scale * keep
    out[n, R_GEO] = geo * keep
    out[n, R_R] = rgb[n, 0]
    out[n, R_G] = rgb[n, 1]
    out[n, R_B] = rgb[n, 2]
    out[n, R_DEPTH] = depth
    rx = math.sqrt(s00)
    ry = math.sqrt(s11)
    bx0 = max(0, math.ceil(sx - rx))
    bx1 = min(width - 1, math.floor(sx + rx))
    by0 = max(0, math.ceil(sy - ry))
    by1 = min(height - 1, math.floor(sy + ry))
    empty = bx0 > bx1 or by0 > by1 or not det > 1e-30
    words[n, R_BOX_X] = NOT_DRAWN if empty else bx0 | (bx1 << 16)
    words[n, R_BOX_Y] = by0 | (by1 << 16)


@fast_parallel_kernel
def project(
    centers: np.ndarray,
    axes: np.ndarray,
    radius: np.ndarray,
    scale: np.ndarray,
    geo: np.ndarray,
    colour: np.ndarray,
    n_spheres: int,
    view: np.ndarray,
    proj: np.ndarray,
    width: int,
    height: int,
    lowpass: float,
    perspective: bool,
    out: np.ndarray,
    out_depth: np.ndarray,
) -> None:
    """Project ellipsoid splats to pixel space (affine approximation at each centre).

    Parameters
    ----------
    centers : (N, 3) world centres
    axes : (N - n_spheres, 3, 3) the ellipsoids' orthogonal semi-axis vectors (rows),
        world units: splat n's at row n - n_spheres
    radius : (N,) sphere radius, or 0 for an ellipsoid (then ``axes`` is used)
    scale : (N,) optical depth per unit of the footprint's chord (tau times weight)
    geo : (N,) the same with unit extinction (the weight alone)
    colour : (N, 3) RGB
    n_spheres : int
        The splats before this one are all spheres.
    view, proj : (4, 4) camera matrices
    lowpass : float
        Pixels^2 added to the projected extent's squared semi-axes (a screen-space
        low-pass filter; 0: none); the amplitude is scaled so the footprint's integral
        is kept.
    out : (N, RECORD) float32
        Written in place: each splat's record (see ``RECORD``), with x0 > x1 for a
        splat that misses the image or lies behind the eye.
    out_depth : (N,) float32
        Written in place: eye-space depth, larger further from the eye.
    """
    # an orthographic camera (no perspective row) has one Jacobian for every splat:
    # spheres then need only their radius (most splats are spheres), in a loop of
    # their own without branches
    ortho = proj[3, 0] == 0.0 and proj[3, 1] == 0.0 and proj[3, 2] == 0.0
    w_o = proj[3, 3] if ortho else 1.0
    o00, o01, o02 = jacobian_row(proj, 0, 0.0, 0.5 * width / w_o)
    o10, o11, o12 = jacobian_row(proj, 1, 0.0, -0.5 * height / w_o)
    jj00 = o00 * o00 + o01 * o01 + o02 * o02
    jj01 = o00 * o10 + o01 * o11 + o02 * o12
    jj11 = o10 * o10 + o11 * o11 + o12 * o12
    words = out.view(np.int32)
    first = n_spheres if ortho and w_o > 1e-12 else 0  # the splats left to the general loop
    for n in prange(first):
        e0, e1, e2, _ = eye_clip(view, proj, centers[n, 0], centers[n, 1], centers[n, 2])
        _, _, sx, sy = pixel(proj, e0, e1, e2, w_o, width, height)
        out_depth[n] = -e2
        # a sphere: S = r^2 J J^T, chord 2 r, its peak depth the same on every ray
        rad = radius[n]
        r2 = rad * rad
        _write_record(
            out, words, n, sx, sy, r2 * jj00, r2 * jj01, r2 * jj11, rad, 0.0, 0.0, 1.0, -e2,
            scale[n], geo[n], colour, lowpass, width, height,
        )  # fmt: skip
    for n in prange(first, centers.shape[0]):
        e0, e1, e2, w = eye_clip(view, proj, centers[n, 0], centers[n, 1], centers[n, 2])
        out_depth[n] = -e2
        words[n, R_BOX_X] = NOT_DRAWN  # unless its record is written below
        if w <= 1e-12 or (n < n_spheres and not radius[n] > 0.0):
            continue  # behind the eye, or a sphere of no size
        nx, ny, sx, sy = pixel(proj, e0, e1, e2, w, width, height)
        s00, s01, s11, half_chord, dgx, dgy, cz = _project_general(
            axes, n - n_spheres, radius[n], view, proj, width, height, perspective, e0, e1, e2,
            w, nx, ny,
        )  # fmt: skip
        if half_chord > 0.0:
            _write_record(
                out, words, n, sx, sy, s00, s01, s11, half_chord, dgx, dgy, cz, -e2,
                scale[n], geo[n], colour, lowpass, width, height,
            )  # fmt: skip


@fast_inline
def _project_general(axes, n, rad, view, proj, width, height, perspective, e0, e1, e2, w, nx, ny):
    """Projection of a splat by the Jacobian at its centre (any camera, sphere or
    ellipsoid; a sphere of radius ``rad`` > 0, else the ellipsoid ``axes[n]``): the projected extent's second moments s00, s01, s11 (pixels^2), half the
    chord through the centre along the ray, the change of the kernel's peak depth per
    pixel in x and y, and the eye depth per unit along the ray; half_chord 0 when the
    extent is degenerate."""
    j00, j01, j02 = jacobian_row(proj, 0, nx, 0.5 * width / w)
    j10, j11, j12 = jacobian_row(proj, 1, ny, -0.5 * height / w)
    if perspective:
        norm = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        d0, d1, d2 = e0 / norm, e1 / norm, e2 / norm
    else:
        d0, d1, d2 = 0.0, 0.0, -1.0
    # projected covariance-like S = sum over semi-axes (J a)(J a)^T; and d^T A d with
    # A = (sum a a^T)^-1, which for orthogonal semi-axes is sum (a . d)^2 / |a|^4
    s00 = 0.0
    s01 = 0.0
    s11 = 0.0
    dad = 0.0
    ad0 = 0.0  # A d, A the unit-ball metric (zero for a sphere once d is removed)
    ad1 = 0.0
    ad2 = 0.0
    if rad > 0.0:  # a sphere: rotation-invariant, S = r^2 J J^T, chord 2 r
        r2 = rad * rad
        s00 = r2 * (j00 * j00 + j01 * j01 + j02 * j02)
        s01 = r2 * (j00 * j10 + j01 * j11 + j02 * j12)
        s11 = r2 * (j10 * j10 + j11 * j11 + j12 * j12)
        dad = 1.0 / r2
    for a in range(3 if rad <= 0.0 else 0):
        wx, wy, wz = axes[n, a, 0], axes[n, a, 1], axes[n, a, 2]
        a0 = view[0, 0] * wx + view[0, 1] * wy + view[0, 2] * wz
        a1 = view[1, 0] * wx + view[1, 1] * wy + view[1, 2] * wz
        a2 = view[2, 0] * wx + view[2, 1] * wy + view[2, 2] * wz
        p0 = j00 * a0 + j01 * a1 + j02 * a2
        p1 = j10 * a0 + j11 * a1 + j12 * a2
        s00 += p0 * p0
        s01 += p0 * p1
        s11 += p1 * p1
        l2 = a0 * a0 + a1 * a1 + a2 * a2
        proj_d = (a0 * d0 + a1 * d1 + a2 * d2) / l2
        dad += proj_d * proj_d
        ad0 += proj_d * a0 / l2
        ad1 += proj_d * a1 / l2
        ad2 += proj_d * a2 / l2
    if dad <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0
    half_chord = 1.0 / math.sqrt(dad)
    # along a ray near the centre (parallel to d) the kernel peaks where
    # s = -(A d . delta) / (d A d), delta the ray's offset across d; delta from a pixel
    # offset through the 2 x 2 map of the plane across d (basis b, c) to pixels
    if perspective:
        bn = math.sqrt(d0 * d0 + d2 * d2)
        b0, b1, b2 = d2 / bn, 0.0, -d0 / bn  # across d, in the eye's x-z plane
        c0, c1, c2 = d1 * b2 - d2 * b1, d2 * b0 - d0 * b2, d0 * b1 - d1 * b0
    else:
        b0, b1, b2, c0, c1, c2 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0
    m00 = j00 * b0 + j01 * b1 + j02 * b2
    m01 = j00 * c0 + j01 * c1 + j02 * c2
    m10 = j10 * b0 + j11 * b1 + j12 * b2
    m11 = j10 * c0 + j11 * c1 + j12 * c2
    mdet = m00 * m11 - m01 * m10
    adb = -(ad0 * b0 + ad1 * b1 + ad2 * b2) / dad
    adc = -(ad0 * c0 + ad1 * c1 + ad2 * c2) / dad
    cz = -d2  # eye depth per unit along d
    dgx, dgy = 0.0, 0.0
    if mdet != 0.0:
        dgx = cz * (adb * m11 - adc * m10) / mdet
        dgy = cz * (adc * m00 - adb * m01) / mdet
    return s00, s01, s11, half_chord, dgx, dgy, cz
