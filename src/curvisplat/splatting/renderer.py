"""Rendering a splat set: the stages of a frame (the grid's hull, project, sort, bin,
rasterise, filter) driven by :class:`SplatRenderer`, and the one-shot :func:`render`.

A frame composited in k-d regions runs the project-to-rasterise stages once per pass
of a few regions, front to back (:meth:`SplatRenderer._passes`), the passes keeping
what they have composited in a state image: the work buffers of a frame (its records,
depths, sort and tile lists) then hold one pass's splats, not the whole set's.

The numba kernels of each stage live in their own module (``_hull``, ``_project``,
``_sort``, ``_bin``, ``_raster``, ``_filter``) and share the record layout of
``_layout``; they are imported on first use, so that importing curvisplat does not
start numba.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..camera import Camera
from ..errors import ParameterError, require
from ..kernels import KERNEL_CODES, tent_table
from ..splatset import SplatSet
from ..transfer import TransferFunction
from .options import RenderOptions, Timings
from .prepare import PreparedSplats, prepare, resolve_tf, splat_geometry, uncut_amplitude

FILTER_SPAN = 128  # pixels across the grid (square root of its area) for the full filter
#: splats a pass of a frame draws at most (unless one region holds more): more regions
#: than that are drawn in passes of one region or a few, so that the frame's work
#: buffers (some 100 bytes a splat) hold one pass's splats, not the set's
PASS_SPLATS = 1 << 18


def grid_hull(
    boundary: tuple[np.ndarray, np.ndarray] | None,
    camera: Camera,
    out: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
):
    """(hull, cut): per pixel, the (H, W) float32 eye depths where its ray first enters
    and last leaves the grid whose boundary surface (points (B, 3), quads (Q, 4)) is
    given, near > far where the ray misses it, and the eye depth it spends inside (a
    :class:`._raster.Hull`), and True.
    Without a boundary, or with the eye at or inside the grid, every ray counts as
    inside everywhere and ``cut`` is False (nothing is cut). ``out``: (near, far, length)
    arrays of the image's shape to reuse."""
    from ._hull import hull_depth
    from ._layout import FAR
    from ._raster import Hull

    shape = (camera.height, camera.width)
    if out is None or out[0].shape != shape:
        out = tuple(np.empty(shape, dtype=np.float32) for _ in range(3))
    near, far, length = out[0], out[1], out[2]
    if boundary is not None:
        if hull_depth(
            boundary[0],
            boundary[1],
            camera.view_matrix,
            camera.projection_matrix,
            camera.width,
            camera.height,
            camera.perspective,
            near,
            far,
            length,
        ):
            return Hull(near, far, length), True
    near.fill(-FAR)
    far.fill(FAR)
    length.fill(2 * FAR)
    return Hull(near, far, length), False


def filter_sigma(postfilter: float, live_pixels: int) -> float:
    """The image filter's standard deviation, pixels, for :attr:`RenderOptions.postfilter`
    when the grid covers ``live_pixels`` pixels: postfilter times min(1, span /
    FILTER_SPAN), the span the square root of that area; 0 where that is below 0.05 px
    (the filter's neighbour taps would be under 1e-40: nothing to do)."""
    sigma = postfilter * min(1.0, math.sqrt(live_pixels) / FILTER_SPAN)
    return sigma if sigma >= 0.05 else 0.0


