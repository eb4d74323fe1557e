"""Camera navigation for the viewer: orbit, pan and zoom about a bounding box, and the
axis views. Plain numpy; the viewer turns mouse events into these calls.

The view is a frame (right ``s``, up ``u``, back ``b``: the eye lies at ``centre + distance
b``), a zoom and a projection. :meth:`Navigator.camera` builds the CONTRACT.md camera at
any image size, with near and far planes fitted to the box, so that every view sees all
of the data in depth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera import DEFAULT_AZIMUTH, DEFAULT_ELEVATION, Camera, frustum, look_at, ortho
from ..errors import CameraError

#: degrees of orbit per image height of drag
ORBIT_DEGREES = 180.0
#: zoom factor per wheel step
WHEEL_FACTOR = 1.1
#: zoom by exp(ZOOM_RATE * drag / height) for a right-drag
ZOOM_RATE = 2.0
#: the named views: eye direction from the centre, and the image's up
AXIS_VIEWS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "+x": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "-x": ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "+y": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "-y": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    "+z": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "-z": ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
    "iso": ((1.0, 1.0, 1.0), (0.0, 0.0, 1.0)),
}


def _frame(direction: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(3, 3) rows right, up, back for an eye in ``direction`` from the centre."""
    b = np.asarray(direction, float) / np.linalg.norm(direction)
    s = np.cross(up, b)
    if np.linalg.norm(s) < 1e-9:  # up along the view: any perpendicular will do
        s = np.cross((0.0, 1.0, 0.0) if abs(b[1]) < 0.9 else (1.0, 0.0, 0.0), b)
    s /= np.linalg.norm(s)
    return np.stack([s, np.cross(b, s), b])


