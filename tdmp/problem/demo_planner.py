"""Demonstrations planned for every query of a task (the families' and the scenarios'
demonstrations): a point movement by tdmp.problem.planner.plan_path, a serial arm's by
tdmp.problem.arm_planner.plan_arm_path, each checked along its whole movement before it is
kept.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..robots.serial_arm import SerialArm
from ..util.progress import Progress
from ..util.validation import (
    TdmpError,
    as_float_array,
    as_times,
    call_user_function,
    check_flag,
    check_positive,
    format_point,
)
from .arm_planner import plan_arm_path
from .planner import check_task_ends, plan_path, slerp_path, verify_plan

__all__ = ["plan_demonstrations"]


def _checked_plan_settings(task, queries, times, waypoints, margin) -> tuple:
    """plan_demonstrations' settings checked in one place: (kind, queries, times, margin),
    kind "arm" (a serial arm) or "points" (the plane, or 3-D points)."""
    from .task import Task

    if not isinstance(task, Task):
        raise TdmpError(f"plan_demonstrations: expected a tdmp.Task, got {type(task).__name__}")
    if waypoints is not None and not callable(waypoints):
        raise TdmpError("plan_demonstrations waypoints: expected a function of the query")
    arm = isinstance(task.task_space, SerialArm)
    if task.task_space is not None and not arm:
        raise TdmpError("plan_demonstrations: plans paths of points (2-D or 3-D) and serial "
                        "arms; for a planar arm, plan task-space lines or circles and map "
                        "them with PlanarArm.inverse")
    if task.goal is None and not arm:
        raise TdmpError("plan_demonstrations: the task must give a goal to plan towards")
    queries = as_float_array(queries, "queries", ndim=2)
    if len(queries) == 0:
        raise TdmpError("plan_demonstrations: no queries")
    times = as_times(times)
    if times.size < 4:
        raise TdmpError(f"plan_demonstrations: needs at least 4 sample times to plan a "
                        f"smooth path, got {times.size}")
    margin = check_positive(margin, "margin", allow_zero=True)
    return ("arm" if arm else "points"), queries, times, margin


def plan_demonstrations(task, queries, times, *,
                        waypoints: Callable | None = None, margin: float = 0.0,
                        progress: bool = False):
    """Plan one demonstration per query: a path of points in the plane or in 3-D (no
    ``task_space``, :func:`plan_path`) or a serial arm's joint trajectory
    (:func:`plan_arm_path`).

    Every returned demonstration is checked as the task's :class:`tdmp.Problem` checks it
    (its start and end clear of the obstacles by the clearance and within the joint limits)
    and along its whole length by :meth:`tdmp.Task.constraint_profile`; a task whose own
    start (or goal) fails that check is refused before anything is planned.

    Parameters
    ----------
    task : tdmp.Task
        Supplies start, goal and obstacles per query. For points the goal must be given;
        for a serial arm the goal, or else the task cost's ``task_goal`` (a 3-D target).
    queries : array_like, shape (M, k)
    times : array_like, shape (T,)
    waypoints : callable, optional
        ``waypoints(q)`` -> list of points for the initial guess: points of the movement's
        dimension (see :func:`plan_path`), or for a serial arm 3-D positions of the tip
        (see :func:`plan_arm_path`). They choose the side on which a movement passes an
        obstacle as far as the optimiser keeps to it: a guess, not a constraint. In 3-D a
        guess over an obstacle may end beside it when that is shorter; check the result
        (or add an obstacle that closes the way you do not want, as
        ``problems/pose_pour.py``'s table does).
    margin : float
        Extra clearance on top of ``task.clearance`` so demonstrations are comfortably clear.
    progress : bool
        "planning n of M" on stderr as each demonstration is planned (a bar on a terminal,
        a line per demonstration elsewhere; :class:`tdmp.util.progress.Progress`).

    Returns
    -------
    tdmp.Demonstrations
        For a pose task, poses (M, T, 7): the planned positions, and orientations turning
        from the task's start orientation to its goal orientation about one axis with the
        same minimum-jerk timing (:func:`slerp_path`); obstacles do not concern them.

    Raises
    ------
    TdmpError
        One line naming the query: its start or goal is refused, or no clear path was
        found.
    """
    from .demonstration_data import Demonstrations

    kind, queries, times, margin = _checked_plan_settings(task, queries, times, waypoints,
                                                          margin)
    # every demonstration takes about a second or more to plan: a line for each
    report = Progress(check_flag(progress, "plan_demonstrations progress"), "planning",
                      interval=0.0)
    clearance = task.clearance + margin
    pose_task, task = task, task.position_task()   # a pose task's positions are planned
    paths = []
    with report.counter(len(queries), "planned", "demo") as counter:
        for q in queries:
            guide = (call_user_function(waypoints, q, "plan_demonstrations waypoints")
                     if waypoints else ())
            if kind == "arm":
                paths.append(plan_arm_path(task, q, times, clearance=clearance,
                                           waypoints=guide))
            else:
                check_task_ends(task, q, times)
                path = plan_path(task.start_for(q), task.goal_for(q), times,
                                 task.obstacles_for(q), clearance=clearance, waypoints=guide)
                verify_plan(task, q, path, times, tolerance=1e-6)
                paths.append(path)
            counter.update(note=f"query {format_point(q)}")
    if pose_task.is_pose:
        paths = [np.hstack([path, slerp_path(pose_task.start_orientation_for(q),
                                             pose_task.goal_orientation_for(q), times)])
                 for q, path in zip(queries, paths)]
    return Demonstrations(queries, np.stack(paths), times)
