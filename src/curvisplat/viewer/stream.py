"""Frames to the browser: the viewer's area for trame-rca's remote-controlled area.

:class:`FrameStream` is the object trame-rca's stream manager talks to: it receives
the area's size and the mouse events (vtk.js names: ``LeftButtonPress``,
``MouseMove``, ``MouseWheel``, ...; ``x`` and ``y`` in pixels from the bottom left),
turns them into camera moves, and pushes encoded frames. Frames are rendered in a
worker thread (the kernels release the interpreter), so events keep arriving while
one is drawn; a frame always shows the latest view. While the view moves, frames are
JPEG and may be coarser (:meth:`ViewerSession.render`); :data:`QUIET_S` after the last
event comes the full frame, lossless PNG.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

from .session import Frame, ViewerMessageError, ViewerSession, check_size, jpeg_bytes, png_bytes

LOG = logging.getLogger("curvisplat.view")
#: seconds without an event before the still frame
QUIET_S = 0.12
#: JPEG quality of the frames drawn while the view moves
MOVING_QUALITY = 85
_PRESS = {"LeftButtonPress": "left", "MiddleButtonPress": "middle", "RightButtonPress": "right"}
_RELEASE = {"LeftButtonRelease", "MiddleButtonRelease", "RightButtonRelease"}


class FrameStream:
    """The viewer's remote-controlled area (trame-rca's area adapter interface).

    Parameters
    ----------
    session : ViewerSession
    name : str
        The area's name in the page.
    on_frame : callable, optional
        Called on the event loop after each frame is pushed, with the
        :class:`~.session.Frame` and whether it was the still frame.
    """

    def __init__(
        self,
        session: ViewerSession,
        name: str,
        on_frame: Callable[[Frame, bool], None] | None = None,
    ) -> None:
        self.session = session
        self.area_name = name
        self.on_frame = on_frame
        self.streamer = None
        self.size = (512, 512)
        self.frames = 0
        self._drag: tuple[str, float, float] | None = None  # (mode, x, y)
        self._dirty = True  # the view changed since the last frame
        self._moving = False  # ... by the mouse
        self._need_still = False  # the last frame was a moving one
        self._last_event = 0.0
        self._wake: asyncio.Event | None = None
        self._task: asyncio.Task | None = None
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="curvisplat-frames")

    # ------------------------------------------------------------ trame-rca's interface

    def set_streamer(self, streamer) -> None:
        self.streamer = streamer

    def update_size(self, _origin, size) -> None:
        try:
            self.size = check_size(round(size.get("w", 512)), round(size.get("h", 512)))
        except (ViewerMessageError, AttributeError, TypeError, ValueError) as exc:
            LOG.warning("rejected an area size: %s", exc)
            return
        self.request()

    def reset(self) -> None:
        self.request()

    def video_codecs(self) -> list:
        return []

    def negotiate_video(self, _codecs) -> dict:
        return {"error": "not-a-video-stream"}

    def on_interaction(self, _origin, event) -> None:
        try:
            self._interaction(event)
        except (ViewerMessageError, AttributeError, KeyError, TypeError, ValueError) as exc:
            LOG.warning("rejected a mouse event: %s", exc)
            self._drag = None

    # ------------------------------------------------------------ events

    def _interaction(self, event: dict) -> None:
        from .session import _number

        kind = event.get("type") if isinstance(event, dict) else None
        if not isinstance(kind, str):
            raise ViewerMessageError(f"a mouse event needs a type, got {event!r:.60}")
        nav = self.session.navigator
        width, height = self.size
        if kind in _PRESS:
            mode = {"left": "orbit", "middle": "pan", "right": "zoom"}[_PRESS[kind]]
            if mode == "orbit" and event.get("shiftKey"):
                mode = "pan"
            self._drag = (mode, _number(event["x"], "x"), _number(event["y"], "y"))
        elif kind == "MouseMove" and self._drag is not None:
            x, y = _number(event["x"], "x"), _number(event["y"], "y")
            mode, x0, y0 = self._drag
            dx, dy = x - x0, y - y0
            self._drag = (mode, x, y)
            if mode == "orbit":
                nav.orbit(dx, dy, height)
            elif mode == "pan":
                nav.pan(dx, dy, width, height)
            else:
                nav.drag_zoom(dy, height)
            self.request(moving=True)
        elif kind in _RELEASE:
            self._drag = None
        elif kind == "MouseWheel":
            nav.wheel(_number(event.get("spinY", 0), "spinY"))
            self.request(moving=True)

    def request(self, moving: bool = False) -> None:
        """Ask for a frame of the current view (``moving``: from the mouse)."""
        self._dirty = True
        self._moving = moving
        if moving:
            self._last_event = time.monotonic()
        if self._wake is not None:
            self._wake.set()

    # ------------------------------------------------------------ frames

    def start(self) -> None:
        """Start delivering frames (on the running event loop)."""
        if self._task is None:
            self._wake = asyncio.Event()
            self._task = asyncio.get_running_loop().create_task(self._run())

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            await asyncio.gather(self._task, return_exceptions=True)
            self._task = None
        self._pool.shutdown(wait=False)

    async def _run(self) -> None:
        assert self._wake is not None
        while True:
            if self._dirty and self.streamer is not None:
                moving = self._moving and time.monotonic() - self._last_event < QUIET_S
                self._dirty = False
                await self._deliver(moving)
                self._need_still = moving
                continue
            if self._need_still:
                left = QUIET_S - (time.monotonic() - self._last_event)
                if left <= 0:
                    self._need_still = False
                    await self._deliver(False)
                    continue
                try:
                    await asyncio.wait_for(self._wake.wait(), left)
                except TimeoutError:
                    pass
            else:
                await self._wake.wait()
            self._wake.clear()

    async def _deliver(self, moving: bool) -> None:
        """Render the current view, encode it and push it."""
        width, height = self.size
        plan = self.session.plan(width, height, interactive=moving)
        loop = asyncio.get_running_loop()
        try:
            frame, content, mime = await loop.run_in_executor(self._pool, self._draw, plan, moving)
        except Exception:  # a frame that fails must not stop the stream
            LOG.exception("a frame failed")
            return
        if self.streamer is None:
            return
        meta = {
            "type": mime,
            "codec": "",
            "w": int(frame.rgb.shape[1]),
            "h": int(frame.rgb.shape[0]),
            "st": int(time.time() * 1000),
            "key": "key",
        }
        self.streamer.push_content(self.area_name, meta, content)
        self.frames += 1
        if self.on_frame is not None:
            self.on_frame(frame, not moving)

    def _draw(self, plan, moving: bool) -> tuple[Frame, bytes, str]:
        frame = self.session.draw(plan)
        if not moving:
            return frame, png_bytes(frame.rgb, compress_level=1), "image/png"
        t0 = time.perf_counter()
        content = jpeg_bytes(frame.rgb, MOVING_QUALITY)
        self.session.encode_ms = 1e3 * (time.perf_counter() - t0) / max(plan.scale**2, 1e-3)
        return frame, content, "image/jpeg"
