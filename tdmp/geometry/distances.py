"""Lists of obstacles: what a task's obstacles may be in its workspace (checked in one place,
with a line that names the bad entry), and the smallest signed distance of points to any
obstacle of a list, batched over many lists.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..util.validation import TdmpError, as_float_array
from .ellipse import Ellipse
from .shapes import Box, Capsule, Circle, Obstacle, Sphere, as_points

__all__ = ["OBSTACLE_KINDS", "check_obstacles", "describe_obstacle", "min_signed_distance",
           "min_signed_distance_each"]


#: The obstacles the solvers take, by dimension (their distances written for numpy and
#: CasADi alike, with gradients).
OBSTACLE_KINDS = {2: ((Circle, Ellipse, Box, Capsule),
              "a planar obstacle (tdmp.Circle, tdmp.Ellipse, or a tdmp.Box or tdmp.Capsule "
              "with 2-D coordinates)"),
          3: ((Sphere, Box, Capsule),
              "a 3-D obstacle (tdmp.Sphere, or a tdmp.Box or tdmp.Capsule with 3-D "
              "coordinates)")}


def describe_obstacle(obstacle) -> str:
    name = type(obstacle).__name__
    dim = getattr(obstacle, "dim", None) if isinstance(obstacle, Obstacle) else None
    return f"a {dim}-D {name}" if isinstance(obstacle, (Box, Capsule)) else name


def check_obstacles(obstacles, dim: int | None, where: str = "obstacles",
                    dim_reason: str = "") -> list[Obstacle]:
    """A task's obstacles as a list, each of the kinds the solvers take in ``dim``
    dimensions: circles, ellipses, rectangles (:class:`Box`) and capsules in the plane;
    spheres, boxes and capsules in 3-D.

    ``dim=None`` takes the first obstacle's dimension (2 or 3) and requires the same of the
    rest. ``dim_reason`` (why ``dim`` is what it is) is added to the message about an
    obstacle of the other dimension. Only these kinds: the solvers rely on their distances
    being written for numpy and CasADi alike, with gradients.
    """
    if isinstance(obstacles, (str, bytes, Obstacle)):
        raise TdmpError(f"{where}: expected a list of obstacles, got "
                        f"{type(obstacles).__name__}")
    try:
        obstacles = list(obstacles)
    except TypeError:
        raise TdmpError(f"{where}: expected a list of obstacles, got "
                        f"{type(obstacles).__name__}") from None
    if not obstacles:
        return obstacles
    inferred = dim is None and isinstance(obstacles[0], Obstacle)
    if inferred:
        dim = obstacles[0].dim
    if dim is not None and dim not in OBSTACLE_KINDS:
        raise TdmpError(f"{where}: obstacles are planar or 3-D; this movement is {dim}-D")
    allowed, wanted = OBSTACLE_KINDS[2 if dim is None else dim]
    for i, obstacle in enumerate(obstacles):
        if not isinstance(obstacle, allowed) or obstacle.dim != dim:
            reason = ""
            if isinstance(obstacle, (Circle, Ellipse, Sphere, Box, Capsule)):
                reason = (" (the task's obstacles must all be planar or all 3-D)" if inferred
                          else f" ({dim_reason})" if dim_reason else "")
            raise TdmpError(f"{where}[{i}]: expected {wanted}, got {describe_obstacle(obstacle)}"
                            f"{reason}")
    return obstacles


def min_signed_distance_each(obstacle_lists: Sequence[Sequence[Obstacle]],
                             paths: np.ndarray) -> np.ndarray:
    """``min_signed_distance(obstacle_lists[i], paths[i])`` for every i: shape (K, T).

    For obstacles that differ between paths (a task whose obstacles depend on the query):
    the ellipses of all paths go through the Newton steps together, once, instead of once
    per path and ellipse (whose numpy overhead was most of a verification grid's time).
    """
    paths = as_points(paths, np.shape(paths)[-1] if np.ndim(paths) else 2)
    if paths.ndim != 3 or len(obstacle_lists) != len(paths):
        raise TdmpError(f"min_signed_distance_each: expected paths of shape (K, T, dim) for "
                        f"K = {len(obstacle_lists)} obstacle lists, got {paths.shape}")
    result = np.full(paths.shape[:-1], np.inf)
    ellipses, rows = [], []
    for i, obstacles in enumerate(obstacle_lists):
        for obstacle in check_obstacles(obstacles, paths.shape[-1], f"obstacle_lists[{i}]"):
            if isinstance(obstacle, Ellipse) and obstacle.uses_ellipse_distance():
                ellipses.append(obstacle)
                rows.append(i)
            else:
                np.minimum(result[i], obstacle.signed_distance(paths[i]), out=result[i])
    if ellipses:
        distances = Ellipse.batch_distance(ellipses, paths[rows])
        for distance, i in zip(distances, rows):
            np.minimum(result[i], distance, out=result[i])
    return result


def min_signed_distance(obstacles: Sequence[Obstacle], points) -> np.ndarray:
    """Smallest signed distance of each point to any obstacle: shape ``points.shape[:-1]``.

    With no obstacles the result is +inf everywhere.
    """
    if (isinstance(obstacles, (str, bytes, Obstacle)) or not hasattr(obstacles, "__iter__")
            or not all(isinstance(o, Obstacle) for o in obstacles)):
        raise TdmpError("min_signed_distance: expected a list of tdmp obstacles")
    obstacles = list(obstacles)
    dims = {o.dim for o in obstacles}
    if len(dims) > 1:
        raise TdmpError("min_signed_distance: planar and 3-D obstacles mixed")
    points = as_points(points, dims.pop() if dims else as_float_array(points, "points").shape[-1]
                        if np.ndim(points) else 2)
    result = np.full(points.shape[:-1], np.inf)
    for obstacle in obstacles:
        np.minimum(result, obstacle.signed_distance(points), out=result)
    return result
