"""Seeded families of random 3-D point problems: a movement in space past a sphere, a box or
a capsule.

The 3-D counterpart of :mod:`tdmp.problem.families`. Every problem starts at the origin and
ends at goals ``(q0, H, z)`` beyond one obstacle standing on the way at ``y = c``: ``z`` is
fixed (1-D queries) or the second query (2-D queries). The obstacle is

* ``"sphere"``: a ball;
* ``"box"``: a cuboid turned about the vertical axis and tilted a little (a rotated box);
* ``"capsule"``: a post, a segment from below to above every movement, slightly slanted,
  with a radius (too tall to pass over: the movement must go round it).

*One-sided* problems put the obstacle to the left (``-x``) of every goal's straight line, so
that every demonstration passes it on its right and one smooth model exists by construction;
*two-sided* problems put it on the line to goals on both sides, with the singular query
``q0 = 0`` in the middle of the domain. Demonstrations are planned by
:func:`tdmp.plan_demonstrations` around the side of their goal; optionally a few "graze"
the obstacle (pulled towards the straight line until they come within the clearance or cut
into it), as careless recordings do.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..dmp import DMP
from ..geometry.shapes import Box, Capsule, Sphere
from ..util.validation import TdmpError, check_choice, check_positive
from .definition import Problem
from .demo_planner import plan_demonstrations
from .demonstration_data import Demonstrations
from .families import FamilyProblem, checked_draw_settings, draw_count, graze_some
from .query_maps import AffineMap
from .task import Task

__all__ = ["POINT_OBSTACLES", "point_family", "random_point_problem"]

#: The obstacle kinds of :func:`random_point_problem`.
POINT_OBSTACLES = ("sphere", "box", "capsule")


@dataclass
class _PointLayout:
    """A drawn 3-D problem's geometry; ``task`` is built once and cached."""

    sides: str
    query_dim: int
    kind: str
    height: float
    center_y: float
    goal_z: float
    obstacle: Sphere | Box | Capsule
    width: float
    clearance: float
    bounds: list

    @functools.cached_property
    def task(self) -> Task:
        # the goal (q0, height, q1 or goal_z), declared affine for the clearance certificate
        matrix = np.zeros((3, self.query_dim))
        matrix[0, 0] = 1.0
        if self.query_dim == 2:
            matrix[2, 1] = 1.0
        offset = [0.0, self.height, 0.0 if self.query_dim == 2 else self.goal_z]
        return Task(start=np.zeros(3), goal=AffineMap(matrix, offset), obstacles=[self.obstacle],
                    query_bounds=self.bounds, clearance=self.clearance)

    def waypoints(self, margin: float):
        """The planner's waypoint per query: beside the obstacle, on the goal's side, at the
        height the straight line has there."""
        def waypoint(q):
            side = 1.0 if self.sides == "one" or q[0] >= 0 else -1.0
            z = (float(q[1]) if self.query_dim == 2 else self.goal_z) * self.center_y / self.height
            return [(side * (self.width + self.clearance + margin + 0.3), self.center_y, z)]
        return waypoint

    def description(self) -> dict:
        obstacle = self.obstacle
        shape = {"sphere": lambda: {"center": obstacle.center, "radius": obstacle.radius},
                 "box": lambda: {"center": obstacle.center,
                                 "half_extents": obstacle.half_extents,
                                 "rotation": obstacle.rotation},
                 "capsule": lambda: {"start": obstacle.start, "end": obstacle.end,
                                     "radius": obstacle.radius}}[self.kind]()
        return {"sides": self.sides, "query_dim": self.query_dim, "obstacle": self.kind,
                "shape": {k: (np.asarray(v).tolist() if v is not None else None)
                          for k, v in shape.items()},
                "height": self.height, "center_y": self.center_y, "goal_z": self.goal_z,
                "width": self.width, "clearance": self.clearance,
                "query_bounds": [list(b) for b in self.bounds]}


