"""Regular grids over a task's query domain (verification, dense evaluation, sweeps)."""

from __future__ import annotations

import numpy as np

from .validation import check_memory

__all__ = ["query_grid"]


def query_grid(bounds: np.ndarray, per_dimension: int) -> np.ndarray:
    """A regular grid over ``bounds`` (k x 2) with ``per_dimension`` points along each axis."""
    k = len(bounds)
    check_memory(16.0 * k * float(per_dimension) ** k,
                 f"a grid of {per_dimension} queries per dimension in {k} dimension(s)")
    axes = [np.linspace(low, high, per_dimension) for low, high in bounds]
    return np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)
