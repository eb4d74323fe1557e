"""How a splat set becomes an image (:class:`RenderOptions`) and where a frame's time
went (:class:`Timings`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..kernels import KERNELS
from ..shading import Shading

ORDERS = ("depth", "axis")
BUDGET_RESOLUTIONS = ("level", "full")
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
        (:func:`curvisplat.sampling.kernel_weights`; falls back to ``"mass"`` for a set
        without weights); ``"mass"`` one factor for the whole set so that its kernels hold the
        volume they cover; ``"paper"`` the footprint times the thickness (table value 1
        at the centre times the chord).
    lowpass : float, default: 1.0
        Screen-space low-pass filter (EWA-style antialiasing; 0 turns it off): pixels^2
        added to every projected extent's squared semi-axes, which for the Gaussian
        kernel (sigma 0.5 of the extent) adds a Gaussian of variance lowpass / 4 px^2.
        4.0 is EWA's unit-variance filter: smoother, and slower, as the many sub-pixel
        splats grow.
    postfilter : float, default: 0.0
        Standard deviation, in pixels, of a Gaussian filter applied to the image over
        the pixels whose ray meets the grid (normalised there, so the silhouette stays
        sharp and nothing bleeds outside; 0 turns it off). It suppresses the finest part
        of the splats' reconstruction ripple; with ``ray_normalise`` there is little
        left to suppress and it blurs more than it smooths, so it is off by default
        (0.6 suits ``ray_normalise=False``). At full strength once the grid covers
        ``FILTER_SPAN`` x ``FILTER_SPAN`` pixels, proportionally weaker below (in so small
        an image the data has detail at the pixel scale, which the filter would blur).
    t_min : float, default: 1e-4
        A pixel stops compositing once its transmittance is below this.
    ray_normalise : bool, default: True
        Scale each pixel's optical depths so that its kernels sum to one along its ray:
        by L / D, L the length of the ray inside the grid and D what the kernels give it
        at unit extinction (in [0.25, 4]). The kernels of irregular points overlap
        unevenly, a grain at the scale of the kernels along every ray and a seam at the
        grid's boundary; this takes it out (the colour as if the ray had one colour, so
        premultiplied colour times (1 - T^s) / (1 - T)). Needs the cut at the grid's
        boundary (``clip_to_grid`` and a set with its boundary surface); every kernel is
        then drawn, transparent ones too (they take their share of the ray).
    clip_to_grid : bool, default: True
        Optical depth is zero outside the grid: with the boundary surface a resampled
        set carries, leave empty every pixel whose ray misses the grid, and keep of each
        kernel only the part of its Gaussian along the pixel's ray between the depths
        where the ray enters and last leaves the grid (kernels near the boundary
        otherwise spill past it), the kernel scaled by the fraction of its mass inside
        the grid (:func:`curvisplat.sampling.kernel_weights`). No effect for a set without a
        boundary, or when the eye is at or inside the grid.
    threads : int or None, default: None
        numba threads (None: all).
    shade : bool, default: False
        Shade each splat with :attr:`shading` (Blinn-Phong with a headlight, the
        scalar's gradient as the normal: :mod:`curvisplat.shading`). The set needs its
        gradients (:func:`curvisplat.sampling.with_gradients`).
    shading : Shading, default: Shading()
        The model's weights, used when ``shade``.
    regions : int, default: 8
        Composite the frame in this many k-d tree regions of the centres (a power of
        two from 1 to 256, :mod:`curvisplat.splatting.regions`): each region's splats
        in depth order and from full transmittance, the regions front to back, in the
        tree's order for the view. A set on a Dask cluster is drawn so, one region per
        task, and one process draws the same regions alike, so both give the same image
        for the same options. ``order="axis"`` has none (the paper's one list per
        axis). 1: one depth order for the whole set (it differs from 8
        regions only near the split planes, by up to about 1 %, and is 5-10 %
        faster). A big set is drawn a region or a few at a time, the regions
        composited so far kept in an image, so that the frame's work buffers hold one
        region's splats (:data:`~curvisplat.splatting.renderer.PASS_SPLATS`): with
        one region they hold the whole set's.
    budget_resolution : {"level", "full"}, default: "level"
        The image size of a frame drawn at a budget (:meth:`SplatRenderer.render`):
        ``"level"`` the size the coarser level resolves, the camera's divided by its
        kernels' growth (N / budget)^(1/3) (at most 4), then scaled up to the camera's
        size (bilinear, premultiplied): a budget of 1/8 draws a quarter of the pixels,
        its kernels being twice as wide, for a quick frame while the view moves;
        ``"full"`` the camera's size.
    """

    kernel: str = "gaussian"
    order: str = "depth"
    normalisation: str = "weights"
    lowpass: float = 1.0
    postfilter: float = 0.0
    t_min: float = 1e-4
    ray_normalise: bool = True
    clip_to_grid: bool = True
    threads: int | None = None
    shade: bool = False
    shading: Shading = field(default_factory=Shading)
    regions: int = 8
    budget_resolution: str = "level"

    def __post_init__(self) -> None:
        from .regions import check_regions

        check_regions(self.regions)
        if self.kernel not in KERNELS:
            raise ParameterError(f"kernel must be one of {', '.join(KERNELS)}, got {self.kernel!r}")
        for name, value, allowed in (
            ("order", self.order, ORDERS),
            ("normalisation", self.normalisation, NORMALISATIONS),
            ("budget_resolution", self.budget_resolution, BUDGET_RESOLUTIONS),
        ):
            if value not in allowed:
                raise ParameterError(f"{name} must be one of {', '.join(allowed)}, got {value!r}")
        for name, value, lo, hi in (
            ("lowpass", self.lowpass, 0.0, 64.0),
            ("postfilter", self.postfilter, 0.0, 8.0),
            ("t_min", self.t_min, 0.0, 0.999),
        ):
            if not isinstance(value, int | float | np.number) or not lo <= value <= hi:
                raise ParameterError(f"{name} must be a number in {lo:g} .. {hi:g}, got {value!r}")
        if not isinstance(self.shading, Shading):
            raise ParameterError(f"shading must be a Shading, got {self.shading!r:.60}")
        for name in ("ray_normalise", "clip_to_grid", "shade"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise ParameterError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if self.threads is not None and (
            not isinstance(self.threads, int | np.integer) or self.threads < 1
        ):
            raise ParameterError(
                f"threads must be a positive integer or None, got {self.threads!r}"
            )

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
            ray_normalise=False,
            clip_to_grid=False,
            regions=1,
        )


@dataclass
class Timings:
    """Seconds spent in each stage of the last frame (``project`` includes the grid's
    hull depths; ``upsample``: scaling a budget frame up to the camera's size)."""

    project: float = 0.0
    sort: float = 0.0
    bin: float = 0.0
    rasterise: float = 0.0
    pairs: int = 0
    visible: int = 0
    filter: float = 0.0
    upsample: float = 0.0

    @property
    def total(self) -> float:
        return self.project + self.sort + self.bin + self.rasterise + self.filter + self.upsample
