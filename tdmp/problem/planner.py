"""Demonstration synthesis: smooth, obstacle-avoiding movements for a query.

:func:`plan_path` solves a minimum-jerk trajectory optimisation in the plane or in space
(CasADi + IPOPT) with the obstacles' signed distances as hard constraints; the side on which
it passes each obstacle is chosen by the waypoints its initial guess runs through (IPOPT, a
local method, keeps that homotopy class). For a planar arm, :func:`min_jerk_profile` times
straight lines and circles in task space, and :meth:`tdmp.PlanarArm.inverse` turns them into
joint trajectories. A serial arm's movements: :mod:`tdmp.problem.arm_planner`; every query of
a task: :func:`tdmp.problem.demo_planner.plan_demonstrations`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..geometry.distances import min_signed_distance
from ..geometry.quaternion import (
    as_quaternions,
    from_rotation_vector,
    quaternion_conjugate,
    quaternion_product,
    rotation_vector,
    sign_continuous,
)
from ..geometry.shapes import Box, Capsule, Obstacle
from ..util.interrupts import recording_interrupts
from ..util.validation import (
    TdmpError,
    as_float_array,
    as_times,
    check_positive,
    format_point,
)

__all__ = ["DETOUR", "PLAN_MARGIN", "circle_path", "line_path", "min_jerk_profile", "plan_path",
           "slerp_path"]


def min_jerk_profile(times) -> np.ndarray:
    """Minimum-jerk progress s(t) from 0 to 1 over ``times``: 10 u^3 - 15 u^4 + 6 u^5."""
    times = as_times(times)
    u = (times - times[0]) / (times[-1] - times[0])
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def slerp_path(start, goal, times) -> np.ndarray:
    """Orientations from ``start`` to ``goal`` (unit quaternions (w, x, y, z)) the short way
    about one fixed axis, with minimum-jerk timing: (T, 4), the counterpart of
    :func:`line_path` on SO(3)."""
    start = as_quaternions(start, "start", ndim=1)
    goal = as_quaternions(goal, "goal", ndim=1)
    turn = rotation_vector(quaternion_product(goal, quaternion_conjugate(start)))
    steps = from_rotation_vector(min_jerk_profile(times)[:, None] * turn)
    return sign_continuous(quaternion_product(steps, start))


def line_path(start, goal, times) -> np.ndarray:
    """Straight line from ``start`` to ``goal`` with minimum-jerk timing: (T, d)."""
    start = as_float_array(start, "start", ndim=1)
    goal = as_float_array(goal, "goal", shape=start.shape)
    s = min_jerk_profile(times)[:, None]
    return start + s * (goal - start)


def circle_path(center, radius: float, times, *, start_angle: float = 0.0,
                turns: float = 1.0) -> np.ndarray:
    """A circle (counter-clockwise) with minimum-jerk timing of the angle: (T, 2)."""
    center = as_float_array(center, "center", shape=(2,))
    radius = check_positive(radius, "radius")
    angle = start_angle + 2.0 * np.pi * turns * min_jerk_profile(times)
    return center + radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)


def guess_through(start, goal, waypoints, times) -> np.ndarray:
    """Piecewise-linear guess through the waypoints, timed by arc length and minimum jerk."""
    corners = np.vstack([start, *waypoints, goal])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(corners, axis=0), axis=1))])
    if arc[-1] == 0:
        return np.repeat(start[None], len(times), axis=0)
    s = min_jerk_profile(times) * arc[-1]
    return np.stack([np.interp(s, arc, corners[:, j]) for j in range(corners.shape[1])], axis=1)


def solve_opti(opti, max_iterations: int, tolerance: float, context: str,
           options: dict | None = None):
    """IPOPT on a planning problem; one line naming ``context`` unless it succeeds, and
    Ctrl-C or SIGTERM inside it raised again rather than taken for a failed solve.
    ``options`` are more IPOPT options (the arm planner's)."""
    opti.solver("ipopt", {"print_time": False},
                {"print_level": 0, "sb": "yes", "max_iter": int(max_iterations),
                 "tol": tolerance, **(options or {})})
    try:
        with recording_interrupts() as interrupts:
            solution = opti.solve()
    except RuntimeError:
        interrupts.raise_if_interrupted()
        status = opti.stats().get("return_status", "unknown")
        if status == "User_Requested_Stop":  # CasADi's interrupt check: Ctrl-C
            raise KeyboardInterrupt from None
        raise TdmpError(f"planner: IPOPT failed ({status}) {context}") from None
    interrupts.raise_if_interrupted()
    return solution


def _checked_points(start, goal, waypoints, obstacles) -> tuple:
    """plan_path's points: start and goal of the same shape, (2,) or (3,), waypoints and
    obstacles of that dimension."""
    start = as_float_array(start, "start", ndim=1)
    if start.shape not in ((2,), (3,)):
        raise TdmpError(f"plan_path start: expected a 2-D or 3-D point, got shape "
                        f"{start.shape}")
    goal = as_float_array(goal, "goal", shape=start.shape)
    waypoints = [as_float_array(w, f"waypoints[{i}]", shape=start.shape)
                 for i, w in enumerate(waypoints)]
    obstacles = list(obstacles)
    for i, obstacle in enumerate(obstacles):
        if not isinstance(obstacle, Obstacle) or obstacle.dim != start.size:
            raise TdmpError(f"plan_path obstacles[{i}]: expected a {start.size}-D tdmp "
                            f"obstacle (the start's dimension), got "
                            f"{type(obstacle).__name__}")
    return start, goal, waypoints, obstacles


#: The point planner's detour limit, in start-to-goal distances: a task whose only clear ways
#: run further than this from the start and the goal is refused before planning.
DETOUR = 10.0
#: Rounds of constraints added where the planned path dips below the clearance between
#: samples (each adds the points where it dips, then solves again from the last path).
CHORD_ROUNDS = 8


@dataclass
class _BetweenSamples:
    """What :func:`plan_path` constrains besides every sample's clearance, built up where a
    solution came too near between two samples."""

    #: extra clearance per sample (a segment that grazes an obstacle beside active samples:
    #: another row nearly equal to theirs would make IPOPT's steps degenerate)
    margins: np.ndarray
    #: fractional sample positions whose points of the segment are constrained (a segment
    #: that grazes an obstacle, e.g. a corner, away from its samples)
    points: list = field(default_factory=list)
    #: samples kept at least half their segments' length further out (a segment that ran
    #: through an obstacle: a sample that far out keeps the whole segment clear, since a
    #: distance changes by at most the distance moved, so the path cannot hop across)
    tube: set = field(default_factory=set)
    #: per obstacle, extra clearance of every sample from the start: what a segment of the
    #: guess's longest step dips between two samples at the clearance of a smooth obstacle
    #: (its boundary bends no tighter than its smallest radius of curvature), so that most
    #: paths need one solve
    prior: tuple = ()

    def add(self, found, clearance: float, samples: np.ndarray) -> bool:
        """Record the dips of a solution (``found``, its polyline profile; ``samples`` its
        samples' own distances): whether anything was added."""
        n = len(samples)
        dips = np.flatnonzero((found.values < clearance - 1e-9)
                              & (found.positions != np.round(found.positions)))
        for k in dips:
            low = min(int(np.floor(found.positions[k])), n - 2)
            if found.values[k] < 0:
                self.tube.update(range(max(low - 3, 1), min(low + 5, n - 1)))
            elif min(samples[low], samples[low + 1]) <= clearance + self.margins[
                    [low, low + 1]].max() + 1e-6:
                self.margins[[low, low + 1]] += clearance - found.values[k] + 1e-9
            else:
                self.points.append(float(found.positions[k]))
        return bool(dips.size)


def _chord_dip(obstacle, clearance: float, step: float) -> float:
    """How far a segment of length ``step`` dips below its ends when both lie ``clearance``
    from a smooth obstacle (a ball, a capsule or an ellipse; the tightest bend of its
    boundary, radius rho, offset by the clearance): rho + c - sqrt((rho + c)^2 - step^2 / 4).
    0 for a box (its corners are handled as they come)."""
    if isinstance(obstacle, (Box,)):
        return 0.0
    if isinstance(obstacle, Capsule):
        radius = obstacle.radius
    elif hasattr(obstacle, "radii"):
        a, b = max(obstacle.radii), min(obstacle.radii)
        radius = b * b / a
    else:
        radius = obstacle.radius
    bend = radius + clearance
    half = min(0.5 * step, bend)
    return float(bend - np.sqrt(bend * bend - half * half))


def _minimum_jerk(start, goal, times, obstacles, clearance, between: _BetweenSamples,
                  initial, max_iterations, scale, context) -> np.ndarray:
    """One IPOPT solve of :func:`plan_path`'s problem: every inner sample at least
    ``clearance`` plus its margin from every obstacle, and what ``between`` adds."""
    import casadi as ca

    n, d = times.size, start.size
    opti = ca.Opti()
    inner = opti.variable(n - 2, d)
    path = ca.vertcat(ca.DM(np.tile(start, (3, 1))), inner, ca.DM(np.tile(goal, (3, 1))))
    jerk = path[3:, :] - 3 * path[2:-1, :] + 3 * path[1:-2, :] - path[:-3, :]
    opti.minimize(ca.sumsqr(jerk) / scale**2 * n**5)

    def sample(i):   # sample i is row i + 2 of ``path`` (start and goal padded twice)
        return path[i + 2, :]

    points = [(1.0 - (p - np.floor(p))) * sample(int(p)) + (p - np.floor(p)) * sample(
        int(p) + 1) for p in between.points]
    for index, obstacle in enumerate(obstacles):
        def distance(rows, obstacle=obstacle):
            return obstacle.signed_distance_casadi(*[rows[:, j] for j in range(d)])

        extra = between.prior[index] if between.prior else 0.0
        # a scalar bound where no sample has a margin (IPOPT solved those faster)
        margins = between.margins[1:-1]
        bound = clearance + extra + (ca.DM(margins) if margins.any() else 0.0)
        opti.subject_to(distance(inner) >= bound)
        if points:
            opti.subject_to(distance(ca.vertcat(*points)) >= clearance)
        for i in sorted(between.tube):
            for other in (i - 1, i + 1):
                step = sample(other) - sample(i)
                opti.subject_to(distance(sample(i))
                                >= clearance + 0.5 * ca.sqrt(ca.sumsqr(step) + 1e-12))
    opti.set_initial(inner, initial[1:-1])
    solution = solve_opti(opti, max_iterations, 1e-9, context)
    return np.vstack([start, np.asarray(solution.value(inner)).reshape(n - 2, d), goal])


def plan_path(start, goal, times, obstacles: Sequence[Obstacle] = (), *,
              clearance: float = 0.0, waypoints: Sequence = (),
              max_iterations: int = 500) -> np.ndarray:
    """A smooth rest-to-rest path from ``start`` to ``goal`` that keeps clear of obstacles,
    in the plane or in 3-D, along its whole length.

    Minimises the summed squared third differences (jerk) of the sampled path, padded with
    the start and goal repeated twice so that it begins and ends at rest, subject to
    ``signed_distance >= clearance`` for every obstacle at every sample and along the
    straight segments between samples: where a solution dips below the clearance between
    two samples (:mod:`tdmp.geometry.polyline`), the point where it dips is constrained too
    and the path solved again, until no segment dips.

    Where planning fails, a grid of the free space (:mod:`tdmp.geometry.free_space`) says
    why when the start is cut off from its goal at this clearance, within :data:`DETOUR`
    times their distance: an enclosed start, a wall with no way round.

    Parameters
    ----------
    start, goal : array_like, shape (2,) or (3,)
    times : array_like, shape (T,)
    obstacles : sequence of Obstacle
        Of the start's dimension (circles and ellipses in the plane, spheres and boxes in
        3-D).
    clearance : float
    waypoints : sequence of points of the start's dimension
        The initial guess runs through them in order; use one beside an obstacle to choose
        the side on which the path passes it. The solution does not pass through them.
    max_iterations : int
        IPOPT iteration limit.

    Returns
    -------
    ndarray, shape (T, 2) or (T, 3)

    Raises
    ------
    TdmpError
        If no clear path can exist, IPOPT does not converge or the result violates the
        clearance.
    """
    from ..geometry.free_space import separation

    times = as_times(times)
    start, goal, waypoints, obstacles = _checked_points(start, goal, waypoints, obstacles)
    clearance = check_positive(clearance, "clearance", allow_zero=True)
    where = f"from {format_point(start)} to {format_point(goal)}"
    guess = guess_through(start, goal, waypoints, times)
    try:
        return _plan_clear_path(start, goal, times, obstacles, clearance, guess,
                                max_iterations, where)
    except TdmpError:
        # why: a start cut off from its goal (an enclosed start, a wall with no way round)
        # has a reason no solver can change; the grid of the free space finds it in tens of
        # milliseconds, so it is only asked when planning failed
        if obstacles:
            distance = float(np.linalg.norm(goal - start))
            reason = separation(obstacles, [(start, goal)], clearance,
                                within=DETOUR * max(distance, clearance, 1e-9))[0]
            if reason is not None:
                raise TdmpError(f"planner: no path {where} keeps the clearance "
                                f"{clearance:g}: {reason}") from None
        raise


def _plan_clear_path(start, goal, times, obstacles, clearance, guess, max_iterations,
                     where) -> np.ndarray:
    """:func:`plan_path`'s solves: the samples constrained, then what dips between them,
    until nothing does (or :data:`CHORD_ROUNDS` rounds)."""
    from ..geometry.polyline import min_distance_along

    n = times.size
    scale = max(float(np.linalg.norm(goal - start)), 1e-3)
    context = f"{where}; try other waypoints or a smaller clearance"
    step = 1.25 * float(np.max(np.linalg.norm(np.diff(guess, axis=0), axis=1), initial=0.0))
    between = _BetweenSamples(np.zeros(n), prior=tuple(_chord_dip(o, clearance, step)
                                                       for o in obstacles))
    for _ in range(CHORD_ROUNDS + 1):
        # from the initial guess every time: IPOPT started at the last solution (its active
        # constraints moved a little) failed to converge on these problems
        result = _minimum_jerk(start, goal, times, obstacles, clearance, between, guess,
                               max_iterations, scale, context)
        if not obstacles or not between.add(min_distance_along(obstacles, result), clearance,
                                            min_signed_distance(obstacles, result)):
            break
    if obstacles:
        worst = float(np.min(min_distance_along(obstacles, result).values))
        if worst < clearance - 1e-6:
            raise TdmpError(f"planner: path {where} has clearance {worst:.4g} < {clearance:g} "
                            f"between its samples; sample it more densely")
    return result


#: How far (m, or rad for a joint limit) above the clearance it is asked for the arm planner
#: holds every sample, the start's and the end configuration's included: IPOPT meets an
#: active constraint only to within its tolerances (1e-8 by its bound relaxation), and a
#: :class:`tdmp.Problem` allows nothing below the clearance.
PLAN_MARGIN = 1e-4


def _refusal(task, q, path: np.ndarray, times: np.ndarray) -> str | None:
    """Why the :class:`tdmp.Problem` of ``task`` would refuse the single demonstration
    ``path`` (T, d) at query ``q``, or None: the Problem's own check, run on a copy of its
    state (the task's demonstration dimension is left as it was)."""
    from ..dmp import DMP
    from .definition import Problem
    from .demonstration_data import Demonstrations

    dim = task._dim
    try:
        Problem(DMP(n_basis=2), task, Demonstrations(q[None], path[None], times), warn=False)
    except TdmpError as exc:
        return str(exc)
    finally:
        task._dim = dim
    return None


def check_task_ends(task, q, times) -> None:
    """Refuse, before planning, a query whose start (or given goal) the task's Problem
    would refuse: within the clearance of an obstacle or beyond a joint limit. That is the
    task's own input, which no planning can mend."""
    start = task.start_for(q)
    reason = _refusal(task, q, np.repeat(start[None], len(times), axis=0), times)
    if reason is None:
        return
    named = re.match(r"Problem: the (start|goal) of demonstration 0 \(query \([^)]*\)\) (.*)$",
                     reason)
    if named:
        raise TdmpError(f"plan_demonstrations: the task's {named.group(1)} at query "
                        f"{format_point(q)} {named.group(2)} (nothing was planned: move the "
                        f"task's {named.group(1)} clear)")
    raise TdmpError(f"plan_demonstrations: at query {format_point(q)}, before planning: "
                    f"{reason}")


def verify_plan(task, q, path: np.ndarray, times, tolerance: float = 0.0) -> None:
    """Raise unless the Problem accepts the planned ``path`` and every sample's constraint
    profile (:meth:`tdmp.Task.constraint_profile`) is at least the task's clearance (less
    ``tolerance``: plan_path's 1e-6, whose ends are the task's own start and goal)."""
    reason = _refusal(task, q, path, times)
    if reason is not None:
        raise TdmpError(f"plan_demonstrations: the movement planned at query "
                        f"{format_point(q)} is refused by its problem ({reason})")
    worst = float(np.min(task.constraint_profile(q[None], path[None])))
    if worst < task.clearance - tolerance:
        raise TdmpError(f"plan_demonstrations: the movement planned at query "
                        f"{format_point(q)} comes within {worst:.4g} < {task.clearance:g} "
                        f"of an obstacle or a joint limit")


