"""A colour legend beside the image: the transfer function's colour ramp with its opacity
curve over it, the scalar's ticks and the field's name, drawn by matplotlib and laid out
so that every label fits (the legend widens for long names and tick labels)."""

from __future__ import annotations

import io
import os

import numpy as np
from PIL import Image

from .image import parse_background, to_rgb8
from .io._atomic import atomic_path
from .transfer import TransferFunction

DPI = 100
MIN_WIDTH = 90  # pixels
MIN_FONT = 5.0  # points


def legend_figure(tf: TransferFunction, height: int, background, title: str = ""):
    """The legend as a matplotlib Figure ``height`` pixels tall, wide enough for its
    labels: a vertical colour bar (high values at the top) with the opacity curve drawn
    across it (0 at its left edge, 1 at its right), ticks of the scalar on the right,
    and ``title`` (the field's name) along its left side.

    Parameters
    ----------
    tf : TransferFunction
        Resolved (absolute control points).
    height : int
        Pixels.
    background : str or (r, g, b)
        As :func:`curvisplat.image.parse_background` takes it; the text is black on a
        light background, light on a dark one.
    title : str
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    bg = parse_background(background)
    fg = (0.0, 0.0, 0.0) if sum(bg) > 1.5 else (0.9, 0.9, 0.9)
    lo = float(min(tf.rgb_points[0, 0], tf.opacity_points[0, 0]))
    hi = float(max(tf.rgb_points[-1, 0], tf.opacity_points[-1, 0]))
    if not hi > lo:
        hi = lo + 1.0
    font = float(np.clip(height / 40.0, 5.0, 10.0))
    fig = Figure(figsize=(MIN_WIDTH / DPI, height / DPI), dpi=DPI, facecolor=bg)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    s = np.linspace(lo, hi, max(2, height))
    ax.imshow(
        np.clip(tf.colour(s), 0, 1)[:, None, :],
        extent=(0.0, 1.0, lo, hi),
        origin="lower",
        aspect="auto",
        interpolation="nearest",
    )
    ax.plot(tf.opacity(s), s, color=fg, linewidth=1.0)
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(lo, hi)
    ax.set_xticks([])
    ax.yaxis.tick_right()
    ax.yaxis.set_major_locator(MaxNLocator(nbins=max(2, height // 60), prune=None))
    ax.tick_params(axis="y", colors=fg, labelsize=font, length=3)
    for spine in ax.spines.values():
        spine.set_color(fg)
    if title:
        ax.set_ylabel(title, color=fg, fontsize=font)
        ax.yaxis.set_label_position("left")
    _fit(fig, ax, height)
    return fig


def _fit(fig, ax, height: int) -> None:
    """Place the bar so that the ticks, their labels and the title fit inside the figure:
    the title's font shrinks (down to MIN_FONT), then its name breaks into lines at
    underscores, until it fits the height; the figure widens as much as the labels
    need."""
    bar = 18  # pixels
    pad = 4
    renderer = fig.canvas.get_renderer()
    label = ax.yaxis.label
    if label.get_text():
        room = height - 2 * pad
        extent = label.get_window_extent(renderer).height
        if extent > room:
            label.set_fontsize(max(MIN_FONT, label.get_fontsize() * room / extent))
        lines = 1
        while label.get_window_extent(renderer).height > room and lines < 6:
            lines += 1
            label.set_text(_wrapped(label.get_text().replace("\n", ""), lines))
    for _ in range(4):
        width = fig.get_figwidth() * DPI
        # what lies left and right of the bar, in pixels, measured with the bar placed
        ax.set_position((0.5, 0.0, bar / width, 1.0))
        box = ax.get_tightbbox(renderer)
        axbox = ax.get_window_extent(renderer)
        left = axbox.x0 - box.x0
        right = box.x1 - axbox.x1
        top = max(0.0, box.y1 - axbox.y1)
        bottom = max(0.0, axbox.y0 - box.y0)
        need = left + bar + right + 2 * pad
        if need > width + 0.5:
            fig.set_figwidth(np.ceil(need) / DPI)
            continue
        margin_y = top + bottom + 2 * pad
        ax.set_position(
            (
                (pad + left) / width,
                (pad + bottom) / height,
                bar / width,
                max(1.0, height - margin_y) / height,
            )
        )
        return


def _wrapped(name: str, lines: int) -> str:
    """``name`` broken into about ``lines`` lines of even length, after underscores
    where it has them (else anywhere)."""
    parts = [p + "_" for p in name.split("_")]
    parts[-1] = parts[-1][:-1]
    if len(parts) < lines:
        size = -(-len(name) // lines)
        parts = [name[i : i + size] for i in range(0, len(name), size)]
    target = len(name) / lines
    out, current = [], ""
    for part in parts:
        if current and len(current) + len(part) > target:
            out.append(current)
            current = ""
        current += part
    out.append(current)
    return "\n".join(out)


def legend_image(tf: TransferFunction, height: int, background, title: str = "") -> Image.Image:
    """The legend (:func:`legend_figure`) as an RGB picture ``height`` pixels tall."""
    fig = legend_figure(tf, height, background, title)
    buf = io.BytesIO()
    fig.canvas.print_png(buf)
    buf.seek(0)
    with Image.open(buf) as im:
        pic = im.convert("RGB")
    if pic.height != height:  # rounding of the figure size
        pic = pic.resize((pic.width, height))
    return pic


def save_png_with_colorbar(
    rgba: np.ndarray,
    path: str | os.PathLike[str],
    tf: TransferFunction,
    background,
    title: str = "",
) -> None:
    """The image with its legend on the right, as a PNG (atomically)."""
    bg = parse_background(background)
    pic = Image.fromarray(to_rgb8(rgba, bg), "RGB")
    legend = legend_image(tf, pic.height, bg, title)
    out = Image.new("RGB", (pic.width + legend.width, pic.height))
    out.paste(pic, (0, 0))
    out.paste(legend, (pic.width, 0))
    with atomic_path(path, suffix=".png") as tmp:
        out.save(tmp, format="PNG")
