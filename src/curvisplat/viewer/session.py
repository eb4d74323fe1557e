"""The viewer's model: what is shown and how, independent of the web framework.

A :class:`ViewerSession` holds the splat set (and the grid it came from, when known),
a kept :class:`~curvisplat.splatting.SplatRenderer`, the transfer function, the
background, the visible blocks and the camera (:class:`.navigation.Navigator`). Every
message a client can send arrives through one of its ``set_*`` or ``handle_*`` methods,
which check it first: a bad one raises :class:`ViewerMessageError` and changes nothing.
"""

from __future__ import annotations

import io
import json
import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..errors import CurvisplatError
from ..grid import CurvilinearGrid
from ..image import to_rgb8
from ..splatset import SplatSet
from ..transfer import DEFAULT_COLORMAP, TransferFunction
from .navigation import AXIS_VIEWS, Navigator

#: the colormap presets offered (matplotlib names, and the default blue to red)
PRESETS = (
    DEFAULT_COLORMAP,
    "viridis",
    "plasma",
    "inferno",
    "magma",
    "cividis",
    "turbo",
    "coolwarm",
    "RdBu_r",
    "jet",
    "gray",
)
#: image sizes a client may ask for, pixels
MIN_SIZE, MAX_SIZE = 1, 8192
#: colour control points sampled from a preset
PRESET_SAMPLES = 12
#: the histogram behind the transfer-function editor
HISTOGRAM_BINS = 64


class ViewerMessageError(CurvisplatError):
    """A client's message is malformed: the viewer logs it and carries on."""


