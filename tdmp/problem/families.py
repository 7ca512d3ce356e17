"""Seeded families of random planar problems, for tests, benchmarks and stress-testing settings.

Every problem starts at the origin and ends at goals ``(q0, H)`` above one or two obstacles.
:func:`random_problem` draws one; :func:`problem_family` draws ``n`` from one seed.

*One-sided* problems put the main obstacle (a circle or an ellipse, optionally sized by the
query) to the left of every goal's straight line, so that every demonstration passes it on its
right: one smooth model exists by construction. *Two-sided* problems put it on the line to
goals on both sides, with the singular query in the middle of the domain; demonstrations pass
on the side of their goal, and no single smooth model exists (the paper's Fig. 1).

Demonstrations are made by the planner (:func:`tdmp.plan_demonstrations`) at random
("irregular") or regular queries. Optionally one outlier is bent through the obstacle, and a
few "grazing" demonstrations are pulled towards the straight line until they come within
``clearance`` of the obstacle or cut into it, as careless recordings do.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..dmp import DMP
from ..geometry.ellipse import Ellipse
from ..geometry.shapes import Box, Circle
from ..util.validation import TdmpError, check_choice, check_flag, check_positive
from .definition import Problem
from .demo_planner import plan_demonstrations
from .demonstration_data import Demonstrations
from .planner import line_path, min_jerk_profile
from .query_maps import AffineMap, Lipschitz
from .task import Task

__all__ = ["FamilyProblem", "problem_family", "random_problem"]

SIDES = ("one", "two")


@dataclass
class FamilyProblem:
    """A generated problem and how it was drawn.

    Attributes
    ----------
    problem : tdmp.Problem
    name : str
        ``"<sides>-<k>d-<seed>"``.
    sides : {"one", "two"}
        Whether a single smooth model exists (``"one"``) or the domain has a singular query.
    description : dict
        Every random choice (JSON-serialisable): obstacle kind and numbers, query bounds,
        number of demonstrations, which demonstration is the outlier, which ones graze.
    """

    problem: Problem
    name: str
    sides: str
    description: dict = field(default_factory=dict)


def draw_count(rng, value, low, high) -> int:
    """A family's demonstration count: ``value`` (checked) if given, else drawn from
    ``low`` to ``high`` with ``rng``."""
    if value is None:
        return int(rng.integers(low, high + 1))
    return check_positive(value, "random_problem n_demos", integer=True)


def random_problem(random_state: int = 0, *, sides: str = "one", query_dim: int = 1,
                   obstacle: str | None = None, n_obstacles: int | None = None,
                   n_demos: int | None = None, outlier: bool | None = None,
                   grazing: int | None = None, regular: bool | None = None,
                   n_basis: int = 20, n_times: int = 200) -> FamilyProblem:
    """Draw one planar problem.

    Parameters
    ----------
    random_state : int
        Seed; the same seed and settings give the same problem.
    sides : {"one", "two"}
        One-sided (a single model exists) or two-sided (singular query mid-domain).
    query_dim : {1, 2}
        1: the query is the goal's x. 2: (goal x, obstacle half-width): the main obstacle is
        then an ellipse whose half-width along x is the second query.
    obstacle : {"circle", "ellipse", "rectangle"}, optional
        Kind of the main obstacle for 1-D queries (random between a circle and an ellipse by
        default; 2-D queries always use an ellipse). Circles may grow with the query (drawn
        at random); a rectangle (:class:`tdmp.Box` in the plane) is turned by a random
        angle of up to 0.4 rad (drawn for rectangles only, so that the other kinds' seeds
        give the problems they always gave).
    n_obstacles : {1, 2}, optional
        A second, smaller circle on the right of every movement (random by default).
    n_demos : int, optional
        Default: random in [5, 30] (at least 8 for 2-D queries).
    outlier : bool, optional
        Bend one demonstration through the main obstacle (random by default).
    grazing : int, optional
        How many demonstrations graze or cut into the obstacle (default: 0-2 at random).
    regular : bool, optional
        Demonstrations on a regular grid of queries instead of random ones (random by
        default, one in four).
    n_basis, n_times : int
        DMP basis functions and samples of the 1 s movements.

    Returns
    -------
    FamilyProblem
    """
    settings = _checked_settings(random_state, sides, query_dim, obstacle, n_obstacles, n_demos,
                                 outlier, grazing, regular, n_times)
    rng = np.random.default_rng(random_state)
    layout = _draw_layout(rng, sides, query_dim, obstacle, n_obstacles)
    queries, is_regular = _draw_queries(rng, layout, settings["n_demos"], regular)
    times = np.linspace(0.0, 1.0, settings["n_times"])
    margin = float(rng.uniform(0.2, 0.5))
    demos = plan_demonstrations(layout.task, queries, times, waypoints=layout.waypoints(margin),
                                margin=margin)
    trajectories = demos.trajectories.copy()
    outlier_index = _bend_outlier(rng, layout, queries, trajectories, times, outlier)
    depths = graze_some(rng, layout, queries, trajectories, times, outlier_index,
                         settings["grazing"])
    # the outlier and the grazing demonstrations are planted (their description names
    # them): no DemonstrationWarning about them
    problem = Problem(dmp=DMP(n_basis=n_basis), task=layout.task,
                      demos=Demonstrations(queries, trajectories, times), warn=False)
    description = {
        **layout.description(), "n_demos": len(queries), "regular": is_regular,
        "outlier": outlier_index, "grazing": {str(i): v for i, v in depths.items()},
    }
    return FamilyProblem(problem=problem, name=f"{sides}-{query_dim}d-{random_state}",
                         sides=sides, description=description)


def _checked_settings(random_state, sides, query_dim, obstacle, n_obstacles, n_demos, outlier,
                      grazing, regular, n_times) -> dict:
    """random_problem's settings checked, with n_demos, grazing and n_times as integers."""
    n_demos, grazing, n_times = checked_draw_settings("random_problem", random_state, sides,
                                                       query_dim, n_demos, grazing, n_times)
    if n_obstacles is not None and (isinstance(n_obstacles, bool)
                                    or n_obstacles not in (1, 2)):
        raise TdmpError(f"random_problem n_obstacles: expected 1 or 2, got {n_obstacles!r}")
    for name, value in (("outlier", outlier), ("regular", regular)):
        if value is not None:
            check_flag(value, f"random_problem {name}")
    check_choice(obstacle, (None, "circle", "ellipse", "rectangle"), "random_problem obstacle")
    return {"n_demos": n_demos, "grazing": grazing, "n_times": n_times}


