"""Rendering a SplatSet: options, splat preparation, and the tiled renderer."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..camera import Camera
from ..errors import CurvisplatError
from ..splatset import SplatSet
from ..transfer import TransferFunction
from . import _kernels as k
from .footprint import KERNEL_CODES, KERNELS, mass, peak, tent_table

ORDERS = ("depth", "axis")
MIN_INSIDE = 0.05  # a kernel cut at the boundary is scaled up at most 20-fold
NORMALISATIONS = ("mass", "paper", "weights")


@dataclass(frozen=True)
class RenderOptions:
    """How a splat set becomes an image.

    Parameters
    ----------
    kernel : {"gaussian", "tent", "tent-table"}, default: "gaussian"
        Reconstruction kernel (:mod:`curvisplat.splatting.footprint`).
    order : {"depth", "axis"}, default: "depth"
        Exact per-view depth sort of the centres, or the paper's three presorted axis
        lists (the one closest to the view axis, walked front to back).
    normalisation : {"weights", "mass", "paper"}, default: "weights"
        Kernel amplitude: ``"weights"`` each kernel holds the volume its point owns
        (:meth:`SplatSet.with_weights`; falls back to ``"mass"`` for a set without
        weights); ``"mass"`` one factor for the whole set so that its kernels hold the
        volume they cover; ``"paper"`` the footprint times the thickness (table value 1
        at the centre times the chord).
    lowpass : float, default: 1.0
        Screen-space low-pass filter (EWA-style antialiasing; 0 turns it off): pixels^2
        added to every projected extent's squared semi-axes, which for the Gaussian
        kernel (sigma 0.5 of the extent) adds a Gaussian of variance lowpass / 4 px^2.
        4.0 is EWA's unit-variance filter: on the blunt fin at 256 x 256 it gives every
        benchmark view SSIM >= 0.99 (45.6 dB mean, against 45.2 at 1.0) but makes frames
        25-30 % longer at 300-512 px, as the many sub-pixel splats grow.
    postfilter : float, default: 0.6
        Standard deviation, in pixels, of a Gaussian filter applied to the image over
        the pixels whose ray meets the grid (normalised there, so the silhouette stays
        sharp and nothing bleeds outside; 0 turns it off). It suppresses the finest part
        of the splats' reconstruction ripple. At full strength once the grid covers
        ``FILTER_SPAN`` x ``FILTER_SPAN`` pixels, proportionally weaker below (in so small
        an image the data has detail at the pixel scale, which the filter would blur).
        On the blunt fin at 256 x 256 it lifts the benchmark views from 45.2 to 45.7 dB
        and the worst view's SSIM from 0.9886 to 0.9908, for 0.2-0.4 ms at 300 x 300; the
        sheared shell with its sharp front gains too (51.33 -> 51.45 dB).
    t_min : float, default: 1e-4
        A pixel stops compositing once its transmittance is below this.
    clip_to_grid : bool, default: True
        Optical depth is zero outside the grid: with the boundary surface a resampled
        set carries, leave empty every pixel whose ray misses the grid, and keep of each
        kernel only the part of its Gaussian along the pixel's ray between the depths
        where the ray enters and last leaves the grid (kernels near the boundary
        otherwise spill past it), the kernel scaled by the fraction of its mass inside
        the grid (:meth:`SplatSet.with_weights`). No effect for a set without a
        boundary, or when the eye is at or inside the grid.
    threads : int or None, default: None
        numba threads (None: all).
    """

    kernel: str = "gaussian"
    order: str = "depth"
    normalisation: str = "weights"
    lowpass: float = 1.0
    postfilter: float = 0.6
    t_min: float = 1e-4
    clip_to_grid: bool = True
    threads: int | None = None

    def __post_init__(self) -> None:
        if self.kernel not in KERNELS:
            raise CurvisplatError(f"kernel must be one of {KERNELS}, got {self.kernel!r}")
        if self.order not in ORDERS:
            raise CurvisplatError(f"order must be one of {ORDERS}, got {self.order!r}")
        if self.normalisation not in NORMALISATIONS:
            raise CurvisplatError(f"normalisation must be one of {NORMALISATIONS}")
        if not self.lowpass >= 0 or not 0 <= self.t_min < 1:
            raise CurvisplatError("lowpass must be >= 0 and t_min in [0, 1)")
        if not 0 <= self.postfilter <= 8:
            raise CurvisplatError(f"postfilter must be in 0 .. 8 pixels, got {self.postfilter!r}")

    @classmethod
    def paper(cls) -> RenderOptions:
        """The paper's method: tent table, thickness scaling, axis-list order, no
        normalisation, no low-pass or image filter, no cutting at the grid's boundary."""
        return cls(
            kernel="tent-table",
            order="axis",
            normalisation="paper",
            lowpass=0.0,
            postfilter=0.0,
            clip_to_grid=False,
        )


