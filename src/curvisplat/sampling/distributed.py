"""Resampling on a Dask cluster (extra ``curvisplat[dask]``).

``resample(grid, scalar, client=client)`` splits the grid as the threads of one process
do: into parts that no other part can meet (blocks whose boxes, grown by twice their
largest extent, do not overlap; overlapping blocks stay in one part, so the overset rule
holds unchanged), each sampled and weighed by :func:`..poisson.sample_component` with
its own seed and structures of its own blocks only. Here each part is a Dask task that
receives only its blocks. The parts stay on the workers (:class:`DistributedSplatSet`)
until :meth:`DistributedSplatSet.gather` joins them in order, as one process does, so
the set is the one-process set whatever the number of workers. A task lost with its
worker is run again by Dask; the same arguments give the same arrays.
"""

from __future__ import annotations

import os
import uuid

from ..splatset import SplatSet


def _on_worker(sample, task):
    """``sample(task)`` (:func:`..poisson.sample_component`) on a worker, on the shipped
    kernels when the worker has not started numba yet."""
    from .. import prebuilt

    prebuilt.activate()
    return sample(task)


def _size(result) -> int:
    """The number of points of a part's result (arrays, darts)."""
    return int(result[0]["is_sphere"].shape[0])


class DistributedSplatSet:
    """A splat set resampled on a Dask cluster: one future per part of the grid, kept on
    the workers until :meth:`gather`.

    Attributes
    ----------
    futures : list of dask.distributed.Future
        Each part's arrays (points in acceptance order, weighed).
    """

    def __init__(self, client, futures: list, join, header=None, weighed: bool = True) -> None:
        self.client = client
        self.futures = futures
        self._join = join
        self._header = header
        self._header_value = None
        self.weighed = weighed  #: whether the parts carry the kernel weights

    def header(self):
        """(multi, boundary, meta) of the set, computed here from the grid once: what a
        part needs to render as part of the whole (the grid's boundary surface for the
        hull, its bounds and scalar range)."""
        if self._header_value is None:
            if self._header is None:
                raise RuntimeError("this DistributedSplatSet was made without its header")
            self._header_value = self._header()
        return self._header_value

    @property
    def n_parts(self) -> int:
        """The number of parts (tasks)."""
        return len(self.futures)

    def __repr__(self) -> str:
        done = sum(f.done() for f in self.futures)
        return f"DistributedSplatSet({self.n_parts} parts, {done} done)"

    def counts(self) -> list[int]:
        """Each part's number of points (only these numbers travel)."""
        sizes = [self.client.submit(_size, f, pure=False) for f in self.futures]
        return [int(n) for n in self.client.gather(sizes)]

    def gather(self) -> SplatSet:
        """The ordinary :class:`SplatSet`: the parts fetched and joined in order, with the
        grid's boundary, meta and hierarchical order (the one-process set)."""
        return self._join(self.client.gather(self.futures))

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the gathered set as the usual ``.npz``."""
        self.gather().save(path)


def submit_parts(client, sample, tasks: list, join, header=None, weighed: bool = True
                 ) -> DistributedSplatSet:  # fmt: skip
    """One task ``sample(task)`` per part; ``join(results)`` makes the gathered set,
    ``header()`` its (multi, boundary, meta); ``weighed``: the parts bring weights."""
    run = uuid.uuid4().hex[:12]
    futures = [
        client.submit(_on_worker, sample, task, key=f"curvisplat-part-{k}-{run}", pure=False)
        for k, task in enumerate(tasks)
    ]
    return DistributedSplatSet(client, futures, join, header, weighed)
