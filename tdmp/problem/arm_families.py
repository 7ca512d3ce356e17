"""Seeded families of random Franka Panda problems: targets on a table past walls, spheres
and posts, for the arm planner's benchmark (``scripts/bench_planner.py``) and tests.

Every problem has a table in front of the Panda with a rectangle of targets above it (the
query is the target's (x, y); the hand's tool point ends a few centimetres above the table,
anywhere the planner finds clear: the task regresses the goal, ``Task(goal=None)`` with a
``TaskCost(task_goal=...)``), and, drawn at random, a wall standing on the table between the
robot and the targets (to reach over), a sphere above the table and up to two posts (tall
boxes from the floor) beside the targets. The arm starts in its home pose turned about the
first joint. Draws that would put the start within reach of an obstacle, a target out of
reach or an obstacle over a target are drawn again, from the same generator: the same seed
always gives the same problem. Needs ``tdmp[robots]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry.shapes import Box, Sphere
from ..util.validation import TdmpError, check_positive
from .cost import TaskCost
from .task import Task

__all__ = ["ArmFamilyProblem", "panda_family", "random_panda_problem"]

#: The hand's room (m): no obstacle but the table comes nearer a target's vertical line
#: than this (plus the clearance), from the target up to :data:`_COLUMN_HEIGHT` above it.
_HAND_ROOM = 0.12
_COLUMN_HEIGHT = 0.5
#: Draws of one obstacle before the problem gives up (never reached in the ranges drawn).
_ATTEMPTS = 200


@dataclass
class ArmFamilyProblem:
    """A generated Panda problem, ready for :func:`tdmp.plan_demonstrations`.

    Attributes
    ----------
    task : tdmp.Task
        Start, obstacles, clearance, the tip's target per query (``goal=None``).
    queries : ndarray, shape (M, 2)
        The targets' (x, y) on a regular grid over the task's query bounds.
    times : ndarray, shape (T,)
    name : str
        ``"panda-<seed>"``.
    description : dict
        Every random choice (JSON-serialisable): the obstacles' kinds and numbers, the
        start's turn, the targets' rectangle and height.
    """

    task: Task
    queries: np.ndarray
    times: np.ndarray
    name: str
    description: dict = field(default_factory=dict)


class _Redraw(Exception):
    """A draw that cannot be completed (no start clear of its obstacles, say): the whole
    layout is drawn again, from the same generator."""


class _TargetAbove:
    """The tip's target for query (x, y): at a fixed height (a class, so tasks pickle)."""

    def __init__(self, height: float):
        self.height = float(height)

    def __call__(self, q) -> np.ndarray:
        return np.array([float(q[0]), float(q[1]), self.height])


def _checked_settings(random_state, grid, clearance, n_times, duration) -> dict:
    """random_panda_problem's settings checked, in one place."""
    if isinstance(random_state, bool) or not isinstance(random_state, (int, np.integer)) \
            or random_state < 0:
        raise TdmpError(f"random_panda_problem random_state: expected an integer >= 0, got "
                        f"{random_state!r}")
    try:
        grid = tuple(check_positive(g, "random_panda_problem grid", integer=True)
                     for g in grid)
    except TypeError:
        raise TdmpError(f"random_panda_problem grid: expected (n_x, n_y), got "
                        f"{grid!r}") from None
    if len(grid) != 2 or min(grid) < 2 or grid[0] * grid[1] > 400:
        raise TdmpError(f"random_panda_problem grid: expected (n_x, n_y), each at least 2, "
                        f"at most 400 targets, got {grid!r}")
    clearance = check_positive(clearance, "random_panda_problem clearance", allow_zero=True)
    if clearance > 0.05:
        raise TdmpError(f"random_panda_problem clearance: expected at most 0.05 m (the "
                        f"ranges drawn leave the hand about 0.1 m), got {clearance:g}")
    n_times = check_positive(n_times, "random_panda_problem n_times", integer=True)
    if not 10 <= n_times <= 1000:
        raise TdmpError(f"random_panda_problem n_times: expected 10 to 1000, got {n_times}")
    duration = check_positive(duration, "random_panda_problem duration")
    return {"grid": grid, "clearance": clearance, "n_times": n_times, "duration": duration}


