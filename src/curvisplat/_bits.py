"""Bit tricks of the kernels: the lowest set bit of a mask of hits.

The kernels test a chunk of 16 candidates at once into a bit mask and then visit its
set bits. Shifting the mask one bit at a time ran a branch per slot up to the highest
hit, mispredicted about once a chunk (the weights' kernel at 128^3: 14 % of its time);
counting the trailing zeros (one ``tzcnt``) jumps from hit to hit, in the same order.
"""

from __future__ import annotations

import numpy as np

from ._jit import inline

try:  # numba's intrinsic for LLVM's cttz
    from numba.cpython.unsafe.numbers import trailing_zeros as _cttz
except ImportError:  # pragma: no cover - an older or newer numba without it
    _cttz = None

#: de Bruijn's sequence for 64 bits and the table it indexes (the fallback)
_DE_BRUIJN = np.uint64(0x03F79D71B4CB0A89)
_POSITIONS = np.array(
    [0, 1, 48, 2, 57, 49, 28, 3, 61, 58, 50, 42, 38, 29, 17, 4, 62, 55, 59, 36, 53, 51, 43,
     22, 45, 39, 33, 30, 24, 18, 12, 5, 63, 47, 56, 27, 60, 41, 37, 16, 54, 35, 52, 21, 44,
     32, 23, 11, 46, 26, 40, 15, 34, 20, 31, 10, 25, 14, 19, 9, 13, 8, 7, 6],
    dtype=np.int64,
)  # fmt: skip


@inline
def lowest_bit_table(mask) -> int:
    """:func:`lowest_bit` by de Bruijn's table (where numba lacks the intrinsic)."""
    low = np.uint64(mask & -mask)
    return _POSITIONS[(low * _DE_BRUIJN) >> np.uint64(58)]


if _cttz is not None:

    @inline
    def lowest_bit(mask) -> int:
        """The index of the lowest set bit of ``mask`` (int64, not 0)."""
        return _cttz(mask)

else:  # pragma: no cover
    lowest_bit = lowest_bit_table
