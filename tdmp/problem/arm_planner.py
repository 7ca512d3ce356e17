"""Demonstrations for a serial arm: a joint trajectory with the whole arm's clearance.

:func:`plan_arm_path` plans it from its own initial guesses (lifted over the obstacles, via
clear configurations, through the tip's waypoints, which choose the side on which the arm
passes an obstacle, as they do for points), each solved by IPOPT on the minimum-jerk cost of
:mod:`tdmp.problem.planner` with the arm's constraint rows, first briefly, then fully with a
continuation on the clearance, and checked along its whole movement before it is returned.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..geometry.shapes import Box, Capsule
from ..robots.serial_arm import SerialArm
from ..util.validation import TdmpError, as_float_array, as_times, check_positive, format_point
from .constraints import ConstraintRows
from .planner import (
    CHORD_ROUNDS,
    PLAN_MARGIN,
    check_task_ends,
    guess_through,
    line_path,
    solve_opti,
    verify_plan,
)

__all__ = ["ARM_IPOPT", "ArmQuery", "LIFT", "QUICK_ITERATIONS", "SEGMENT_PROBES", "arm_query",
           "plan_arm_path"]


#: Configurations per segment at which the arm planner looks for where a segment dips.
SEGMENT_PROBES = 33


#: IPOPT options of the arm planner: the adaptive barrier update (Nocedal, Waechter and
#: Waltz 2009) on these problems of many active clearance rows, and constraint tolerances
#: far below :data:`PLAN_MARGIN`.
ARM_IPOPT = {"mu_strategy": "adaptive", "constr_viol_tol": 1e-7,
              "acceptable_constr_viol_tol": 1e-6, "acceptable_tol": 1e-6,
              "acceptable_iter": 10}
#: IPOPT iterations of the arm planner's first, short solve from each initial guess.
QUICK_ITERATIONS = 100
#: How far above the target (m) the via-point of the lifted initial guesses passes, on top
#: of the highest obstacle.
LIFT = 0.15


@dataclass
class ArmQuery:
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


def arm_query(task, q, times, clearance, max_iterations, waypoints=()) -> ArmQuery:
    """plan_arm_path's inputs checked: start, goal or target, the constraint rows, the
    waypoints of the tip."""
    from .task import Task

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
    return ArmQuery(task=task, q=q, times=times, start=start, goal=goal, target=target,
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
    query = arm_query(task, q, times, clearance, max_iterations, waypoints)
    check_task_ends(task, query.q, times)
    failures, tried = [], []
    # First every initial guess with a short solve (most converge in 15-30 iterations),
    # then each again with the clearance continuation and the full iteration limit: a
    # guess that needs hundreds of iterations usually ends in a worse local optimum than
    # the next guess reaches quickly.
    def quick(guess):
        return _optimise_path(query, guess, query.clearance,
                              min(QUICK_ITERATIONS, query.max_iterations))

    def recorded(guesses):
        for label, guess in guesses:
            tried.append((label, guess))
            yield label, guess

    rounds = ((recorded(_initial_guesses(query, failures)), quick, ""),
              (tried, lambda guess: _optimise_with_continuation(query, guess),
               ", by continuation"))
    for guesses, solve, how in rounds:
        for label, guess in guesses:
            try:
                path = solve(guess)
            except TdmpError as exc:
                failures.append(f"{label}{how}: {_status(exc)}")
                continue
            path = _clear_between_samples(query, path)
            verify_plan(task, query.q, path, times)
            return path
    raise TdmpError(f"planner: no path {query.context} ({'; '.join(failures)}); "
                    f"{_advice(query)}")


def _advice(query: ArmQuery) -> str:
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


def _initial_guesses(query: ArmQuery, failures: list):
    """(label, initial joint trajectory) for every end configuration and path guess, in
    the order tried; with waypoints, only the path through them (the planner's other
    guesses would not keep the side they choose)."""
    if query.waypoints:
        vias = _via_configurations(query)
        for end_name, end in _end_configurations(query, failures, after=vias[-1]):
            yield (f"the path through the waypoints to {end_name}",
                   guess_through(query.start, end, vias, query.times))
        return
    for end_name, end in _end_configurations(query, failures):
        for guess_name, guess in _path_guesses(query, end):
            yield f"{guess_name} to {end_name}", guess


def _status(exc: TdmpError) -> str:
    """The IPOPT status of a failed solve's message (or the message)."""
    text = str(exc)
    return text[text.index("(") + 1:text.index(")")] if "IPOPT failed (" in text else text


def _via_configurations(query: ArmQuery) -> list[np.ndarray]:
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


def _end_configurations(query: ArmQuery, failures: list, after: np.ndarray | None = None):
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


def _clear_configuration(query: ArmQuery, point, seed) -> np.ndarray | None:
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
        solution = solve_opti(opti, query.max_iterations, 1e-8, query.context, ARM_IPOPT)
    except TdmpError:
        return None
    return np.asarray(solution.value(config), dtype=float).reshape(arm.n_joints)


def _path_guesses(query: ArmQuery, end: np.ndarray):
    """(name, initial joint trajectory) in the order tried: the straight joint-space line,
    then through a via-configuration with the tip lifted above the end's, and above the
    start's."""
    times, start = query.times, query.start
    yield "the straight line", line_path(start, end, times)
    arm = query.arm
    tips = arm.forward(np.stack([start, end]))
    top = max([_top(o) for o in query.rows.obstacles] + [tips[1, 2]])
    for name, (which, seed) in (("above the end", (1, end)), ("above the start", (0, start))):
        point = np.array([tips[which, 0], tips[which, 1], top + LIFT])
        via = _clear_configuration(query, point, seed)
        if via is not None:
            yield f"a path {name}", guess_through(start, end, [via], times)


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


def _clear_between_samples(query: ArmQuery, path: np.ndarray) -> np.ndarray:
    """``path``, solved again with more configurations constrained where the swept arm's
    bound (:meth:`tdmp.Task.constraint_profile`) comes below the clearance between samples
    (every sample keeps the planning clearance already): on each such segment, the one of
    :data:`SEGMENT_PROBES` evenly spaced configurations whose rows are least; at most
    :data:`CHORD_ROUNDS` times."""
    between: list[float] = []
    n = len(path)
    fractions = np.linspace(0.0, 1.0, SEGMENT_PROBES)
    for _ in range(CHORD_ROUNDS):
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


def _optimise_with_continuation(query: ArmQuery, guess: np.ndarray) -> np.ndarray:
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


def _optimise_path(query: ArmQuery, guess: np.ndarray, clearance: float,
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
    solution = solve_opti(opti, max_iterations, 1e-8, query.context, ARM_IPOPT)
    final = query.goal if query.goal is not None else np.asarray(solution.value(end)).reshape(d)
    return np.vstack([start, np.asarray(solution.value(inner)).reshape(n - 2, d), final])