@dataclass
class Timings:
    """Seconds spent in each stage of the last frame (``project`` includes the grid's
    hull depths)."""

    project: float = 0.0
    sort: float = 0.0
    bin: float = 0.0
    rasterise: float = 0.0
    pairs: int = 0
    visible: int = 0
    filter: float = 0.0

    @property
    def total(self) -> float:
        return self.project + self.sort + self.bin + self.rasterise + self.filter


@dataclass
class PreparedSplats:
    """A splat set's arrays in the renderer's layout, for one transfer function.

    Only splats with non-zero extinction are kept (transparent ones cost nothing).
    """

    centers: np.ndarray  # (N, 3) float32, like every array here but ``index``
    axes: np.ndarray  # (N, 3, 3)
    radius: np.ndarray  # (N,) sphere radius, 0 for ellipsoids
    scale: np.ndarray  # (N,) optical depth per unit chord of the footprint
    colour: np.ndarray  # (N, 3)
    index: np.ndarray  # (N,) positions in the full set (spheres then ellipsoids)
    n_spheres: int  # the kept spheres, rows 0 .. n_spheres - 1
    scale_uncut: np.ndarray  # (N,) ``scale`` for frames that cut nothing at the boundary
    axis_orders: list[np.ndarray] = field(default_factory=list)  # (x up, x down, y up, ...)


def data_range(splats: SplatSet) -> tuple[float, float]:
    """The scalar range the transfer function spans by default: the grid's (recorded at
    resampling), else the splat values'."""
    rng = splats.meta.get("scalar_range")
    if rng is not None and len(rng) == 2 and np.all(np.isfinite(rng)):
        return float(rng[0]), float(rng[1])
    v = splats.values()
    return (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)


def resolve_tf(splats: SplatSet, tf: TransferFunction) -> TransferFunction:
    """``tf`` made absolute for this set's data range and size."""
    c = splats.centers()
    diag = float(np.linalg.norm(np.ptp(c, axis=0))) if c.shape[0] > 1 else 1.0
    lo, hi = data_range(splats)
    return tf.resolve(lo, hi, diag)


def amplitude_weights(
    splats: SplatSet, options: RenderOptions, cut: bool | None = None
) -> np.ndarray:
    """Per-splat kernel amplitude (N + M,), footprint units: optical depth of a chord
    through the centre is ``tau * weight * half_chord * F(0)``. ``cut``: the kernels
    are cut at the grid's boundary this frame (default: whenever the options and the
    set allow it), so each is scaled by the share of its mass inside the grid."""
    n = splats.n_points
    if options.normalisation == "paper":
        # footprint = table value (F(0) = 1) times the thickness (the full chord)
        return np.full(n, 2.0 / peak(options.kernel))
    ax = splats.axes()
    ext_volume = np.abs(np.linalg.det(ax))  # product of semi-axes
    inside = splats.inside_fractions()
    if cut is None:
        cut = options.clip_to_grid and splats.boundary_points is not None
    if cut and inside is not None:
        # kernels are cut at the grid's boundary: what is left must hold the volume
        ext_volume = ext_volume * np.maximum(inside, MIN_INSIDE)
    if options.normalisation == "weights":
        w = splats.weights()
        if w is not None:  # each kernel holds the volume its point owns
            return w / (ext_volume * mass(options.kernel))
    volume = splats.meta.get("volume")
    total = float(ext_volume.sum()) * mass(options.kernel)
    if volume is None or total <= 0:
        # without a recorded volume assume the packing of maximal sampling
        from ..sampling.poisson import PACKING

        return np.full(n, (4.0 * np.pi / 3.0) / (PACKING * mass(options.kernel)))
    return np.full(n, float(volume) / total)


