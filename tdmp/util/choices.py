"""Choices that rounding cannot flip: argmin and comparisons with a tolerance for ties.

A fit makes discrete choices from computed numbers: the kernel count with the lowest error,
the training query nearest a grid point, whether a sample lies inside the others' range.
Where two candidates are equal in exact arithmetic (a regular grid of queries, a grid point
midway between two samples, a query axis that does not vary) their computed values differ
only in the last bits, and which one wins then depends on the CPU's BLAS kernels, on thread
counts and on changes of the data at the level of rounding. Every such choice goes through
these functions: values within ``TIE_TOLERANCE`` (relative) of each other are a tie, broken
by position (the first, in the order the caller lists the candidates).
"""

from __future__ import annotations

import numpy as np

__all__ = ["TIE_TOLERANCE", "first_within", "nearest", "rounded", "spans"]

#: Two values closer than this, relative to their size, are equal for every choice.
TIE_TOLERANCE = 1e-9


def first_within(values, tolerance: float = TIE_TOLERANCE, scale: float | None = None) -> int:
    """Index of the first value within ``tolerance`` of the smallest: a deterministic
    ``argmin``. The tolerance is relative to the smallest value, or to ``scale`` when given
    (for distances, whose smallest may be zero: the size of their space)."""
    values = np.asarray(values, dtype=float)
    lowest = np.min(values)
    size = max(abs(lowest), 1e-300) if scale is None else scale
    return int(np.flatnonzero(values <= lowest + tolerance * size)[0])


def nearest(distances, scale: float, tolerance: float = TIE_TOLERANCE) -> np.ndarray:
    """Per row of ``distances`` (n, m), the first column within ``tolerance * scale`` of the
    row's smallest: a deterministic row-wise ``argmin``. ``scale`` is the size of the
    distances' space (its extent), so that a tie at distance zero is one too."""
    distances = np.asarray(distances, dtype=float)
    close = distances <= distances.min(axis=1, keepdims=True) + tolerance * scale
    return np.argmax(close, axis=1)


def rounded(value: float, digits: int = 8) -> float:
    """``value`` to ``digits`` significant digits (inf where not finite): a sort key whose
    order of candidates rounding in the last bits does not change."""
    return float(f"{value:.{digits - 1}e}") if np.isfinite(value) else np.inf


def spans(points, tolerance: float = TIE_TOLERANCE) -> np.ndarray:
    """Per column of ``points`` (n, k), its extent max - min, or 0 where it is rounding of a
    constant (below ``tolerance`` of the column's magnitude)."""
    points = np.asarray(points, dtype=float)
    extent = points.max(axis=0) - points.min(axis=0)
    magnitude = np.maximum(np.abs(points).max(axis=0), 1.0)
    return np.where(extent > tolerance * magnitude, extent, 0.0)