def checked_draw_settings(where: str, random_state, sides, query_dim, n_demos, grazing,
                           n_times) -> tuple:
    """The settings every family generator shares (``where`` names it in the messages),
    checked: (n_demos, grazing, n_times) as integers (or None where not given)."""
    if isinstance(random_state, bool) or not isinstance(random_state, (int, np.integer)) \
            or random_state < 0:
        raise TdmpError(f"{where} random_state: expected an integer >= 0, got "
                        f"{random_state!r}")
    check_choice(sides, SIDES, f"{where} sides")
    if isinstance(query_dim, bool) or query_dim not in (1, 2):
        raise TdmpError(f"{where} query_dim: expected 1 or 2, got {query_dim!r}")
    if n_demos is not None:
        n_demos = check_positive(n_demos, f"{where} n_demos", integer=True)
        if not 3 <= n_demos <= 1000:
            raise TdmpError(f"{where} n_demos: expected 3 to 1000, got {n_demos}")
    if grazing is not None:
        grazing = check_positive(grazing, f"{where} grazing", integer=True, allow_zero=True)
        if n_demos is not None and grazing > n_demos // 2:
            raise TdmpError(f"{where} grazing: at most half the demonstrations "
                            f"({n_demos // 2}), got {grazing}")
    n_times = check_positive(n_times, f"{where} n_times", integer=True)
    if not 10 <= n_times <= 100000:
        raise TdmpError(f"{where} n_times: expected 10 to 100000, got {n_times}")
    return n_demos, grazing, n_times


