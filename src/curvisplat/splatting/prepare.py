"""A splat set made ready for the renderer: its geometry once (:class:`SplatGeometry`),
its colours and extinctions per transfer function (:class:`PreparedSplats`).

A transfer function change re-prepares only the second: the values' colour and
extinction, and which splats are kept (transparent ones cost nothing per frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..kernels import mass, peak
from ..splatset import PACKING, SplatSet
from ..transfer import MAX_OPACITY, TransferFunction
from .options import RenderOptions
from .regions import KdRegions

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
    spheres (rows 0 .. n_spheres - 1) then ellipsoids, each in region-major order when
    the frame is composited in regions (:attr:`regions`): region r's spheres are rows
    ``sphere_offsets[r]:sphere_offsets[r + 1]``, its ellipsoids rows ``n_spheres +
    ellipsoid_offsets[r]`` on, so that a frame projects, sorts and draws one region at
    a time (:class:`~.renderer.SplatRenderer`)."""

    centers: np.ndarray  #: (N, 3) float32
    axes: np.ndarray  #: (N - n_spheres, 3, 3) float32 the ellipsoids' semi-axes (rows)
    radius: np.ndarray  #: (N,) float32 sphere radius, 0 for ellipsoids
    values: np.ndarray  #: (N,) float32 the scalar
    amplitude: np.ndarray  #: (N,) float32 :func:`amplitude_weights`, cut at the boundary
    n_spheres: int
    sphere_offsets: np.ndarray  #: (R + 1,) int64 each region's first sphere row
    ellipsoid_offsets: np.ndarray  #: (R + 1,) int64 its first ellipsoid, from n_spheres
    #: (N,) uint8 each point's region in the set's order, None without regions
    leaf: np.ndarray | None = None
    regions: KdRegions | None = None  #: the k-d regions of the centres, None for one
    cuts: bool = False  #: whether frames may cut kernels at the grid's boundary
    axis_orders: tuple[np.ndarray, ...] = ()  #: (N,) int32 x up, x down, y up, ... (paper)
    gradients: np.ndarray | None = None  #: (N, 3) float64 the scalar's, when shading
    shading: object = None  #: the options' :class:`~curvisplat.shading.Shading` when shading

    def rows(self, per_point: np.ndarray) -> np.ndarray:
        """An array over the set's points (N, ...), spheres first, in this geometry's
        row order."""
        if self.leaf is None:
            return per_point
        return per_point[self.order()]

    def order(self) -> np.ndarray:
        """(N,) int64 the set's point of each row (the regions' stable order of the
        spheres, then of the ellipsoids)."""
        ns = self.n_spheres
        if self.leaf is None:
            return np.arange(self.values.size)
        spheres = np.argsort(self.leaf[:ns], kind="stable")
        ellipsoids = np.argsort(self.leaf[ns:], kind="stable") + ns
        return np.concatenate([spheres, ellipsoids])


def splat_geometry(splats: SplatSet, options: RenderOptions) -> SplatGeometry:
    """:class:`SplatGeometry` of a set for these options (``order="axis"`` presorts the
    centres along the three axes; ``order="depth"`` with more than one region puts them
    in region-major order)."""
    from .regions import regions_of

    n, ns = splats.n_points, splats.n_spheres
    centers = np.empty((n, 3), dtype=_F32)
    centers[:ns] = splats.sphere_centers
    centers[ns:] = splats.ellipsoid_centers
    radius = np.zeros(n, dtype=_F32)
    radius[:ns] = splats.sphere_radii
    axes = np.ascontiguousarray(splats.ellipsoid_axes, dtype=_F32)  # spheres need none
    values = np.concatenate([splats.sphere_values, splats.ellipsoid_values]).astype(_F32)
    amplitude = amplitude_weights(splats, options).astype(_F32)
    gradients = splats.gradients() if options.shade else None
    orders: tuple[np.ndarray, ...] = ()
    if options.order == "axis":
        ups = [np.argsort(centers[:, a], kind="stable").astype(np.int32) for a in range(3)]
        orders = tuple(o for up in ups for o in (up, np.ascontiguousarray(up[::-1])))
    tree, leaf = None, None
    sphere_offsets = np.array([0, ns], dtype=np.int64)
    ellipsoid_offsets = np.array([0, n - ns], dtype=np.int64)
    if options.regions > 1 and options.order == "depth":
        tree = regions_of(centers, splats.bounds, options.regions)
        leaf = tree.leaf_of(centers).astype(np.uint8)
        counts = np.bincount(leaf[:ns], minlength=tree.n_regions)
        sphere_offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        counts = np.bincount(leaf[ns:], minlength=tree.n_regions)
        ellipsoid_offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    geometry = SplatGeometry(
        centers=centers,
        axes=axes,
        radius=radius,
        values=values,
        amplitude=amplitude,
        n_spheres=ns,
        sphere_offsets=sphere_offsets,
        ellipsoid_offsets=ellipsoid_offsets,
        leaf=leaf,
        regions=tree,
        cuts=bool(options.clip_to_grid and splats.boundary_points is not None),
        axis_orders=orders,
        gradients=gradients,
        shading=options.shading if options.shade else None,
    )
    if leaf is None:
        return geometry
    # every array into region-major rows, in place where it is the geometry's own
    # (the axes may be the set's array: a new one)
    order = geometry.order()
    centers[:] = centers[order]
    radius[:] = radius[order]
    values[:] = values[order]
    amplitude[:] = amplitude[order]
    if gradients is not None:
        gradients[:] = gradients[order]
    return replace(geometry, axes=np.ascontiguousarray(axes[order[ns:] - ns]))