@dataclass
class Navigator:
    """The viewer's camera state over the box ``bounds`` (xmin, xmax, ymin, ymax, zmin,
    zmax), world units.

    Parameters
    ----------
    bounds : (6,) array
    perspective : bool, default: False
    view_angle : float, degrees, default: 30
        Vertical view angle of the perspective camera at zoom 1.
    """

    bounds: np.ndarray
    perspective: bool = False
    view_angle: float = 30.0
    centre: np.ndarray = field(init=False)
    frame: np.ndarray = field(init=False)  #: (3, 3) rows right, up, back
    zoom: float = field(init=False)
    distance: float = field(init=False)

    def __post_init__(self) -> None:
        b = np.asarray(self.bounds, dtype=np.float64).reshape(6)
        if not np.all(np.isfinite(b)):
            raise CameraError("the viewer needs finite bounds")
        self.bounds = b
        self.half_diag = 0.5 * float(np.linalg.norm(b[1::2] - b[0::2])) or 1.0
        self.reset()

    # ------------------------------------------------------------------ views

    def reset(self) -> None:
        """The command line's default view (``curvisplat render`` without view options)."""
        az, el = np.radians(DEFAULT_AZIMUTH), np.radians(DEFAULT_ELEVATION)
        direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        up = np.array([-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)])
        self._look(direction, up)

    def axis_view(self, name: str) -> None:
        """Look at the box from one of :data:`AXIS_VIEWS` (``"+x"`` ... ``"iso"``)."""
        if name not in AXIS_VIEWS:
            raise CameraError(f"unknown view {name!r}; known: {', '.join(AXIS_VIEWS)}")
        direction, up = AXIS_VIEWS[name]
        self._look(np.array(direction), np.array(up))

    def _look(self, direction: np.ndarray, up: np.ndarray) -> None:
        b = self.bounds
        self.centre = np.array([b[0] + b[1], b[2] + b[3], b[4] + b[5]]) / 2
        self.frame = _frame(direction, up)
        self.zoom = 1.0
        self.distance = self._home_distance()

    def _home_distance(self) -> float:
        if self.perspective:
            return self.half_diag / np.sin(np.radians(self.view_angle) / 2)
        return 2.0 * self.half_diag

    # ------------------------------------------------------------------ moves

    def orbit(self, dx: float, dy: float, height: int) -> None:
        """Turn the view about the centre for a drag of (dx, dy) pixels (x right, y up)
        in an image ``height`` pixels high: the data follows the mouse."""
        k = np.radians(ORBIT_DEGREES) / max(height, 1)
        s, u, b = self.frame
        a = dx * k  # the eye moves against the drag, so the data turns with it
        b, s = b * np.cos(a) - s * np.sin(a), s * np.cos(a) + b * np.sin(a)
        a = dy * k
        b, u = b * np.cos(a) - u * np.sin(a), u * np.cos(a) + b * np.sin(a)
        self.frame = _frame(b, u)  # re-orthonormalised

    def pan(self, dx: float, dy: float, width: int, height: int) -> None:
        """Move the centre so that the data follows a drag of (dx, dy) pixels in a
        ``width`` x ``height`` image."""
        s, u, _ = self.frame
        width, height = max(width, 1), max(height, 1)
        per_pixel = 2.0 * self._half_height(max(1.0, height / width)) / height
        self.centre = self.centre - (dx * s + dy * u) * per_pixel

    def zoom_by(self, factor: float) -> None:
        """Magnify by ``factor`` (> 1 closer), kept within 1e-3 .. 1e4."""
        if np.isfinite(factor) and factor > 0:
            self.zoom = float(np.clip(self.zoom * factor, 1e-3, 1e4))

    def wheel(self, steps: float) -> None:
        """A wheel turn of ``steps`` notches (positive away from the user: zoom out)."""
        self.zoom_by(WHEEL_FACTOR ** (-float(np.clip(steps, -20, 20))))

    def drag_zoom(self, dy: float, height: int) -> None:
        """Zoom for a vertical drag of ``dy`` pixels (up: closer)."""
        self.zoom_by(float(np.exp(ZOOM_RATE * np.clip(dy, -1e4, 1e4) / max(height, 1))))

    # ------------------------------------------------------------------ cameras

    def _half_height(self, aspect_factor: float) -> float:
        """World half-height of the view at the centre's depth."""
        if self.perspective:
            tan_half = np.tan(np.radians(self.view_angle) / 2) / self.zoom
            return self.distance * tan_half * aspect_factor
        return self.half_diag / self.zoom * aspect_factor

    def camera(self, width: int, height: int) -> Camera:
        """The camera of this view at ``width`` x ``height`` pixels."""
        _, u, b = self.frame
        eye = self.centre + self.distance * b
        view = look_at(eye, self.centre, u)
        lo, hi = self.bounds[0::2], self.bounds[1::2]
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])  # fmt: skip
        depth = -(corners @ view[:3, :3].T + view[:3, 3])[:, 2]
        span = max(float(depth.max() - depth.min()), 1e-9 * self.half_diag, 1e-30)
        aspect = width / height
        if self.perspective:
            near = max(float(depth.min()) - 0.01 * span, 1e-3 * self.distance)
            far = max(float(depth.max()) + 0.01 * span, 2.0 * near)
            top = near * np.tan(np.radians(self.view_angle) / 2) / self.zoom
            top *= max(1.0, 1.0 / aspect)
            proj = frustum(-top * aspect, top * aspect, -top, top, near, far)
        else:
            near, far = float(depth.min()) - 0.01 * span, float(depth.max()) + 0.01 * span
            top = self._half_height(max(1.0, height / width))
            proj = ortho(-top * aspect, top * aspect, -top, top, near, far)
        return Camera(width, height, view, proj)

    def set_camera(self, camera: Camera) -> None:
        """Take the view of ``camera`` (a camera file's): its eye, direction and
        magnification; the centre becomes the point of its axis nearest the box centre."""
        inv = np.linalg.inv(camera.view_matrix)
        s, u, b = inv[:3, 0], inv[:3, 1], inv[:3, 2]
        frame = _frame(b, u)
        eye = inv[:3, 3]
        box_centre = (self.bounds[0::2] + self.bounds[1::2]) / 2
        p = camera.projection_matrix
        self.perspective = camera.perspective
        self.frame = frame
        if self.perspective:
            depth = max(float((eye - box_centre) @ frame[2]), 1e-6 * self.half_diag)
            self.centre = eye - depth * frame[2]
            self.distance = depth
            tan_half = 1.0 / p[1, 1]  # top / near, for a symmetric frustum
            aspect = camera.width / camera.height
            tan_half /= max(1.0, 1.0 / aspect)
            self.zoom = float(np.tan(np.radians(self.view_angle) / 2) / tan_half)
        else:
            self.centre = box_centre + ((eye - box_centre) @ s) * s + ((eye - box_centre) @ u) * u
            self.distance = self._home_distance()
            top = 1.0 / p[1, 1]
            self.zoom = float(self.half_diag * max(1.0, camera.height / camera.width) / top)
