"""Arrays borrowed without a reference count, for the threads of a parallel kernel.

numba counts the references to each array it holds (its meminfo) with atomic adds. A
kernel's inlined helpers take a reference to each array they are given, and to each
array of a bundle (a named tuple) they read a field of, wherever numba cannot prove the
pair redundant: an accepted point's bookkeeping took some 60 such pairs. Two threads
that count references to the same arrays (the grid's, the points', the lists') pass
the counters' cache line to and fro: in a 216^3 sampling at 2 threads about 6 % of the
samples sat on those two instructions.

:func:`borrowed` gives the same arrays (same data, shape and strides) without a
meminfo: numba's counting skips a null one, so the threads write no shared counter. The
original arrays must outlive the borrowed ones: a parallel kernel borrows its
arguments inside its loop, and nothing borrowed may be returned or kept.
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _unshare(context, builder, ty, value):
    """``value`` of numba type ``ty`` with every array in it (through tuples) without
    its meminfo and parent."""
    if isinstance(ty, types.Array):
        src = context.make_array(ty)(context, builder, value=value)
        out = context.make_array(ty)(context, builder)
        cgutils.copy_struct(out, src)
        out.meminfo = cgutils.get_null_value(out.meminfo.type)
        out.parent = cgutils.get_null_value(out.parent.type)
        return out._getvalue()
    if isinstance(ty, types.BaseTuple):
        out = value
        for i, member in enumerate(ty):
            item = _unshare(context, builder, member, builder.extract_value(value, i))
            out = builder.insert_value(out, item, i)
        return out
    return value


@intrinsic
def borrowed(typingctx, x):
    """``x`` (an array, or a tuple or named tuple of arrays and scalars, nested or not)
    with its arrays borrowed: no reference counts (module docstring)."""

    def codegen(context, builder, signature, args):
        return _unshare(context, builder, signature.args[0], args[0])

    return x(x), codegen


__all__ = ["borrowed"]
