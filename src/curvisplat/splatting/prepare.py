"""A splat set made ready for the renderer: its geometry once (:class:`SplatGeometry`),
its colours and extinctions per transfer function (:class:`PreparedSplats`).

A transfer function change re-prepares only the second: the values' colour and
extinction, and which splats are kept (transparent ones cost nothing per frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..kernels import mass, peak
from ..splatset import PACKING, SplatSet
from ..transfer import MAX_OPACITY, TransferFunction
from .options import RenderOptions

MIN_INSIDE = 0.05  # a kernel cut at the boundary is scaled up at most 20-fold
_F32 = np.float32  # the set's own precision, and what the projection reads fastest


def data_range(splats: SplatSet) -> tuple[float, float]:
    """The scalar range the transfer function spans by default: the grid's (recorded at
    resampling), else the splat values'."""
    rng = splats.meta.get("scalar_range")
    if rng is not None and len(rng) == 2 and np.all(np.isfinite(rng)):
        return float(rng[0]), float(rng[1])
    v = splats.values()
    return (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)


def resolve_tf(splats: SplatSet, tf: TransferFunction) -> TransferFunction:
    """``tf`` made absolute for this set's data range and size (its bounds' diagonal)."""
    box = splats.bounds
    diag = float(np.linalg.norm(box[:, 1] - box[:, 0])) or 1.0
    lo, hi = data_range(splats)
    return tf.resolve(lo, hi, diag)


def extent_volume_factors(splats: SplatSet) -> np.ndarray:
    """(N + M,) float64 product of each extent's semi-axes (its volume over 4 pi / 3):
    r^3 for a sphere, the product of the rows' lengths for an ellipsoid."""
    r = splats.sphere_radii.astype(np.float64)
    ax = splats.ellipsoid_axes.astype(np.float64)
    ell = np.sqrt(np.einsum("nab,nab->na", ax, ax).prod(axis=1))
    return np.concatenate([r * r * r, ell])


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
    ext_volume = extent_volume_factors(splats)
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
        return np.full(n, (4.0 * np.pi / 3.0) / (PACKING * mass(options.kernel)))
    return np.full(n, float(volume) / total)


@dataclass(frozen=True, eq=False)
class SplatGeometry:
    """A splat set's arrays in the renderer's layout, whatever the transfer function:
    spheres (rows 0 .. n_spheres - 1) then ellipsoids."""

    centers: np.ndarray  #: (N, 3) float32
    axes: np.ndarray  #: (N - n_spheres, 3, 3) float32 the ellipsoids' semi-axes (rows)
    radius: np.ndarray  #: (N,) float32 sphere radius, 0 for ellipsoids
    values: np.ndarray  #: (N,) float64 the scalar
    amplitude: np.ndarray  #: (N,) float64 :func:`amplitude_weights`, cut at the boundary
    amplitude_uncut: np.ndarray  #: (N,) float64 the same for frames that cut nothing
    n_spheres: int
    axis_orders: tuple[np.ndarray, ...] = ()  #: (N,) int32 x up, x down, y up, ... (paper)
    gradients: np.ndarray | None = None  #: (N, 3) float64 the scalar's, when shading
    shading: object = None  #: the options' :class:`~curvisplat.shading.Shading` when shading


def splat_geometry(splats: SplatSet, options: RenderOptions) -> SplatGeometry:
    """:class:`SplatGeometry` of a set for these options (``order="axis"`` presorts the
    centres along the three axes)."""
    n, ns = splats.n_points, splats.n_spheres
    centers = np.empty((n, 3), dtype=_F32)
    centers[:ns] = splats.sphere_centers
    centers[ns:] = splats.ellipsoid_centers
    axes = np.ascontiguousarray(splats.ellipsoid_axes, dtype=_F32)  # spheres need none
    radius = np.zeros(n, dtype=_F32)
    radius[:ns] = splats.sphere_radii
    orders: tuple[np.ndarray, ...] = ()
    if options.order == "axis":
        ups = [np.argsort(centers[:, a], kind="stable").astype(np.int32) for a in range(3)]
        orders = tuple(o for up in ups for o in (up, np.ascontiguousarray(up[::-1])))
    return SplatGeometry(
        centers=centers,
        axes=axes,
        radius=radius,
        values=splats.values(),
        amplitude=amplitude_weights(splats, options),
        amplitude_uncut=amplitude_weights(splats, options, cut=False),
        n_spheres=ns,
        axis_orders=orders,
        gradients=splats.gradients() if options.shade else None,
        shading=options.shading if options.shade else None,
    )


