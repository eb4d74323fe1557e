"""Large work arrays of which a run touches only a part: anonymous memory maps.

The sampler sizes its pools (list chunks, point rows, deferred entries) for the worst
case and uses a fraction of them. Pages of an anonymous map cost nothing until written,
and read as zeros. numpy asks the kernel for transparent huge pages on its large
allocations; for these pools that means 2 MiB zeroed (and on a fragmented machine,
compacted) for each first write, which made the first phase of a parallel sampling 20
to 50 times slower on our 2-core box and kept untouched memory resident. These maps opt
out of huge pages where the platform allows it.
"""

from __future__ import annotations

import functools
import mmap
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np


def sparse_zeros(shape: int | tuple[int, ...], dtype: np.dtype | type = np.float64) -> np.ndarray:
    """A zeroed C-contiguous array of ``shape`` and ``dtype`` in an anonymous memory map
    without transparent huge pages (module docstring); its pages are taken from the
    system when first written. Empty shapes get a plain numpy array."""
    dtype = np.dtype(dtype)
    shape = (shape,) if isinstance(shape, int | np.integer) else tuple(shape)
    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if nbytes < mmap.PAGESIZE:
        return np.zeros(shape, dtype=dtype)
    # private (where the platform has the flag): a read of a page never written maps
    # the system's zero page, which costs no memory; a shared map (mmap's default) gave
    # each such page memory of its own
    private = getattr(mmap, "MAP_PRIVATE", None)
    if private is None:
        buffer = mmap.mmap(-1, nbytes)
    else:
        buffer = mmap.mmap(-1, nbytes, flags=private | mmap.MAP_ANONYMOUS)
    if hasattr(mmap, "MADV_NOHUGEPAGE"):
        buffer.madvise(mmap.MADV_NOHUGEPAGE)
    return np.frombuffer(buffer, dtype=dtype).reshape(shape)


def release(array: np.ndarray) -> None:
    """Hand the pages of a :func:`sparse_zeros` array back to the system; the array
    stays usable, its contents afterwards unspecified (zeros on Linux), its pages taken
    again as it is written. For a pool whose contents are done with, so that a run
    holds only the part it is writing (nothing for any other array)."""
    buffer = array.base
    while isinstance(buffer, np.ndarray):
        buffer = buffer.base
    if isinstance(buffer, memoryview):
        buffer = buffer.obj
    # a private map's pages go with MADV_DONTNEED (a shared one's would only be
    # unmapped, their memory still held: that takes MADV_REMOVE)
    private = getattr(mmap, "MAP_PRIVATE", None) is not None
    advice = getattr(mmap, "MADV_DONTNEED" if private else "MADV_REMOVE", None)
    if isinstance(buffer, mmap.mmap) and advice is not None:
        buffer.madvise(advice)


def _switch() -> Callable[[bool], bool] | None:
    """numpy's (private) switch of huge pages for its allocations, where it has one."""
    try:
        from numpy._core.multiarray import _set_madvise_hugepage
    except ImportError:  # numpy 1
        try:
            from numpy.core.multiarray import _set_madvise_hugepage
        except ImportError:
            return None
    return _set_madvise_hugepage


_pages_lock = threading.Lock()
_pages_depth = 0
_pages_before = True


@contextmanager
def small_pages() -> Iterator[None]:
    """Within the block, numpy's own large allocations do not ask for transparent huge
    pages either (module docstring): the arrays a big grid's resampling writes once
    (node fields, cell boxes, the set's columns) then cost their first write and no
    compaction. Resampling a 96^3 grid took 20 % less on our box.

    numpy's switch is process-wide: it is turned off on the first entry and restored
    on the last exit of nested or concurrent blocks (counted under a lock). A numpy
    without the switch is left as it is."""
    global _pages_depth, _pages_before
    switch = _switch()
    if switch is None:
        yield
        return
    with _pages_lock:
        if _pages_depth == 0:
            _pages_before = bool(switch(False))
        _pages_depth += 1
    try:
        yield
    finally:
        with _pages_lock:
            _pages_depth -= 1
            if _pages_depth == 0:
                switch(_pages_before)


def with_small_pages(func: Callable) -> Callable:
    """``func`` run within :func:`small_pages`."""

    @functools.wraps(func)
    def wrapped(*args, **kwargs):
        with small_pages():
            return func(*args, **kwargs)

    return wrapped


@functools.cache
def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim``, where the C library is glibc."""
    import ctypes
    import ctypes.util

    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc (macOS, Windows, musl)
        return None


def trim_heap() -> None:
    """Hand the free pages of the C heap back to the system (glibc's ``malloc_trim``;
    nothing elsewhere). glibc serves arrays below a threshold that grows with the
    largest one freed (up to 32 MiB) from its heap, whose freed pages stay resident:
    at the end of a sampling of 2 M points some 50 MB of them, called here before the
    points are put in acceptance order (the sampling's peak)."""
    trim = _malloc_trim()
    if trim is not None:
        trim(0)