def post_filter(
    image: np.ndarray,
    hull: tuple[np.ndarray, np.ndarray],
    sigma: float,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """``image`` (H, W, 4) float32 filtered by a Gaussian of ``sigma`` pixels over the
    pixels whose ray meets the grid (``hull`` = (near, far) of :func:`grid_hull`), see
    :attr:`RenderOptions.postfilter`: written into ``out`` (H, W, 4) float32, another
    array than ``image``, or a new one, and returned."""
    from . import _filter

    src = np.ascontiguousarray(image, dtype=np.float32)
    if out is None:
        out = np.empty_like(src)
    taps = _filter.filter_weights(sigma)
    _filter.post_filter(src.reshape(-1), hull[0], hull[1], taps, out.reshape(-1))
    return out


def grid_mask(boundary: tuple[np.ndarray, np.ndarray] | None, camera: Camera) -> np.ndarray:
    """(H, W) uint8: 1 where the pixel's ray meets the grid (see :func:`grid_hull`)."""
    hull, _ = grid_hull(boundary, camera)
    return (hull.near <= hull.far).astype(np.uint8)


def ray_scale(camera: Camera, on: bool):
    """The rasteriser's :class:`._raster.RayScale` for ``camera``; ``on``: normalise
    each pixel's ray (:attr:`RenderOptions.ray_normalise`)."""
    from ._raster import RayScale

    p = camera.projection_matrix
    return RayScale(
        bool(on), bool(camera.perspective), float(p[0, 0]), float(p[0, 2]), float(p[1, 1]),
        float(p[1, 2]), int(camera.width), int(camera.height),
    )  # fmt: skip


def axis_order(prepared: PreparedSplats, camera: Camera) -> np.ndarray:
    """The paper's order: the presorted list along the world axis closest to the view
    direction, walked from the eye's side."""
    view_dir = -camera.view_matrix[2, :3]  # world direction the camera looks along
    a = int(np.argmax(np.abs(view_dir)))
    return prepared.axis_orders[2 * a + (view_dir[a] <= 0)]


def shaded_colours(prep: PreparedSplats, shading, camera: Camera) -> np.ndarray:
    """(K, 3) float32 the kept splats' colours shaded for this camera's headlight: the
    direction to the eye (orthographic: the view's back axis)."""
    if camera.perspective:
        light = camera.eye[None, :] - prep.centers.astype(np.float64)
        light /= np.maximum(np.linalg.norm(light, axis=1), 1e-300)[:, None]
    else:
        back = camera.view_matrix[2, :3]
        light = back / np.linalg.norm(back)
    cosine = shading.cosines(prep.gradients, light)
    return np.ascontiguousarray(shading.shade(prep.colour, cosine), dtype=np.float32)


class SplatRenderer:
    """Renders one splat set repeatedly: any camera, and a transfer function that
    :meth:`set_transfer_function` changes without preparing the geometry again.

    Parameters
    ----------
    splats : SplatSet
    tf : TransferFunction, optional
        Default :meth:`TransferFunction.default`.
    options : RenderOptions, optional

    Examples
    --------
    >>> r = SplatRenderer(splats, TransferFunction.default())  # doctest: +SKIP
    >>> rgba = r.render(Camera.orbit(grid.bounds, 512, 512))  # doctest: +SKIP
    >>> r.set_transfer_function(TransferFunction.from_colormap("viridis"))  # doctest: +SKIP
    """

    def __init__(
        self,
        splats: SplatSet,
        tf: TransferFunction | None = None,
        options: RenderOptions | None = None,
    ) -> None:
        require(splats, SplatSet, "splats", "a SplatSet (curvisplat.resample or SplatSet.load)")
        if options is not None:
            require(options, RenderOptions, "options", "a RenderOptions")
        self.options = options or RenderOptions()
        if self.options.shade and splats.gradients() is None:
            raise ParameterError(
                "shading needs the points' gradients: curvisplat.sampling.with_gradients("
                "splats, grid)"
            )
        self.splats = splats
        self.geometry = splat_geometry(splats, self.options)
        self.timings = Timings()
        self._table32 = tent_table().astype(np.float32)
        # per-frame work buffers for the most splats one pass draws (a region's, or the
        # whole set's), kept so that frames do not pay for fresh pages
        self._pass_size = 0
        self._records = self._depth = self._sort_buffers = self._layer = None
        self._boundary = None
        self._hull = None  # the last frame's hull depth images, reused
        self._raster = None  # the last frame's image before the image filter, reused
        self._kernel_sum = None  # the kernel sum of the regions composited so far, reused
        self._bin_ranges = None  # the binning's scratch and tile lists, reused
        self._bin_room = np.empty(0, dtype=np.int32)
        self._uncut = None  # (scale, geo) of frames that cut nothing, made when needed
        self._coarse: tuple[int, SplatRenderer] | None = None  # (budget, its renderer)
        #: the k-d regions a frame is composited in, when more than one
        self.regions = self.geometry.regions
        if self.options.clip_to_grid and splats.boundary_points is not None:
            self._boundary = (
                np.ascontiguousarray(splats.boundary_points, dtype=np.float64),
                np.ascontiguousarray(splats.boundary_quads, dtype=np.int32),
            )
        self.set_transfer_function(TransferFunction.default() if tf is None else tf)

    def _coarse_renderer(self, budget: int) -> SplatRenderer:
        """The renderer of the set's first ``budget`` points (the last one is kept)."""
        if self._coarse is None or self._coarse[0] != budget:
            self._coarse = (
                budget,
                SplatRenderer(self.splats.prefix(budget), self.tf, self.options),
            )
        return self._coarse[1]

    def set_transfer_function(self, tf: TransferFunction) -> None:
        """Use ``tf`` from the next frame on: only the splats' colours, extinctions and
        which of them are visible are prepared again."""
        require(tf, TransferFunction, "tf", "a TransferFunction")
        self.tf = resolve_tf(self.splats, tf)
        if self._coarse is not None:
            self._coarse[1].set_transfer_function(self.tf)
        # normalised rays need every kernel's share of them, transparent ones too
        keep_all = self.options.ray_normalise and self._boundary is not None
        self.prepared = prepare(self.geometry, self.tf, keep_all)
        self._uncut = None

    def set_values(self, splats: SplatSet, tf: TransferFunction | None = None) -> None:
        """Draw ``splats`` from the next frame on: the same points with other values
        (:meth:`SplatSet.revalue`: a time step, another field), with ``tf`` (default the
        current transfer function). Only colours and extinctions are prepared again.

        Raises
        ------
        ParameterError
            When ``splats`` does not hold the same number of spheres and ellipsoids.
        """
        from dataclasses import replace

        require(splats, SplatSet, "splats", "a SplatSet (SplatSet.revalue of the drawn set)")
        if (splats.n_spheres, splats.n_ellipsoids) != (
            self.splats.n_spheres,
            self.splats.n_ellipsoids,
        ):
            raise ParameterError(
                "set_values needs the same points with other values (SplatSet.revalue): "
                f"{splats.n_spheres} + {splats.n_ellipsoids} splats for "
                f"{self.splats.n_spheres} + {self.splats.n_ellipsoids}"
            )
        gradients = splats.gradients() if self.options.shade else None
        if self.options.shade and gradients is None:
            raise ParameterError("shading needs the new set's gradients (with_gradients)")
        self.splats = splats
        g = self.geometry
        values = np.concatenate([splats.sphere_values, splats.ellipsoid_values])
        self.geometry = replace(
            g,
            values=g.rows(values).astype(np.float32),
            gradients=None if gradients is None else g.rows(gradients),
        )
        self._coarse = None
        self.set_transfer_function(self.tf if tf is None else tf)

    def render_raw(self, camera: Camera) -> np.ndarray:
        """(H, W, 5) float32 this set's unnormalised frame for compositing elsewhere:
        per pixel the premultiplied colour R, G, B and the transmittance T, composited
        from T = 1 (0 where the ray misses the grid) in depth order and stopped by its
        own T, and the kernel sum D (:mod:`._raster`); transparent kernels are drawn
        for their share of D wherever ray normalisation is on. The image filter is not
        applied. A region of a set composited on a cluster (:mod:`.distributed`)."""
        require(camera, Camera, "camera", "a Camera")
        return self._frame(camera, raw=True)

    def render(self, camera: Camera | None = None, budget: int | None = None) -> np.ndarray:
        """The (H, W, 4) float32 premultiplied RGBA image of CONTRACT.md; without a
        camera, :meth:`Camera.default_view` of the set's bounds.

        ``budget``: draw only the first ``budget`` points of the set's hierarchical
        order, a coarser Poisson set with its kernels grown to cover the volume
        (:meth:`SplatSet.prefix`): for a quick frame while the view moves, by default
        at the image size that level resolves, scaled up to the camera's
        (:attr:`RenderOptions.budget_resolution`). The renderer of the last budget is
        kept, so repeated frames at one budget cost only the frame. None, or at least
        the set's size: every point."""
        if camera is None:
            camera = Camera.default_view(self.splats.bounds)
        require(camera, Camera, "camera", "a Camera")
        if budget is not None:
            if isinstance(budget, bool) or not isinstance(budget, int | np.integer) or budget < 1:
                raise ParameterError(f"budget must be a positive number of points, got {budget!r}")
            if budget < self.splats.n_points:
                return self._budget_frame(camera, int(budget))
        return self._frame(camera, raw=False)

    def _budget_frame(self, camera: Camera, budget: int) -> np.ndarray:
        """A frame of the first ``budget`` points, at the size their level resolves
        (:attr:`RenderOptions.budget_resolution`)."""
        from dataclasses import replace

        from ._filter import upsample

        coarse = self._coarse_renderer(budget)
        shrink = 1.0
        if self.options.budget_resolution == "level":
            shrink = min(4.0, (self.splats.n_points / budget) ** (1.0 / 3.0))
        w = max(1, round(camera.width / shrink))
        h = max(1, round(camera.height / shrink))
        if (w, h) == (camera.width, camera.height):
            image = coarse.render(camera)
            self.timings = coarse.timings
            return image
        small = coarse.render(camera.with_size(w, h))
        t = time.perf_counter()
        image = np.empty((camera.height, camera.width, 4), dtype=np.float32)
        upsample(small, image)
        self.timings = replace(coarse.timings, upsample=time.perf_counter() - t)
        return image

    def _passes(self, camera: Camera, raw: bool) -> list[list[tuple[int, int, int, int]]]:
        """The passes of a frame: each a list of the kept rows (spheres ``s0:s1``,
        ellipsoids ``e0:e1``) of the regions it draws, front to back, as many regions
        in a row as hold at most :data:`PASS_SPLATS` splats together (or one region).
        One pass of the whole set without regions, or for a raw frame."""
        prep = self.prepared
        n = prep.centers.shape[0]
        if self.regions is None or raw:
            return [[(0, prep.n_spheres, prep.n_spheres, n)]]
        passes: list[list[tuple[int, int, int, int]]] = []
        size = 0
        for r in self.regions.front_to_back(camera):
            rows = prep.region_rows(int(r))
            m = rows[1] - rows[0] + rows[3] - rows[2]
            if m == 0:
                continue
            if not passes or size + m > PASS_SPLATS:
                passes.append([])
                size = 0
            passes[-1].append(rows)
            size += m
        return passes or [[(0, prep.n_spheres, prep.n_spheres, n)]]

    def _pass_buffers(self, size: int) -> None:
        """Work buffers for a pass of up to ``size`` splats (grown, never shrunk)."""
        from ._layout import records
        from ._sort import sort_buffers

        if size > self._pass_size or self._records is None:
            self._pass_size = size
            self._records = records(size)
            self._depth = np.empty(size, dtype=np.float32)
            self._sort_buffers = sort_buffers(size)
            self._bin_ranges = np.empty((size, 4), dtype=np.int16)  # tiles: at most 2048
            self._layer = np.empty(size, dtype=np.int32)

    def _frame(self, camera: Camera, raw: bool) -> np.ndarray:
        """The frame's stages, one pass of them per region (:meth:`_passes`): RGBA, or
        with ``raw`` the planes of :meth:`render_raw`."""
        import numba

        from . import _bin, _filter, _project, _raster, _sort

        opt, prep = self.options, self.prepared
        if opt.threads is not None:
            numba.set_num_threads(max(1, min(opt.threads, numba.config.NUMBA_NUM_THREADS)))
        width, height = camera.width, camera.height
        n = prep.centers.shape[0]
        t0 = time.perf_counter()
        hull, cut = grid_hull(self._boundary, camera, self._hull)
        self._hull = hull
        scale, geo = prep.scale, prep.geo
        if not cut and self.geometry.cuts:  # the eye inside the grid: nothing is cut
            if self._uncut is None:
                self._uncut = prep.uncut(uncut_amplitude(self.splats, self.geometry, opt))
            scale, geo = self._uncut
        colour = prep.colour if not opt.shade else shaded_colours(prep, opt.shading, camera)
        passes = self._passes(camera, raw)
        sizes = [sum(s1 - s0 + e1 - e0 for s0, s1, e0, e1 in rows) for rows in passes]
        self._pass_buffers(max(sizes))
        tiles_x = -(-width // _raster.TILE_W)
        tiles_y = -(-height // _raster.TILE_H)
        # the image filter reads the rasterised frame from a buffer kept between frames
        # and writes the returned image; every tile writes all its pixels
        sigma = 0.0
        if opt.postfilter > 0 and not raw:
            sigma = filter_sigma(opt.postfilter, _filter.live_pixels(hull.near, hull.far))
        image = np.empty((height, width, 5 if raw else 4), dtype=np.float32)
        target = image
        if sigma > 0:
            if self._raster is None or self._raster.shape != image.shape:
                self._raster = np.empty_like(image)
            target = self._raster
        # the passes of several keep what they have composited in the frame's own image
        # (R, G, B, T) and a kernel sum image (D)
        state, kernel_sum = None, None
        if len(passes) > 1:
            if self._kernel_sum is None or self._kernel_sum.shape != (height, width):
                self._kernel_sum = np.empty((height, width), dtype=np.float32)
            state, kernel_sum = target, self._kernel_sum
        rays = ray_scale(camera, opt.ray_normalise and cut)
        stages = np.zeros(4)
        pairs = 0
        t1 = time.perf_counter()
        stages[0] += t1 - t0
        for i, (rows, m) in enumerate(zip(passes, sizes, strict=True)):
            t = time.perf_counter()
            records, depth = self._records[:m], self._depth[:m]
            layer = self._layer[:m] if len(rows) > 1 else self._layer[:0]
            # the pass's rows in the arrays' order (each region's rank in ``layer``),
            # the runs of adjacent rows projected by one call
            pieces = sorted((lo, hi, rank) for rank, (s0, s1, e0, e1) in enumerate(rows)
                            for lo, hi in ((s0, s1), (e0, e1)) if hi > lo)  # fmt: skip
            at, runs = 0, []
            for lo, hi, rank in pieces:
                if layer.size:
                    layer[at : at + hi - lo] = rank
                at += hi - lo
                kind = lo < prep.n_spheres
                if runs and runs[-1][1] == lo and runs[-1][2] == kind:
                    runs[-1][1] = hi
                else:
                    runs.append([lo, hi, kind])
            at = 0
            for lo, hi, spheres in runs:
                ax = (
                    prep.axes[:0]
                    if spheres
                    else prep.axes[lo - prep.n_spheres : hi - prep.n_spheres]
                )
                _project.project(
                    prep.centers[lo:hi],
                    ax,
                    prep.radius[lo:hi],
                    scale[lo:hi],
                    geo[lo:hi],
                    colour[lo:hi],
                    hi - lo if spheres else 0,
                    camera.view_matrix,
                    camera.projection_matrix,
                    width,
                    height,
                    opt.lowpass,
                    camera.perspective,
                    records[at : at + hi - lo],
                    depth[at : at + hi - lo],
                )
                at += hi - lo
            t_sort = time.perf_counter()
            if opt.order == "axis":
                order = axis_order(prep, camera)
            else:
                b = self._sort_buffers
                buffers = _sort.SortBuffers(b.keys[:m], b.keys2[:m], b.order[:m], b.tmp[:m])
                order = _sort.radix_argsort(depth, buffers, layer)
            t_bin = time.perf_counter()
            offsets, items = _bin.bin_tiles(order, records, tiles_x, tiles_y, self._bin_ranges,
                                            self._bin_room)  # fmt: skip
            if items.size > self._bin_room.size:  # kept, with some room to grow
                self._bin_room = np.empty(items.size + items.size // 4, dtype=np.int32)
            pairs += int(items.size)
            t_raster = time.perf_counter()
            # a tile of transparent kernels alone draws nothing in a frame of one pass
            # (other passes, and other machines' for a raw frame, may need their D)
            alone = len(passes) == 1 and not (raw and opt.ray_normalise and cut)
            mode = _raster.Pass(i == 0, i == len(passes) - 1, raw, alone)
            _raster.rasterise(
                offsets, items, records, hull, width, height, tiles_x, KERNEL_CODES[opt.kernel],
                self._table32, opt.t_min, target, rays, mode, state, layer, kernel_sum,
            )  # fmt: skip
            t_end = time.perf_counter()
            stages += (t_sort - t, t_bin - t_sort, t_raster - t_bin, t_end - t_raster)
        t4 = time.perf_counter()
        if sigma > 0:
            post_filter(target, hull, sigma, out=image)
        t5 = time.perf_counter()
        self.timings = Timings(*stages, pairs, n, t5 - t4)
        return image
