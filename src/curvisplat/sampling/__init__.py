"""Poisson sphere/ellipsoid resampling of curvilinear grids (ALGORITHM.md sections 1-4)."""

from .poisson import SamplingParameters, resample

__all__ = ["SamplingParameters", "resample"]
