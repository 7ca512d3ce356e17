"""Demonstration synthesis: smooth, obstacle-avoiding movements for a query.

:func:`plan_path` solves a minimum-jerk trajectory optimisation in the plane (CasADi + IPOPT)
with the obstacles' signed distances as hard constraints; the side on which it passes each
obstacle is chosen by the waypoints its initial guess runs through (IPOPT, a local method,
keeps that homotopy class). :func:`plan_demonstrations` does this for every query of a task.
For a :class:`tdmp.SerialArm`, :func:`plan_arm_path` plans the joint trajectory with the whole
arm's clearance, from its own initial guesses or through waypoints of the tip (which choose
the side on which the arm passes an obstacle, as they do for points). For a planar arm,
:func:`min_jerk_profile` times straight lines and circles in task space, and
:meth:`tdmp.PlanarArm.inverse` turns them into joint trajectories.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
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
from ..robots.serial_arm import SerialArm
from ..util.interrupts import recording_interrupts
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
from .constraints import ConstraintRows

__all__ = ["DETOUR", "PLAN_MARGIN", "circle_path", "line_path", "min_jerk_profile", "plan_arm_path",
           "plan_demonstrations", "plan_path", "slerp_path"]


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


def _guess_through(start, goal, waypoints, times) -> np.ndarray:
    """Piecewise-linear guess through the waypoints, timed by arc length and minimum jerk."""
    corners = np.vstack([start, *waypoints, goal])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(corners, axis=0), axis=1))])
    if arc[-1] == 0:
        return np.repeat(start[None], len(times), axis=0)
    s = min_jerk_profile(times) * arc[-1]
    return np.stack([np.interp(s, arc, corners[:, j]) for j in range(corners.shape[1])], axis=1)


def _solve(opti, max_iterations: int, tolerance: float, context: str,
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
_CHORD_ROUNDS = 8
#: Configurations per segment at which the arm planner looks for where a segment dips.
_SEGMENT_PROBES = 33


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
    solution = _solve(opti, max_iterations, 1e-9, context)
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
    guess = _guess_through(start, goal, waypoints, times)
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
    until nothing does (or :data:`_CHORD_ROUNDS` rounds)."""
    from ..geometry.polyline import min_distance_along

    n = times.size
    scale = max(float(np.linalg.norm(goal - start)), 1e-3)
    context = f"{where}; try other waypoints or a smaller clearance"
    step = 1.25 * float(np.max(np.linalg.norm(np.diff(guess, axis=0), axis=1), initial=0.0))
    between = _BetweenSamples(np.zeros(n), prior=tuple(_chord_dip(o, clearance, step)
                                                       for o in obstacles))
    for _ in range(_CHORD_ROUNDS + 1):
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
#: IPOPT options of the arm planner: the adaptive barrier update (Nocedal, Waechter and
#: Waltz 2009) on these problems of many active clearance rows, and constraint tolerances
#: far below :data:`PLAN_MARGIN`.
_ARM_IPOPT = {"mu_strategy": "adaptive", "constr_viol_tol": 1e-7,
              "acceptable_constr_viol_tol": 1e-6, "acceptable_tol": 1e-6,
              "acceptable_iter": 10}
#: IPOPT iterations of the arm planner's first, short solve from each initial guess.
_QUICK_ITERATIONS = 100
#: How far above the target (m) the via-point of the lifted initial guesses passes, on top
#: of the highest obstacle.
_LIFT = 0.15


@dataclass
class _ArmQuery:
    """What every attempt of the arm planner at one query shares."""

    task: object
    q: np.ndarray
    times: np.ndarray
    start: np.ndarray
    goal: np.ndarray | None
    target: np.ndarray | None
    rows: ConstraintRows
    clearance: float
    max_iterations: int
    #: Tip positions, (3,) each, the initial guess runs through in order (may be empty).
    waypoints: tuple = ()

    @property
    def arm(self) -> SerialArm:
        return self.task.task_space

    @property
    def context(self) -> str:
        return f"for the arm at query {format_point(self.q)}"


