"""Shared fixtures: the bundled blunt fin and its default resampling, made once per run.

Small analytic grids and other helpers are in ``helpers.py``.
"""

from __future__ import annotations

import pytest

import curvisplat as cs


def pytest_configure(config: pytest.Config) -> None:
    """Run on the shipped kernels, as the command line does, rather than compile every
    kernel natively first (minutes with an empty numba cache); stale or foreign entries
    are skipped, and ``CURVISPLAT_NATIVE_KERNELS=1`` compiles them all natively."""
    cs.prebuilt.activate()


@pytest.fixture(scope="session")
def blunt_fin() -> cs.CurvilinearGrid:
    return cs.datasets.blunt_fin()


@pytest.fixture(scope="session")
def fin_splats(blunt_fin) -> cs.SplatSet:
    """The blunt fin's density resampled with the default parameters (and weights)."""
    return cs.resample(blunt_fin, "density")
