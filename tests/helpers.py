"""Test helpers: small analytic grids, and an independent brute-force Poisson check."""

from __future__ import annotations

import numpy as np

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


def wall_grid(n: int) -> cs.CurvilinearGrid:
    """An n^3 grid of the kind CFD codes write: cells clustered geometrically toward
    the wall z = 0 (the first cell about 1/1000 of the height), the lattice sheared and
    waved, and a field ``density`` with a thin shear layer (as the benchmarks' warped
    grid)."""
    s = np.linspace(0.0, 1.0, n)
    z = np.expm1(np.log(1000.0 / n) * s) / np.expm1(np.log(1000.0 / n))
    i, j, k = np.meshgrid(s, s, z, indexing="ij")
    x = i + 0.15 * np.sin(np.pi * j) * k
    y = j + 0.1 * np.sin(2 * np.pi * i) * (1 - k)
    zz = 0.6 * k + 0.05 * np.sin(2 * np.pi * i) * np.sin(np.pi * j)
    layer = np.tanh((zz - 0.25 - 0.03 * np.sin(3 * np.pi * x)) / 0.02)
    density = 1.0 + 0.3 * layer + 0.1 * np.cos(2 * np.pi * x) * y
    return cs.CurvilinearGrid(np.stack([x, y, zz], axis=-1), {"density": density})


def brute_force_violations(splats: cs.SplatSet) -> int:
    """Poisson violations counted over all pairs in plain numpy, independent of the
    package's spatial index: point j violates when its centre lies inside the extent of
    a point i accepted before it (``|M_i (c_j - c_i)|^2 < 1``, M_i the extent's
    unit-ball map built here from the semi-axes). Quadratic: small sets only."""
    order = splats.order()
    centers = splats.centers()[order]
    axes = splats.axes()[order]
    inverse = np.linalg.inv(axes.transpose(0, 2, 1))  # x = A^T u: u = A^-T x
    bad = np.zeros(len(centers), dtype=bool)
    for i in range(len(centers) - 1):
        later = centers[i + 1 :] - centers[i]
        u = later @ inverse[i].T
        bad[i + 1 :] |= np.einsum("nj,nj->n", u, u) < 1.0
    return int(bad.sum())