def _arm_query(task, q, times, clearance, max_iterations, waypoints=()) -> _ArmQuery:
    """plan_arm_path's inputs checked: start, goal or target, the constraint rows, the
    waypoints of the tip."""
    from .definition import Task

    if not isinstance(task, Task) or not isinstance(task.task_space, SerialArm):
        raise TdmpError("plan_arm_path: expected a tdmp.Task with a tdmp.SerialArm as its "
                        "task_space")
    arm = task.task_space
    q = as_float_array(q, "query", shape=(task.query_dim,))
    start, goal = task.start_for(q), task.goal_for(q)
    target = task.cost.task_goal_for(q) if task.cost.task_goal is not None else None
    if goal is None and target is None:
        raise TdmpError("plan_demonstrations: the task gives neither a goal nor a task_goal "
                        "in its cost to plan towards")
    if target is not None and target.shape != (3,):
        raise TdmpError(f"plan_demonstrations: task_goal at query {format_point(q)} has "
                        f"{target.size} coordinates; a serial arm's tip is 3-D")
    for name, value in (("start", start), ("goal", goal)):
        if value is not None and value.shape != (arm.n_joints,):
            raise TdmpError(f"plan_demonstrations: the task's {name} at query "
                            f"{format_point(q)} has shape {value.shape}; the arm has "
                            f"{arm.n_joints} joints")
    clearance = task.clearance if clearance is None else check_positive(
        clearance, "plan_arm_path clearance", allow_zero=True)
    max_iterations = check_positive(max_iterations, "plan_arm_path max_iterations",
                                    integer=True)
    if isinstance(waypoints, (str, bytes)) or not hasattr(waypoints, "__iter__"):
        raise TdmpError(f"plan_arm_path waypoints at query {format_point(q)}: expected a "
                        f"list of 3-D tip positions, got {type(waypoints).__name__}")
    # The tip's positions: a serial arm's waypoints live in task space, whatever its joints.
    waypoints = tuple(as_float_array(w, f"waypoints[{i}] at query {format_point(q)}",
                                     shape=(3,)) for i, w in enumerate(waypoints))
    return _ArmQuery(task=task, q=q, times=times, start=start, goal=goal, target=target,
                     rows=ConstraintRows(arm, task.obstacles_for(q), task.clearance),
                     clearance=clearance + PLAN_MARGIN, max_iterations=max_iterations,
                     waypoints=waypoints)


def plan_arm_path(task, q, times, *, clearance: float | None = None,
                  waypoints: Sequence = (), max_iterations: int = 1000) -> np.ndarray:
    """A smooth rest-to-rest joint trajectory of a :class:`tdmp.SerialArm` task at query
    ``q``: from the task's start to its goal, or, when the task regresses the goal, to any
    configuration whose tip is at the task cost's ``task_goal(q)``.

    Minimises the summed squared third differences of the joint trajectory (as
    :func:`plan_path` does in the plane) subject to the task's constraint rows
    (:mod:`tdmp.problem.constraints`: the whole arm's clearance of every obstacle, the joint
    limits) ``>= clearance +`` :data:`PLAN_MARGIN` at every sample, the end configuration's
    included. Without a goal, the end configuration is first found clear of the obstacles
    (inverse kinematics as a small constrained problem, from the home pose, then from the
    start). Initial guesses, in a fixed order: the straight joint-space line, then lines
    through a via-configuration with the tip lifted above the target and above the start
    (over the highest obstacle). With ``waypoints``, the only initial guess is the line
    through one via-configuration per waypoint instead (each the clear configuration with
    the tip at the waypoint nearest the inverse kinematics from the previous one, the
    first from the start), and without a goal the end configuration is sought from the
    last of them: that is how a user chooses the side on which the arm passes an obstacle
    (IPOPT, a local method, keeps the side of its initial guess in practice, not by
    guarantee: check the result if it matters). Each gets a short solve first; if none
    converges, each is solved again with the full iteration limit, and if that fails too,
    first at a smaller clearance and then, warm-started from that, at the full one. The
    first path that converges is returned, after the check of :func:`plan_demonstrations`.
    Deterministic: the same inputs give the same path, and nothing is kept from one call to
    the next.

    Parameters
    ----------
    task : tdmp.Task
        With a :class:`tdmp.SerialArm` as ``task_space``.
    q : array_like, shape (k,)
    times : array_like, shape (T,)
    clearance : float, optional
        Default: ``task.clearance``.
    waypoints : sequence of array_like, shape (3,) each
        Positions of the tip (in the arm's base frame, as ``arm.forward``) that the initial
        guess runs through in order; the planned path does not pass through them exactly.
        Empty (the default): the planner's own initial guesses.
    max_iterations : int
        IPOPT iteration limit of each solve.

    Returns
    -------
    ndarray, shape (T, n_joints)

    Raises
    ------
    TdmpError
        If the task's own start (or goal) is within the clearance or beyond a joint limit,
        a waypoint has no configuration clear of the obstacles and within the limits, or no
        initial guess converges to a path the task's :class:`tdmp.Problem` accepts.
    """
    times = as_times(times)
    query = _arm_query(task, q, times, clearance, max_iterations, waypoints)
    _check_task_ends(task, query.q, times)
    failures, tried = [], []
    # First every initial guess with a short solve (most converge in 15-30 iterations),
    # then each again with the clearance continuation and the full iteration limit: a
    # guess that needs hundreds of iterations usually ends in a worse local optimum than
    # the next guess reaches quickly.
    for label, guess in _initial_guesses(query, failures):
        tried.append((label, guess))
        try:
            path = _optimise_path(query, guess, query.clearance,
                                  min(_QUICK_ITERATIONS, query.max_iterations))
        except TdmpError as exc:
            failures.append(f"{label}: {_status(exc)}")
            continue
        path = _clear_between_samples(query, path)
        _verify(task, query.q, path, times)
        return path
    for label, guess in tried:
        try:
            path = _optimise_with_continuation(query, guess)
        except TdmpError as exc:
            failures.append(f"{label}, by continuation: {_status(exc)}")
            continue
        path = _clear_between_samples(query, path)
        _verify(task, query.q, path, times)
        return path
    raise TdmpError(f"planner: no path {query.context} ({'; '.join(failures)}); "
                    f"{_advice(query)}")


