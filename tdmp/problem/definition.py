"""The problem: a task (:mod:`tdmp.problem.task`) and its demonstrations
(:mod:`tdmp.problem.demonstration_data`) bound to a DMP, checked against each other.

Problem files (a Python file that defines a module-level ``problem``) and the shipped
scenarios are loaded by :mod:`tdmp.problem.files`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ..dmp import DMP
from ..geometry.quaternion import as_quaternions
from ..util.validation import (
    DemonstrationWarning,
    TdmpError,
    check_flag,
    format_point,
)
from .demonstration_data import Demonstrations

# Where the declared query maps lived before they had a module of their own: code (and
# pickles) that name them here still find them.
from .query_maps import (  # noqa: F401
    AffineMap,
    AffineObstacle,
    AffineObstacleList,
    ConstantMap,
    Lipschitz,
)
from .task import Task

__all__ = ["Problem"]


@dataclass
class Problem:
    """A DMP, a task and the demonstrations to generalise from.

    Parameters
    ----------
    dmp : DMP
        Shared DMP settings; sample times come from the demonstrations.
    task : Task
    demos : Demonstrations
    warn : bool
        Warn (:class:`tdmp.DemonstrationWarning`, one line per kind) about demonstrations
        that contradict the task: a start or end away from the task's start or goal at their
        query (by more than 2 % of their path length), or a movement that comes within the
        clearance, between samples too (:func:`tdmp.problem.feasibility.demonstration_warnings`).
        Nothing is refused for it: refinement repairs crossing demonstrations.
    """

    dmp: DMP
    task: Task
    demos: Demonstrations
    warn: bool = field(default=True, repr=False, compare=False)
    #: A pose task's position part (the problem itself otherwise), and the orientation's
    #: imitated weights once computed.
    _position: Problem | None = field(default=None, init=False, repr=False, compare=False)
    _orientation_weights: np.ndarray | None = field(default=None, init=False, repr=False,
                                                    compare=False)

    def __post_init__(self):
        for name, kind in (("dmp", DMP), ("task", Task), ("demos", Demonstrations)):
            if not isinstance(getattr(self, name), kind):
                raise TdmpError(f"Problem {name}: expected tdmp.{kind.__name__}, got "
                                f"{type(getattr(self, name)).__name__}")
        self.warn = check_flag(self.warn, "Problem warn")
        if self.task.is_pose:
            self._check_pose()
            return
        self._position = self
        demos, task = self.demos, self.task
        if demos.query_dim != task.query_dim:
            raise TdmpError(f"Problem: demonstrations have {demos.query_dim}-D queries but "
                            f"task query_bounds has {task.query_dim} dimension(s)")
        spatial_terms = (task.has_obstacles or bool(task.cost.via_points)
                         or task.cost.task_goal is not None or task.cost.task_path is not None)
        if task.task_space is None and demos.dim not in (2, 3) and spatial_terms:
            raise TdmpError(f"Problem: demonstrations are {demos.dim}-D and the task has no "
                            f"task_space, but obstacles, via-points and task goals live in "
                            f"the plane or in 3-D; give 2-D or 3-D movements, or an arm as "
                            f"the task_space")
        if (task.task_space is None and not callable(task.obstacles) and task.obstacles
                and task.obstacles[0].dim != demos.dim):
            raise TdmpError(f"Problem: the task's obstacles are {task.obstacles[0].dim}-D but "
                            f"the demonstrations are {demos.dim}-D movements (without a "
                            f"task_space the movement itself keeps clear of them)")
        if task.task_space is not None and demos.dim != task.task_space.n_joints:
            raise TdmpError(f"Problem: demonstrations are {demos.dim}-D but the task's arm has "
                            f"{task.task_space.n_joints} joints")
        ends = []
        for i, q in enumerate(demos.queries):
            start, goal = task.start_for(q), task.goal_for(q)
            for name, value in (("start", start), ("goal", goal)):
                if value is not None and value.shape != (demos.dim,):
                    raise TdmpError(f"Problem: task {name} at demonstration {i} (query "
                                    f"{format_point(q)}) has shape {value.shape}, demonstrations "
                                    f"are {demos.dim}-D")
            ends.append({"start": start,
                         "goal": demos.trajectories[i, -1] if goal is None else goal})
        task._dim = demos.dim
        self._check_ends_clear(ends)
        if self.warn:
            from .feasibility import demonstration_warnings

            for line in demonstration_warnings(self):
                warnings.warn(line, DemonstrationWarning, stacklevel=3)

    def _check_pose(self) -> None:
        """A pose task: the position part is checked as a problem of its own, and every
        demonstrated quaternion must be one."""
        demos = self.demos
        if demos.dim != 7:
            raise TdmpError(f"Problem: the task is a pose task (it has orientations), so its "
                            f"demonstrations are poses (M, T, 7): position (x, y, z), then "
                            f"quaternion (w, x, y, z); {demos.source} has {demos.dim} "
                            f"values per sample")
        as_quaternions(demos.trajectories[..., 3:],
                       f"{demos.source}: trajectories (the quaternion part, entries 3-6)")
        positions = Demonstrations(demos.queries, demos.trajectories[..., :3], demos.times,
                                   source=demos.source)
        self._position = Problem(self.dmp, self.task.position_task(), positions,
                                 warn=self.warn)
        for q in demos.queries:   # the orientation functions answer at every demonstration
            self.task.start_orientation_for(q)
            self.task.goal_orientation_for(q)
        self.task._dim = 3

    @property
    def is_pose(self) -> bool:
        """Whether the movements are poses (3-D position, then quaternion (w, x, y, z))."""
        return self.task.is_pose

    @property
    def position_problem(self) -> Problem:
        """The problem of the positions: for a pose task, its 3-D position movements and the
        task without orientation (what every regression and refinement fits); otherwise the
        problem itself."""
        return self._position

    @property
    def orientation_dmp(self):
        """The orientation's :class:`tdmp.QuaternionDMP` (the DMP's settings, one phase and
        basis with the position); ``None`` for a problem without orientation."""
        if not self.is_pose:
            return None
        from ..pose.quaternion_dmp import QuaternionDMP

        return QuaternionDMP(**self.dmp.get_params())

    def orientation_weights(self) -> np.ndarray:
        """Orientation weights imitating each demonstration (M, 3, n_basis), computed once."""
        if not self.is_pose:
            raise TdmpError("orientation_weights: this problem has no orientation")
        if self._orientation_weights is None:
            self._orientation_weights = self.orientation_dmp.imitate(
                self.demos.times, self.demos.trajectories[..., 3:])
        return self._orientation_weights.copy()

    def start_orientations(self, queries) -> np.ndarray:
        """Start orientations (n, 4) of a pose task for each query."""
        return np.array([self.task.start_orientation_for(q) for q in np.atleast_2d(queries)])

    def goal_orientations(self, queries) -> np.ndarray:
        """Goal orientations (n, 4) of a pose task for each query."""
        return np.array([self.task.goal_orientation_for(q) for q in np.atleast_2d(queries)])

    def _check_ends_clear(self, ends: list[dict]) -> None:
        """Refuse a demonstration whose start or goal (``ends``, per demonstration) lies
        within the clearance of an obstacle or beyond a joint limit: no movement can begin
        or end there, and a fit would quietly stop short. Task-space goals and via-points
        must have the task space's dimension."""
        task, demos = self.task, self.demos
        dim = task.workspace_dim
        for i, q in enumerate(demos.queries):
            points = []
            if task.cost.task_goal is not None:
                points.append(("task_goal", task.cost.task_goal_for(q)))
            points += [("via point", p) for _, p in task.cost.via_points_for(q)]
            if task.cost.task_path is not None:
                path = task.cost.task_path_for(q, demos.times.size)
                points.append(("task_path", path[0]))
            for name, point in points:
                if point.shape != (dim,):
                    raise TdmpError(f"Problem: the TaskCost {name} at demonstration {i} "
                                    f"(query {format_point(q)}) has {point.size} coordinates; "
                                    f"the task space is {dim}-D")
        for i, (q, points) in enumerate(zip(demos.queries, ends)):
            for name, point in points.items():
                config = np.asarray(point, dtype=float)[None, None]
                verb = "begin" if name == "start" else "end"
                margin = float(task.limit_margin(config)[0, 0])
                if margin < 0:
                    raise TdmpError(f"Problem: the {name} of demonstration {i} (query "
                                    f"{format_point(q)}) is beyond a joint limit (by "
                                    f"{-margin:.3g} rad): no movement can {verb} there")
                if not task.has_obstacles:
                    continue
                distance = float(task.clearance_profile(q[None], config,
                                                        between_samples=False)[0, 0])
                if distance < task.clearance:
                    raise TdmpError(f"Problem: the {name} of demonstration {i} (query "
                                    f"{format_point(q)}) is {distance:.3g} from an obstacle, "
                                    f"inside the clearance {task.clearance:g}: no movement "
                                    f"can {verb} there")

    @property
    def times(self) -> np.ndarray:
        return self.demos.times

    def demo_weights(self) -> np.ndarray:
        """DMP weights imitating each demonstration: shape (M, d, n_basis); for a pose task
        (M, 6, n_basis), the position rows then the orientation rows (as
        :meth:`tdmp.CartesianDMP.imitate`)."""
        if self.is_pose:
            return np.concatenate([self._position.demo_weights(),
                                   self.orientation_weights()], axis=1)
        return self.dmp.imitate(self.demos.times, self.demos.trajectories)

    def starts(self, queries) -> np.ndarray:
        """Task starts for each query: shape (n, d)."""
        return self.task.points_for(self.task.start, queries, "start")

    def goals(self, queries) -> np.ndarray | None:
        """Task goals for each query (shape (n, d)), or ``None`` when goals are regressed."""
        if self.task.goal is None:
            return None
        return self.task.points_for(self.task.goal, queries, "goal")