def _turned(yaw: float, tilt: float) -> np.ndarray:
    """A rotation about z by ``yaw`` after one about x by ``tilt``."""
    cy, sy, ct, st = math.cos(yaw), math.sin(yaw), math.cos(tilt), math.sin(tilt)
    about_z = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    about_x = np.array([[1.0, 0.0, 0.0], [0.0, ct, -st], [0.0, st, ct]])
    return about_z @ about_x


def _draw_obstacle(rng, kind: str, center_y: float, reach_z: float):
    """The obstacle and its half-width along x (how far right of x = 0 it reaches)."""
    if kind == "sphere":
        radius = float(rng.uniform(0.8, 1.6))
        return Sphere(center=(0.0, center_y, 0.0), radius=radius), radius
    if kind == "box":
        half = np.array([rng.uniform(0.6, 1.3), rng.uniform(0.4, 1.0), rng.uniform(0.8, 1.6)])
        rotation = _turned(float(rng.uniform(-0.6, 0.6)), float(rng.uniform(-0.2, 0.2)))
        box = Box(center=(0.0, center_y, 0.0), half_extents=tuple(half), rotation=rotation)
        return box, float(np.abs(np.array(box.rotation)[0]) @ half)
    radius = float(rng.uniform(0.5, 1.1))
    lean = rng.uniform(-0.3, 0.3, size=2)
    top = reach_z + radius + 1.0   # above and below every movement: no way over it
    capsule = Capsule(start=(-lean[0], center_y - lean[1], -top),
                      end=(lean[0], center_y + lean[1], top), radius=radius)
    return capsule, radius + abs(float(lean[0]))


def _draw_point_layout(rng, sides: str, query_dim: int, kind: str | None) -> _PointLayout:
    """The obstacle, goals and query bounds (the draws in a fixed order)."""
    height = float(rng.uniform(7.0, 10.0))
    center_y = float(height * rng.uniform(0.4, 0.6))
    kind = kind or str(rng.choice(POINT_OBSTACLES))
    goal_z = float(rng.uniform(-0.5, 0.5))
    z_span = float(rng.uniform(0.5, 1.5))
    obstacle, width = _draw_obstacle(rng, kind, center_y, max(abs(goal_z), z_span))
    clearance = float(rng.uniform(0.05, 0.2))
    if sides == "one":
        low = float(rng.uniform(0.2, 0.8)) * width   # the lowest goals' lines cut into it
        bounds = [(low, low + float(rng.uniform(3.0, 6.0)))]
    else:
        span = float(rng.uniform(2.5, 5.0))
        bounds = [(-span, span)]
    if query_dim == 2:
        bounds.append((-z_span, z_span))
    return _PointLayout(sides=sides, query_dim=query_dim, kind=kind, height=height,
                        center_y=center_y, goal_z=goal_z, obstacle=obstacle, width=width,
                        clearance=clearance, bounds=bounds)


def _draw_point_queries(rng, layout: _PointLayout, n_demos) -> np.ndarray:
    """Random queries covering the ends of the first axis, off the singular query."""
    m = draw_count(rng, n_demos, 8 if layout.query_dim == 2 else 5, 30)
    lows, highs = np.array(layout.bounds).T
    queries = lows + rng.random((m, layout.query_dim)) * (highs - lows)
    queries[0, 0], queries[1, 0] = lows[0], highs[0]
    if layout.sides == "two":
        near = 0.05 * max(abs(lows[0]), abs(highs[0]))
        queries[:, 0] = np.where(np.abs(queries[:, 0]) < near,
                                 np.sign(queries[:, 0] + 1e-12) * near, queries[:, 0])
    return queries


