"""Shared fixtures: the bundled blunt fin and its default resampling, made once per run.

Small analytic grids and other helpers are in ``helpers.py``.
"""

from __future__ import annotations

import pytest

import curvisplat as cs


@pytest.fixture(scope="session")
def blunt_fin() -> cs.CurvilinearGrid:
    return cs.datasets.blunt_fin()


@pytest.fixture(scope="session")
def fin_splats(blunt_fin) -> cs.SplatSet:
    """The blunt fin's density resampled with the default parameters (and weights)."""
    return cs.resample(blunt_fin, "density")