def prepare(splats: SplatSet, tf: TransferFunction, options: RenderOptions) -> PreparedSplats:
    """Colour, extinction and amplitude per splat; transparent splats dropped."""
    tf = resolve_tf(splats, tf)
    values = splats.values()
    tau = tf.extinction(values)
    keep = np.nonzero(tau > 0)[0]
    weight = amplitude_weights(splats, options)
    uncut = amplitude_weights(splats, options, cut=False)
    f32 = np.float32  # the set's own precision, and what the projection reads fastest
    prepared = PreparedSplats(
        centers=np.ascontiguousarray(splats.centers()[keep], dtype=f32),
        axes=np.ascontiguousarray(splats.axes()[keep], dtype=f32),
        radius=np.ascontiguousarray(
            np.concatenate([splats.sphere_radii, np.zeros(splats.n_ellipsoids)])[keep], dtype=f32
        ),
        scale=np.ascontiguousarray((tau * weight)[keep], dtype=f32),
        colour=np.ascontiguousarray(tf.colour(values[keep]), dtype=f32),
        index=keep,
        n_spheres=int(np.count_nonzero(keep < splats.n_spheres)),
        scale_uncut=np.ascontiguousarray((tau * uncut)[keep], dtype=f32),
    )
    if options.order == "axis":
        for a in range(3):  # each axis walked both ways
            up = np.argsort(prepared.centers[:, a], kind="stable").astype(np.int32)
            prepared.axis_orders += [up, np.ascontiguousarray(up[::-1])]
    return prepared


