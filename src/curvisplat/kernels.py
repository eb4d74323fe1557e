"""Reconstruction kernels and their footprints (ALGORITHM.md section 5).

A kernel is a radial function h(r) on the unit ball. Its footprint is the line integral
through the ball at impact parameter b (``q = b^2``):

- ``"tent"``: the paper's linear filter ``h = 1 - r``; closed form
  ``F(b) = L - b^2 atanh(L)``, ``L = sqrt(1 - b^2)``, ``F(0) = 1``.
- ``"tent-table"``: the same through the paper's generic table (100 entries, linear
  interpolation), for the paper mode.
- ``"gaussian"``: ``h = exp(-r^2 / (2 sigma^2))`` with ``sigma = 0.5`` (2 sigma at the
  boundary), footprint ``sqrt(2 pi) sigma exp(-q / (2 sigma^2))``, cut at q = 1 (the
  width was chosen against the ray caster, see ``benchmarks/bench_quality.py``).

The volume integral of each kernel over the unit ball (``mass``) lets a splat set be
normalised so that its kernels hold as much as the volume they cover. The sampler's
per-point weights (:mod:`curvisplat.sampling.weights`) and the renderer both use these
definitions.
"""

from __future__ import annotations

import numpy as np

SIGMA = 0.5
TABLE_SIZE = 100
KERNELS = ("tent", "tent-table", "gaussian")
KERNEL_CODES = {"tent": 0, "tent-table": 1, "gaussian": 2}


def tent_footprint(b: np.ndarray) -> np.ndarray:
    """Line integral of the unit tent kernel at impact parameter ``b`` (closed form)."""
    b = np.clip(np.asarray(b, dtype=np.float64), 0.0, 1.0)
    q = b * b
    ell = np.sqrt(1.0 - q)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = ell - q * np.arctanh(np.minimum(ell, 1.0 - 1e-16))
    return np.where(b < 1.0, np.where(q > 0, out, 1.0), 0.0)


def gaussian_footprint(b: np.ndarray) -> np.ndarray:
    """Line integral of the (uncut) unit Gaussian kernel, cut at b = 1."""
    q = np.asarray(b, dtype=np.float64) ** 2
    return np.where(q < 1.0, np.sqrt(2 * np.pi) * SIGMA * np.exp(-q / (2 * SIGMA**2)), 0.0)


def tent_table(size: int = TABLE_SIZE) -> np.ndarray:
    """The paper's generic footprint table: the tent footprint at b = i / (size - 1)."""
    return tent_footprint(np.linspace(0.0, 1.0, size))


def table_footprint(b: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Footprint through a table with linear interpolation (0 outside the unit disc)."""
    b = np.asarray(b, dtype=np.float64)
    return np.where(b < 1.0, np.interp(b, np.linspace(0.0, 1.0, table.size), table), 0.0)


def check_kernel(kernel: str) -> str:
    """``kernel`` if it names a kernel, else :class:`~curvisplat.ParameterError`."""
    from .errors import ParameterError  # here: the kernels' own modules import this one

    if kernel not in KERNELS:
        raise ParameterError(f"unknown kernel {kernel!r}; choose from {', '.join(KERNELS)}")
    return kernel


def profile(kernel: str, r2: np.ndarray) -> np.ndarray:
    """The kernel's value at squared unit-ball radius ``r2`` (1 at the centre, 0 from
    the unit sphere on)."""
    check_kernel(kernel)
    r2 = np.asarray(r2, dtype=np.float64)
    inside = r2 < 1.0
    if kernel == "gaussian":
        return np.where(inside, np.exp(-r2 / (2.0 * SIGMA * SIGMA)), 0.0)
    return np.where(inside, 1.0 - np.sqrt(np.minimum(r2, 1.0)), 0.0)


def footprint(kernel: str, b: np.ndarray) -> np.ndarray:
    """Footprint of a named kernel at impact parameter ``b``."""
    check_kernel(kernel)
    if kernel == "tent":
        return tent_footprint(b)
    if kernel == "tent-table":
        return table_footprint(b, tent_table())
    return gaussian_footprint(b)


def mass(kernel: str) -> float:
    """Integral of the kernel over the unit ball (its footprint integrated over the disc)."""
    check_kernel(kernel)
    if kernel in ("tent", "tent-table"):
        return np.pi / 3.0  # 4 pi int_0^1 (1 - r) r^2 dr
    # the footprint is cut at b = 1: integrate the Gaussian column over the unit disc
    return float(
        2 * np.pi * np.sqrt(2 * np.pi) * SIGMA * SIGMA**2 * (1 - np.exp(-1 / (2 * SIGMA**2)))
    )


def peak(kernel: str) -> float:
    """Footprint at the centre, F(0)."""
    return float(footprint(kernel, np.zeros(1))[0])
