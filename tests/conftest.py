"""Shared fixtures: small analytic grids and the bundled blunt fin."""

from __future__ import annotations

import numpy as np
import pytest

import curvisplat as cs


def box_grid(dims=(5, 4, 3), lengths=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0)) -> cs.CurvilinearGrid:
    """An axis-aligned uniform box of ``dims`` nodes spanning ``lengths``."""
    axes = [o + np.linspace(0.0, L, n) for o, L, n in zip(origin, lengths, dims, strict=True)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    return cs.CurvilinearGrid(pts)


def curved_grid(dims=(9, 7, 5), f32: bool = False) -> cs.CurvilinearGrid:
    """A cylindrical-shell sector with a shear: curved, warped, right-handed."""
    i, j, k = np.meshgrid(*[np.linspace(0, 1, n) for n in dims], indexing="ij")
    r = 1.0 + i
    theta = 0.8 * j + 0.2 * k
    pts = np.stack([r * np.cos(theta), r * np.sin(theta), 0.5 * k + 0.1 * i], axis=-1)
    if f32:
        pts = pts.astype(np.float32).astype(np.float64)
    return cs.CurvilinearGrid(pts)


@pytest.fixture(scope="session")
def blunt_fin() -> cs.CurvilinearGrid:
    return cs.datasets.blunt_fin()
