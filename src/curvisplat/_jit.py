"""The numba decorator flavours of every kernel module, defined once.

Every compiled function is cached on disk (``cache=True``). ``inline`` helpers are
inlined into their callers at numba's IR level, so the caller's constants fold through
them. The ``fast_`` flavours allow LLVM to reassociate floating-point arithmetic and to
assume no NaN or infinity (``fastmath``): the rasteriser's vector lanes need that; the
sampler and the ray caster, whose results must not depend on it, do not use them.

numba checks a cached kernel against its own module file only; every kernel defined here
is also watched for changes in the modules it imports (:func:`._numba_cache.watch`).
"""

from __future__ import annotations

from collections.abc import Callable

from numba import njit

from . import _numba_cache


def _flavour(**flags: object) -> Callable:
    decorate = njit(cache=True, **flags)

    def define(func: Callable) -> Callable:
        dispatcher = decorate(func)
        _numba_cache.watch(dispatcher)
        return dispatcher

    return define


#: a serial kernel
kernel = _flavour(nogil=True)
#: a kernel whose ``prange`` loops run on numba's threads
parallel_kernel = _flavour(nogil=True, parallel=True)
#: a small helper inlined into its callers
inline = _flavour(inline="always")
#: the rasteriser's flavours (see the module docstring)
fast_kernel = _flavour(nogil=True, fastmath=True)
fast_parallel_kernel = _flavour(nogil=True, parallel=True, fastmath=True)
fast_inline = _flavour(inline="always", fastmath=True)

__all__ = [
    "fast_inline",
    "fast_kernel",
    "fast_parallel_kernel",
    "inline",
    "kernel",
    "parallel_kernel",
]
