"""The task: what the movement must achieve, as functions of the query.

:class:`Task` holds the start and goal (constants, functions, :class:`tdmp.AffineMap` or an
:class:`tdmp.InverseKinematicsGoal`), the obstacles (a list or a function of the query), the
query domain, the clearance, the task space (none, a planar arm or a serial arm) and the task
cost, all checked when it is made; it measures movements against them along their whole
length (:meth:`Task.clearance_profile`, :meth:`Task.constraint_profile`). The problem that
binds a task to a DMP and demonstrations is :class:`tdmp.Problem`
(:mod:`tdmp.problem.definition`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..geometry.distances import check_obstacles, min_signed_distance, min_signed_distance_each
from ..geometry.quaternion import as_quaternions
from ..geometry.shapes import Obstacle
from ..robots.planar_arm import PlanarArm
from ..robots.serial_arm import InverseKinematicsGoal, SerialArm
from ..util.validation import (
    TdmpError,
    as_float_array,
    call_user_function,
    check_magnitude,
    check_positive,
    format_point,
)
from .constraints import ConstraintRows, PointSpace, has_joint_limits
from .cost import TaskCost
from .query_maps import (
    AffineMap,
    AffineObstacle,
    AffineObstacleList,
    ConstantMap,
    constant_or_callable,
)

__all__ = ["Task"]

#: Queries whose obstacles a task remembers at most (:meth:`Task.obstacles_for`).
OBSTACLE_MEMORY = 65536


@dataclass
class Task:
    """What the movement must achieve, as functions of the query.

    Parameters
    ----------
    start : callable or array_like
        DMP start for query ``q`` (or a constant), shape (d,).
    goal : callable, array_like or None
        DMP goal for query ``q``; ``None`` means the goal is regressed with the weights.
    obstacles : list of Obstacle, or callable
        Obstacles of the task space, or a function of the query returning them: circles,
        ellipses, rectangles (:class:`tdmp.Box`) and capsules in the plane; spheres, boxes
        and capsules in 3-D (a :class:`tdmp.SerialArm`'s workspace, or a 3-D point movement
        without an arm). Entries of the list may be :class:`tdmp.AffineObstacle` (moving
        with the query, declared affine); for the clearance certificate a function is
        wrapped in :class:`tdmp.Lipschitz`.
    query_bounds : sequence of (low, high)
        The query domain, one pair per query dimension.
    clearance : float
        Required margin between the task-space path and every obstacle.
    task_space : PlanarArm or SerialArm, optional
        If given, the DMP runs in joint space. Without one the movement itself (2-D or 3-D)
        is what keeps clear of the obstacles. With a planar arm obstacles are measured on
        the end effector's path; with a serial arm against every collision sphere (the
        whole arm), and its joint limits are constraints too (:mod:`tdmp.problem.constraints`).
        Task-space goals and via-points are the tip's position either way.
    cost : TaskCost, optional
        The task-oriented cost R of eq. 18 (default: ``TaskCost()``, acceleration only).
    start_orientation, goal_orientation : callable or array_like, optional
        A *pose task*: the movement is a 3-D position (``start`` and ``goal``) and an
        orientation, the unit quaternion (w, x, y, z), scalar first, from
        ``start_orientation`` to ``goal_orientation`` (functions of the query or
        constants; normalised, a zero quaternion is an error). Give both or neither. The
        demonstrations are then poses (M, T, 7): position (x, y, z), then quaternion
        (w, x, y, z); the orientation is the quaternion DMP of Ude et al. 2014
        (:class:`tdmp.QuaternionDMP`, with the problem DMP's settings). Obstacles act on
        the position. For an arm, a pose target is the goal configuration instead:
        ``goal=tdmp.InverseKinematicsGoal(arm, target, orientation=...)``.
    """

    start: Callable | np.ndarray
    goal: Callable | np.ndarray | None = None
    obstacles: Sequence[Obstacle] | Callable = ()
    query_bounds: Sequence[tuple[float, float]] = ()
    clearance: float = 0.0
    task_space: PlanarArm | SerialArm | None = None
    cost: TaskCost | None = None
    start_orientation: Callable | np.ndarray | None = None
    goal_orientation: Callable | np.ndarray | None = None
    #: The DMP dimension d, set by the :class:`Problem` the task belongs to, so that a start
    #: or goal of the wrong length is refused at any query, not only at the demonstrations'.
    _dim: int | None = field(default=None, init=False, repr=False, compare=False)
    #: The obstacles of the queries seen, for obstacles given as a function (the function
    #: they came from, {query bytes: obstacles}): a fit asks for the same grid queries'
    #: obstacles in every check, and building them dominated its time on small problems.
    _obstacles_seen: tuple = field(default_factory=lambda: (None, {}), init=False,
                                   repr=False, compare=False)

    def __post_init__(self):
        if self.start is None:
            raise TdmpError("Task start: required (a function of the query or a constant)")
        self.start = constant_or_callable(self.start, "start")
        self.goal = constant_or_callable(self.goal, "goal")
        _check_orientations(self)
        self.query_bounds = _checked_query_bounds(self.query_bounds)
        self.clearance = check_positive(self.clearance, "Task clearance", allow_zero=True)
        if self.task_space is not None and not isinstance(self.task_space,
                                                          (PlanarArm, SerialArm)):
            raise TdmpError(f"Task task_space: expected a tdmp.PlanarArm, a tdmp.SerialArm "
                            f"or None, got {type(self.task_space).__name__}")
        if isinstance(self.obstacles, (list, tuple)) and any(
                isinstance(it, AffineObstacle) for it in self.obstacles):
            self.obstacles = _affine_obstacles(self.obstacles, self.query_dim,
                                               self.query_bounds)
        if not callable(self.obstacles):
            self.obstacles = _checked_obstacles(self, self.obstacles)
        if (isinstance(self.task_space, SerialArm) and not self.task_space.n_spheres
                and self.has_obstacles):
            raise TdmpError("Task: the serial arm has no collision spheres (its URDF gives no "
                            "collision geometry), so nothing of it can keep clear of the "
                            "obstacles")
        if self.cost is None:
            self.cost = TaskCost()
        elif not isinstance(self.cost, TaskCost):
            raise TdmpError(f"Task cost: expected a tdmp.TaskCost, got "
                            f"{type(self.cost).__name__}")

    @property
    def is_pose(self) -> bool:
        """Whether the movement is a pose (3-D position and orientation)."""
        return self.start_orientation is not None

    def start_orientation_for(self, q) -> np.ndarray:
        """Start orientation at query ``q``: a unit quaternion (w, x, y, z)."""
        return self._orientation("start_orientation", q)

    def goal_orientation_for(self, q) -> np.ndarray:
        """Goal orientation at query ``q``: a unit quaternion (w, x, y, z)."""
        return self._orientation("goal_orientation", q)

    def _orientation(self, name: str, q) -> np.ndarray:
        function = getattr(self, name)
        if function is None:
            raise TdmpError(f"Task {name}: this task has no orientation (not a pose task)")
        value = call_user_function(function, self._query(q), f"Task {name}")
        try:
            return as_quaternions(value, f"Task {name}", ndim=1)
        except TdmpError as exc:
            raise TdmpError(str(exc).replace(f"Task {name}",
                                             f"Task {name} at query {format_point(q)}", 1)
                            ) from None

    def position_task(self) -> Task:
        """The task without its orientation: what the position of a pose task must do (the
        task itself when it is no pose task)."""
        if not self.is_pose:
            return self
        return dataclasses.replace(self, start_orientation=None, goal_orientation=None)

    @property
    def query_dim(self) -> int:
        return self.query_bounds.shape[0]

    @property
    def space(self):
        """The task space: the arm, or :class:`tdmp.problem.constraints.PointSpace` (the
        movement's own positions) without one."""
        if self.task_space is not None:
            return self.task_space
        return PointSpace(self.workspace_dim)

    @property
    def workspace_dim(self) -> int:
        """2 (the plane) or 3: an arm's workspace, or without an arm the movement's own
        dimension (known from the demonstrations once the task is in a :class:`Problem`,
        else from a constant start or the obstacles; 2 if nothing tells)."""
        if self.task_space is not None:
            return self.task_space.workspace_dim
        dim = self._movement_dim()
        if dim is None and not callable(self.obstacles) and self.obstacles:
            dim = self.obstacles[0].dim
        return 2 if dim is None else dim

    def _movement_dim(self) -> int | None:
        """Without an arm, the movement's dimension where it is known already."""
        if self._dim is not None:
            return self._dim
        if isinstance(self.start, ConstantMap):
            return self.start.value.size
        return None

    def _query(self, q) -> np.ndarray:
        return as_float_array(q, "query", shape=(self.query_dim,))

    def _checked_queries(self, queries) -> bool:
        """Whether ``queries`` is already what :meth:`_query` makes of each row (a finite
        float64 array of rows of ``query_dim`` values), so its rows need no check."""
        return (type(queries) is np.ndarray and queries.dtype == np.float64
                and queries.ndim == 2 and queries.shape[1] == self.query_dim
                and bool(np.isfinite(queries).all()))

    def points_for(self, function, queries, name: str) -> np.ndarray:
        """``function`` (the task's start or goal) at every query: shape (n, d), each row as
        :meth:`start_for` / :meth:`goal_for` gives it.

        A constant or a :class:`AffineMap` on validated queries is evaluated without
        checking every query and value again (the same arithmetic row by row, so the same
        numbers): a single-query ``generate`` spent a fifth of its time there. A plain
        function's values are checked together when they are arrays of one shape. An
        :class:`tdmp.InverseKinematicsGoal` solves the queries it has not seen in one batch
        (:meth:`tdmp.InverseKinematicsGoal.solve_many`).
        """
        return _points_for(self, function, queries, name)

    def start_for(self, q) -> np.ndarray:
        """DMP start for query ``q``, validated: shape (d,)."""
        return self._validated(call_user_function(self.start, self._query(q), "Task start"),
                               "start", q)

    def goal_for(self, q) -> np.ndarray | None:
        """DMP goal for query ``q`` (``None`` when the goal is regressed)."""
        if self.goal is None:
            return None
        return self._validated(call_user_function(self.goal, self._query(q), "Task goal"),
                               "goal", q)

    def _validated(self, value, name: str, q) -> np.ndarray:
        # The query goes into the message only on failure: formatting it for every call
        # cost more than the call itself on dense query grids.
        try:
            value = as_float_array(value, f"Task {name}", ndim=1)
        except TdmpError as exc:
            raise TdmpError(str(exc).replace(f"Task {name}",
                                             f"Task {name} at query {format_point(q)}", 1)
                            ) from None
        if self._dim is not None and value.shape != (self._dim,):
            raise TdmpError(f"Task {name} at query {format_point(q)}: has shape "
                            f"{value.shape}, the demonstrations are {self._dim}-D")
        return value

    def obstacles_for(self, q) -> list[Obstacle]:
        """The obstacles at query ``q`` (a function's evaluated once per query: it is taken
        to be a function of the query alone)."""
        if not callable(self.obstacles):
            return self.obstacles
        return self._remembered_obstacles([self._query(q)])[0]

    def obstacles_for_each(self, queries) -> list[list[Obstacle]]:
        """:meth:`obstacles_for` at every query (rows of ``queries``), the queries checked
        once as an array instead of one by one (a grid check asks for thousands)."""
        if not callable(self.obstacles):
            return [self.obstacles for _ in range(len(queries))]
        checked = self._checked_queries(queries)
        return self._remembered_obstacles(queries if checked
                                          else [self._query(q) for q in queries])

    def _remembered_obstacles(self, queries) -> list[list[Obstacle]]:
        """The obstacle function's result at checked queries, each query's kept (up to
        ``OBSTACLE_MEMORY`` queries; asked again when the function is replaced); every
        caller gets its own list."""
        function, seen = self._obstacles_seen
        if function is not self.obstacles:
            seen = {}
            self._obstacles_seen = (self.obstacles, seen)
        found = []
        for q in queries:
            key = q.tobytes()
            if key not in seen:
                if len(seen) >= OBSTACLE_MEMORY:
                    seen.clear()
                seen[key] = self._evaluated_obstacles(np.array(q))
            found.append(list(seen[key]))
        return found

    def _evaluated_obstacles(self, q: np.ndarray) -> list[Obstacle]:
        """The obstacle function's checked result at query ``q``."""
        found = call_user_function(self.obstacles, q, "Task obstacles")
        try:
            return _checked_obstacles(self, found, "Task obstacles")
        except TdmpError as exc:
            detail = str(exc).replace("Task obstacles", "obstacles", 1)
            what = ("the obstacles there are" if isinstance(self.obstacles,
                                                            AffineObstacleList)
                    else "the function's result is")
            raise TdmpError(f"Task obstacles at query {format_point(q)}: {what} not "
                            f"valid ({detail})") from None

    def to_task_space(self, trajectories) -> np.ndarray:
        """The task-space path: (..., T, 2), or (..., T, 3) with a serial arm (its tip);
        the movement itself without an arm (a pose task's poses (..., T, 7): their
        positions)."""
        trajectories = np.asarray(trajectories, dtype=float)
        if self.task_space is None:
            if self.is_pose and trajectories.shape[-1:] == (7,):
                return trajectories[..., :3]   # a pose's position
            return trajectories
        return self.task_space.forward(trajectories)

    def constraint_rows(self, q) -> ConstraintRows:
        """The rows the solvers constrain at query ``q`` (:mod:`tdmp.problem.constraints`)."""
        return ConstraintRows(self.space, self.obstacles_for(q), self.clearance)

    def clearance_profile(self, queries, trajectories, *, between_samples: bool = True,
                          care: float | None = None) -> np.ndarray:
        """Signed distance to the nearest obstacle near every sample: shape (n, T).

        A movement is the polyline through its samples (in the DMP's space: straight
        segments of the point's path, or of the joint angles for an arm). With
        ``between_samples`` (default) sample k's value is the smallest distance on the
        movement from sample k to sample k + 1, both included (the last sample: its own;
        :mod:`tdmp.geometry.polyline`: exact for a point's path; for an arm a lower bound
        on the swept collision points, :mod:`tdmp.robots.swept`), so the profile's minimum
        is the movement's; without it, the distance at the sample alone.

        With a serial arm this is the whole arm's: the nearest collision sphere's distance
        (:meth:`tdmp.SerialArm.clearance`).

        Parameters
        ----------
        queries : array_like, shape (n, k)
        trajectories : array_like, shape (n, T, d)
            In DMP space. Without obstacles the profile is +inf.
        between_samples : bool
        care : float, optional
            For an arm: values below this are bounded tightly on every segment (by default
            only near each movement's smallest one; elsewhere they are valid, looser lower
            bounds). A point's path is exact everywhere.
        """
        return _clearance_along(self, queries, trajectories, between_samples, care)[0]

    def clearance_points(self, queries, trajectories) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`clearance_profile` (between samples) and where each value is attained, as
        fractional sample positions (n, T) in [k, k + 1] (for an arm, where its joint-space
        segment's bound is attained: :func:`tdmp.robots.swept.swept_clearance_profile`)."""
        return _clearance_along(self, queries, trajectories, True, None)

    def constraint_points(self, queries, trajectories) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`constraint_profile` (between samples) and where each value is attained
        (:meth:`clearance_points`; a joint limit's, at its sample)."""
        profile, where = self.clearance_points(queries, trajectories)
        if not self.has_limits:
            return profile, where
        limits = self.clearance + self.limit_margin(trajectories)
        nearer = limits < profile
        samples = np.broadcast_to(np.arange(profile.shape[1], dtype=float), profile.shape)
        return np.where(nearer, limits, profile), np.where(nearer, samples, where)

    def task_goal_error(self, queries, trajectories) -> np.ndarray | None:
        """How far each movement's task-space end (an arm's tip) is from the task cost's
        ``task_goal(q)``: shape (n,), None without a task_goal."""
        if self.cost.task_goal is None:
            return None
        queries = as_float_array(queries, "queries", ndim=2)
        ends = self.to_task_space(np.asarray(trajectories, dtype=float)[:, -1:])[:, 0]
        return np.linalg.norm(ends - self.task_goals(queries), axis=1)

    def task_goals(self, queries) -> np.ndarray:
        """The task cost's ``task_goal(q)`` of each query: shape (n, workspace_dim)."""
        if not len(queries):
            return np.zeros((0, self.workspace_dim))
        return np.stack([self.cost.task_goal_for(q) for q in queries])

    @property
    def reaches_task_goal(self) -> bool:
        """Whether the end configuration can be moved onto ``task_goal(q)``
        (:mod:`tdmp.problem.goal_reach`): an arm, ``goal=None`` and a
        ``TaskCost(task_goal=...)``."""
        return (self.goal is None and self.task_space is not None
                and self.cost.task_goal is not None)

    def reached_goals(self, queries, goals) -> np.ndarray:
        """Regressed end configurations ``goals`` (n, d) at ``queries`` moved onto
        ``task_goal(q)`` (:func:`tdmp.problem.goal_reach.reached_goals`)."""
        from .goal_reach import reached_goals

        if not self.reaches_task_goal:
            raise TdmpError("Task.reached_goals: needs an arm, goal=None and a "
                            "TaskCost(task_goal=...)")
        return reached_goals(self.task_space, goals, self.task_goals(queries))

    @property
    def has_limits(self) -> bool:
        """Whether the task space has joint limits (a serial arm)."""
        return has_joint_limits(self.space)

    def limit_margin(self, trajectories) -> np.ndarray:
        """How far every sample is inside the joint limits (radians; negative outside):
        shape (..., T) of trajectories (..., T, d), +inf without limits."""
        trajectories = as_float_array(trajectories, "trajectories")
        if not self.has_limits:
            return np.full(trajectories.shape[:-1], np.inf)
        space = self.space
        if trajectories.ndim < 1 or trajectories.shape[-1] != len(space.lower):
            raise TdmpError(f"trajectories: expected {len(space.lower)} joints in the last "
                            f"axis, got shape {trajectories.shape}")
        return np.minimum(trajectories - space.lower, space.upper - trajectories).min(axis=-1)

    def constraint_profile(self, queries, trajectories, *, between_samples: bool = True,
                           care: float | None = None) -> np.ndarray:
        """What verification checks, per sample (n, T): the clearance profile
        (:meth:`clearance_profile`, between samples by default), and where a joint is nearer
        to its limit than that, ``clearance + margin`` (so the profile is below the
        clearance exactly where an obstacle is too near or a limit is crossed; the joints
        move linearly between samples, so the samples' limit margins are the movement's)."""
        profile = self.clearance_profile(queries, trajectories,
                                         between_samples=between_samples, care=care)
        if self.has_limits:
            profile = np.minimum(profile, self.clearance + self.limit_margin(trajectories))
        return profile

    @property
    def has_obstacles(self) -> bool:
        """Whether any query can have obstacles (a callable counts as yes)."""
        return callable(self.obstacles) or bool(self.obstacles)

    def min_clearance(self, queries, trajectories) -> np.ndarray:
        """Smallest signed distance to any obstacle along each movement, between its samples
        too (shape (n,); :meth:`clearance_profile`); +inf with none."""
        return self.clearance_profile(queries, trajectories).min(axis=1)


# What Task checks and measures, as functions of the task (its methods call them).
def _checked_query_bounds(value) -> np.ndarray:
    """Task query_bounds as a (k, 2) array of finite (low, high) pairs, low < high."""
    bounds = check_magnitude(as_float_array(value, "Task query_bounds", ndim=2),
                             "Task query_bounds")
    if bounds.shape[1] != 2 or bounds.shape[0] == 0:
        raise TdmpError(f"Task query_bounds: expected one (low, high) pair per query "
                        f"dimension, got shape {bounds.shape}")
    if np.any(bounds[:, 0] >= bounds[:, 1]):
        i = int(np.argmax(bounds[:, 0] >= bounds[:, 1]))
        raise TdmpError(f"Task query_bounds: dimension {i} has low {bounds[i, 0]:g} >= "
                        f"high {bounds[i, 1]:g}")
    return bounds


def _affine_obstacles(obstacles, query_dim: int, query_bounds) -> AffineObstacleList:
    """A list with :class:`AffineObstacle` entries, checked: their maps take ``query_dim``
    values and their radii stay positive within ``query_bounds``."""
    for i, item in enumerate(obstacles):
        if not isinstance(item, AffineObstacle):
            continue
        if item.query_dim != query_dim:
            raise TdmpError(f"Task obstacles[{i}]: the AffineObstacle's maps take "
                            f"{item.query_dim} query value(s), the query has {query_dim}")
        smallest = item.smallest_radius(query_bounds)
        if smallest is not None and smallest <= 0:
            raise TdmpError(f"Task obstacles[{i}]: the AffineObstacle's radius comes down to "
                            f"{smallest:.4g} within the query bounds; it must stay > 0")
    return AffineObstacleList(obstacles)


def _check_orientations(task) -> None:
    """A pose task's orientations: both or neither, constants as unit quaternions, no arm."""
    given = [task.start_orientation is not None, task.goal_orientation is not None]
    if not any(given):
        return
    if not all(given):
        missing = "goal_orientation" if given[0] else "start_orientation"
        raise TdmpError(f"Task {missing}: a pose task needs both start_orientation and "
                        f"goal_orientation (unit quaternions (w, x, y, z), or functions "
                        f"of the query)")
    if task.task_space is not None:
        raise TdmpError("Task goal_orientation: with an arm the movement is in joint "
                        "space; give the tip's orientation to the goal instead, "
                        "goal=tdmp.InverseKinematicsGoal(arm, target, orientation=...)")
    for name in ("start_orientation", "goal_orientation"):
        value = getattr(task, name)
        if not callable(value):
            value = ConstantMap(as_quaternions(value, f"Task {name}", ndim=1))
        setattr(task, name, value)
    if isinstance(task.start, ConstantMap) and task.start.value.size != 3:
        raise TdmpError(f"Task start: a pose task's start is the 3-D position, got "
                        f"{task.start.value.size} values")


def _checked_obstacles(task, obstacles, where: str = "Task obstacles") -> list[Obstacle]:
    """``obstacles`` checked against the task's workspace (an arm's, or the movement's own
    dimension)."""
    if task.task_space is not None:
        return check_obstacles(obstacles, task.task_space.workspace_dim, where)
    dim = task._movement_dim()
    if dim not in (None, 2, 3) and not isinstance(obstacles, Obstacle) and \
            hasattr(obstacles, "__len__") and len(obstacles):
        raise TdmpError(f"{where}: without a task_space the movement itself keeps clear "
                        f"of the obstacles, so it must be 2-D or 3-D, but it is {dim}-D; "
                        f"for joint-space movements give a tdmp.PlanarArm or "
                        f"tdmp.SerialArm as the task_space")
    source = "the demonstrations are" if task._dim is not None else "the start is"
    return check_obstacles(obstacles, dim, where,
                           dim_reason=f"{source} {dim}-D; without a task_space the "
                                      f"obstacles have the movement's dimension")


def _clearance_along(task, queries, trajectories, between_samples, care):
    """(clearance profile, where each value is attained) of :meth:`Task.clearance_profile`."""
    from ..geometry.polyline import min_distance_along
    from ..robots.swept import swept_clearance_profile

    queries = as_float_array(queries, "queries", ndim=2)
    trajectories = as_float_array(trajectories, "trajectories", ndim=3)
    if len(queries) != len(trajectories):
        raise TdmpError(f"clearance: {len(queries)} queries but {len(trajectories)} "
                        f"trajectories")
    samples = np.broadcast_to(np.arange(trajectories.shape[1], dtype=float),
                              trajectories.shape[:2])
    arm = task.task_space
    if arm is not None:
        arm.joint_array(trajectories)
        if not between_samples:
            if isinstance(arm, SerialArm):
                if not callable(task.obstacles):
                    return arm.clearance(trajectories, task.obstacles), samples
                return np.stack([arm.clearance(path, obstacles) for obstacles, path
                                 in zip(task.obstacles_for_each(queries), trajectories)]
                                ), samples
        else:
            shared = not callable(task.obstacles)
            obstacles = (task.obstacles if shared
                         else task.obstacles_for_each(queries))
            return swept_clearance_profile(arm, trajectories, obstacles, shared=shared,
                                           care=care, positions=True)
    paths = task.to_task_space(trajectories)
    if paths.shape[-1] != task.workspace_dim and task.has_obstacles:
        raise TdmpError(f"clearance: the obstacles are {task.workspace_dim}-D, but the "
                        f"task-space paths have {paths.shape[-1]} dimensions")
    if not between_samples:
        if not callable(task.obstacles):   # the same obstacles everywhere: one batched call
            return min_signed_distance(task.obstacles, paths), samples
        return min_signed_distance_each(task.obstacles_for_each(queries),
                                        paths), samples
    if not callable(task.obstacles):
        found = min_distance_along(task.obstacles, paths)
    else:
        found = min_distance_along(task.obstacles_for_each(queries), paths, each=True)
    return found.values, found.positions


def _points_for(task, function, queries, name: str) -> np.ndarray:
    """:meth:`Task.points_for`."""
    queries = np.atleast_2d(queries)
    kind = type(function)
    checked = task._checked_queries(queries)
    plain = checked and kind in (ConstantMap, AffineMap)
    if plain and kind is ConstantMap:
        # validated when the task was made
        value = function.value
        if value.ndim == 1 and (task._dim is None or value.size == task._dim):
            return np.repeat(value[None], len(queries), axis=0)
    elif plain:
        values = np.array([function.matrix @ q + function.offset for q in queries])
        if (values.ndim == 2 and (task._dim is None or values.shape[1] == task._dim)
                and np.isfinite(values).all()):
            return values
    elif checked and kind is InverseKinematicsGoal:
        # one batch of inverse kinematics for every query not solved before (each
        # query's goal is the one it gets alone)
        values = function.solve_many(queries)
        if task._dim is None or values.shape[1:] == (task._dim,):
            return values
    elif checked and callable(function):
        # a plain function: called on every query, its values checked at once when they
        # are arrays of numbers of one shape (as :meth:`_validated` would pass them)
        raw = [call_user_function(function, q, f"Task {name}") for q in queries]
        if all(type(v) is np.ndarray and v.dtype.kind in "fiu" and v.shape == raw[0].shape
               for v in raw):
            values = np.array(raw, dtype=float)
            if (values.ndim == 2 and (task._dim is None or values.shape[1] == task._dim)
                    and np.isfinite(values).all()):
                return values
        return np.array([task._validated(v, name, q) for v, q in zip(raw, queries)])
    # anything else (or a value to refuse): query by query, with their messages
    each = task.start_for if name == "start" else task.goal_for
    return np.array([each(q) for q in queries])