def _advice(query: _ArmQuery) -> str:
    """What to try when no guess converged: a smaller margin when the task's own start or
    goal is nearer than the planning clearance (a path cannot be clearer than its ends),
    else a smaller clearance or another start."""
    ends = [("start", query.start)] + ([("goal", query.goal)] if query.goal is not None
                                       else [])
    for name, config in ends:
        near = float(query.task.constraint_profile(query.q[None], config[None, None])[0, 0])
        if near < query.clearance:
            return (f"the task's {name} is only {near:.4g} from an obstacle or a joint "
                    f"limit, less than the {query.clearance - PLAN_MARGIN:g} planned for: "
                    f"plan with a smaller margin")
    return "try a smaller clearance or another start"


def _initial_guesses(query: _ArmQuery, failures: list):
    """(label, initial joint trajectory) for every end configuration and path guess, in
    the order tried; with waypoints, only the path through them (the planner's other
    guesses would not keep the side they choose)."""
    if query.waypoints:
        vias = _via_configurations(query)
        for end_name, end in _end_configurations(query, failures, after=vias[-1]):
            yield (f"the path through the waypoints to {end_name}",
                   _guess_through(query.start, end, vias, query.times))
        return
    for end_name, end in _end_configurations(query, failures):
        for guess_name, guess in _path_guesses(query, end):
            yield f"{guess_name} to {end_name}", guess


def _status(exc: TdmpError) -> str:
    """The IPOPT status of a failed solve's message (or the message)."""
    text = str(exc)
    return text[text.index("(") + 1:text.index(")")] if "IPOPT failed (" in text else text


def _via_configurations(query: _ArmQuery) -> list[np.ndarray]:
    """One clear configuration per waypoint, the tip at it: each from the inverse
    kinematics started at the previous one (the first at the start), so that the arm moves
    on continuously from one to the next."""
    vias, previous = [], query.start
    for i, point in enumerate(query.waypoints):
        seed = _inverse_or_clipped(query.arm, point, previous)
        via = _clear_configuration(query, point, seed)
        if via is None:
            raise TdmpError(f"planner: no configuration with the tip at waypoints[{i}] "
                            f"{format_point(point)} is clear by {query.clearance:.4g} and "
                            f"within the joint limits {query.context}; move the waypoint "
                            f"further from the obstacles or nearer the arm")
        vias.append(via)
        previous = via
    return vias


def _inverse_or_clipped(arm: SerialArm, point, initial) -> np.ndarray:
    """The inverse kinematics of ``point`` from ``initial``, or ``initial`` clipped into the
    limits where it does not converge (a seed for :func:`_clear_configuration`, which
    holds the tip at the point itself)."""
    try:
        return arm.inverse(point, initial=initial, tolerance=1e-6, max_iterations=1000)
    except TdmpError:
        return np.clip(initial, arm.lower, arm.upper)