def random_panda_problem(random_state: int = 0, *, grid=(4, 3), clearance: float = 0.02,
                         n_times: int = 40, duration: float = 2.0) -> ArmFamilyProblem:
    """Draw one Panda problem (module docstring).

    Parameters
    ----------
    random_state : int
        Seed; the same seed and settings give the same problem.
    grid : (int, int)
        Targets along x and y (at least 2 each): ``grid[0] * grid[1]`` queries.
    clearance : float
        The task's clearance (m), at most 0.05.
    n_times, duration : int, float
        Samples and length (s) of the movements.

    Returns
    -------
    ArmFamilyProblem
    """
    from ..robots.panda import panda

    settings = _checked_settings(random_state, grid, clearance, n_times, duration)
    rng = np.random.default_rng(random_state)
    arm = panda()
    for _ in range(_ATTEMPTS):
        try:
            layout = _draw_layout(rng, arm, settings["clearance"])
            break
        except _Redraw:
            continue
    else:   # pragma: no cover - the ranges drawn always allow a layout
        raise TdmpError(f"random_panda_problem: no layout drawn for seed {random_state}")
    bounds = layout["targets"]
    axes = [np.linspace(low, high, count) for (low, high), count in zip(bounds,
                                                                          settings["grid"])]
    queries = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)
    task = Task(start=layout.pop("start"), goal=None, obstacles=layout.pop("obstacles"),
                query_bounds=bounds, clearance=settings["clearance"], task_space=arm,
                cost=TaskCost(task_goal=_TargetAbove(layout["target_z"])))
    times = np.linspace(0.0, settings["duration"], settings["n_times"])
    return ArmFamilyProblem(task=task, queries=queries, times=times,
                            name=f"panda-{random_state}", description=layout)


def _draw_layout(rng, arm, clearance: float) -> dict:
    """The targets' rectangle, the table, then wall, sphere and posts, then the start (in
    that order: a seed's problem must not change)."""
    targets, table, top = _draw_table(rng, arm)
    target_z = top + float(rng.uniform(0.08, 0.15))
    corners = np.array([[x, y, target_z] for x in targets[0] for y in targets[1]])
    obstacles = [table]
    description = {"targets": [list(t) for t in targets], "target_z": target_z,
                   "table": _describe(table)}
    if rng.random() < 0.75:
        obstacles.append(_draw_wall(rng, table, targets, top))
        description["wall"] = _describe(obstacles[-1])
    if rng.random() < 0.75:
        sphere = _draw_clear(rng, lambda: _sphere(rng, targets, top), corners, clearance)
        obstacles.append(sphere)
        description["sphere"] = _describe(sphere)
    for i in range(int(rng.integers(0, 3))):
        post = _draw_clear(rng, lambda: _post(rng, table, targets, top), corners, clearance)
        obstacles.append(post)
        description[f"post {i}"] = _describe(post)
    if len(obstacles) == 1:   # the table alone: one sphere more (every problem has one)
        sphere = _draw_clear(rng, lambda: _sphere(rng, targets, top), corners, clearance)
        obstacles.append(sphere)
        description["sphere"] = _describe(sphere)
    description["start_turn"] = turn = _draw_start(rng, arm, obstacles, clearance)
    description["start"] = arm.home + np.eye(arm.n_joints)[0] * turn
    description["obstacles"] = obstacles
    return description


def _describe(obstacle) -> dict:
    if isinstance(obstacle, Sphere):
        return {"center": list(obstacle.center), "radius": obstacle.radius}
    return {"center": list(obstacle.center), "half_extents": list(obstacle.half_extents)}


def _draw_table(rng, arm) -> tuple:
    """The targets' rectangle ((x low, x high), (y low, y high)) within the Panda's reach,
    the table under it (a box from the floor) and the table's top."""
    for _ in range(_ATTEMPTS):
        x_low = float(rng.uniform(0.42, 0.55))
        x_high = x_low + float(rng.uniform(0.08, 0.18))
        y_mid, y_half = float(rng.uniform(-0.2, 0.2)), float(rng.uniform(0.08, 0.22))
        top = float(rng.uniform(0.05, 0.3))
        reach = np.hypot(x_high, abs(y_mid) + y_half)
        if reach <= 0.72 and np.hypot(x_high, top) < 0.8:
            break
    else:   # pragma: no cover - the ranges above always allow a draw
        raise TdmpError("random_panda_problem: no reachable targets drawn")
    near = max(0.28, x_low - float(rng.uniform(0.15, 0.25)))
    far = x_high + float(rng.uniform(0.08, 0.25))
    half_y = y_half + float(rng.uniform(0.1, 0.3))
    table = Box(center=((near + far) / 2, y_mid, top / 2),
                half_extents=((far - near) / 2, half_y, top / 2))
    return ((x_low, x_high), (y_mid - y_half, y_mid + y_half)), table, top


