"""Whether any path can keep the clearance: the free space between start and goal, on a grid.

A point that keeps ``clearance`` from every obstacle lies in the free space F = {p : sd_o(p) >=
clearance for every o}. If the start and the goal lie in different connected parts of F, no
movement from one to the other keeps the clearance, however it is planned or fitted. This is
decided conservatively on a grid of cells: a cell is *blocked* when one obstacle keeps every
point of it within the clearance. The signed distance of a convex obstacle is convex, so its
largest value over a cell (a box) is at one of the cell's corners: the test is exact, corner
values below the clearance. Unblocked cells are joined to every neighbour they touch (faces,
edges and corners); a continuous path of F passes only through unblocked cells, from each to a
neighbour, so start and goal in different components of unblocked cells proves that none
exists. The converse is not claimed: where the grid is too coarse to see a wall, the answer is
"maybe" (``None``), never a false refusal.

The grid is fine (:data:`FINE_CELLS` per axis in the plane, :data:`FINE_CELLS_3D` in space)
over the box of the start and goal widened by their distance on every side, and coarser (a
geometric progression) out to every obstacle's extent plus a free border, so an obstacle
that reaches far (a wall across the plane) is seen whole; with a tensor grid, cells far out
along a wall stay thin across it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .ellipse import Ellipse
from .shapes import Ball, Box, Capsule, Obstacle

__all__ = ["FINE_CELLS", "FINE_CELLS_3D", "bounding_box", "separation"]

FINE_CELLS = 400
FINE_CELLS_3D = 56
#: Growth of the cells outside the fine region, per cell.
GROWTH = 1.3


def bounding_box(obstacle: Obstacle) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned box (low, high) that contains ``obstacle``."""
    if isinstance(obstacle, Ball):
        center = np.asarray(obstacle.center, dtype=float)
        return center - obstacle.radius, center + obstacle.radius
    if isinstance(obstacle, Ellipse):
        center = np.asarray(obstacle.center, dtype=float)
        a, b = obstacle.radii
        c, s = math.cos(obstacle.angle), math.sin(obstacle.angle)
        half = np.array([math.hypot(a * c, b * s), math.hypot(a * s, b * c)])
        return center - half, center + half
    if isinstance(obstacle, Box):
        axes = (np.eye(obstacle.dim) if obstacle.rotation_axes is None
                else np.asarray(obstacle.rotation_axes))
        half = np.abs(axes) @ np.asarray(obstacle.half_extents, dtype=float)
        center = np.asarray(obstacle.center, dtype=float)
        return center - half, center + half
    if isinstance(obstacle, Capsule):
        ends = np.array([obstacle.start, obstacle.end], dtype=float)
        return ends.min(axis=0) - obstacle.radius, ends.max(axis=0) + obstacle.radius
    raise TypeError(f"no bounding box for {type(obstacle).__name__}")


def _axis(low: float, high: float, outer_low: float, outer_high: float,
          cells: int) -> np.ndarray:
    """Cell edges along one axis: ``cells`` equal cells over [low, high], growing by
    :data:`GROWTH` outwards to [outer_low, outer_high]."""
    fine = np.linspace(low, high, cells + 1)
    step = (high - low) / cells
    below, edge, size = [], low, step
    while edge > outer_low:
        size *= GROWTH
        edge -= size
        below.append(edge)
    above, edge, size = [], high, step
    while edge < outer_high:
        size *= GROWTH
        edge += size
        above.append(edge)
    return np.concatenate([np.array(below[::-1]), fine, np.array(above)])


def _labels_at(points: np.ndarray, edges: list[np.ndarray], labels: np.ndarray) -> np.ndarray:
    """The component label of the cell containing each point (n, dim); 0 where that cell is
    blocked (a point on a cell boundary is given one of its cells)."""
    index = tuple(np.clip(np.searchsorted(e, points[:, j], side="right") - 1, 0, len(e) - 2)
                  for j, e in enumerate(edges))
    return labels[index]


