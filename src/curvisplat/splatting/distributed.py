"""Rendering a splat set on a Dask cluster (extra ``curvisplat[dask]``): regions drawn on
the workers, composited here.

:class:`DistributedRenderer` splits the set resampled on the cluster
(:class:`~curvisplat.sampling.DistributedSplatSet`) into the k-d tree regions of its
centres (:mod:`.regions`): the tree comes from integer histograms that each part
computes of its own points, one round a level; then each part cuts its points by region
and each region's pieces are joined on a worker, once. Per frame the camera and the
transfer function go out, and each region's raw frame (premultiplied colour,
transmittance and kernel sum, over the box of pixels it touches:
:meth:`SplatRenderer.render_raw`) comes back; splats never travel again. The client
composites them front to back in the tree's order for the camera, normalises each ray
by the summed kernel sums over the length of the whole grid's hull, and applies the
image filter: one process compositing in the same regions
(``RenderOptions(regions=R)``) does exactly this arithmetic, so the images agree to
float32 rounding. Each region's renderer is kept on its worker between frames.
"""

from __future__ import annotations

import uuid
from dataclasses import replace

import numpy as np

from ..camera import Camera
from ..errors import ParameterError, require
from ..transfer import TransferFunction
from .options import RenderOptions
from .regions import KdRegions

_KEPT_RENDERERS = 64  # per worker process
_renderers: dict[str, tuple[int, object]] = {}  # on a worker: token -> (tf version, renderer)


def _histograms(part, tree: KdRegions, level: int) -> np.ndarray:
    """A part's counts for :meth:`KdRegions.build` (on a worker)."""
    return tree.node_histograms(part[0]["centers"], level)


def _cut(part, tree: KdRegions) -> list[dict[str, np.ndarray]]:
    """A part's points cut by region, each piece in the part's order (on a worker)."""
    arrays = part[0]
    leaf = tree.leaf_of(arrays["centers"])
    pieces = []
    for r in range(tree.n_regions):
        rows = np.nonzero(leaf == r)[0]
        pieces.append({k: a[rows] for k, a in arrays.items()})
    return pieces


def _piece(pieces: list, r: int) -> dict[str, np.ndarray]:
    return pieces[r]


def _region_set(header, *pieces):
    """One region's SplatSet from its pieces in part order (on a worker): the gathered
    set's points of that region, in its order (spheres, then ellipsoids)."""
    from ..sampling.poisson import _splat_set

    multi, boundary, meta = header
    arrays = {k: np.concatenate([p[k] for p in pieces]) for k in pieces[0]}
    return _splat_set(arrays, multi, boundary, meta)


def _crop(raw: np.ndarray) -> tuple[int, int, np.ndarray]:
    """The box of pixels a region's raw frame changes (T below 1, colour or D above
    0), as (top row, left column, planes); an empty frame is a 0 x 0 box."""
    touched = (raw[..., 3] != 1.0) | np.any(raw[..., [0, 1, 2, 4]] != 0.0, axis=-1)
    touched &= raw[..., 3] != 0.0  # rays that miss the grid start at T = 0: nothing
    rows = np.nonzero(touched.any(axis=1))[0]
    if rows.size == 0:
        return 0, 0, np.zeros((0, 0, 5), dtype=np.float32)
    cols = np.nonzero(touched.any(axis=0))[0]
    y0, y1, x0, x1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    return int(y0), int(x0), np.ascontiguousarray(raw[y0:y1, x0:x1])


def _given(value):
    """The value itself, as a task's result (a future with lineage)."""
    return value


def _size(splats) -> int:
    return splats.n_points


def _render_region(region, token: str, tf: TransferFunction, version: int,
                   options: RenderOptions, camera: Camera):  # fmt: skip
    """A region's cropped raw frame (on a worker), its renderer kept under ``token``
    (``version`` numbers the transfer functions it was given)."""
    from .. import prebuilt
    from .renderer import SplatRenderer

    prebuilt.activate()
    kept = _renderers.get(token)
    if kept is None:
        while len(_renderers) >= _KEPT_RENDERERS:
            _renderers.pop(next(iter(_renderers)))
        kept = (version, SplatRenderer(region, tf, options))
    elif kept[0] != version:
        kept[1].set_transfer_function(tf)
        kept = (version, kept[1])
    _renderers[token] = kept
    return _crop(kept[1].render_raw(camera))


def _forget(prefix: str) -> int:
    """Drop the renderers kept under tokens starting with ``prefix`` (on a worker)."""
    gone = [t for t in _renderers if t.startswith(prefix)]
    for t in gone:
        del _renderers[t]
    return len(gone)


