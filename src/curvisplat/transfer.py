"""Transfer functions: scalar to colour and extinction, ParaView-preset JSON files.

Colour c(s) and opacity a(s) are piecewise linear between control points and clamped
outside them. ``a`` is the opacity of a slab ``opacity_unit_distance`` thick, so the
extinction is ``tau(s) = -ln(1 - min(a(s), 0.9999)) / opacity_unit_distance``
(CONTRACT.md).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .errors import TransferFunctionError, located, read_json

MAX_OPACITY = 0.9999
#: the colormap name of the default transfer function (blue to red)
DEFAULT_COLORMAP = "blue-red"
#: default opacity unit distance as a fraction of the data's bounding-box diagonal
DEFAULT_UNIT_FRACTION = 1.0 / 50.0


@dataclass(frozen=True, eq=False)
class TransferFunction:
    """Scalar to colour and opacity.

    Parameters
    ----------
    rgb_points : (K, 4) array
        Rows (x, r, g, b), x increasing, colours in [0, 1].
    opacity_points : (L, 2) array
        Rows (x, a), x increasing, opacities in [0, 1].
    opacity_unit_distance : float or None
        World length over which opacity ``a`` is reached; None: 1/50 of the data's
        bounding-box diagonal, fixed at render time.
    relative : bool, default: False
        Control points' x are fractions of the data range (0 = min, 1 = max), mapped to
        the data at render time; False: absolute scalar values.
    """

    rgb_points: np.ndarray
    opacity_points: np.ndarray
    opacity_unit_distance: float | None = None
    relative: bool = False

    def __post_init__(self) -> None:
        rgb = np.asarray(self.rgb_points, dtype=np.float64)
        op = np.asarray(self.opacity_points, dtype=np.float64)
        if rgb.ndim != 2 or rgb.shape[1] != 4 or rgb.shape[0] < 1:
            raise TransferFunctionError("RGBPoints must hold (x, r, g, b) quadruples")
        if op.ndim != 2 or op.shape[1] != 2 or op.shape[0] < 1:
            raise TransferFunctionError("opacity points must hold (x, a) pairs")
        for name, arr in (("RGBPoints", rgb), ("Points", op)):
            if not np.all(np.isfinite(arr)):
                raise TransferFunctionError(f"{name} holds NaN or infinite values")
            if np.any(np.diff(arr[:, 0]) < 0):
                raise TransferFunctionError(f"{name} scalar values must not decrease")
        if np.any((rgb[:, 1:] < 0) | (rgb[:, 1:] > 1)):
            raise TransferFunctionError("RGBPoints colours must lie in [0, 1]")
        if np.any((op[:, 1] < 0) | (op[:, 1] > 1)):
            raise TransferFunctionError("opacities must lie in [0, 1]")
        d = self.opacity_unit_distance
        if d is not None and not (np.isfinite(d) and d > 0):
            raise TransferFunctionError(f"opacity_unit_distance must be > 0, got {d!r}")
        object.__setattr__(self, "rgb_points", rgb)
        object.__setattr__(self, "opacity_points", op)
        object.__setattr__(self, "opacity_unit_distance", None if d is None else float(d))

    # ------------------------------------------------------------------ building

    @classmethod
    def default(cls) -> TransferFunction:
        """Blue (low) to red (high) with a linear opacity ramp 0 to 0.5, as in the paper."""
        return cls(
            rgb_points=np.array([[0.0, 0.0, 0.0, 1.0], [1.0, 1.0, 0.0, 0.0]]),
            opacity_points=np.array([[0.0, 0.0], [1.0, 0.5]]),
            relative=True,
        )

    @classmethod
    def from_colormap(
        cls,
        name: str,
        opacity: Sequence[tuple[float, float]] | None = None,
        *,
        range: tuple[float, float] | None = None,
        opacity_unit_distance: float | None = None,
        samples: int = 64,
    ) -> TransferFunction:
        """A transfer function from a matplotlib colormap and opacity control points.

        Parameters
        ----------
        name : str
            Any matplotlib colormap name (``"viridis"``, ``"coolwarm"``, ...), or
            :data:`DEFAULT_COLORMAP` (``"blue-red"``) for the default.
        opacity : sequence of (x, a), optional
            Opacity control points, x as fractions of the range (default: a linear ramp
            0 to 0.5).
        range : (lo, hi), optional
            Scalar range the colormap spans; default the data's, at render time.
        opacity_unit_distance : float, optional
        samples : int, default: 64
            Colour control points taken from the colormap.
        """
        if not isinstance(name, str):
            raise TransferFunctionError(f"a colormap name must be a string, got {name!r}")
        if not isinstance(samples, int | np.integer) or not 2 <= samples <= 4096:
            raise TransferFunctionError(f"samples must be an integer in 2 .. 4096, got {samples!r}")
        ramp = np.linspace(0.0, 1.0, samples)
        if name == DEFAULT_COLORMAP:
            colours = np.stack([ramp, np.zeros_like(ramp), 1 - ramp], axis=1)
        else:
            try:
                import matplotlib

                cmap = matplotlib.colormaps[name]
            except KeyError:
                raise TransferFunctionError(f"unknown colormap {name!r}") from None
            colours = np.asarray(cmap(ramp))[:, :3]
        op = np.asarray(
            opacity if opacity is not None else [(0.0, 0.0), (1.0, 0.5)], dtype=np.float64
        )
        if op.ndim != 2 or op.shape[1] != 2:
            raise TransferFunctionError("opacity must be (x, a) pairs")
        rgb = np.column_stack([ramp, colours])
        tf = cls(rgb, op, opacity_unit_distance, relative=True)
        return tf if range is None else tf.resolve(*range)

    def resolve(self, lo: float, hi: float, diagonal: float | None = None) -> TransferFunction:
        """An absolute transfer function for data in [lo, hi] and a box ``diagonal``:
        relative points mapped onto the range, a missing unit distance filled in."""
        tf = self
        if self.relative:
            span = hi - lo if hi > lo else 1.0
            rgb = self.rgb_points.copy()
            op = self.opacity_points.copy()
            rgb[:, 0] = lo + rgb[:, 0] * span
            op[:, 0] = lo + op[:, 0] * span
            tf = replace(tf, rgb_points=rgb, opacity_points=op, relative=False)
        if tf.opacity_unit_distance is None:
            unit = (diagonal or 1.0) * DEFAULT_UNIT_FRACTION
            tf = replace(tf, opacity_unit_distance=unit)
        return tf

    # ------------------------------------------------------------------ evaluating

    def colour(self, s: np.ndarray) -> np.ndarray:
        """(N, 3) colour at scalar values ``s`` (N,)."""
        s = np.asarray(s, dtype=np.float64)
        x = self.rgb_points[:, 0]
        return np.stack([np.interp(s, x, self.rgb_points[:, c]) for c in (1, 2, 3)], axis=-1)

    def opacity(self, s: np.ndarray) -> np.ndarray:
        """(N,) opacity ``a`` at scalar values ``s``."""
        return np.interp(
            np.asarray(s, dtype=np.float64), self.opacity_points[:, 0], self.opacity_points[:, 1]
        )

    def extinction(self, s: np.ndarray) -> np.ndarray:
        """(N,) extinction tau in 1 / world units; needs a resolved unit distance."""
        if self.opacity_unit_distance is None:
            raise TransferFunctionError("resolve() the transfer function before evaluating tau")
        a = np.minimum(self.opacity(s), MAX_OPACITY)
        return -np.log1p(-a) / self.opacity_unit_distance

    def tables(self, lo: float, hi: float, n: int = 4096) -> tuple[np.ndarray, np.ndarray]:
        """Colour (n, 3) and extinction (n,) sampled at ``n`` even steps over [lo, hi]."""
        s = np.linspace(lo, hi, n)
        return self.colour(s), self.extinction(s)

    # ------------------------------------------------------------------ files

    def to_dict(self) -> dict:
        """The ParaView-style preset object (absolute points; resolve() relative ones)."""
        if self.relative:
            raise TransferFunctionError("resolve() a relative transfer function before saving")
        points = []
        for x, a in self.opacity_points:
            points += [float(x), float(a), 0.5, 0.0]
        doc = {
            "ColorSpace": "RGB",
            "Name": "curvisplat",
            "RGBPoints": [float(v) for v in self.rgb_points.ravel()],
            "Points": points,
        }
        if self.opacity_unit_distance is not None:
            doc["opacity_unit_distance"] = self.opacity_unit_distance
        return doc

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the preset JSON (atomically)."""
        from .io._atomic import atomic_open

        with atomic_open(path, "w") as fh:
            json.dump(self.to_dict(), fh, indent=1)

    @classmethod
    def from_dict(cls, doc: object, where: str = "transfer function") -> TransferFunction:
        """A transfer function from a ParaView preset object (or a list holding one)."""
        if isinstance(doc, list):
            if len(doc) != 1 or not isinstance(doc[0], dict):
                raise TransferFunctionError(located(where, "expected one preset object"))
            doc = doc[0]
        if not isinstance(doc, dict) or "RGBPoints" not in doc:
            raise TransferFunctionError(located(where, "a preset needs RGBPoints"))
        try:
            rgb = _numbers(doc["RGBPoints"])
            points = doc.get("Points")
            unit = doc.get("opacity_unit_distance")
            if rgb.ndim != 1 or rgb.size % 4 or rgb.size == 0:
                raise TransferFunctionError(
                    located(where, "RGBPoints length must be a multiple of 4")
                )
            rgb = rgb.reshape(-1, 4)
            if points is None:  # no opacity: a ramp 0 to 1 over the colour range
                op = np.array([[rgb[0, 0], 0.0], [rgb[-1, 0], 1.0]])
            else:
                p = _numbers(points)
                if p.ndim != 1 or p.size % 4 or p.size == 0:
                    raise TransferFunctionError(
                        located(where, "Points length must be a multiple of 4")
                    )
                op = p.reshape(-1, 4)[:, :2]
            return cls(rgb, op, None if unit is None else float(unit))
        except TransferFunctionError as exc:  # before ValueError, which it also is
            msg = str(exc)
            raise TransferFunctionError(
                msg if msg.startswith(str(where)) else located(where, msg)
            ) from None
        except (TypeError, ValueError):
            raise TransferFunctionError(located(where, "control points must be numbers")) from None

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TransferFunction:
        """Read a ParaView-style preset JSON file (CONTRACT.md)."""
        return cls.from_dict(read_json(path, TransferFunctionError), str(Path(path)))


def _numbers(value: object) -> np.ndarray:
    """A preset's list of control-point numbers as float64; ``TypeError`` for anything
    but numbers (JSON strings such as ``"0"`` included, which numpy would convert)."""
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iuf":
            raise TypeError("control points must be numbers")
    elif not isinstance(value, list | tuple) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in value
    ):
        raise TypeError("control points must be numbers")
    return np.asarray(value, dtype=np.float64)


def parse_opacity(text: str) -> list[tuple[float, float]]:
    """Opacity control points from ``"x:a,x:a,..."`` (x a fraction of the data range, a
    the opacity), as the command line's ``--opacity`` takes them.

    Raises
    ------
    TransferFunctionError
        When the text is not of that form (the points' values are checked by
        :class:`TransferFunction`).
    """
    try:
        points = [tuple(float(v) for v in pair.split(":")) for pair in text.split(",")]
    except ValueError:
        points = []
    if not points or any(len(p) != 2 for p in points):
        raise TransferFunctionError(f"--opacity must be x:a,x:a,..., got {text!r}")
    return [(p[0], p[1]) for p in points]
