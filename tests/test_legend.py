"""The colour legend: the field's whole name and every tick label fit, none overlapping."""

from __future__ import annotations

import numpy as np
import pytest

import curvisplat as cs
from curvisplat.legend import legend_figure, legend_image


def _texts(fig):
    fig.canvas.draw()  # as when the picture is made: labels take their places
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    labels = [t for t in ax.get_yticklabels() if t.get_visible() and t.get_text()]
    y0, y1 = ax.get_ylim()
    labels = [t for t in labels if y0 <= t.get_position()[1] <= y1]
    title = ax.yaxis.label
    return renderer, labels, title


@pytest.mark.parametrize("height", [64, 128, 512, 1024])
@pytest.mark.parametrize(
    "name, lo, hi",
    [
        ("velocity_magnitude", 0.0, 3.1),
        ("vorticity_magnitude_of_the_flow", -1234567.0, 9876543.0),
        ("density", 0.1926, 4.9775),
    ],
)
def test_every_label_fits_and_none_overlaps(name, lo, hi, height):
    tf = cs.TransferFunction.default().resolve(lo, hi, 1.0)
    fig = legend_figure(tf, height, "black", name)
    renderer, labels, title = _texts(fig)
    assert title.get_text().replace("\n", "") == name  # the whole name, not cut
    assert labels, "no tick labels"
    frame = fig.bbox
    boxes = [t.get_window_extent(renderer) for t in [*labels, title]]
    for box in boxes:  # inside the legend
        assert box.x0 >= frame.x0 - 0.5 and box.x1 <= frame.x1 + 0.5
        assert box.y0 >= frame.y0 - 0.5 and box.y1 <= frame.y1 + 0.5
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not a.overlaps(b), "labels overlap"
    bar = fig.axes[0].get_window_extent(renderer)
    for t in labels:  # tick labels beside the bar, never over it
        assert t.get_window_extent(renderer).x0 >= bar.x1
    assert title.get_window_extent(renderer).x1 <= bar.x0


def test_the_legend_picture_is_as_tall_as_the_image():
    tf = cs.TransferFunction.default().resolve(0.0, 1.0, 1.0)
    pic = legend_image(tf, 300, "white", "density")
    assert pic.height == 300 and pic.width >= 40
    rgb = np.asarray(pic)
    assert (rgb[..., 2] > 200).any() and (rgb[..., 0] > 200).any()  # blue and red in the ramp
