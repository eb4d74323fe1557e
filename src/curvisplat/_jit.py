"""The numba decorator flavours of every kernel module, defined once.

Every compiled function is cached on disk (``cache=True``). ``inline`` helpers are
inlined into their callers at numba's IR level, so the caller's constants fold through
them. The ``fast_`` flavours allow LLVM to reassociate floating-point arithmetic and to
assume no NaN or infinity (``fastmath``): the rasteriser's vector lanes need that; the
sampler and the ray caster, whose results must not depend on it, do not use them.
"""

from __future__ import annotations

from numba import njit

#: a serial kernel
kernel = njit(cache=True, nogil=True)
#: a kernel whose ``prange`` loops run on numba's threads
parallel_kernel = njit(cache=True, nogil=True, parallel=True)
#: a small helper inlined into its callers
inline = njit(cache=True, inline="always")
#: the rasteriser's flavours (see the module docstring)
fast_kernel = njit(cache=True, nogil=True, fastmath=True)
fast_parallel_kernel = njit(cache=True, nogil=True, parallel=True, fastmath=True)
fast_inline = njit(cache=True, inline="always", fastmath=True)

__all__ = ["fast_inline", "fast_kernel", "fast_parallel_kernel", "inline", "kernel", "parallel_kernel"]