def _end_configurations(query: _ArmQuery, failures: list, after: np.ndarray | None = None):
    """(name, configuration) of the planner's end: the goal, or clear configurations with
    the tip at the target, from deterministic initial guesses (home, then the start; only
    ``after``, the last waypoint's configuration, when it is given)."""
    if query.goal is not None:
        yield "the goal", query.goal
        return
    arm, found = query.arm, []
    initials = ((("the last waypoint's configuration", after),) if after is not None
                else (("home", arm.home), ("start", query.start)))
    for name, initial in initials:
        seed = _inverse_or_clipped(arm, query.target, initial)
        end = _clear_configuration(query, query.target, seed)
        if end is None:
            failures.append(f"no clear end configuration from {_pose(name)}")
        elif not any(np.allclose(end, other, atol=1e-3) for other in found):
            found.append(end)
            yield f"the end from {_pose(name)}", end


def _pose(name: str) -> str:
    """``"the home pose"`` for a named pose, a described configuration as it is."""
    return name if name.startswith("the ") else f"the {name} pose"


def _clear_configuration(query: _ArmQuery, point, seed) -> np.ndarray | None:
    """The configuration nearest ``seed`` with the tip at ``point`` and every constraint
    row above the planner's clearance (a small IPOPT problem), or None."""
    import casadi as ca

    arm = query.arm
    opti = ca.Opti()
    config = opti.variable(1, arm.n_joints)
    opti.minimize(ca.sumsqr(config - ca.DM(seed[None])))
    opti.subject_to(ca.horzcat(*arm.forward_casadi(config)) == ca.DM(np.asarray(point)[None]))
    for row in query.rows.casadi(config):
        opti.subject_to(row >= query.clearance)
    opti.set_initial(config, seed[None])
    try:
        solution = _solve(opti, query.max_iterations, 1e-8, query.context, _ARM_IPOPT)
    except TdmpError:
        return None
    return np.asarray(solution.value(config), dtype=float).reshape(arm.n_joints)


def _path_guesses(query: _ArmQuery, end: np.ndarray):
    """(name, initial joint trajectory) in the order tried: the straight joint-space line,
    then through a via-configuration with the tip lifted above the end's, and above the
    start's."""
    times, start = query.times, query.start
    yield "the straight line", line_path(start, end, times)
    arm = query.arm
    tips = arm.forward(np.stack([start, end]))
    top = max([_top(o) for o in query.rows.obstacles] + [tips[1, 2]])
    for name, (which, seed) in (("above the end", (1, end)), ("above the start", (0, start))):
        point = np.array([tips[which, 0], tips[which, 1], top + _LIFT])
        via = _clear_configuration(query, point, seed)
        if via is not None:
            yield f"a path {name}", _guess_through(start, end, [via], times)


def _top(obstacle) -> float:
    """The highest z of a 3-D obstacle: a box's highest corner (turned or not), a
    capsule's higher end plus its radius, a sphere's top."""
    if isinstance(obstacle, Capsule):
        return max(obstacle.start[2], obstacle.end[2]) + obstacle.radius
    if isinstance(obstacle, Box):
        # Row 2 of the rotation (the box's axes as columns) gives each axis's share of z.
        axes = np.eye(3) if obstacle.rotation_axes is None else np.asarray(obstacle.rotation_axes)
        return obstacle.center[2] + float(np.abs(axes[2]) @ np.asarray(obstacle.half_extents))
    return obstacle.center[2] + obstacle.radius


def _clear_between_samples(query: _ArmQuery, path: np.ndarray) -> np.ndarray:
    """``path``, solved again with more configurations constrained where the swept arm's
    bound (:meth:`tdmp.Task.constraint_profile`) comes below the clearance between samples
    (every sample keeps the planning clearance already): on each such segment, the one of
    :data:`_SEGMENT_PROBES` evenly spaced configurations whose rows are least; at most
    :data:`_CHORD_ROUNDS` times."""
    between: list[float] = []
    n = len(path)
    fractions = np.linspace(0.0, 1.0, _SEGMENT_PROBES)
    for _ in range(_CHORD_ROUNDS):
        profile = query.task.constraint_profile(query.q[None], path[None])[0]
        low = np.flatnonzero(profile < query.task.clearance)
        segments = sorted({k for i in low for k in (i - 1, i) if 0 <= k < n - 1})
        added = []
        for k in segments:
            probes = path[k] + fractions[:, None] * (path[k + 1] - path[k])
            values = query.rows.values(probes).min(axis=0)
            position = k + float(fractions[int(np.argmin(values))])
            if values.min() < query.task.clearance and all(
                    abs(position - p) > 1e-6 for p in between + added):
                added.append(position)
        if not added:
            break
        between += added
        path = _optimise_path(query, path, query.clearance, query.max_iterations, between)
    return path


