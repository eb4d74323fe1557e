"""Running the viewer for tests and benchmarks: ``curvisplat view`` in a subprocess on a
free loopback port, and Debian's Chromium driven by Playwright (never a downloaded
browser). :func:`skip_reason` says why they cannot run here, or None."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

#: the system browsers looked for, in order
BROWSERS = ("chromium", "chromium-browser", "google-chrome")
START_TIMEOUT_S = 180.0  # resampling the blunt fin and loading kernels on a cold machine


def browser_path() -> str | None:
    """The system Chromium's executable, or None."""
    env = os.environ.get("CURVISPLAT_BROWSER")
    if env:
        return env
    for name in BROWSERS:
        found = shutil.which(name)
        if found:
            return found
    return None


def skip_reason() -> str | None:
    """Why the browser tests cannot run on this machine, or None when they can."""
    for module, extra in (("trame", "view"), ("trame_rca", "view"), ("playwright", "test")):
        try:
            __import__(module)
        except ImportError:
            return f"{module} is not installed (pip install '.[{extra}]')"
    if browser_path() is None:
        return "no system Chromium (apt-get install chromium)"
    return None


def free_port() -> int:
    """A loopback port free at the time of asking."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class ViewerProcess:
    """``curvisplat view --no-browser`` in a subprocess; its output is collected."""

    def __init__(self, args: list[str], cache_dir: Path | None = None) -> None:
        self.port = free_port()
        self.cache_dir = cache_dir
        env = dict(os.environ)
        if cache_dir is not None:
            env["CURVISPLAT_CACHE_DIR"] = str(cache_dir)
        command = [sys.executable, "-m", "curvisplat", "view", "--no-browser", "--quiet"]
        self.proc = subprocess.Popen(
            [*command, "--port", str(self.port), *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
        )
        self.lines: list[str] = []
        self._url = threading.Event()
        self.url = ""
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if not self._url.wait(START_TIMEOUT_S) or not self.url:
            self.stop()
            raise RuntimeError("the viewer did not start:\n" + "".join(self.lines))

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line)
            if line.startswith("curvisplat view: http"):
                self.url = line.split(": ", 1)[1].strip()
                self._url.set()
        self._url.set()

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self._reader.join(10)
        if self.proc.stdout is not None:
            self.proc.stdout.close()


#: counts the view images as they arrive in the page: window.__frameTimes holds the
#: performance.now() of each new image source
FRAME_OBSERVER = """
window.__frameTimes = [];
new MutationObserver((records) => {
  for (const r of records) {
    if (r.target.tagName === 'IMG' && r.target.closest('.view-area')) {
      window.__frameTimes.push(performance.now());
    }
  }
}).observe(document, {subtree: true, attributes: true, attributeFilter: ['src']});
"""
_SHOWN = (
    "window.trame && window.trame.state && window.__frameTimes.length > 0"
    " && Array.from(document.querySelectorAll('.view-area img'))"
    ".every(i => i.complete && i.naturalWidth > 0)"
)


@contextlib.contextmanager
def chromium(width: int = 1100, height: int = 700) -> Iterator[object]:
    """A Playwright page in headless system Chromium."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=browser_path(), headless=True, args=["--no-sandbox"]
        )
        try:
            context = browser.new_context(
                viewport={"width": width, "height": height}, accept_downloads=True
            )
            page = context.new_page()
            page.add_init_script(FRAME_OBSERVER)
            yield page
        finally:
            browser.close()


def wait_frames(page, more_than: int, timeout_ms: float = 20_000) -> int:
    """Wait until the server has delivered more than ``more_than`` frames; the count."""
    page.wait_for_function(
        f"window.trame && window.trame.state && window.trame.state.get('frames') > {more_than}",
        timeout=timeout_ms,
    )
    return int(page.evaluate("window.trame.state.get('frames')"))


def wait_still(page, timeout_s: float = 10.0) -> None:
    """Wait until the latest frame is the still (full-quality) one, the page shows an
    image, and no other arrives for 150 ms."""
    still = f"{_SHOWN} && window.trame.state.get('frame_kind') === 'still'"
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        page.wait_for_function(still, timeout=1e3 * max(0.1, end - time.monotonic()))
        count = page.evaluate("window.__frameTimes.length")
        page.wait_for_timeout(150)
        if page.evaluate("window.__frameTimes.length") == count and page.evaluate(still):
            return
    raise TimeoutError("no still frame")


def area_box(page) -> dict:
    """The view image's box in the page (x, y, width, height)."""
    return page.locator(".view-area").first.bounding_box()


def view_pixels(page):
    """The view image as the browser shows it: (H, W, 3) uint8."""
    import io

    import numpy as np
    from PIL import Image

    png = page.locator(".view-area").first.screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