def _draw_wall(rng, table, targets, top) -> Box:
    """A thin wall on the table between the robot and the targets, 0.1-0.25 m high."""
    thickness = float(rng.uniform(0.01, 0.025))
    gap = float(rng.uniform(0.1, 0.16))
    near_edge = table.center[0] - table.half_extents[0]
    x = max(targets[0][0] - gap - thickness, near_edge + thickness)
    height = float(rng.uniform(0.1, 0.25))
    (y_low, y_high), extra = targets[1], float(rng.uniform(0.0, 0.15))
    return Box(center=(x, (y_low + y_high) / 2, top + height / 2),
               half_extents=(thickness, (y_high - y_low) / 2 + extra, height / 2))


def _sphere(rng, targets, top) -> Sphere:
    """A sphere of radius 5-10 cm over or before the targets, 0.25-0.5 m above the table."""
    radius = float(rng.uniform(0.05, 0.1))
    x = float(rng.uniform(0.25, targets[0][1] + 0.1))
    y = float(rng.uniform(targets[1][0] - 0.3, targets[1][1] + 0.3))
    return Sphere(center=(x, y, top + float(rng.uniform(0.25, 0.5))), radius=radius)


def _post(rng, table, targets, top) -> Box:
    """A post (a box 4-8 cm square, 0.3-0.6 m above the table) standing on the floor
    beside, before or behind the targets."""
    half = float(rng.uniform(0.02, 0.04))
    height = top + float(rng.uniform(0.3, 0.6))
    x_low = table.center[0] - table.half_extents[0] + half
    x = float(rng.uniform(x_low, targets[0][1] + 0.3))
    y = float(rng.uniform(targets[1][0] - 0.35, targets[1][1] + 0.35))
    return Box(center=(x, y, height / 2), half_extents=(half, half, height / 2))


def _draw_clear(rng, draw, corners: np.ndarray, clearance: float):
    """``draw()`` again until the obstacle keeps the hand's room clear above every target
    (the targets' rectangle and its corners' vertical lines)."""
    samples = np.linspace(0.0, _COLUMN_HEIGHT, 11)
    low, high = corners[:, :2].min(axis=0), corners[:, :2].max(axis=0)
    xs, ys = np.linspace(low[0], high[0], 5), np.linspace(low[1], high[1], 5)
    column = np.array([[x, y, corners[0, 2] + h] for x in xs for y in ys for h in samples])
    for _ in range(_ATTEMPTS):
        obstacle = draw()
        if np.min(obstacle.signed_distance(column)) >= _HAND_ROOM + clearance:
            return obstacle
    raise _Redraw("no obstacle clear of the targets")


def _draw_start(rng, arm, obstacles, clearance: float) -> float:
    """The start's turn of the first joint (rad): the home pose turned, clear of every
    obstacle by the clearance and 3 cm more."""
    for _ in range(_ATTEMPTS):
        turn = float(rng.uniform(-np.pi / 2, np.pi / 2))
        start = arm.home + np.eye(arm.n_joints)[0] * turn
        if float(arm.clearance(start, obstacles)) >= clearance + 0.03:
            return turn
    raise _Redraw("no start clear of the obstacles")


def panda_family(n_problems: int, *, random_state: int = 0,
                 **settings) -> list[ArmFamilyProblem]:
    """``n_problems`` Panda problems drawn with seeds ``random_state, random_state + 1, ...``.

    Other keyword arguments go to :func:`random_panda_problem` (``grid``, ``clearance``,
    ``n_times``, ``duration``).
    """
    n_problems = check_positive(n_problems, "panda_family n_problems", integer=True)
    random_state = check_positive(random_state, "panda_family random_state", integer=True,
                                  allow_zero=True)
    known = {"grid", "clearance", "n_times", "duration"}
    unknown = sorted(set(settings) - known)
    if unknown:
        raise TdmpError(f"panda_family: unknown setting(s) {unknown} (expected some of "
                        f"{sorted(known)})")
    return [random_panda_problem(random_state + i, **settings) for i in range(n_problems)]