def _optimise_with_continuation(query: _ArmQuery, guess: np.ndarray) -> np.ndarray:
    """The minimum-jerk path from ``guess``: at the full clearance; if that fails, first at
    a clearance lowered to what the guess already has (at least 0), then warm-started."""
    try:
        return _optimise_path(query, guess, query.clearance, query.max_iterations)
    except TdmpError:
        pass
    profile = query.rows.values(guess)                       # (G, T)
    lowered = float(np.clip(np.min(profile) - 0.01, -0.05, query.clearance - 0.01))
    rough = _optimise_path(query, guess, lowered, query.max_iterations)
    return _optimise_path(query, rough, query.clearance, query.max_iterations)


def _optimise_path(query: _ArmQuery, guess: np.ndarray, clearance: float,
                   max_iterations: int, between: Sequence[float] = ()) -> np.ndarray:
    """One IPOPT solve: minimum jerk from ``guess`` (T, d) with every sample's rows, the
    start's and the end's included, ``>= clearance``, and those of the configurations at the
    fractional sample positions ``between`` (on the joint-space segments); the end free when
    there is no goal (its tip held at the target)."""
    import casadi as ca

    arm, start, n, d = query.arm, query.start, query.times.size, query.arm.n_joints
    opti = ca.Opti()
    inner = opti.variable(n - 2, d)
    end = ca.DM(query.goal[None]) if query.goal is not None else opti.variable(1, d)
    path = ca.vertcat(ca.DM(np.tile(start, (3, 1))), inner, ca.repmat(end, 3, 1))
    jerk = path[3:, :] - 3 * path[2:-1, :] + 3 * path[1:-2, :] - path[:-3, :]
    scale = max(float(np.linalg.norm(guess[-1] - start)), 1e-3)
    opti.minimize(ca.sumsqr(jerk) / scale**2 * n**5)
    # A given goal is the task's own (checked before planning): a constant, no constraint.
    for row in query.rows.casadi(inner if query.goal is not None else ca.vertcat(inner, end)):
        opti.subject_to(row >= clearance)
    if len(between):
        # sample i is row i + 2 of ``path`` (the start and the end are padded by copies)
        rows = [(1.0 - (p - int(p))) * path[int(p) + 2, :] + (p - int(p)) * path[int(p) + 3, :]
                for p in between]
        for row in query.rows.casadi(ca.vertcat(*rows)):
            opti.subject_to(row >= clearance)
    if query.goal is None:
        opti.subject_to(ca.horzcat(*arm.forward_casadi(end)) == ca.DM(query.target[None]))
        opti.set_initial(end, guess[-1][None])
    opti.set_initial(inner, guess[1:-1])
    solution = _solve(opti, max_iterations, 1e-8, query.context, _ARM_IPOPT)
    final = query.goal if query.goal is not None else np.asarray(solution.value(end)).reshape(d)
    return np.vstack([start, np.asarray(solution.value(inner)).reshape(n - 2, d), final])


def _refusal(task, q, path: np.ndarray, times: np.ndarray) -> str | None:
    """Why the :class:`tdmp.Problem` of ``task`` would refuse the single demonstration
    ``path`` (T, d) at query ``q``, or None: the Problem's own check, run on a copy of its
    state (the task's demonstration dimension is left as it was)."""
    from ..dmp import DMP
    from .definition import Demonstrations, Problem

    dim = task._dim
    try:
        Problem(DMP(n_basis=2), task, Demonstrations(q[None], path[None], times), warn=False)
    except TdmpError as exc:
        return str(exc)
    finally:
        task._dim = dim
    return None


def _check_task_ends(task, q, times) -> None:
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


def _verify(task, q, path: np.ndarray, times, tolerance: float = 0.0) -> None:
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


def _checked_plan_settings(task, queries, times, waypoints, margin) -> tuple:
    """plan_demonstrations' settings checked in one place: (kind, queries, times, margin),
    kind "arm" (a serial arm) or "points" (the plane, or 3-D points)."""
    from .definition import Task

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
    from .definition import Demonstrations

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
                _check_task_ends(task, q, times)
                path = plan_path(task.start_for(q), task.goal_for(q), times,
                                 task.obstacles_for(q), clearance=clearance, waypoints=guide)
                _verify(task, q, path, times, tolerance=1e-6)
                paths.append(path)
            counter.update(note=f"query {format_point(q)}")
    if pose_task.is_pose:
        paths = [np.hstack([path, slerp_path(pose_task.start_orientation_for(q),
                                             pose_task.goal_orientation_for(q), times)])
                 for q, path in zip(queries, paths)]
    return Demonstrations(queries, np.stack(paths), times)
