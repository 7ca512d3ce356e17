"""What a problem allows before anything is fitted, and what its demonstrations contradict.

:func:`check_feasible` refuses, in one line and within seconds, queries at which no movement
can keep the task's clearance: a start or goal within the clearance of an obstacle (or beyond
a joint limit), at any query the caller names (a fit's grid), or, for a point moving in the
plane or in space, a start cut off from its goal by the obstacles
(:func:`tdmp.geometry.free_space.separation`: an enclosed start, a wall with no way round) at
a demonstration's query whose demonstration does not show a way. The fits call it before they
solve anything, instead of failing after minutes with advice about kernels. For an arm only
the ends are checked (its free space is in joint space).

:func:`demonstration_warnings` lists what a problem's demonstrations contradict in their task:
a start or end away from the task's start or goal at the demonstration's query, and a
movement that comes within the clearance (between its samples too). The :class:`tdmp.Problem`
warns with them (:class:`tdmp.DemonstrationWarning`), and refuses nothing: crossing
demonstrations are what refinement repairs.
"""

from __future__ import annotations

import numpy as np

from ..geometry.free_space import separation
from ..util.validation import TdmpError, format_point

__all__ = ["ENDS_TOLERANCE", "check_feasible", "check_moving", "demonstration_warnings"]

#: How far (relative to its own path length) a demonstration may start or end from the
#: task's start or goal at its query before it is warned about.
ENDS_TOLERANCE = 0.02
#: Demonstrations' queries at which the free space is searched, at most (those whose
#: demonstration does not keep the clearance; a grid of the free space each where the
#: obstacles move with the query).
SEPARATION_QUERIES = 25


def _end_profile(task, queries: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The constraint value (n,) of single configurations ``points`` (n, d) at ``queries``."""
    return task.constraint_profile(queries, points[:, None, :], between_samples=False)[:, 0]


def check_moving(problem, where: str) -> None:
    """Refuse demonstrations of which none moves (every fit and refinement normalises by
    the demonstrations' path length, and there is no movement to learn), in one line that
    starts with ``where``."""
    paths = problem.demos.trajectories
    scale = max(1.0, float(np.abs(paths).max()))
    lengths = np.linalg.norm(np.diff(paths, axis=1), axis=2).sum(axis=1)
    if np.all(lengths <= 1e-12 * scale):
        raise TdmpError(f"{where}: every demonstration of {problem.demos.source} has zero "
                        f"length (none moves from its first sample): there is no movement "
                        f"to learn")


def check_feasible(problem, queries, where: str) -> None:
    """Refuse queries at which no movement of ``problem``'s task can keep its clearance.

    Parameters
    ----------
    problem : tdmp.Problem
    queries : array_like, shape (n, k)
        Where the caller needs movements (a fit's training and verification queries).
    where : str
        What the message starts with (the fit's name).

    Raises
    ------
    TdmpError
        Naming the query and what is wrong: its start or goal within the clearance, or (at
        a demonstration's query) its start cut off from its goal, and the obstacles that do
        it.
    """
    problem = problem.position_problem
    task = problem.task
    if not (task.has_obstacles or task.has_limits):
        return
    queries = np.atleast_2d(np.asarray(queries, dtype=float))
    starts, goals = problem.starts(queries), problem.goals(queries)
    for name, points in (("start", starts), ("goal", goals)):
        if points is None:
            continue
        values = _end_profile(task, queries, points)
        low = np.flatnonzero(values < task.clearance)
        if low.size:
            i = int(low[np.argmin(values[low])])
            verb = "begin" if name == "start" else "end"
            raise TdmpError(f"{where}: the task's {name} at query {format_point(queries[i])} "
                            f"is {values[i]:.3g} from an obstacle or a joint limit, inside "
                            f"the clearance {task.clearance:g}: no movement can {verb} there "
                            f"({low.size} of {len(queries)} queries like it)")
    if task.task_space is not None or problem.task.goal is None or not task.has_obstacles:
        return
    # The free space is searched only where a demonstration does not show a way already:
    # one that keeps the clearance along its whole length proves that its query has a path.
    demos = problem.demos
    crossing = np.flatnonzero(task.min_clearance(demos.queries, demos.trajectories)
                              < task.clearance)[:SEPARATION_QUERIES]
    if not crossing.size:
        return
    queries = demos.queries[crossing]
    starts, goals = problem.starts(queries), problem.goals(queries)
    if callable(task.obstacles):
        reasons = [separation(task.obstacles_for(q), [(a, b)], task.clearance)[0]
                   if task.obstacles_for(q) else None for q, a, b in zip(queries, starts, goals)]
    else:
        reasons = separation(task.obstacles, list(zip(starts, goals)), task.clearance)
    for i, reason in enumerate(reasons):
        if reason is not None:
            count = sum(r is not None for r in reasons)
            raise TdmpError(f"{where}: no movement at query {format_point(queries[i])} can "
                            f"keep the clearance {task.clearance:g} from its start "
                            f"{format_point(starts[i])} to its goal {format_point(goals[i])}: "
                            f"{reason} ({count} of {len(queries)} demonstrations' queries "
                            f"like it)")


def demonstration_warnings(problem) -> list[str]:
    """One line per kind of contradiction between the demonstrations and their task (module
    docstring); empty when there is none."""
    task, demos = problem.task, problem.demos
    queries, paths = demos.queries, demos.trajectories
    lengths = np.linalg.norm(np.diff(paths, axis=1), axis=2).sum(axis=1)
    lines = []
    for name, points, sample in (("start", problem.starts(queries), 0),
                                 ("end", problem.goals(queries), -1)):
        if points is None:
            continue
        off = np.linalg.norm(paths[:, sample] - points, axis=1)
        far = np.flatnonzero(off > ENDS_TOLERANCE * np.maximum(lengths, 1e-300))
        if far.size:
            i = int(far[0])
            what = "start" if name == "start" else "goal"
            more = f" (and {far.size - 1} more)" if far.size > 1 else ""
            lines.append(f"Problem: demonstration {i} (query {format_point(queries[i])}) "
                         f"{name}s at {format_point(paths[i, sample])}, "
                         f"{off[i]:.3g} from the task's {what} {format_point(points[i])} "
                         f"there{more}; generated movements {name} at the task's {what}, "
                         f"not where this demonstration does")
    if task.has_obstacles or task.has_limits:
        profile = task.constraint_profile(queries, paths)
        low = np.flatnonzero(profile.min(axis=1) < task.clearance)
        if low.size:
            i = int(low[0])
            k = int(np.argmin(profile[i]))
            at = (f"sample {k}" if k == paths.shape[1] - 1
                  else f"between samples {k} and {k + 1}")
            more = f" (and {low.size - 1} more)" if low.size > 1 else ""
            lines.append(f"Problem: demonstration {i} (query {format_point(queries[i])}) comes "
                         f"within {profile[i, k]:.3g} of an obstacle or a joint limit {at}, "
                         f"inside the clearance {task.clearance:g}{more}; refinement "
                         f"(tdmp refine, model switching's first step) repairs it")
    return lines
