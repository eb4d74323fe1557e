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

import mmap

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
    buffer = mmap.mmap(-1, nbytes)
    if hasattr(mmap, "MADV_NOHUGEPAGE"):
        buffer.madvise(mmap.MADV_NOHUGEPAGE)
    return np.frombuffer(buffer, dtype=dtype).reshape(shape)