def random_point_problem(random_state: int = 0, *, sides: str = "one", query_dim: int = 1,
                         obstacle: str | None = None, n_demos: int | None = None,
                         grazing: int | None = None, n_basis: int = 20,
                         n_times: int = 200) -> FamilyProblem:
    """Draw one 3-D point problem (module docstring).

    Parameters
    ----------
    random_state : int
        Seed of the layout, the queries and the grazing; a rerun with it gives the same
        problem.
    sides : {"one", "two"}
        ``"one"``: the obstacle left of every goal's line, every demonstration passes it
        on its right. ``"two"``: on the line, goals on both sides of ``q0 = 0``.
    query_dim : {1, 2}
        1: the query is the goal's x. 2: (goal x, goal z).
    obstacle : {"sphere", "box", "capsule"}, optional
        Random by default.
    n_demos : int, optional
        Default: random in [5, 30] (at least 8 for 2-D queries).
    grazing : int, optional
        How many demonstrations graze or cut into the obstacle (default: 0-2 at random).
    n_basis, n_times : int
        DMP basis functions and samples of the 1 s movements.

    Returns
    -------
    FamilyProblem
        Named ``"point-<sides>-<k>d-<seed>"``.
    """
    n_demos, grazing, n_times = _checked_point_settings(random_state, sides, query_dim,
                                                        obstacle, n_demos, grazing, n_times)
    rng = np.random.default_rng(random_state)
    layout = _draw_point_layout(rng, sides, query_dim, obstacle)
    queries = _draw_point_queries(rng, layout, n_demos)
    times = np.linspace(0.0, 1.0, n_times)
    margin = float(rng.uniform(0.2, 0.5))
    demos = plan_demonstrations(layout.task, queries, times, waypoints=layout.waypoints(margin),
                                margin=margin)
    trajectories = demos.trajectories.copy()
    depths = graze_some(rng, layout, queries, trajectories, times, None, grazing)
    # the outlier and the grazing demonstrations are planted (their description names
    # them): no DemonstrationWarning about them
    problem = Problem(dmp=DMP(n_basis=n_basis), task=layout.task,
                      demos=Demonstrations(queries, trajectories, times), warn=False)
    description = {**layout.description(), "n_demos": len(queries),
                   "grazing": {str(i): v for i, v in depths.items()}}
    return FamilyProblem(problem=problem, name=f"point-{sides}-{query_dim}d-{random_state}",
                         sides=sides, description=description)


def _checked_point_settings(random_state, sides, query_dim, obstacle, n_demos, grazing,
                            n_times) -> tuple:
    """random_point_problem's settings checked: n_demos, grazing and n_times as integers."""
    checked = checked_draw_settings("random_point_problem", random_state, sides, query_dim,
                                     n_demos, grazing, n_times)
    if obstacle is not None:
        check_choice(obstacle, POINT_OBSTACLES, "random_point_problem obstacle")
    return checked


def point_family(n: int, *, random_state: int = 0, sides: str = "one", query_dims=(1, 2),
                 obstacles=POINT_OBSTACLES, **settings) -> list[FamilyProblem]:
    """``n`` problems drawn with seeds ``random_state, random_state + 1, ...``.

    Query dimensions alternate over ``query_dims`` and obstacle kinds over ``obstacles``
    (so that 6 consecutive problems cover every pair of the defaults); other keyword
    arguments go to :func:`random_point_problem`.
    """
    n = check_positive(n, "point_family n", integer=True)
    for name, value in (("query_dims", query_dims), ("obstacles", obstacles)):
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or not len(value):
            raise TdmpError(f"point_family {name}: expected a non-empty sequence, got "
                            f"{value!r}")
    import inspect

    unknown = sorted(set(settings) - set(inspect.signature(random_point_problem).parameters))
    if unknown or {"query_dim", "obstacle"} & set(settings):
        raise TdmpError(f"point_family: unknown setting(s) {unknown or sorted(settings)} "
                        f"(random_point_problem's keywords; query_dims and obstacles "
                        f"alternate)")
    return [random_point_problem(random_state + i, sides=sides,
                                 query_dim=query_dims[i % len(query_dims)],
                                 obstacle=obstacles[(i // len(query_dims)) % len(obstacles)],
                                 **settings)
            for i in range(n)]