def _number(value: object, what: str) -> float:
    """``value`` as a finite float, or :class:`ViewerMessageError`."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ViewerMessageError(f"{what} must be a number, got {value!r:.40}")
    out = float(value)
    if not math.isfinite(out):
        raise ViewerMessageError(f"{what} must be finite, got {out}")
    return out


def check_size(width: object, height: object) -> tuple[int, int]:
    """An image size from a client: integers in :data:`MIN_SIZE` .. :data:`MAX_SIZE`."""
    out = []
    for name, v in (("width", width), ("height", height)):
        f = _number(v, f"image {name}")
        if f != int(f) or not MIN_SIZE <= f <= MAX_SIZE:
            raise ViewerMessageError(
                f"image {name} must be an integer in {MIN_SIZE} .. {MAX_SIZE}, got {v!r}"
            )
        out.append(int(f))
    return out[0], out[1]


def _points(nodes: object, width: int, what: str) -> np.ndarray:
    """Control points (K, width) from a client's list of lists, values in [0, 1] after
    the first column, sorted by the first."""
    if not isinstance(nodes, list | tuple) or not nodes:
        raise ViewerMessageError(f"{what} must be a non-empty list of points")
    rows = []
    for node in nodes:
        if isinstance(node, list | tuple) and len(node) == 2 and isinstance(node[1], list | tuple):
            node = [node[0], *node[1]]  # the editor's (x, [r, g, b])
        if not isinstance(node, list | tuple) or len(node) < width:
            raise ViewerMessageError(f"each of {what} must hold {width} numbers, got {node!r:.60}")
        rows.append([_number(v, what) for v in node[:width]])
    out = np.array(rows, dtype=np.float64)
    if np.any((out[:, 1:] < 0) | (out[:, 1:] > 1)):
        raise ViewerMessageError(f"{what}: colours and opacities must lie in [0, 1]")
    return out[np.argsort(out[:, 0], kind="stable")]


@dataclass
class FramePlan:
    """What a frame will draw: the camera (at the drawn size), the points' budget
    (None: all) and the image scale."""

    camera: Camera
    budget: int | None
    scale: float


@dataclass
class Frame:
    """One rendered frame: (H, W, 3) uint8 over the background, and what it cost."""

    rgb: np.ndarray
    ms: float
    budget: int | None  #: points drawn when coarser than the whole set, else None
    scale: float  #: image size over the view's (1: full resolution)


class ViewerSession:
    """Everything the viewer shows, and the checked ways to change it.

    Parameters
    ----------
    splats : SplatSet
    grids : list of CurvilinearGrid, optional
        The blocks the set was resampled from: with them every scalar field of the grid
        can be shown (revalued at the points, no resampling) and hidden blocks leave the
        grid's outline too.
    tf : TransferFunction, optional
        Default :meth:`TransferFunction.default`.
    background : str, default: "black"
    options : RenderOptions, optional
        As ``curvisplat render`` takes them; default its defaults.
    tf_name : str, optional
        The name of ``tf`` (a ParaView-style file's): it joins the presets, its colours
        spread over whichever field's range is shown.
    series : sequence of lists of CurvilinearGrid, optional
        The steps of a time series (each the blocks the set was resampled from, with
        that step's fields): :meth:`set_step` revalues the points for another step.
        The colours then span each field's range over every step.
    frame_budget_ms : float, default: 33
        While the view moves and a full frame with its encoding takes longer than this,
        coarser frames are drawn (the first points of the hierarchical order, then a
        smaller image).
    """

    def __init__(
        self,
        splats: SplatSet,
        grids: list[CurvilinearGrid] | None = None,
        tf: TransferFunction | None = None,
        background: str = "black",
        options=None,
        frame_budget_ms: float = 33.0,
        series=None,
        tf_name: str | None = None,
    ) -> None:
        from ..splatting import RenderOptions

        self.series = series
        self.step = 0
        self._series_ranges: dict[str, tuple[float, float]] = {}
        if series is not None:
            grids = list(series[0])
        self.grids = grids
        self.lock = threading.RLock()  # frames are drawn in a worker thread
        self.options = options or RenderOptions()
        self.frame_budget_ms = float(frame_budget_ms)
        self.navigator = Navigator(splats.bounds)
        self.background = "black"
        self.set_background(background)
        self.full_ms: float | None = None  # the last full frame's cost, ms
        self.coarse_ms: float | None = None  # the last coarse frame's cost, ms
        self.encode_ms = 0.0  # the last moving frame's encoding, ms
        self._drag_level: tuple[int | None, float] | None = None  # (budget, scale)
        self._all = splats  # every block's points, for the field in use
        self.visible = sorted({int(b) for b in np.unique(splats.blocks())})
        self.blocks = list(self.visible)
        self.field = str(splats.meta.get("scalar", "scalar"))
        self.fields = self._scalar_fields() or [self.field]
        self.presets = list(PRESETS)
        self.preset = DEFAULT_COLORMAP
        self._file_colours: dict[str, np.ndarray] = {}  # name -> (K, 4) x in [0, 1]
        if tf is not None and tf_name:
            rgb = tf.rgb_points.copy()
            span = rgb[-1, 0] - rgb[0, 0]
            if not tf.relative:
                rgb[:, 0] = (rgb[:, 0] - rgb[0, 0]) / (span if span > 0 else 1.0)
            name = tf_name if tf_name not in PRESETS else f"{tf_name} (file)"
            self._file_colours[name] = rgb
            self.presets.append(name)
            self.preset = name
        self.unit_distance: float | None = None
        self._renderer = None
        self._use(splats, tf or TransferFunction.default())

    # ------------------------------------------------------------------ data

    def _scalar_fields(self) -> list[str]:
        if not self.grids:
            return []
        g = self.grids[0]
        names = []
        for name in g.field_names():
            try:
                if g.field(name).ndim == 3:
                    names.append(name)
            except CurvisplatError:
                continue
        return names

    @property
    def splats(self) -> SplatSet:
        """The points drawn now (the visible blocks')."""
        return self._renderer.splats

    @property
    def scalar_range(self) -> tuple[float, float]:
        """The field's (lo, hi) over the whole set (of a series: over every step)."""
        if self.series is not None and len(self.series) > 1:
            if self.field not in self._series_ranges:
                per = []
                for k in range(len(self.series)):
                    v = [g.scalar(g.field_name(self.field)) for g in self.series[k]]
                    per.append((min(float(a.min()) for a in v), max(float(a.max()) for a in v)))
                lo, hi = min(r[0] for r in per), max(r[1] for r in per)
                self._series_ranges[self.field] = (lo, hi if hi > lo else lo + 1.0)
            return self._series_ranges[self.field]
        rng = self._all.meta.get("scalar_range")
        if rng:
            lo, hi = float(rng[0]), float(rng[1])
        else:
            v = self._all.values()
            lo, hi = float(np.nanmin(v)), float(np.nanmax(v))
        return (lo, hi if hi > lo else lo + 1.0)

    @property
    def diagonal(self) -> float:
        b = self._all.bounds
        return float(np.linalg.norm(b[1::2] - b[0::2])) or 1.0

    def _use(self, splats: SplatSet, tf: TransferFunction) -> None:
        """Draw ``splats`` (every block) with ``tf``, resolved on their range."""
        from ..splatting import SplatRenderer

        self._all = splats
        lo, hi = self.scalar_range
        self.tf = tf.resolve(lo, hi, self.diagonal)
        self.unit_distance = self.tf.opacity_unit_distance
        renderer = SplatRenderer(self._visible_set(), self.tf, self.options)
        with self.lock:
            self._renderer = renderer
        self.full_ms = self.coarse_ms = None

    def _visible_set(self) -> SplatSet:
        if self.visible == self.blocks:
            return self._all
        return _select_blocks(self._all, self.visible, self.grids)

    def set_field(self, name: object) -> None:
        """Show another scalar field of the grid: the points are revalued, not resampled,
        and the transfer function's preset is spread over the new range."""
        if not isinstance(name, str) or name not in self.fields:
            raise ViewerMessageError(f"unknown field {name!r:.60}; known: {', '.join(self.fields)}")
        if name == self.field:
            return
        lo, hi = self.scalar_range
        opacity = self.tf.opacity_points.copy()
        opacity[:, 0] = (opacity[:, 0] - lo) / (hi - lo)  # the opacity's shape is kept
        revalued = self._all.revalue(self.grids, name)
        self.field = name
        self._use(revalued, TransferFunction(self._preset_colours(self.preset), opacity,
                                             self.unit_distance, relative=True))  # fmt: skip

    def set_step(self, step: object) -> None:
        """Show step ``step`` of the series: the points revalued at their computational
        coordinates; the transfer function is kept (it spans the series' range)."""
        n = 0 if self.series is None else len(self.series)
        k = _number(step, "step")
        if k != int(k) or not 0 <= k < n:
            raise ViewerMessageError(f"step must be an integer in 0 .. {n - 1}, got {step!r:.40}")
        k = int(k)
        if k == self.step:
            return
        blocks = list(self.series[k])
        revalued = self._all.revalue(blocks, self.field)
        self.grids, self.step = blocks, k
        if self.visible == self.blocks:
            self._all = revalued
            with self.lock:
                self._renderer.set_values(revalued, self.tf)
        else:
            self._use(revalued, self.tf)

    # ------------------------------------------------------------------ mapping

    def _preset_colours(self, name: str) -> np.ndarray:
        """(K, 4) colour points of a preset, x as fractions of the range."""
        if name in self._file_colours:
            return self._file_colours[name].copy()
        return TransferFunction.from_colormap(name, samples=PRESET_SAMPLES).rgb_points

    def set_preset(self, name: object) -> None:
        """Colours from one of :attr:`presets` (:data:`PRESETS` and the transfer-function
        file's) over the field's range; the opacity points stay."""
        if not isinstance(name, str) or name not in self.presets:
            raise ViewerMessageError(f"unknown colormap {name!r:.60}")
        lo, hi = self.scalar_range
        rgb = self._preset_colours(name)
        rgb[:, 0] = lo + rgb[:, 0] * (hi - lo)
        self.preset = name
        self._set_tf(TransferFunction(rgb, self.tf.opacity_points, self.unit_distance))

    def set_transfer_function(self, color_nodes: object, opacity_nodes: object) -> None:
        """Colour points (x, r, g, b) and opacity points (x, a), x in the field's units,
        as the colour and opacity editor sends them."""
        rgb = _points(color_nodes, 4, "colour points")
        op = _points(opacity_nodes, 2, "opacity points")
        self._set_tf(TransferFunction(rgb, op, self.unit_distance))

    def set_unit_distance(self, value: object) -> None:
        """The opacity unit distance, world units (> 0)."""
        d = _number(value, "opacity unit distance")
        if not d > 0:
            raise ViewerMessageError(f"opacity unit distance must be > 0, got {d}")
        self.unit_distance = d
        self._set_tf(TransferFunction(self.tf.rgb_points, self.tf.opacity_points, d))

    def _set_tf(self, tf: TransferFunction) -> None:
        with self.lock:
            self.tf = tf
            self._renderer.set_transfer_function(tf)

    def set_shade(self, on: object) -> None:
        """Shade with a headlight (:class:`~curvisplat.shading.Shading`, the render
        options' model) or not; the points' gradients are taken from the grid once."""
        from dataclasses import replace

        if not isinstance(on, bool):
            raise ViewerMessageError(f"shade must be true or false, got {on!r:.40}")
        if on == self.options.shade:
            return
        if on and self._all.gradients() is None:
            if not self.grids:
                raise ViewerMessageError("shading needs the grid (this splat set has no gradients)")
            from ..sampling import with_gradients

            self._all = with_gradients(self._all, self.grids, self.field)
        self.options = replace(self.options, shade=on)
        self._use(self._all, self.tf)

    def set_background(self, name: object) -> None:
        """``"black"`` or ``"white"``."""
        if name not in ("black", "white"):
            raise ViewerMessageError(f"background must be black or white, got {name!r:.40}")
        self.background = str(name)

    def set_visible_blocks(self, blocks: object) -> None:
        """Draw only these blocks (a non-empty list of block numbers)."""
        if not isinstance(blocks, list | tuple) or not blocks:
            raise ViewerMessageError("visible blocks must be a non-empty list of block numbers")
        chosen = sorted({int(_number(b, "block number")) for b in blocks})
        if any(b not in self.blocks for b in chosen):
            raise ViewerMessageError(f"blocks {chosen} are not all among {self.blocks}")
        if chosen != self.visible:
            self.visible = chosen
            self._use(self._all, self.tf)

    def histogram(self) -> list[list[float]]:
        """The field's histogram at the points, (x, height) with heights log-scaled
        into [0, 1], for the editor's background."""
        lo, hi = self.scalar_range
        counts, edges = np.histogram(self._all.values(), bins=HISTOGRAM_BINS, range=(lo, hi))
        h = np.log1p(counts.astype(np.float64))
        h /= h.max() or 1.0
        x = 0.5 * (edges[1:] + edges[:-1])
        return np.column_stack([x, h]).tolist()

    # ------------------------------------------------------------------ camera

    def handle_view(self, name: object) -> None:
        """``"reset"`` or one of the axis views."""
        if name == "reset":
            self.navigator.reset()
        elif isinstance(name, str) and name in AXIS_VIEWS:
            self.navigator.axis_view(name)
        else:
            raise ViewerMessageError(f"unknown view {name!r:.40}")

    def set_camera(self, doc: object) -> None:
        """Take the view of a camera file's JSON object (CONTRACT.md)."""
        try:
            camera = Camera.from_dict(doc, "camera message")
        except CurvisplatError as exc:
            raise ViewerMessageError(str(exc)) from None
        self.navigator.set_camera(camera)

    def camera(self, width: int, height: int) -> Camera:
        """The view's camera at ``width`` x ``height`` pixels."""
        return self.navigator.camera(*check_size(width, height))

    # ------------------------------------------------------------------ frames

    def plan(self, width: int, height: int, interactive: bool = False) -> FramePlan:
        """What the next frame draws at ``width`` x ``height``.

        ``interactive``: the view is moving. At the first such frame of a drag the
        level is chosen for the whole drag (no flicker between levels): when the last
        full frame and its encoding took longer than the frame budget, 1/8 of the
        points (the hierarchical order's coarser level); when that too was slower, or
        the set has no hierarchical order, a half-size image as well. A still frame
        ends the drag."""
        width, height = check_size(width, height)
        if not interactive:
            self._drag_level = None
            return FramePlan(self.navigator.camera(width, height), None, 1.0)
        if self._drag_level is None:
            self._drag_level = self._moving_level()
        budget, scale = self._drag_level
        w, h = max(1, round(width * scale)), max(1, round(height * scale))
        return FramePlan(self.navigator.camera(w, h), budget, scale)

    def _moving_level(self) -> tuple[int | None, float]:
        """(budget, scale) of the frames of a drag."""
        cost = self.full_ms
        if cost is None or cost + self.encode_ms <= self.frame_budget_ms:
            return None, 1.0
        n = self.splats.n_points
        if self.splats.prefix_order() is None or n < 64:
            return None, 0.5
        if self.coarse_ms is not None and self.coarse_ms + self.encode_ms > self.frame_budget_ms:
            return n // 8, 0.5
        return n // 8, 1.0

    def draw(self, plan: FramePlan) -> Frame:
        """Render a planned frame (from any thread)."""
        with self.lock:
            t0 = time.perf_counter()
            rgba = self._renderer.render(plan.camera, budget=plan.budget)
            rgb = over_background(rgba, self.background)
            ms = 1e3 * (time.perf_counter() - t0)
        if plan.scale == 1.0:
            if plan.budget is None:
                self.full_ms = ms
            else:
                self.coarse_ms = ms
        return Frame(rgb, ms, plan.budget, plan.scale)

    def render(self, width: int, height: int, interactive: bool = False) -> Frame:
        """:meth:`plan` and :meth:`draw` a frame."""
        return self.draw(self.plan(width, height, interactive))

    def screenshot(self, width: object, height: object) -> bytes:
        """A PNG of the view rendered at ``width`` x ``height`` (not scaled)."""
        w, h = check_size(width, height)
        camera = self.navigator.camera(w, h)
        with self.lock:
            rgba = self._renderer.render(camera)
        return png_bytes(to_rgb8(rgba, self.background))

    def camera_file(self, width: object, height: object) -> str:
        """The camera file (JSON text) of the view at ``width`` x ``height``, as
        ``curvisplat render --camera`` reads it."""
        return json.dumps(self.camera(*check_size(width, height)).to_dict(), indent=1)

    def tf_file(self) -> str:
        """The transfer-function file (JSON text), as ``render --tf`` reads it."""
        return json.dumps(self.tf.to_dict(), indent=1)


def over_background(rgba: np.ndarray, background: str) -> np.ndarray:
    """Premultiplied (H, W, 4) float32 over black or white as (H, W, 3) uint8: the
    composite of :func:`curvisplat.image.to_rgb8` in float32, for frames (it may differ
    from it by one level where a value falls on a half)."""
    rgb = rgba[..., :3] * np.float32(255.0)
    if background == "white":
        rgb += np.float32(255.0) * (np.float32(1.0) - rgba[..., 3:4])
    rgb += np.float32(0.5)
    np.clip(rgb, 0.0, 255.0, out=rgb)
    return rgb.astype(np.uint8)


def png_bytes(rgb: np.ndarray, compress_level: int = 6) -> bytes:
    """(H, W, 3) uint8 as PNG bytes."""
    from PIL import Image

    out = io.BytesIO()
    Image.fromarray(rgb, "RGB").save(out, format="PNG", compress_level=compress_level)
    return out.getvalue()


def jpeg_bytes(rgb: np.ndarray, quality: int = 85) -> bytes:
    """(H, W, 3) uint8 as JPEG bytes."""
    from PIL import Image

    out = io.BytesIO()
    Image.fromarray(rgb, "RGB").save(out, format="JPEG", quality=quality)
    return out.getvalue()


def _select_blocks(splats: SplatSet, blocks: list[int], grids) -> SplatSet:
    """The points of ``blocks`` only, with the outline of those blocks when the grids
    are known (else none: the renderer then leaves kernels uncut)."""
    keep = np.isin(splats.blocks(), blocks)
    ns = splats.n_spheres
    sph, ell = keep[:ns], keep[ns:]
    arrays = {}
    for key, a in splats._arrays().items():
        if key.startswith("boundary_") or key.endswith("_prefix_rank"):
            continue
        arrays[key] = a[sph] if key.startswith("sphere_") else a[ell]
    if grids:
        from ..geometry.blocks import block_set
        from ..geometry.boundary import union_boundary

        points, quads = union_boundary(block_set([grids[b] for b in blocks]))
        arrays["boundary_points"] = points
        arrays["boundary_quads"] = quads.astype(np.int32)
    meta = {k: v for k, v in splats.meta.items() if k != "levels"}
    return SplatSet(**arrays, meta=meta)
