"""float32 arithmetic of the rasteriser's vector lanes: footprints, 1 - exp(-x), erf,
and a software prefetch. Branch-free polynomials, so that an 8-pixel block compiles to a
handful of AVX2 instructions.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from .._jit import fast_inline
from ..kernels import SIGMA

GAUSS_K = 1.0 / (2.0 * SIGMA * SIGMA)  # exp(-q / (2 sigma^2))
GAUSS_PEAK = math.sqrt(2.0 * math.pi) * SIGMA
EXP_CLAMP = 40.0

F32 = np.float32
_INV64 = np.float32(1.0 / 64.0)
_CLAMP = np.float32(EXP_CLAMP)
ONE32 = np.float32(1.0)
ZERO32 = np.float32(0.0)
HALF32 = np.float32(0.5)
GP32 = np.float32(GAUSS_PEAK)


def _gauss_coefficients(degree: int = 8) -> tuple:
    """GAUSS_PEAK exp(-GAUSS_K q) for q in [0, 1] as a polynomial in t = q - 1/2:
    float32 power coefficients (constant first) of its Chebyshev interpolant, within
    3e-7 relative there (see the tests)."""
    cheb = np.polynomial.chebyshev.Chebyshev.interpolate(
        lambda t: GAUSS_PEAK * np.exp(-GAUSS_K * (t + 0.5)), degree, domain=[-0.5, 0.5]
    )
    poly = cheb.convert(kind=np.polynomial.Polynomial, domain=[-0.5, 0.5], window=[-0.5, 0.5])
    return tuple(np.float32(c) for c in poly.coef)


_G = _gauss_coefficients()

SMALL_OD = 0.25  # below this optical depth a short series for alpha is accurate to 1e-7
_K = tuple(np.float32(1.0 / k) for k in range(2, 10))


@fast_inline
def alpha_of(x):
    """1 - exp(-x) for float32 x >= 0, accurate to a few 1e-7 relative even when tiny.

    Kept as d = 1 - exp(-y): d = y (1 - y/2 (1 - y/3 (...))) at y = x / 64, then six
    doublings exp(-2y) = (1 - d)^2, i.e. d <- d (2 - d), which never cancel."""
    y = min(x, _CLAMP) * _INV64
    k2, k3, k4, k5, k6, _, _, _ = _K
    d = y * (
        ONE32 - y * k2 * (ONE32 - y * k3 * (ONE32 - y * k4 * (ONE32 - y * k5 * (ONE32 - y * k6))))
    )
    two = F32(2.0)
    d = d * (two - d)
    d = d * (two - d)
    d = d * (two - d)
    d = d * (two - d)
    d = d * (two - d)
    return d * (two - d)


# 1 - exp(-x) = x (1 - x/2 + x^2/6 - ...): its Taylor coefficients after the first
_A = tuple(np.float32((-1.0) ** k / math.factorial(k + 1)) for k in range(1, 6))


@fast_inline
def alpha_small(x):
    """1 - exp(-x) for float32 0 <= x <= SMALL_OD: its Taylor series to x^6 (truncated
    below 5e-8 relative; 1.2e-7 with float32 rounding) in Horner form, six
    multiply-adds."""
    a1, a2, a3, a4, a5 = _A
    return x * (ONE32 + x * (a1 + x * (a2 + x * (a3 + x * (a4 + x * a5)))))


@fast_inline
def fp_gauss(q):
    """GAUSS_PEAK exp(-GAUSS_K q), 0 <= q <= 1: eight multiply-adds, within 3e-7
    relative (see ``_gauss_coefficients``; a Taylor series squared to the 8th power,
    as before, had 7e-7)."""
    g0, g1, g2, g3, g4, g5, g6, g7, g8 = _G
    t = q - HALF32
    return g0 + t * (g1 + t * (g2 + t * (g3 + t * (g4 + t * (g5 + t * (g6 + t * (g7 + t * g8)))))))


@fast_inline
def fp_tent(q):
    qd = float(q)
    ell = math.sqrt(1.0 - qd)
    if qd <= 0.0:
        return ONE32
    return F32(ell - 0.5 * qd * math.log((1.0 + ell) / max(1.0 - ell, 1e-300)))


@fast_inline
def fp_table(q, table):
    nt = table.size - 1
    pos = math.sqrt(q) * F32(nt)
    i0 = min(int(pos), nt - 1)
    fr = pos - F32(i0)
    return table[i0] * (ONE32 - fr) + table[i0 + 1] * fr


_ERF = tuple(
    np.float32(c)
    for c in (0.0705230784, 0.0422820123, 0.0092705272, 0.0001520143, 0.0002765672, 0.0000430638)
)
_ERF_CLAMP = np.float32(6.0)


@fast_inline
def erf32(x):
    """erf(x) for float32 to 2e-6 (Abramowitz and Stegun 7.1.28, 1 - p(|x|)^-16 with p a
    degree-6 polynomial; |x| clamped at 6, where erf is 1 to float32), branch-free and
    without an exp."""
    a1, a2, a3, a4, a5, a6 = _ERF
    ax = min(abs(x), _ERF_CLAMP)
    p = ONE32 + ax * (a1 + ax * (a2 + ax * (a3 + ax * (a4 + ax * (a5 + ax * a6)))))
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    y = ONE32 - ONE32 / p
    return y if x >= ZERO32 else -y


CUT_NEAR, CUT_FAR, CUT_BOTH = 1, 2, 3  # which of the hull's depths a block cuts at
# a kernel is cut at a hull depth only where that depth is within CUT_REACH / si (about
# 5 sigma) of its centre along the ray: beyond, erf is 1 - 7e-7, and the 4e-7 of the


@intrinsic
def prefetch_row(typingctx, array, row):
    """Ask the CPU to fetch the cache line holding the start of ``array[row]`` (a 2-D
    C-contiguous array; a splat record is one line) into its caches (``llvm.prefetch``:
    read, keep): issued some iterations ahead of a random gather, so that many cache
    misses are in flight at once."""

    def codegen(context, builder, signature, args):
        aryty, rowty = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        index = [
            context.cast(builder, args[1], rowty, types.intp),
            context.get_constant(types.intp, 0),
        ]
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, index)
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [cgutils.voidptr_t, i32, i32, i32])
        fn = builder.module.declare_intrinsic("llvm.prefetch", [cgutils.voidptr_t], fnty)
        builder.call(fn, [builder.bitcast(ptr, cgutils.voidptr_t), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return types.void(array, row), codegen
