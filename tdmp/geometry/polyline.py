"""Signed distances along a sampled movement: the polyline through its samples, not only its
samples.

A movement is given by its samples; between two samples it is the straight segment (what a
controller that interpolates its set points does, and what the contract measures). Every
obstacle of :mod:`.shapes` is convex, so its signed distance ``sd`` is a convex function of the
position, and along a segment ``a + s (b - a)``, ``s`` in [0, 1], the function
``g(s) = sd(a + s (b - a))`` is convex: its minimum over the segment is at an end where
``g'(0) >= 0`` or ``g'(1) <= 0``, otherwise inside, where ``g'`` changes sign. Balls have it in
closed form (the segment's closest point to the center); every other shape by a search on
the sign of ``g'(s) = grad sd . (b - a)`` (regula falsi, Illinois rule), stopped once the
tangents at the bracket's ends (below a convex ``g``) bound the minimum to within 1e-12 of
its size: the value given is that bound, never above the minimum.

:func:`polyline_profile` returns, per sample k, the least distance on the segment from sample
k to sample k + 1, both ends included (the last sample: its own distance): ``min`` over the
samples of that profile is the minimum over the whole polyline, a constraint "profile >=
clearance" at every sample is "every point of the polyline >= clearance", and each value is a
continuous function of the samples (a minimum over a segment that moves with them). The
result says where each value is attained (a fractional sample position in [k, k + 1]) and
gives the distance's gradient there, so that solvers can linearise it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .distances import check_obstacles
from .ellipse import Ellipse
from .shapes import EPS, NUMPY_OPS, Ball, Obstacle

__all__ = ["SEARCH_STEPS", "SEARCH_TOLERANCE", "PolylineProfile", "min_distance_along",
           "polyline_profile", "segment_minima", "segment_profile"]

#: Most steps of the search for a segment's interior minimum (:func:`_segment_minima`).
SEARCH_STEPS = 60
#: The search stops once the minimum is bracketed to within this fraction of its
#: magnitude plus the segment's length.
SEARCH_TOLERANCE = 1e-12


class PolylineProfile(NamedTuple):
    """Least signed distance near every sample of polylines.

    Attributes
    ----------
    values : ndarray, shape (..., T)
        Per sample k: the smallest signed distance on the segment from sample k to sample
        k + 1, its ends included (the last sample: its own).
    positions : ndarray, shape (..., T)
        Where that value is attained, as a fractional sample index in [k, k + 1] (k or
        k + 1 where an end is the nearest point).
    gradients : ndarray, shape (..., T, dim), or None
        The signed distance's gradient at that point (when asked for).
    """

    values: np.ndarray
    positions: np.ndarray
    gradients: np.ndarray | None


class _Evaluator:
    """Signed distances and gradients of one obstacle, or of one obstacle per path (a batch
    of balls or ellipses with their parameters stacked): ``rows`` say which path each
    leading index of the points belongs to."""

    def __init__(self, obstacles: Sequence[Obstacle]):
        self.obstacles = list(obstacles)
        first = self.obstacles[0]
        self.single = len(self.obstacles) == 1
        self.balls = isinstance(first, Ball)
        if self.single:
            return
        if self.balls:
            self.centers = np.array([o.center for o in self.obstacles], dtype=float)
            self.radii = np.array([o.radius for o in self.obstacles], dtype=float)
        else:   # plain ellipses
            self.parameters = np.array([(*o.center, math.cos(o.angle), math.sin(o.angle),
                                         *o.half_axes(), o.radii[0] < o.radii[1])
                                        for o in self.obstacles])

    def centers_of(self, rows) -> np.ndarray:
        if self.single:
            return np.broadcast_to(np.asarray(self.obstacles[0].center, dtype=float),
                                   (len(rows), self.obstacles[0].dim))
        return self.centers[rows]

    def __call__(self, points: np.ndarray, rows) -> tuple[np.ndarray, np.ndarray]:
        """(values, gradients) of points (P, ..., dim); ``rows`` (P,) index the batch."""
        if self.single:
            return self.obstacles[0].distance_and_gradient(points)
        extra = (1,) * (points.ndim - 2)
        if self.balls:
            offsets = points - self.centers[rows].reshape((len(rows),) + extra + (-1,))
            norm = np.sqrt(EPS + np.sum(offsets * offsets, axis=-1))
            return (norm - self.radii[rows].reshape((len(rows),) + extra),
                    offsets / norm[..., None])
        cx, cy, c, s, a, b, r, swapped = (
            column.reshape((len(rows),) + extra) for column in self.parameters[rows].T)
        dx, dy = points[..., 0] - cx, points[..., 1] - cy
        u, v = c * dx + s * dy, -s * dx + c * dy
        flip = swapped > 0
        u, v = np.where(flip, v, u), np.where(flip, -u, v)
        t = Ellipse.closest_angle(np.abs(u), np.abs(v), a, b, r, NUMPY_OPS)
        values = Ellipse.frame_distance(u, v, a, b, r, NUMPY_OPS, angle=t)
        n0, n1 = np.cos(t) / a, np.sin(t) / b
        norm = np.sqrt(n0 * n0 + n1 * n1)
        gu = np.where(u >= 0, 1.0, -1.0) * n0 / norm
        gv = np.where(v >= 0, 1.0, -1.0) * n1 / norm
        gu, gv = np.where(flip, -gv, gu), np.where(flip, gu, gv)
        return values, np.stack([c * gu - s * gv, s * gu + c * gv], axis=-1)


def segment_minima(obstacle: Obstacle, starts: np.ndarray, ends: np.ndarray,
                   gradients: bool = False):
    """Smallest signed distance on each segment from ``starts`` to ``ends`` (both (C, dim)),
    for segments known to have it inside (``g'(0) < 0 < g'(1)``).

    Returns ``(values (C,), fractions (C,), gradients (C, dim) or None)``.
    """
    evaluate = _Evaluator([obstacle])
    rows = np.zeros(len(starts), dtype=int)
    values, fraction, normal = _segment_minima(evaluate, starts, ends, rows,
                                               evaluate(starts, rows), evaluate(ends, rows))
    return values, fraction, normal if gradients else None


def _segment_minima(evaluate: _Evaluator, starts, ends, rows, at_starts, at_ends):
    """The interior minima of segments whose convex ``g`` falls at the start and rises at
    the end, given ``at_starts`` and ``at_ends`` = (values, gradients) there.

    Balls in closed form. Every other shape by a search on the sign of ``g'``: regula falsi
    with the Illinois rule (the end kept twice in a row has its slope halved; superlinear
    on a smooth ``g``, and it brackets throughout, so a kink does not stop it), stopped once
    the two tangents at the bracket's ends (lines below a convex ``g``) meet within
    :data:`SEARCH_TOLERANCE` of the lower end value: the value returned is where they meet,
    below the minimum by at most that, never above it."""
    direction = ends - starts
    if evaluate.balls:
        length_squared = np.einsum("cj,cj->c", direction, direction)
        with np.errstate(divide="ignore", invalid="ignore"):
            fraction = np.einsum("cj,cj->c", evaluate.centers_of(rows) - starts,
                                 direction) / length_squared
        fraction = np.clip(np.nan_to_num(fraction, nan=0.0), 0.0, 1.0)
        values, normal = evaluate(starts + fraction[:, None] * direction, rows)
        return values, fraction, normal
    n = len(starts)
    low, high = np.zeros(n), np.ones(n)
    (value_low, normal_low), (value_high, normal_high) = at_starts, at_ends
    value_low, value_high = np.array(value_low, dtype=float), np.array(value_high, dtype=float)
    normal_low, normal_high = np.array(normal_low), np.array(normal_high)
    slope_low = np.einsum("cj,cj->c", normal_low, direction)       # < 0
    slope_high = np.einsum("cj,cj->c", normal_high, direction)     # > 0
    scaled_low, scaled_high = slope_low.copy(), slope_high.copy()
    kept = np.zeros(n, dtype=int)         # the end kept by the last step: -1 low, +1 high
    scale = np.abs(np.minimum(value_low, value_high)) + np.sqrt(
        np.einsum("cj,cj->c", direction, direction))
    bound = np.full(n, -np.inf)           # the tightest of the tangents' meeting values
    active = np.arange(n)
    for _ in range(SEARCH_STEPS):
        a = active
        with np.errstate(divide="ignore", invalid="ignore"):
            meet = (value_high[a] - value_low[a] + slope_low[a] * low[a]
                    - slope_high[a] * high[a]) / (slope_low[a] - slope_high[a])
        below = value_low[a] + slope_low[a] * (meet - low[a])
        bound[a] = np.where(np.isfinite(below), np.maximum(below, bound[a]), bound[a])
        gap = np.minimum(value_low[a], value_high[a]) - bound[a]
        open_ = (gap > SEARCH_TOLERANCE * scale[a]) & (high[a] - low[a] > 2.0**-52)
        active = a[open_]
        if not active.size:
            break
        a = active
        width = high[a] - low[a]
        with np.errstate(divide="ignore", invalid="ignore"):
            trial = low[a] - scaled_low[a] * width / (scaled_high[a] - scaled_low[a])
        inside = np.isfinite(trial) & (trial > low[a]) & (trial < high[a])
        trial = np.where(inside, trial, low[a] + 0.5 * width)
        value, normal = evaluate(starts[a] + trial[:, None] * direction[a], rows[a])
        slope = np.einsum("cj,cj->c", normal, direction[a])
        falling = slope < 0
        lo, hi = a[falling], a[~falling]
        # Illinois: an end kept a second time in a row has its slope halved
        scaled_high[lo] = np.where(kept[lo] == 1, 0.5 * scaled_high[lo], scaled_high[lo])
        scaled_low[hi] = np.where(kept[hi] == -1, 0.5 * scaled_low[hi], scaled_low[hi])
        low[lo], value_low[lo], slope_low[lo] = trial[falling], value[falling], slope[falling]
        normal_low[lo], scaled_low[lo], kept[lo] = normal[falling], slope[falling], 1
        high[hi], value_high[hi] = trial[~falling], value[~falling]
        slope_high[hi], normal_high[hi] = slope[~falling], normal[~falling]
        scaled_high[hi], kept[hi] = slope[~falling], -1
    nearer_low = value_low <= value_high
    bound = np.minimum(bound, np.minimum(value_low, value_high))
    fraction = np.where(nearer_low, low, high)
    normal = np.where(nearer_low[:, None], normal_low, normal_high)
    return bound, fraction, normal


def _dips(evaluate: _Evaluator, paths: np.ndarray, floor: float = -np.inf):
    """Distances and gradients at the samples of paths (B, T, dim), and the segments whose
    minimum lies inside: their path and segment indices, that minimum, where and its
    gradient. A segment whose minimum the tangents at its ends already bound to ``floor``
    or more gets that bound (at its nearer end) without a search."""
    values, normal = evaluate(paths, np.arange(len(paths)))
    if paths.shape[1] < 2:
        empty = np.zeros(0, dtype=int)
        return values, normal, (empty, empty, np.zeros(0), np.zeros(0),
                                np.zeros((0, paths.shape[2])))
    direction = paths[:, 1:] - paths[:, :-1]                               # (B, T-1, dim)
    leaving = np.einsum("btj,btj->bt", normal[:, :-1], direction)
    arriving = np.einsum("btj,btj->bt", normal[:, 1:], direction)
    b, k = np.nonzero((leaving < 0) & (arriving > 0))
    if b.size == 0:
        return values, normal, (b, k, np.zeros(0), np.zeros(0), np.zeros((0, paths.shape[2])))
    start, end = values[b, k], values[b, k + 1]
    later = end < start
    dip = np.minimum(start, end)
    fraction = later.astype(float)
    dip_normal = np.where(later[:, None], normal[b, k + 1], normal[b, k])
    if floor > -np.inf:
        slope_start, slope_end = leaving[b, k], arriving[b, k]
        with np.errstate(divide="ignore", invalid="ignore"):
            meet = (end - start - slope_end) / (slope_start - slope_end)
        tangents = start + slope_start * meet
        known = np.isfinite(tangents) & (tangents >= floor)
        dip[known] = np.minimum(tangents[known], dip[known])
        search = np.flatnonzero(~known)
    else:
        search = np.arange(b.size)
    if search.size:
        bs, ks = b[search], k[search]
        dip[search], fraction[search], dip_normal[search] = _segment_minima(
            evaluate, paths[bs, ks], paths[bs, ks + 1], bs, (values[bs, ks], normal[bs, ks]),
            (values[bs, ks + 1], normal[bs, ks + 1]))
    return values, normal, (b, k, dip, fraction, dip_normal)


def _profile_one(evaluate: _Evaluator, paths: np.ndarray, gradients: bool,
                 floor: float = -np.inf) -> PolylineProfile:
    """:func:`polyline_profile` for paths (B, T, dim), the obstacle(s) of ``evaluate``."""
    n_batch, n_t, _ = paths.shape
    values, normal, (b, k, dip, fraction, dip_normal) = _dips(evaluate, paths, floor)
    positions = np.broadcast_to(np.arange(n_t, dtype=float), (n_batch, n_t)).copy()
    if n_t < 2:
        return PolylineProfile(values, positions, normal if gradients else None)
    profile, where = values.copy(), positions.copy()
    # segment k's ends: the later one where it is nearer
    later = values[:, 1:] < values[:, :-1]
    profile[:, :-1] = np.where(later, values[:, 1:], values[:, :-1])
    where[:, :-1] = positions[:, :-1] + later
    best = normal.copy() if gradients else None
    if gradients:
        best[:, :-1] = np.where(later[..., None], normal[:, 1:], normal[:, :-1])
    # and its inside where it dips below both (each segment has at most one dip)
    lower = dip < profile[b, k]
    b, k = b[lower], k[lower]
    profile[b, k] = dip[lower]
    where[b, k] = k + fraction[lower]
    if gradients:
        best[b, k] = dip_normal[lower]
    return PolylineProfile(profile, where, best)


def segment_profile(obstacle: Obstacle, paths, positions: bool = False):
    """The smallest signed distance to ``obstacle`` on every segment of polylines, its ends
    included: shape (..., T - 1) for paths (..., T, dim); with ``positions`` also where
    along each segment (a fraction in [0, 1], the same shape)."""
    paths = np.asarray(paths, dtype=float)
    if paths.ndim < 2 or paths.shape[-1] != obstacle.dim or paths.shape[-2] < 2:
        raise ValueError(f"paths: expected shape (..., T >= 2, {obstacle.dim}), got "
                         f"{paths.shape}")
    flat = paths.reshape((-1,) + paths.shape[-2:])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        values, _, (b, k, dip, fraction, _) = _dips(_Evaluator([obstacle]), flat)
    segments = np.minimum(values[:, :-1], values[:, 1:])
    shape = paths.shape[:-2] + (paths.shape[-2] - 1,)
    if not positions:
        segments[b, k] = np.minimum(segments[b, k], dip)
        return segments.reshape(shape)
    at = (values[:, 1:] < values[:, :-1]).astype(float)
    inside = dip < segments[b, k]
    segments[b, k] = np.where(inside, dip, segments[b, k])
    at[b[inside], k[inside]] = fraction[inside]
    return segments.reshape(shape), at.reshape(shape)


def polyline_profile(obstacle: Obstacle, paths, gradients: bool = False,
                     floor: float | None = None) -> PolylineProfile:
    """The least signed distance to ``obstacle`` near every sample of polylines (module
    docstring).

    Parameters
    ----------
    obstacle : Obstacle
    paths : array_like, shape (..., T, dim)
        Samples in time order along axis -2.
    gradients : bool
        Also the distance's gradient where each value is attained.
    floor : float, optional
        Exact only below this value: a segment whose minimum is bound to ``floor`` or more
        by the tangents at its ends (the distance is convex along it) gets that lower bound,
        not the minimum itself, and no search (a cost that only charges distances below
        ``floor`` needs no more). Values below ``floor`` are exact; none is ever above the
        segment's minimum.

    Returns
    -------
    PolylineProfile
    """
    paths = np.asarray(paths, dtype=float)
    if paths.ndim < 2 or paths.shape[-1] != obstacle.dim:
        raise ValueError(f"paths: expected shape (..., T, {obstacle.dim}), got {paths.shape}")
    return _reshaped(_Evaluator([obstacle]), paths, gradients,
                     -np.inf if floor is None else float(floor))


def _reshaped(evaluate: _Evaluator, paths: np.ndarray, gradients: bool,
              floor: float = -np.inf) -> PolylineProfile:
    lead = paths.shape[:-2]
    flat = paths.reshape((-1,) + paths.shape[-2:])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        found = _profile_one(evaluate, flat, gradients, floor)
    shape = lead + paths.shape[-2:-1]
    return PolylineProfile(found.values.reshape(shape), found.positions.reshape(shape),
                           None if found.gradients is None
                           else found.gradients.reshape(shape + (paths.shape[-1],)))


def _merge(best: PolylineProfile | None, found: PolylineProfile) -> PolylineProfile:
    """The smaller of two profiles, sample by sample (where each value is attained too)."""
    if best is None:
        return found
    lower = found.values < best.values
    gradients = None
    if best.gradients is not None:
        gradients = np.where(lower[..., None], found.gradients, best.gradients)
    return PolylineProfile(np.where(lower, found.values, best.values),
                           np.where(lower, found.positions, best.positions), gradients)


def min_distance_along(obstacle_lists: Sequence[Sequence[Obstacle]] | Sequence[Obstacle],
                       paths, *, each: bool = False) -> PolylineProfile:
    """The least signed distance to any obstacle near every sample of polylines.

    Parameters
    ----------
    obstacle_lists : sequence of Obstacle, or (with ``each``) one sequence per path
    paths : array_like, shape (..., T, dim), or (K, T, dim) with ``each``
    each : bool
        ``obstacle_lists[i]`` are the obstacles of ``paths[i]``.

    Returns
    -------
    PolylineProfile
        Without gradients; +inf where there are no obstacles.
    """
    paths = np.asarray(paths, dtype=float)
    shape = paths.shape[:-1]
    if not each:
        best = None
        for obstacle in obstacle_lists:
            best = _merge(best, polyline_profile(obstacle, paths))
        if best is None:
            return PolylineProfile(np.full(shape, np.inf),
                                   np.broadcast_to(np.arange(shape[-1], dtype=float),
                                                   shape).copy(), None)
        return best
    values = np.full(shape, np.inf)
    positions = np.broadcast_to(np.arange(shape[-1], dtype=float), shape).copy()
    # One pass per kind for the balls and plain ellipses of every path (their parameters
    # stacked: a task whose obstacles move with the query has a list per path), one per
    # distinct obstacle for the rest.
    batches: dict = {}
    for i, obstacles in enumerate(obstacle_lists):
        for obstacle in check_obstacles(obstacles, paths.shape[-1], f"obstacle_lists[{i}]"):
            if isinstance(obstacle, Ball):
                key = "balls"
            elif isinstance(obstacle, Ellipse) and obstacle.uses_ellipse_distance():
                key = "ellipses"
            else:
                key = obstacle
            batches.setdefault(key, ([], []))
            batches[key][0].append(obstacle)
            batches[key][1].append(i)
    for key, (members, rows) in batches.items():
        rows = np.asarray(rows)
        evaluate = _Evaluator(members if isinstance(key, str) else [key])
        found = _reshaped(evaluate, paths[rows], False)
        # a path may have several members of one batch: the smallest of each sample
        for row, value, position in zip(rows, found.values, found.positions):
            lower = value < values[row]
            values[row] = np.where(lower, value, values[row])
            positions[row] = np.where(lower, position, positions[row])
    return PolylineProfile(values, positions, None)
