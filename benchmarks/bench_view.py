"""The viewer in headless Chromium: frames delivered per second while dragging, and the
latency from a mouse event to the frame that answers it.

``curvisplat view --no-browser`` (the blunt fin) runs in a subprocess at each thread
count (``NUMBA_NUM_THREADS``), and Debian's Chromium, driven by Playwright, shows it with
the view area sized to ``--size`` x ``--size`` pixels. Per round:

- **drag**: the left button held while the mouse circles for ``--seconds`` seconds, a
  move every 16 ms; frames per second counted as the page receives them (new image
  sources of the view), and the time from the last move to the still frame;
- **latency**: ``--moves`` single moves 300 ms apart with the button held; for each, the
  time from the browser's pointer event to the next frame the page receives.

The table gives the median, min and max over ``--rounds`` rounds (latency: over every
move of every round).

    python benchmarks/bench_view.py [--size 512] [--seconds 3] [--rounds 3] [--threads 1 2]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

import browser  # noqa: E402
from _common import machine, table  # noqa: E402

#: records each pointer move's time in the page
MOVES = """
window.__moveTimes = [];
window.addEventListener('pointermove', () => window.__moveTimes.push(performance.now()),
                        {capture: true});
"""


def size_area(page, size: int) -> dict:
    """Resize the viewport until the view area is ``size`` x ``size``; its box."""
    for _ in range(4):
        box = browser.area_box(page)
        if round(box["width"]) == size and round(box["height"]) == size:
            return box
        vp = page.viewport_size
        page.set_viewport_size(
            {
                "width": vp["width"] + size - round(box["width"]),
                "height": vp["height"] + size - round(box["height"]),
            }
        )
        page.wait_for_timeout(500)
    return browser.area_box(page)


def drag_round(page, box: dict, seconds: float) -> tuple[float, float]:
    """Frames per second during a circling drag, ms from the last move to the still
    frame, and pointer moves per second."""
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    browser.wait_still(page)
    page.mouse.move(cx + 100, cy)
    page.mouse.down()
    t_start = page.evaluate("performance.now()")
    t0 = time.perf_counter()
    i = 0
    while time.perf_counter() - t0 < seconds:
        i += 1
        a = 2 * math.pi * i / 120
        page.mouse.move(cx + 100 * math.cos(a), cy + 100 * math.sin(a))
        pause = t0 + 0.016 * i - time.perf_counter()  # a move every 16 ms, as a mouse
        if pause > 0:
            time.sleep(pause)
    t_end = page.evaluate("performance.now()")
    last_move = page.evaluate("window.__moveTimes[window.__moveTimes.length - 1]")
    page.mouse.up()
    browser.wait_still(page)
    frames = page.evaluate(f"window.__frameTimes.filter(t => t > {t_start} && t <= {t_end}).length")
    moves = page.evaluate(f"window.__moveTimes.filter(t => t > {t_start} && t <= {t_end}).length")
    still = page.evaluate("window.__frameTimes[window.__frameTimes.length - 1]")
    span = (t_end - t_start) / 1e3
    return frames / span, still - last_move, moves / span


def latency_round(page, box: dict, moves: int) -> list[float]:
    """ms from each of ``moves`` single pointer moves to the next frame received."""
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    browser.wait_still(page)
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.wait_for_timeout(300)
    out = []
    for k in range(moves):
        n_moves = page.evaluate("window.__moveTimes.length")
        page.mouse.move(cx + 8 * ((k % 2) * 2 - 1), cy + 3)
        page.wait_for_timeout(300)
        t_move = page.evaluate(f"window.__moveTimes[{n_moves}]")
        after = page.evaluate(f"window.__frameTimes.filter(t => t > {t_move})")
        if after:
            out.append(after[0] - t_move)
    page.mouse.up()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--moves", type=int, default=20)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--frame-budget", type=float, help="the viewer's --frame-budget, ms")
    args = parser.parse_args()
    reason = browser.skip_reason()
    if reason:
        sys.exit(f"bench_view: {reason}")
    print(machine())
    print(
        f"blunt fin, view area {args.size} x {args.size}, headless Chromium "
        f"({browser.browser_path()}); {args.rounds} rounds of a {args.seconds:g} s drag "
        f"and {args.moves} single moves\n"
    )
    rows = []
    for threads in args.threads:
        os.environ["NUMBA_NUM_THREADS"] = str(threads)
        extra = [] if args.frame_budget is None else ["--frame-budget", str(args.frame_budget)]
        proc = browser.ViewerProcess(extra)
        try:
            with browser.chromium(args.size + 360, args.size + 100) as page:
                page.add_init_script(MOVES)
                page.goto(proc.url)
                browser.wait_frames(page, 0, timeout_ms=120_000)
                box = size_area(page, args.size)
                drag_round(page, box, 1.0)  # warm up
                fps, still, lat, rate = [], [], [], []
                for _ in range(args.rounds):
                    f, s, r = drag_round(page, box, args.seconds)
                    fps.append(f)
                    still.append(s)
                    rate.append(r)
                    lat += latency_round(page, box, args.moves)
        finally:
            proc.stop()
        rows.append(
            [
                threads,
                f"{statistics.median(fps):.1f} ({min(fps):.1f}-{max(fps):.1f})",
                f"{statistics.median(lat):.0f} ({min(lat):.0f}-{max(lat):.0f})",
                f"{statistics.median(still):.0f} ({min(still):.0f}-{max(still):.0f})",
                f"{statistics.median(rate):.0f}",
                f"{round(box['width'])} x {round(box['height'])}",
            ]
        )
    print(
        table(
            [
                "threads",
                "frames/s during drag, median (min-max)",
                "event to frame ms, median (min-max)",
                "last event to still frame ms",
                "pointer moves/s",
                "view",
            ],
            rows,
        )
    )


if __name__ == "__main__":
    main()