@dataclass
class PreparedSplats:
    """The splats a transfer function leaves visible (non-zero extinction), with their
    colours and optical depths, in the renderer's layout."""

    centers: np.ndarray  # (K, 3) float32, like every array here but ``index``
    axes: np.ndarray  # (K - n_spheres, 3, 3) the kept ellipsoids' semi-axes (rows)
    radius: np.ndarray  # (K,) sphere radius, 0 for ellipsoids
    scale: np.ndarray  # (K,) optical depth per unit chord of the footprint
    colour: np.ndarray  # (K, 3)
    index: np.ndarray  # (K,) positions in the full set (spheres then ellipsoids)
    n_spheres: int  # the kept spheres, rows 0 .. n_spheres - 1
    scale_uncut: np.ndarray  # (K,) ``scale`` for frames that cut nothing at the boundary
    geo: np.ndarray  # (K,) float32 the amplitude (``scale`` at unit extinction)
    geo_uncut: np.ndarray  # (K,) likewise for frames that cut nothing
    axis_orders: list[np.ndarray] = field(default_factory=list)  # (x up, x down, y up, ...)
    gradients: np.ndarray | None = None  # (K, 3) float64 the scalar's, when shading


def prepare(
    geometry: SplatGeometry, tf: TransferFunction, keep_all: bool = False
) -> PreparedSplats:
    """Colour, extinction and amplitude per splat for a resolved transfer function;
    transparent splats dropped (the geometry's arrays used as they are when none is),
    unless ``keep_all`` (ray normalisation needs every kernel's share of each ray)."""
    from ._shade import shade

    g = geometry
    n = g.values.size
    colour = np.empty((n, 3), dtype=_F32)
    scale = np.empty(n, dtype=_F32)
    scale_uncut = np.empty(n, dtype=_F32)
    visible = np.empty(n, dtype=np.bool_)
    visible_count = shade(
        g.values,
        np.ascontiguousarray(tf.rgb_points[:, 0]),
        np.ascontiguousarray(tf.rgb_points[:, 1:]),
        np.ascontiguousarray(tf.opacity_points[:, 0]),
        np.ascontiguousarray(tf.opacity_points[:, 1:2]),
        MAX_OPACITY,
        float(tf.opacity_unit_distance),
        g.amplitude,
        g.amplitude_uncut,
        colour,
        scale,
        scale_uncut,
        visible,
    )
    if g.shading is not None and g.gradients is not None and g.shading.gradient_opacity > 0:
        fade = g.shading.extinction_scale(g.gradients).astype(_F32)
        scale *= fade
        scale_uncut *= fade
    every = visible_count == n or keep_all
    keep = np.arange(n) if every else np.nonzero(visible)[0]

    def kept(a: np.ndarray) -> np.ndarray:
        return a if every else np.ascontiguousarray(a[keep])

    orders = list(g.axis_orders)
    if orders and not every:  # each presorted list, filtered, in kept positions
        position = np.cumsum(visible, dtype=np.int64) - 1
        orders = [position[o[visible[o]]].astype(np.int32) for o in orders]
    return PreparedSplats(
        centers=kept(g.centers),
        axes=g.axes
        if every
        else np.ascontiguousarray(g.axes[keep[keep >= g.n_spheres] - g.n_spheres]),
        radius=kept(g.radius),
        scale=kept(scale),
        colour=kept(colour),
        index=keep,
        n_spheres=int(np.count_nonzero(keep < g.n_spheres)),
        scale_uncut=kept(scale_uncut),
        geo=kept(g.amplitude.astype(_F32)),
        geo_uncut=kept(g.amplitude_uncut.astype(_F32)),
        axis_orders=orders,
        gradients=None if g.gradients is None else kept(g.gradients),
    )
