"""Regular grids over a task's query domain (verification, dense evaluation, sweeps)."""

from __future__ import annotations

import numpy as np

from .validation import check_memory

__all__ = ["check_batch_memory", "query_grid", "verification_resolution"]

#: (n, T, d) float arrays a batch of movements holds at once while it is rolled out and its
#: clearance measured between samples (positions, task-space paths, distances, gradients
#: and the temporaries of their products).
BATCH_ARRAYS = 12.0


def check_batch_memory(n_movements: int, n_samples: int, dim: int, what: str) -> None:
    """Refuse, naming ``what``, a batch of movements (rolled out and checked) that would not
    fit the memory budget (:func:`tdmp.util.validation.check_memory`), before any of it is
    allocated."""
    check_memory(BATCH_ARRAYS * 8.0 * float(n_movements) * n_samples * max(dim, 3), what)


def query_grid(bounds: np.ndarray, per_dimension: int) -> np.ndarray:
    """A regular grid over ``bounds`` (k x 2) with ``per_dimension`` points along each axis."""
    k = len(bounds)
    check_memory(16.0 * k * float(per_dimension) ** k,
                 f"a grid of {per_dimension} queries per dimension in {k} dimension(s)")
    axes = [np.linspace(low, high, per_dimension) for low, high in bounds]
    return np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)


def verification_resolution(query_dim: int) -> int:
    """Verification grid points per query dimension by default (the task fit's dense grid
    and model switching's grid check): 201 for a 1-D query, 41 for 2-D, 12 beyond."""
    return 201 if query_dim == 1 else 41 if query_dim == 2 else 12
