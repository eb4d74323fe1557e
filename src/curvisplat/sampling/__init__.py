"""Poisson sphere/ellipsoid resampling of curvilinear grids (ALGORITHM.md sections 1-4):
dart throwing and gap filling (:mod:`.poisson`), then the per-point kernel weights
(:mod:`.weights`), then the hierarchical order (:mod:`.levels`); the scalar's gradient at the points for
shading (:mod:`.gradients`). Numba kernels live in the underscored modules: the local rate and
extent (``_rate``), the per-cell extent lists (``_lists``), the darts (``_darts``) and the
weights (``_weights``).
"""

from .distributed import DistributedSplatSet
from .files import resample
from .gradients import with_gradients
from .levels import hierarchical_order
from .poisson import MOST_POINTS, SamplingParameters, node_grid_size
from .weights import kernel_weights

__all__ = [
    "MOST_POINTS",
    "DistributedSplatSet",
    "SamplingParameters",
    "hierarchical_order",
    "kernel_weights",
    "node_grid_size",
    "resample",
    "with_gradients",
]