def grid_hull(
    boundary: tuple[np.ndarray, np.ndarray] | None,
    camera: Camera,
    out: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """(near, far, cut): per pixel, (H, W) float32 eye depths where its ray first enters
    and last leaves the grid whose boundary surface (points (B, 3), quads (Q, 4)) is
    given, near > far where the ray misses it, and True. Without a boundary, or with the
    eye at or inside the grid, every ray counts as inside everywhere and ``cut`` is
    False (nothing is cut). ``out``: (near, far) arrays of the image's shape to reuse."""
    shape = (camera.height, camera.width)
    if out is None or out[0].shape != shape:
        out = (np.empty(shape, dtype=np.float32), np.empty(shape, dtype=np.float32))
    near, far = out
    if boundary is not None and k.hull_depth(
        boundary[0],
        boundary[1],
        camera.view_matrix,
        camera.projection_matrix,
        camera.width,
        camera.height,
        camera.perspective,
        near,
        far,
    ):
        return near, far, True
    near.fill(-k.FAR)
    far.fill(k.FAR)
    return near, far, False


FILTER_SPAN = 128  # pixels across the grid (square root of its area) for the full filter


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
    src = np.ascontiguousarray(image, dtype=np.float32)
    if out is None:
        out = np.empty_like(src)
    k.post_filter(src.reshape(-1), hull[0], hull[1], k.filter_weights(sigma), out.reshape(-1))
    return out


def grid_mask(boundary: tuple[np.ndarray, np.ndarray] | None, camera: Camera) -> np.ndarray:
    """(H, W) uint8: 1 where the pixel's ray meets the grid (see :func:`grid_hull`)."""
    near, far, _ = grid_hull(boundary, camera)
    return (near <= far).astype(np.uint8)


def _axis_order(prepared: PreparedSplats, camera: Camera) -> np.ndarray:
    """The paper's order: the presorted list along the world axis closest to the view
    direction, walked from the eye's side."""
    view_dir = -camera.view_matrix[2, :3]  # world direction the camera looks along
    a = int(np.argmax(np.abs(view_dir)))
    return prepared.axis_orders[2 * a + (view_dir[a] <= 0)]


class SplatRenderer:
    """Renders one splat set repeatedly (the transfer function fixed, any camera).

    Examples
    --------
    >>> r = SplatRenderer(splats, TransferFunction.default())  # doctest: +SKIP
    >>> rgba = r.render(Camera.orbit(grid.bounds, 512, 512))  # doctest: +SKIP
    """

    def __init__(
        self, splats: SplatSet, tf: TransferFunction, options: RenderOptions | None = None
    ) -> None:
        options = options or RenderOptions()
        self.options = options
        self.tf = resolve_tf(splats, tf)
        self.prepared = prepare(splats, self.tf, options)
        self.timings = Timings()
        self._table32 = tent_table().astype(np.float32)
        n = self.prepared.centers.shape[0]
        # per-frame work buffers, kept so that frames do not pay for fresh pages
        self._records = k.records(n)
        self._depth = np.empty(n, dtype=np.float32)
        self._sort_buffers = k.sort_buffers(n)
        self._boundary = None
        self._hull = None  # the last frame's hull depth images, reused
        self._raster = None  # the last frame's image before the image filter, reused
        if options.clip_to_grid and splats.boundary_points is not None:
            self._boundary = (
                np.ascontiguousarray(splats.boundary_points, dtype=np.float64),
                np.ascontiguousarray(splats.boundary_quads, dtype=np.int32),
            )

    def render(self, camera: Camera) -> np.ndarray:
        """The (H, W, 4) float32 premultiplied RGBA image of CONTRACT.md."""
        import numba

        opt, prep = self.options, self.prepared
        if opt.threads is not None:
            numba.set_num_threads(max(1, min(opt.threads, numba.config.NUMBA_NUM_THREADS)))
        width, height = camera.width, camera.height
        n = prep.centers.shape[0]
        t0 = time.perf_counter()
        near, far, cut = grid_hull(self._boundary, camera, self._hull)
        self._hull = (near, far)
        scale = prep.scale if cut else prep.scale_uncut
        records, depth = self._records, self._depth
        k.project(
            prep.centers,
            prep.axes,
            prep.radius,
            scale,
            prep.colour,
            prep.n_spheres,
            camera.view_matrix,
            camera.projection_matrix,
            width,
            height,
            opt.lowpass,
            camera.perspective,
            records,
            depth,
        )
        t1 = time.perf_counter()
        order = (
            _axis_order(prep, camera)
            if opt.order == "axis"
            else k.radix_argsort(depth, self._sort_buffers)
        )
        t2 = time.perf_counter()
        tiles_x = -(-width // k.TILE_W)
        tiles_y = -(-height // k.TILE_H)
        offsets, items = k.bin_tiles(order, records, tiles_x, tiles_y)
        t3 = time.perf_counter()
        # the image filter reads the rasterised frame from a buffer kept between frames
        # and writes the returned image; every tile writes all its pixels
        sigma = 0.0
        if opt.postfilter > 0:
            sigma = filter_sigma(opt.postfilter, k.live_pixels(near, far))
        image = np.empty((height, width, 4), dtype=np.float32)
        target = image
        if sigma > 0:
            if self._raster is None or self._raster.shape != image.shape:
                self._raster = np.empty_like(image)
            target = self._raster
        k.rasterise(
            offsets,
            items,
            records,
            self._hull,
            width,
            height,
            tiles_x,
            KERNEL_CODES[opt.kernel],
            self._table32,
            opt.t_min,
            target,
        )
        t4 = time.perf_counter()
        if sigma > 0:
            post_filter(target, self._hull, sigma, out=image)
        t5 = time.perf_counter()
        self.timings = Timings(t1 - t0, t2 - t1, t3 - t2, t4 - t3, int(items.size), n, t5 - t4)
        return image


def render(
    splats: SplatSet,
    camera: Camera,
    tf: TransferFunction | None = None,
    options: RenderOptions | None = None,
) -> np.ndarray:
    """Render a splat set: (H, W, 4) float32 premultiplied RGBA (CONTRACT.md).

    Parameters
    ----------
    splats : SplatSet
    camera : Camera
    tf : TransferFunction, optional
        Default :meth:`TransferFunction.default` (blue to red, linear opacity ramp).
    options : RenderOptions, optional

    Returns
    -------
    (H, W, 4) float32
        Colour premultiplied by alpha, and alpha = 1 - transmittance.
    """
    return SplatRenderer(
        splats, tf or TransferFunction.default(), options or RenderOptions()
    ).render(camera)