class DistributedRenderer:
    """Renders a set resampled on a Dask cluster on its workers, region by region, and
    composites the regions here; see the module.

    Parameters
    ----------
    splats : DistributedSplatSet
    tf : TransferFunction, optional
        Default :meth:`TransferFunction.default`.
    options : RenderOptions, optional
        Its ``regions`` (default 8) are the tasks of a frame. Not offered: shading, the
        paper's axis order, and kernel amplitudes from the whole set's volume (a set
        resampled without weights, or ``normalisation="mass"``).

    Attributes
    ----------
    regions : KdRegions
    region_sizes : list of int
        Points per region.
    bytes_last_frame : int
        Bytes of the regions' frames that came back for the last frame.
    """

    def __init__(self, splats, tf: TransferFunction | None = None,
                 options: RenderOptions | None = None) -> None:  # fmt: skip
        from ..sampling.distributed import DistributedSplatSet
        from .prepare import resolve_tf

        require(splats, DistributedSplatSet, "splats", "a DistributedSplatSet")
        options = options or RenderOptions()
        require(options, RenderOptions, "options", "a RenderOptions")
        if options.shade:
            raise ParameterError("shading is not offered for a set on a cluster yet")
        if options.order != "depth":
            raise ParameterError('a set on a cluster renders in order="depth" only')
        if options.normalisation == "mass" or (
            options.normalisation == "weights" and not splats.weighed
        ):
            raise ParameterError(
                "a set on a cluster needs each kernel's own amplitude: resample it with "
                'weights, or render with normalisation="paper"'
            )
        self.splats = splats
        self.client = client = splats.client
        self.options = options
        self._region_options = replace(options, regions=1, postfilter=0.0)
        header = splats.header()
        self._header = header
        _, boundary, meta = header
        bounds = np.asarray(meta["bounds"], dtype=np.float64).reshape(3, 2)
        self.bounds = bounds
        parts = splats.futures

        def histograms(tree: KdRegions, level: int) -> np.ndarray:
            counts = client.gather(
                [client.submit(_histograms, f, tree, level, pure=False) for f in parts]
            )
            return np.sum(counts, axis=0)

        self.regions = KdRegions.build(bounds, self.options.regions, histograms)
        cuts = [client.submit(_cut, f, self.regions, pure=False) for f in parts]
        # kept while the regions live: Dask rebuilds a region lost with its worker from it.
        # A task, not scattered data: the memory manager keeps one replica of scattered
        # data, which has no lineage, and a region needing it is lost with that worker
        self._header_future = header_future = client.submit(_given, header, pure=False)
        self._regions = []
        for r in range(self.regions.n_regions):
            pieces = [client.submit(_piece, c, r, pure=False) for c in cuts]
            self._regions.append(client.submit(_region_set, header_future, *pieces, pure=False))
        self.region_sizes = [int(n) for n in client.gather(
            [client.submit(_size, f, pure=False) for f in self._regions]
        )]  # fmt: skip
        del cuts
        self._token = f"curvisplat-{uuid.uuid4().hex[:12]}"
        self._boundary = None
        if self.options.clip_to_grid and boundary is not None:
            self._boundary = (
                np.ascontiguousarray(boundary[0], dtype=np.float64),
                np.ascontiguousarray(boundary[1], dtype=np.int32),
            )
        self._resolve = lambda t: resolve_tf(_Bounds(bounds, meta), t)
        self.bytes_last_frame = 0
        self._tf_version = 0
        self.set_transfer_function(TransferFunction.default() if tf is None else tf)

    def set_transfer_function(self, tf: TransferFunction) -> None:
        """Use ``tf`` from the next frame on (each worker prepares its colours again)."""
        require(tf, TransferFunction, "tf", "a TransferFunction")
        self.tf = self._resolve(tf)
        self._tf_version += 1

    def render(self, camera: Camera | None = None) -> np.ndarray:
        """The (H, W, 4) float32 premultiplied RGBA image (CONTRACT.md); without a camera,
        :meth:`Camera.default_view` of the set's bounds."""
        from . import _composite
        from .renderer import filter_sigma, grid_hull, post_filter, ray_scale

        if camera is None:
            camera = Camera.default_view(self.bounds)
        require(camera, Camera, "camera", "a Camera")
        client = self.client
        where = client.who_has(self._regions)
        frames = []
        for r, f in enumerate(self._regions):
            if self.region_sizes[r] == 0:
                frames.append(None)  # an empty region changes no pixel
                continue
            # pinned to the worker holding the region; none while a lost worker's region
            # is being rebuilt (Dask then refuses allow_other_workers)
            workers = list(where.get(f.key, ()))
            pinned = {"workers": workers, "allow_other_workers": True} if workers else {}
            frames.append(client.submit(
                _render_region, f, f"{self._token}-{r}", self.tf, self._tf_version,
                self._region_options, camera, pure=False, **pinned,
            ))  # fmt: skip
        hull, cut = grid_hull(self._boundary, camera)
        got = iter(client.gather([f for f in frames if f is not None]))
        empty = (0, 0, np.zeros((0, 0, 5), dtype=np.float32))
        results = [empty if f is None else next(got) for f in frames]
        order = self.regions.front_to_back(camera)
        boxes = np.zeros((len(order), 5), dtype=np.int64)
        offset = 0
        for k, r in enumerate(order):
            y0, x0, planes = results[r]
            boxes[k] = (y0, x0, planes.shape[0], planes.shape[1], offset)
            offset += planes.size
        flat = np.concatenate([results[r][2].ravel() for r in order] + [np.zeros(0, np.float32)])
        self.bytes_last_frame = int(flat.nbytes)
        image = np.empty((camera.height, camera.width, 4), dtype=np.float32)
        opt = self.options
        ray = ray_scale(camera, opt.ray_normalise and cut)
        _composite.composite(flat, boxes, hull, ray, np.float32(opt.t_min), image)
        if opt.postfilter > 0:
            from . import _filter

            sigma = filter_sigma(opt.postfilter, _filter.live_pixels(hull.near, hull.far))
            if sigma > 0:
                image = post_filter(image, hull, sigma)
        return image

    def close(self) -> None:
        """Let the workers drop this renderer's regions and kept renderers."""
        try:
            self.client.run(_forget, self._token)
        finally:
            self._regions = []
            self._header_future = None

    def __enter__(self) -> DistributedRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Bounds:
    """What :func:`.prepare.resolve_tf` reads of a set: its bounds and meta."""

    def __init__(self, bounds: np.ndarray, meta: dict) -> None:
        self.bounds = bounds
        self.meta = meta

    def values(self) -> np.ndarray:  # only for a set without a recorded scalar range
        return np.zeros(1)
