"""Cameras: OpenGL-style view and projection matrices, and the camera file of CONTRACT.md.

``view_matrix`` maps world to eye space (the eye looks along -z, +y is up);
``projection_matrix`` maps eye space to clip space (glOrtho or glFrustum). Pixel
(column i, row j), row 0 at the top, has its centre at NDC
``x = 2 (i + 0.5) / W - 1``, ``y = 1 - 2 (j + 0.5) / H``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import CameraError, located, read_json

#: the default view of ``curvisplat render`` and of :func:`curvisplat.render` without a
#: camera: azimuth and elevation in degrees, image size in pixels
DEFAULT_AZIMUTH = -110.0
DEFAULT_ELEVATION = 55.0
DEFAULT_SIZE = 512


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """World-to-eye matrix (4, 4) of an eye at ``eye`` looking at ``target``."""
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ np.asarray(eye, float)
    return m


def ortho(
    left: float, right: float, bottom: float, top: float, near: float, far: float
) -> np.ndarray:
    """glOrtho projection matrix (4, 4)."""
    m = np.eye(4)
    m[0, 0] = 2.0 / (right - left)
    m[1, 1] = 2.0 / (top - bottom)
    m[2, 2] = -2.0 / (far - near)
    m[0, 3] = -(right + left) / (right - left)
    m[1, 3] = -(top + bottom) / (top - bottom)
    m[2, 3] = -(far + near) / (far - near)
    return m


def frustum(
    left: float, right: float, bottom: float, top: float, near: float, far: float
) -> np.ndarray:
    """glFrustum projection matrix (4, 4)."""
    m = np.zeros((4, 4))
    m[0, 0] = 2.0 * near / (right - left)
    m[1, 1] = 2.0 * near / (top - bottom)
    m[0, 2] = (right + left) / (right - left)
    m[1, 2] = (top + bottom) / (top - bottom)
    m[2, 2] = -(far + near) / (far - near)
    m[2, 3] = -2.0 * far * near / (far - near)
    m[3, 2] = -1.0
    return m


def _check_size(width: object, height: object) -> None:
    """Raise CameraError unless both are integers in 1 .. 32768 (pixels)."""
    for name, v in (("width", width), ("height", height)):
        if not isinstance(v, int | np.integer) or isinstance(v, bool) or not 1 <= v <= 32768:
            raise CameraError(f"camera {name} must be an integer in 1 .. 32768, got {v!r}")


@dataclass(frozen=True, eq=False)
class Camera:
    """An image size with view and projection matrices.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    view_matrix : (4, 4) array
        World to eye space.
    projection_matrix : (4, 4) array
        Eye to clip space; ``[3, :] == [0, 0, 0, 1]`` means orthographic.
    """

    width: int
    height: int
    view_matrix: np.ndarray
    projection_matrix: np.ndarray

    def __post_init__(self) -> None:
        _check_size(self.width, self.height)
        for name in ("view_matrix", "projection_matrix"):
            m = np.asarray(getattr(self, name), dtype=np.float64)
            if m.shape != (4, 4) or not np.all(np.isfinite(m)):
                raise CameraError(f"camera {name} must be a finite 4 x 4 matrix")
            object.__setattr__(self, name, m)
        if abs(np.linalg.det(self.projection_matrix @ self.view_matrix)) < 1e-300:
            raise CameraError("camera matrices are singular")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    # ------------------------------------------------------------------ building

    @classmethod
    def orbit(
        cls,
        bounds: tuple[float, float, float, float, float, float] | np.ndarray,
        width: int,
        height: int,
        azimuth: float = 30.0,
        elevation: float = 20.0,
        roll: float = 0.0,
        zoom: float = 1.0,
        perspective: bool = False,
        view_angle: float = 30.0,
    ) -> Camera:
        """A camera circling the centre of a bounding box.

        Parameters
        ----------
        bounds : (xmin, xmax, ymin, ymax, zmin, zmax), (3, 2) array, or anything with
            such ``bounds`` (a grid, a pyvista grid, a splat set)
        width, height : int
            Image size in pixels.
        azimuth, elevation : float, degrees
            The eye lies in direction (cos el cos az, cos el sin az, sin el) from the
            box centre, looking at it.
        roll : float, degrees
            Rotation of the image about the view direction.
        zoom : float, default: 1
            Magnification: orthographic half-height is half the box diagonal / zoom,
            times max(1, H / W); perspective narrows the view angle by it.
        perspective : bool, default: False
        view_angle : float, degrees, default: 30
            Vertical view angle of the perspective camera at zoom 1.

        Notes
        -----
        Up is +z projected on the image plane: (-sin el cos az, -sin el sin az, cos el),
        which is its limit when looking along z.
        """
        _check_size(width, height)
        bounds = getattr(bounds, "bounds", bounds)  # a grid, a pyvista grid or a splat set
        try:
            b = np.asarray(bounds, dtype=np.float64).reshape(6)
        except (TypeError, ValueError):
            raise CameraError(f"bounds must be 6 numbers, got {bounds!r}") from None
        if not np.all(np.isfinite(b)):
            raise CameraError("bounds must be finite")
        if not zoom > 0 or not 0 < view_angle < 180:
            raise CameraError("zoom must be > 0 and view_angle in (0, 180) degrees")
        centre = np.array([b[0] + b[1], b[2] + b[3], b[4] + b[5]]) / 2
        half_diag = 0.5 * float(np.linalg.norm([b[1] - b[0], b[3] - b[2], b[5] - b[4]])) or 1.0
        az, el = np.radians(azimuth), np.radians(elevation)
        direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        up = np.array([-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)])
        if roll:
            # rotate up about the view axis (Rodrigues); positive roll turns the image
            # counter-clockwise
            axis, r = -direction, np.radians(roll)
            up = (
                up * np.cos(r)
                + np.cross(axis, up) * np.sin(r)
                + axis * (axis @ up) * (1 - np.cos(r))
            )
        aspect = width / height
        if perspective:
            tan_half = np.tan(np.radians(view_angle) / 2) / zoom
            dist = half_diag / np.sin(np.radians(view_angle) / 2)
            near = max(dist - half_diag, 1e-3 * dist)
            far = dist + half_diag
            top = near * tan_half * max(1.0, 1.0 / aspect)
            proj = frustum(-top * aspect, top * aspect, -top, top, near, far)
        else:
            dist = 2.0 * half_diag
            near, far = dist - half_diag * 1.01, dist + half_diag * 1.01
            top = half_diag / zoom * max(1.0, height / width)
            proj = ortho(-top * aspect, top * aspect, -top, top, near, far)
        eye = centre + dist * direction
        return cls(width, height, look_at(eye, centre, up), proj)

    @classmethod
    def default_view(
        cls,
        bounds: tuple[float, float, float, float, float, float] | np.ndarray,
        width: int = DEFAULT_SIZE,
        height: int = DEFAULT_SIZE,
    ) -> Camera:
        """The command line's default view of a bounding box: :meth:`orbit` at
        :data:`DEFAULT_AZIMUTH` and :data:`DEFAULT_ELEVATION`, orthographic.

        Parameters
        ----------
        bounds : (xmin, xmax, ymin, ymax, zmin, zmax), (3, 2) array, or a grid or splat set
            As ``grid.bounds`` or ``splats.bounds`` give it.
        width, height : int, default: 512
        """
        return cls.orbit(
            bounds, width, height, azimuth=DEFAULT_AZIMUTH, elevation=DEFAULT_ELEVATION
        )

    # ------------------------------------------------------------------ facts

    @property
    def perspective(self) -> bool:
        """True for a perspective (frustum) projection."""
        return not np.allclose(self.projection_matrix[3], [0.0, 0.0, 0.0, 1.0])

    @property
    def eye(self) -> np.ndarray:
        """(3,) world position of the eye (for orthographic cameras a point on the axis)."""
        return np.linalg.inv(self.view_matrix)[:3, 3]

    def with_size(self, width: int, height: int) -> Camera:
        """The same view at another image size (same matrices)."""
        return Camera(width, height, self.view_matrix, self.projection_matrix)

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Ray of every pixel per CONTRACT.md: unproject(x, y, -1) to unproject(x, y, +1).

        Returns
        -------
        origins, ends : (H, W, 3) float64
            World points on the near and the far plane.
        """
        inv = np.linalg.inv(self.projection_matrix @ self.view_matrix)
        x = 2.0 * (np.arange(self.width) + 0.5) / self.width - 1.0
        y = 1.0 - 2.0 * (np.arange(self.height) + 0.5) / self.height
        xx, yy = np.meshgrid(x, y)
        out = []
        for z in (-1.0, 1.0):
            ndc = np.stack([xx, yy, np.full_like(xx, z), np.ones_like(xx)], axis=-1)
            w = ndc @ inv.T
            out.append(w[..., :3] / w[..., 3:4])
        return out[0], out[1]

    # ------------------------------------------------------------------ files

    def to_dict(self) -> dict:
        """The camera file's JSON object."""
        return {
            "width": self.width,
            "height": self.height,
            "view_matrix": self.view_matrix.tolist(),
            "projection_matrix": self.projection_matrix.tolist(),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the camera file (JSON, atomically)."""
        from .io._atomic import atomic_open

        with atomic_open(path, "w") as fh:
            json.dump(self.to_dict(), fh, indent=1)

    @classmethod
    def from_dict(cls, doc: object, where: str = "camera") -> Camera:
        """A camera from the camera file's JSON object."""
        if not isinstance(doc, dict):
            raise CameraError(located(where, "a camera file holds one JSON object"))
        missing = [
            k for k in ("width", "height", "view_matrix", "projection_matrix") if k not in doc
        ]
        if missing:
            raise CameraError(located(where, f"camera file lacks {', '.join(missing)}"))
        try:
            view = np.array(doc["view_matrix"], dtype=np.float64)
            proj = np.array(doc["projection_matrix"], dtype=np.float64)
        except (TypeError, ValueError):
            raise CameraError(located(where, "camera matrices must be 4 x 4 numbers")) from None
        try:
            return cls(doc["width"], doc["height"], view, proj)
        except CameraError as exc:
            raise CameraError(located(where, str(exc))) from None

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Camera:
        """Read a camera file (CONTRACT.md)."""
        return cls.from_dict(read_json(path, CameraError), str(Path(path)))