def separation(obstacles: Sequence[Obstacle], pairs: Sequence[tuple], clearance: float, *,
               within: float | None = None) -> list[str | None]:
    """For each (start, goal) pair, why no path between them keeps ``clearance`` from the
    obstacles, or ``None`` where the grid finds a way (or cannot tell).

    Parameters
    ----------
    obstacles : sequence of Obstacle
        Of one dimension, 2 or 3; the same for every pair.
    pairs : sequence of (start, goal)
        Points of that dimension.
    clearance : float
    within : float, optional
        Only paths that stay within this distance of the box of the starts and goals count
        (a planner's detour limit): what lies beyond is treated as blocked. Default: any
        path, however far round.

    Returns
    -------
    list of str or None
        A reason names the obstacles that close the start's part of the free space off
        ("obstacles 0, 3 enclose the start or cut across the way").
    """
    from scipy import ndimage

    obstacles = list(obstacles)
    if not obstacles or not len(pairs):
        return [None] * len(pairs)
    dim = obstacles[0].dim
    ends = np.array([[np.asarray(s, float), np.asarray(g, float)] for s, g in pairs])
    low, high = ends.reshape(-1, dim).min(axis=0), ends.reshape(-1, dim).max(axis=0)
    spread = max(float(np.max(high - low)), 10.0 * clearance, 1e-6)
    low, high = low - spread, high + spread
    boxes = np.array([bounding_box(o) for o in obstacles])               # (O, 2, dim)
    border = clearance + 0.1 * spread
    outer_low = np.minimum(boxes[:, 0].min(axis=0), low) - border
    outer_high = np.maximum(boxes[:, 1].max(axis=0), high) + border
    if within is not None:
        reach = float(within) + spread
        outer_low = np.maximum(outer_low, low + spread - reach)
        outer_high = np.minimum(outer_high, high - spread + reach)
    cells = FINE_CELLS if dim == 2 else FINE_CELLS_3D
    edges = [_axis(low[j], high[j], outer_low[j], outer_high[j], cells) for j in range(dim)]
    corners = np.stack(np.meshgrid(*edges, indexing="ij"), axis=-1)       # vertices
    owner = np.full(tuple(len(e) - 1 for e in edges), -1)
    for index, obstacle in enumerate(obstacles):
        # Beyond its bounding box widened by the clearance no point is within the clearance
        # of an obstacle (it lies inside that box): only the vertices inside are measured,
        # a small part of the grid for most obstacles (an ellipse's distance is iterative).
        near = np.all((corners >= boxes[index, 0] - clearance)
                      & (corners <= boxes[index, 1] + clearance), axis=-1)
        inside = np.zeros(near.shape, dtype=bool)
        if near.any():
            inside[near] = obstacle.signed_distance(corners[near]) < clearance
        # a cell is blocked by this obstacle when every one of its corners is
        covered = np.ones(owner.shape, dtype=bool)
        for offset in np.ndindex(*(2,) * dim):
            covered &= inside[tuple(slice(o, o + n) for o, n in zip(offset, owner.shape))]
        owner[(owner < 0) & covered] = index
    free = owner < 0
    labels, _ = ndimage.label(free, structure=np.ones((3,) * dim, dtype=int))
    start_parts = _labels_at(ends[:, 0], edges, labels)
    goal_parts = _labels_at(ends[:, 1], edges, labels)
    reasons: list[str | None] = []
    closed: dict = {}   # start part -> why (the same for every pair that starts in it)
    for start_part, goal_part in zip(start_parts, goal_parts):
        # on a blocked cell (the ends are checked elsewhere: cannot tell), or joined
        if start_part == 0 or goal_part == 0 or start_part == goal_part:
            reasons.append(None)
            continue
        if start_part not in closed:
            rim = ndimage.binary_dilation(labels == start_part,
                                          structure=np.ones((3,) * dim, dtype=bool))
            closing = sorted({int(i) for i in np.unique(owner[rim & ~free])})
            names = ", ".join(str(i) for i in closing)
            which = "obstacle" if len(closing) == 1 else "obstacles"
            verb = "encloses" if len(closing) == 1 else "enclose"
            where = "" if within is None else f" within {within:.3g} of the start and goal"
            closed[start_part] = (f"{which} {names} {verb} the start or cut across the way "
                                  f"to the goal at this clearance{where}")
        reasons.append(closed[start_part])
    return reasons