def uncut_amplitude(splats: SplatSet, geometry: SplatGeometry, options: RenderOptions):
    """(N,) float32 the amplitudes of frames that cut nothing at the boundary, in the
    geometry's rows (the geometry's own where no frame cuts)."""
    if not geometry.cuts:
        return geometry.amplitude
    return geometry.rows(amplitude_weights(splats, options, cut=False)).astype(_F32)


@dataclass
class PreparedSplats:
    """The splats a transfer function leaves visible (non-zero extinction), with their
    colours and optical depths, in the geometry's layout and order (a region's kept
    spheres are rows ``sphere_offsets[r]:sphere_offsets[r + 1]``, its ellipsoids rows
    ``n_spheres + ellipsoid_offsets[r]`` on)."""

    centers: np.ndarray  # (K, 3) float32, like every array here but ``index``
    axes: np.ndarray  # (K - n_spheres, 3, 3) the kept ellipsoids' semi-axes (rows)
    radius: np.ndarray  # (K,) sphere radius, 0 for ellipsoids
    scale: np.ndarray  # (K,) optical depth per unit chord of the footprint
    colour: np.ndarray  # (K, 3)
    index: np.ndarray | None  # (K,) int64 the kept geometry rows, None when all are kept
    n_spheres: int  # the kept spheres, rows 0 .. n_spheres - 1
    geo: np.ndarray  # (K,) float32 the amplitude (``scale`` at unit extinction)
    sphere_offsets: np.ndarray  # (R + 1,) int64, see the class
    ellipsoid_offsets: np.ndarray  # (R + 1,) int64
    axis_orders: list[np.ndarray] = field(default_factory=list)  # (x up, x down, y up, ...)
    gradients: np.ndarray | None = None  # (K, 3) float64 the scalar's, when shading

    def kept(self, rows: np.ndarray) -> np.ndarray:
        """The kept rows of a geometry array (N, ...)."""
        return rows if self.index is None else np.ascontiguousarray(rows[self.index])

    def uncut(self, amplitude_uncut: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(scale, geo) (K,) float32 for frames that cut nothing at the boundary, from
        the geometry's uncut amplitudes (N,): the extinction is ``scale / geo``."""
        geo_uncut = self.kept(amplitude_uncut)
        ext = np.divide(self.scale, self.geo, out=np.zeros_like(self.scale), where=self.geo > 0)
        return (ext * geo_uncut).astype(_F32), geo_uncut

    @property
    def n_regions(self) -> int:
        return self.sphere_offsets.size - 1

    def region_rows(self, r: int) -> tuple[int, int, int, int]:
        """Region ``r``'s kept rows: spheres ``s0:s1``, ellipsoids ``e0:e1`` (absolute)."""
        ns = self.n_spheres
        so, eo = self.sphere_offsets, self.ellipsoid_offsets
        return int(so[r]), int(so[r + 1]), ns + int(eo[r]), ns + int(eo[r + 1])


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
        colour,
        scale,
        visible,
    )
    if g.shading is not None and g.gradients is not None and g.shading.gradient_opacity > 0:
        scale *= g.shading.extinction_scale(g.gradients).astype(_F32)
    every = visible_count == n or keep_all
    keep = None if every else np.nonzero(visible)[0]

    def kept(a: np.ndarray) -> np.ndarray:
        return a if keep is None else np.ascontiguousarray(a[keep])

    orders = list(g.axis_orders)
    so, eo = g.sphere_offsets, g.ellipsoid_offsets
    n_spheres = g.n_spheres
    if keep is not None:
        position = np.cumsum(visible, dtype=np.int64)  # kept rows before each row, + 1
        below = np.concatenate([[0], position])  # kept rows before row i: below[i]
        if orders:  # each presorted list, filtered, in kept positions
            orders = [(position[o[visible[o]]] - 1).astype(np.int32) for o in orders]
        n_spheres = int(below[g.n_spheres])
        so = below[so]
        eo = below[g.n_spheres + eo] - n_spheres
    return PreparedSplats(
        centers=kept(g.centers),
        axes=g.axes
        if keep is None
        else np.ascontiguousarray(g.axes[keep[keep >= g.n_spheres] - g.n_spheres]),
        radius=kept(g.radius),
        scale=kept(scale),
        colour=kept(colour),
        index=keep,
        n_spheres=n_spheres,
        geo=kept(g.amplitude),
        sphere_offsets=np.asarray(so, dtype=np.int64),
        ellipsoid_offsets=np.asarray(eo, dtype=np.int64),
        axis_orders=orders,
        gradients=None if g.gradients is None else kept(g.gradients),
    )