@dataclass
class _Layout:
    """A drawn problem's geometry: heights, the obstacles, the query bounds.

    ``second_x`` is set by :func:`_draw_layout` after the rest (it depends on the widest
    detour); ``task`` is built once and cached."""

    sides: str
    query_dim: int
    kind: str
    height: float
    center_y: float
    half_height: float
    base_width: float
    growth: float
    clearance: float
    bounds: list
    second: bool
    second_radius: float
    second_y: float
    second_x: float = 0.0
    angle: float = 0.0

    @property
    def max_x(self) -> float:
        """The largest goal |x|."""
        return max(abs(self.bounds[0][0]), abs(self.bounds[0][1]))

    def main_obstacle(self, q):
        if self.query_dim == 2:
            return Ellipse(center=(0.0, self.center_y), radii=(float(q[1]), self.half_height))
        if self.kind == "circle":
            return Circle(center=(0.0, self.center_y),
                          radius=self.base_width + self.growth * abs(float(q[0])))
        if self.kind == "rectangle":
            return Box(center=(0.0, self.center_y),
                       half_extents=(self.base_width, self.half_height), angle=self.angle)
        return Ellipse(center=(0.0, self.center_y), radii=(self.base_width, self.half_height))

    def reach(self, q) -> float:
        """How far the main obstacle reaches along x from its center at query ``q``."""
        obstacle = self.main_obstacle(q)
        if isinstance(obstacle, Circle):
            return obstacle.radius
        if isinstance(obstacle, Box):
            c, s = abs(np.cos(self.angle)), abs(np.sin(self.angle))
            return c * self.base_width + s * self.half_height
        return obstacle.radii[0]

    def obstacles(self, q):
        found = [self.main_obstacle(q)]
        if self.second:
            found.append(Circle(center=(self.second_x, self.second_y),
                                radius=self.second_radius))
        return found

    @property
    def obstacle_lipschitz(self) -> float:
        """How fast any obstacle's signed distance can move with the query: the circle's
        radius grows by ``growth`` per unit of |q0|; the ellipse of a 2-D query has the
        half-width q1 (a change of one radius by r moves the boundary by at most r)."""
        if self.query_dim == 2:
            return 1.0
        return self.growth if self.kind == "circle" else 0.0

    @functools.cached_property
    def task(self) -> Task:
        # the goal (q0, height), declared affine, and the obstacles' Lipschitz constant: what
        # the clearance certificate needs (tdmp.task.certificate)
        matrix = np.zeros((2, self.query_dim))
        matrix[0, 0] = 1.0
        return Task(start=np.zeros(2), goal=AffineMap(matrix, [0.0, self.height]),
                    obstacles=Lipschitz(self.obstacles, self.obstacle_lipschitz),
                    query_bounds=self.bounds, clearance=self.clearance)

    def waypoints(self, margin: float):
        """The planner's waypoint per query: beside the main obstacle, on the goal's side."""
        def waypoint(q):
            side = 1.0 if self.sides == "one" or q[0] >= 0 else -1.0
            return [(side * (self.reach(q) + self.clearance + margin + 0.3), self.center_y)]
        return waypoint

    def description(self) -> dict:
        return {
            "sides": self.sides, "query_dim": self.query_dim, "obstacle": self.kind,
            "height": self.height, "center_y": self.center_y, "width": self.base_width,
            "half_height": self.half_height, "growth": self.growth,
            "clearance": self.clearance, "query_bounds": [list(b) for b in self.bounds],
            **({"angle": self.angle} if self.kind == "rectangle" else {}),
            "second_obstacle": ([self.second_x, self.second_y, self.second_radius]
                                if self.second else None),
        }


def _draw_layout(rng, sides, query_dim, obstacle, n_obstacles) -> _Layout:
    """The obstacles, goals and query bounds (the draws in a fixed order: a seed's problem
    must not change)."""
    height = float(rng.uniform(7.0, 10.0))
    center_y = float(height * rng.uniform(0.4, 0.6))
    kind = "ellipse" if query_dim == 2 else obstacle or str(rng.choice(["circle", "ellipse"]))
    half_height = float(rng.uniform(0.6, 1.4))
    base_width = float(rng.uniform(0.8, 1.6))
    growth = float(rng.choice([0.0, rng.uniform(0.05, 0.15)])) if kind == "circle" else 0.0
    clearance = float(rng.uniform(0.05, 0.2))
    if sides == "one":
        # Goals right of the obstacle: the lowest goals' straight lines cut into it.
        low = float(rng.uniform(0.2, 0.8)) * base_width
        bounds = [(low, low + float(rng.uniform(3.0, 6.0)))]
    else:
        span = float(rng.uniform(2.5, 5.0))
        bounds = [(-span, span)]
    if query_dim == 2:
        # Half-widths up to about a quarter of the height: movements must bend far round it.
        width_low = float(rng.uniform(0.6, 1.4))
        bounds.append((width_low, width_low + float(rng.uniform(0.4, 1.2))))
    second = (n_obstacles if n_obstacles is not None else int(rng.integers(1, 3))) == 2
    layout = _Layout(sides=sides, query_dim=query_dim, kind=kind, height=height,
                     center_y=center_y, half_height=half_height, base_width=base_width,
                     growth=growth, clearance=clearance, bounds=bounds, second=second,
                     second_radius=float(rng.uniform(0.3, 0.7)),
                     second_y=float(center_y + rng.uniform(-1.0, 1.0)))
    if kind == "rectangle":
        layout.angle = float(rng.uniform(-0.4, 0.4))
    widest = bounds[1][1] if query_dim == 2 else max(layout.reach([b]) for b in bounds[0])
    # The second circle stands right of every goal's line and of every detour round the first.
    layout.second_x = float(max(layout.max_x, widest + 1.0) + layout.second_radius
                            + rng.uniform(1.0, 2.0))
    return layout


def _draw_queries(rng, layout: _Layout, n_demos, regular) -> tuple[np.ndarray, bool]:
    """The demonstrations' queries, random or on a regular grid, and which it was."""
    query_dim, bounds = layout.query_dim, layout.bounds
    m = draw_count(rng, n_demos, 8 if query_dim == 2 else 5, 30)
    is_regular = bool(rng.random() < 0.25) if regular is None else bool(regular)
    lows, highs = np.array(bounds).T
    if is_regular:
        per_axis = max(2, int(round(m ** (1.0 / query_dim))))
        axes = [np.linspace(lo, hi, per_axis) for lo, hi in bounds]
        queries = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)
    else:
        queries = lows + rng.random((m, query_dim)) * (highs - lows)
        # Cover the domain's ends so that extrapolation is not what is being tested.
        queries[0, 0], queries[1, 0] = lows[0], highs[0]
    if layout.sides == "two":
        # Keep demonstrations off the singular query itself: which side would be arbitrary.
        near = 0.05 * layout.max_x
        queries[:, 0] = np.where(np.abs(queries[:, 0]) < near,
                                 np.sign(queries[:, 0] + 1e-12) * near, queries[:, 0])
    return queries, is_regular


def _bend_outlier(rng, layout: _Layout, queries, trajectories, times, outlier) -> int | None:
    """Bend one demonstration (in place) through the main obstacle; its index, or None."""
    has_outlier = bool(rng.random() < 0.5) if outlier is None else bool(outlier)
    if not has_outlier:
        return None
    index = int(rng.integers(2, len(queries))) if len(queries) > 2 else 0
    q = queries[index]
    task = layout.task
    line = line_path(task.start_for(q), task.goal_for(q), times)
    bend = np.sin(np.pi * min_jerk_profile(times)) ** 2
    # Bent towards the obstacle's center so that it crosses it deep inside.
    shift = q[0] * layout.center_y / layout.height
    trajectories[index] = line - shift * bend[:, None] * np.array([1.0, 0.0])
    return index


def graze_some(rng, layout: _Layout, queries, trajectories, times, outlier_index,
                grazing) -> dict:
    """Pull a few demonstrations (in place) onto the main obstacle; index -> clearance."""
    task, clearance = layout.task, layout.clearance
    n_grazing = int(rng.integers(0, 3)) if grazing is None else int(grazing)
    # Only demonstrations whose straight line cuts the obstacle can be pulled onto it.
    lines = np.stack([line_path(task.start_for(q), task.goal_for(q), times) for q in queries])
    cutting = task.min_clearance(queries, lines) < 0.0
    candidates = [i for i in range(len(queries)) if i != outlier_index and cutting[i]]
    grazing_indices = sorted(int(i) for i in rng.permutation(candidates)[:n_grazing])
    depths = {}
    for i in grazing_indices:
        depth = float(rng.uniform(-0.5, 1.0)) * clearance
        trajectories[i] = _graze(task, queries[i], trajectories[i], times, depth)
        depths[i] = float(task.min_clearance(queries[i:i + 1], trajectories[i:i + 1])[0])
    return depths


def _graze(task, q, path, times, target: float) -> np.ndarray:
    """``path`` pulled towards the straight line until its clearance is ``target``.

    Bisection on the blend factor; if even the straight line stays further away, the line.
    """
    line = line_path(task.start_for(q), task.goal_for(q), times)

    def clearance_of(blend):
        blended = (1.0 - blend) * path + blend * line
        return float(task.min_clearance(q[None], blended[None])[0])

    if clearance_of(1.0) >= target:
        return line
    low, high = 0.0, 1.0
    for _ in range(40):
        middle = 0.5 * (low + high)
        if clearance_of(middle) > target:
            low = middle
        else:
            high = middle
    return (1.0 - low) * path + low * line


def problem_family(n: int, *, random_state: int = 0, sides: str = "one",
                   query_dims=(1, 2), **settings) -> list[FamilyProblem]:
    """``n`` problems drawn with seeds ``random_state, random_state + 1, ...``.

    Query dimensions alternate over ``query_dims``; other keyword arguments go to
    :func:`random_problem` (for example ``outlier=False``).
    """
    n = check_positive(n, "problem_family n", integer=True)
    if (isinstance(query_dims, (str, bytes)) or not hasattr(query_dims, "__len__")
            or len(query_dims) == 0):
        raise TdmpError(f"problem_family query_dims: expected a non-empty sequence such as "
                        f"(1, 2), got {query_dims!r}")
    import inspect

    unknown = sorted(set(settings) - set(inspect.signature(random_problem).parameters))
    if unknown:
        raise TdmpError(f"problem_family: unknown setting(s) {unknown} (random_problem's "
                        f"keywords)")
    if "query_dim" in settings:
        raise TdmpError("problem_family: pass query_dims=(k,) (the dimensions alternate), "
                        "not query_dim")
    return [random_problem(random_state + i, sides=sides,
                           query_dim=query_dims[i % len(query_dims)], **settings)
            for i in range(n)]
