"""The task-oriented cost R of eq. 18: selectable terms integrated along a rollout.

Each term is written once, with arithmetic that works on numpy arrays and CasADi expressions
alike (the few reductions dispatch on the argument's type), so the NLP optimises exactly the
cost that reports and model switching evaluate; a test pins the two backends together.

R(w) = sum over terms of  weight_term * raw_term(w) / scale_term,

where each scale is fixed when a model is fitted (see :meth:`TaskCost.scales`), so that R = 1
means "as costly as the demonstrations" for the acceleration term and the other terms are in
units of the movements' length squared.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..util.validation import TdmpError, as_float_array, call_user_function, check_positive

__all__ = ["Arrival", "TaskCost", "dmp_path_length", "mean_path_length", "task_cost_terms",
           "task_cost_values"]

#: Default weight of the end-point error in the arrival term (:class:`Arrival`).
END_WEIGHT = 1000.0
#: Default weight of the final velocity in the arrival term.
END_VELOCITY_WEIGHT = 10.0
#: The task-oriented fit's defaults. There A is part of each constrained query's task cost,
#: inside beta * (mean over the queries), so it needs larger weights than the refinement's.
#: On ten generated one-sided problems (seeds 900-909; the largest over a dense grid):
#: without A a movement ended 20 % of the path length from its goal at 1.4x the mean speed;
#: the refinement's weights left 0.8 % and 12 %; these 0.07 % and 2.8 %, with the same
#: imitation error and total fit time (a final-velocity weight of 1e3 made the SCP need 7x
#: as long on one problem for 1 %).
FIT_END_WEIGHT = 1e5
#: The task-oriented fit's default weight of the final velocity.
FIT_END_VELOCITY_WEIGHT = 100.0


def mean_path_length(paths: np.ndarray) -> float:
    """Mean polyline length of paths (M, T, c): the length scale of the task cost's terms,
    of clearance margins and of the refinement's arrival term."""
    return float(np.mean(np.linalg.norm(np.diff(paths, axis=1), axis=2).sum(axis=1)))


def dmp_path_length(problem) -> float:
    """L_q: the demonstrations' mean path length in DMP space (joint space for an arm), the
    arrival term's scale."""
    return mean_path_length(problem.demos.trajectories)


@dataclass(frozen=True)
class Arrival:
    """The arrival term A, not in the paper: the DMP reaches its goal only asymptotically.

    A movement whose late forcing term was reshaped (by the refinement, or by the
    task-oriented fit's pull away from the demonstrations) can stop short of its goal or still
    be moving at the last sample T. With L_q the demonstrations' mean path length in DMP
    space and tau the movement's duration,

        A = end_weight * ||y_T - g||^2 / L_q^2 + end_velocity_weight * ||tau ydot_T||^2 / L_q^2,

    both dimensionless (tau ydot_T / L_q is the final speed relative to the mean speed).
    The rollout is affine in the weights, so A is a convex quadratic in them. The defaults
    (:data:`END_WEIGHT`, :data:`END_VELOCITY_WEIGHT`) make an end error of 1 % of the path
    cost 0.1, and a final speed of 10 % of the mean speed as much.

    Parameters
    ----------
    end_weight, end_velocity_weight : float
        0 switches a part off.
    length : float
        L_q (:func:`dmp_path_length`).
    duration : float
        tau, the movement's duration.
    """

    end_weight: float = END_WEIGHT
    end_velocity_weight: float = END_VELOCITY_WEIGHT
    length: float = 1.0
    duration: float = 1.0

    def __post_init__(self):
        for name in ("end_weight", "end_velocity_weight"):
            object.__setattr__(self, name, check_positive(getattr(self, name),
                                                          f"Arrival {name}", allow_zero=True))
        object.__setattr__(self, "duration", check_positive(self.duration, "Arrival duration"))
        # A path of length 0 (movements that stand still): the scale of a tiny one.
        object.__setattr__(self, "length", max(check_positive(self.length, "Arrival length",
                                                              allow_zero=True), 1e-12))

    def scaled(self, factor: float) -> Arrival:
        """The same term with both weights times ``factor``."""
        return Arrival(self.end_weight * factor, self.end_velocity_weight * factor,
                       length=self.length, duration=self.duration)

    @property
    def active(self) -> bool:
        return self.end_weight > 0 or self.end_velocity_weight > 0

    @property
    def factors(self) -> tuple[float, float]:
        """sqrt(end_weight) / L_q and sqrt(end_velocity_weight) tau / L_q: the residuals'
        factors."""
        return (float(np.sqrt(self.end_weight)) / self.length,
                float(np.sqrt(self.end_velocity_weight)) * self.duration / self.length)

    def residuals(self, end_position, end_velocity, goal):
        """Residuals whose sum of squares is A: the end-point error, then the final
        velocity, each times its factor.

        numpy: ``end_position``, ``end_velocity`` (..., d) and ``goal`` (d,) or (..., d) give
        (..., 2 d), or (..., 0) when inactive. CasADi: columns (d x 1) give a column (2 d x 1).
        """
        end, speed = self.factors
        if _is_casadi(end_position) or _is_casadi(end_velocity) or _is_casadi(goal):
            import casadi as ca

            return ca.vertcat((end_position - goal) * end, end_velocity * speed)
        if not self.active:
            return np.zeros(np.shape(end_position)[:-1] + (0,))
        return np.concatenate([(end_position - goal) * end, end_velocity * speed], axis=-1)


def _is_casadi(value) -> bool:
    return type(value).__module__.startswith("casadi")


def _sum_squares(value):
    if _is_casadi(value):
        import casadi as ca

        return ca.sumsqr(value)
    return float(np.sum(np.square(value)))


def _positive_part(value):
    if _is_casadi(value):
        import casadi as ca

        return ca.fmax(value, 0.0)
    return np.maximum(value, 0.0)


@dataclass(frozen=True)
class TaskCost:
    """Which immediate costs c_t the task-oriented regression integrates, and how much.

    Parameters
    ----------
    acceleration : float
        Weight of sum_t ||ydd_t||^2 dt (DMP space: joint space for an arm).
    proximity : float
        Weight of sum_t max(0, proximity_margin - d_t)^2 over the checked rollout points, d_t
        the signed distance to the nearest obstacle (task space). Hard clearance constraints
        apply regardless; this term keeps movements further away where it is cheap.
    proximity_margin : float
        Distance beyond which obstacles cost nothing.
    via_points : sequence of (time, point), or callable
        Task-space points the movement should pass at the given times (seconds from the
        start; the nearest sample is used); or ``via_points(q)`` returning such a list.
    via_weight : float
        Weight of sum ||p(t_v) - point_v||^2.
    task_goal : callable, optional
        ``task_goal(q)`` -> task-space goal; adds ||p(T) - task_goal(q)||^2 (through the
        task's arm, for joint-space DMPs).
    task_goal_weight : float
        Weight of the task-space goal term.
    task_path : callable, optional
        ``task_path(q)`` -> the task-space positions (T, 2 or 3) the movement should follow
        at the problem's T sample times: the task's shape (a circle of the queried radius,
        a straight approach to the queried goal). Adds (1/T) sum_t ||p(t) - P_t||^2,
        P = task_path(q), over every sample (p through the task's arm, for joint-space
        DMPs). Without it nothing in R says what shape the movement has, and
        the acceleration term alone rewards shrinking it (a smaller circle, a shorter
        reach: docs/equations.md, "The arm experiments").
    task_path_weight : float
        Weight of the task-path term. Like the other spatial terms it is divided by the
        demonstrations' mean path length squared, so a deviation of 1 % of that length all
        along the movement costs 1e-4 times this weight (1e4: as much as the
        demonstrations' whole acceleration cost).
    task_goal_tolerance : float, optional
        With a ``task_goal``: the task-oriented fit (and model switching's task models)
        makes every movement end within this distance of ``task_goal(q)``, a constraint as
        the clearance is: at the constrained queries of the NLP and on the verification
        grid (:func:`tdmp.task.fit_frame.verification_profile`). Without it (the paper's
        form) the task-space goal is a term of the cost alone, traded against the others;
        ``Generated.task_goal_error`` reports what it leaves either way. For a goal the
        task gives, a target it does not reach cannot be met: give one or the other.
    """

    acceleration: float = 1.0
    proximity: float = 0.0
    proximity_margin: float = 0.5
    via_points: Sequence | Callable = ()
    via_weight: float = 1.0
    task_goal: Callable | None = None
    task_goal_weight: float = 1.0
    task_path: Callable | None = None
    task_path_weight: float = 1.0
    task_goal_tolerance: float | None = None

    def __post_init__(self):
        for name in ("acceleration", "proximity", "via_weight", "task_goal_weight",
                     "task_path_weight"):
            object.__setattr__(self, name, check_positive(getattr(self, name),
                                                          f"TaskCost {name}", allow_zero=True))
        object.__setattr__(self, "proximity_margin",
                           check_positive(self.proximity_margin, "TaskCost proximity_margin"))
        if self.task_goal is not None and not callable(self.task_goal):
            raise TdmpError("TaskCost task_goal: expected a function of the query")
        if self.task_goal_tolerance is not None:
            object.__setattr__(self, "task_goal_tolerance", check_positive(
                self.task_goal_tolerance, "TaskCost task_goal_tolerance"))
            if self.task_goal is None:
                raise TdmpError("TaskCost task_goal_tolerance: there is no task_goal to reach "
                                "(give task_goal=lambda q: ... as well)")
        if self.task_path is not None and not callable(self.task_path):
            raise TdmpError("TaskCost task_path: expected a function of the query")
        if not callable(self.via_points):
            self.via_points_for(None)  # validate the constant list once

    def via_points_for(self, q) -> list[tuple[float, np.ndarray]]:
        """The via-points at query ``q`` as (time, point) pairs."""
        raw = (call_user_function(self.via_points, q, "TaskCost via_points")
               if callable(self.via_points) else self.via_points)
        if isinstance(raw, (str, bytes)) or not hasattr(raw, "__iter__"):
            raise TdmpError(f"TaskCost via_points: expected a list of (time, point) pairs, got "
                            f"{type(raw).__name__}")
        points = []
        for i, item in enumerate(raw):
            try:
                time, point = item
            except (TypeError, ValueError):
                raise TdmpError(f"TaskCost via_points[{i}]: expected (time, point)") from None
            time = as_float_array(time, f"TaskCost via_points[{i}] time", shape=())
            point = as_float_array(point, f"TaskCost via_points[{i}]", ndim=1)
            if point.size not in (2, 3):
                raise TdmpError(f"TaskCost via_points[{i}]: expected a 2-D or 3-D point, got "
                                f"{point.size} coordinates")
            points.append((float(time), point))
        return points

    def task_goal_for(self, q) -> np.ndarray:
        """The task-space goal at query ``q`` (2-D or 3-D), validated."""
        goal = as_float_array(call_user_function(self.task_goal, q, "TaskCost task_goal"),
                              "TaskCost task_goal", ndim=1)
        if goal.size not in (2, 3):
            raise TdmpError(f"TaskCost task_goal: expected a 2-D or 3-D point, got "
                            f"{goal.size} coordinates")
        return goal

    def task_path_for(self, q, n_samples: int) -> np.ndarray:
        """The task-space reference path at query ``q``, (n_samples, 2 or 3), validated."""
        path = as_float_array(call_user_function(self.task_path, q, "TaskCost task_path"),
                              "TaskCost task_path", ndim=2)
        if path.shape[0] != n_samples or path.shape[1] not in (2, 3):
            raise TdmpError(f"TaskCost task_path: expected {n_samples} samples of a 2-D or "
                            f"3-D point (one per sample time), got shape {path.shape}")
        return path

    def residuals(self, q, times, accelerations, positions, distances,
                  distance_samples=None) -> dict:
        """Each term as residuals whose sum of squares is the term (numpy or CasADi inputs).

        This is the one definition of the task cost: :meth:`raw_terms` sums the squares (the
        NLP's objective and every report), the QP refinement linearises the residuals
        (Gauss-Newton), and PI2 spreads their squares over time (``samples``).

        Parameters
        ----------
        q : ndarray, shape (k,)
        times : ndarray, shape (T,)
        accelerations : array or expression
            DMP-space accelerations at every sample (T, d), or any matrix with the same sum
            of squares (the NLP passes the triangular factor of the acceleration map times
            the movement, which is much smaller). numpy inputs may carry leading batch axes,
            (..., T, d): the blocks then carry them too.
        positions : callable
            ``positions(indices)`` -> task-space positions (..., len(indices), 2 or 3) at
            those samples.
        distances : list of arrays/expressions
            Signed distances to each obstacle at the checked points, (..., T) (may be
            empty); the obstacle groups of :class:`tdmp.problem.constraints.ConstraintRows`.
        distance_samples : ndarray of int, optional
            The samples the distances belong to (default: every sample).

        Returns
        -------
        dict
            name -> list of (residual, samples): a residual block (rows x columns, after any
            batch axes) and the sample index of each row.
        """
        terms = {}
        if self.acceleration > 0:
            dt = float(np.mean(np.diff(times)))
            rows = accelerations.shape[-2]
            terms["acceleration"] = [(accelerations * np.sqrt(dt), np.arange(rows))]
        if self.proximity > 0 and distances:
            samples = (np.arange(len(times)) if distance_samples is None
                       else np.asarray(distance_samples))
            terms["proximity"] = [(_positive_part(self.proximity_margin - d), samples)
                                  for d in distances]
        vias = self.via_points_for(q)
        if self.via_weight > 0 and vias:
            indices = np.array([int(np.argmin(np.abs(times - times[0] - t))) for t, _ in vias])
            target = np.stack([p for _, p in vias])
            terms["via"] = [(positions(list(indices)) - target, indices)]
        if self.task_goal is not None and self.task_goal_weight > 0:
            goal = self.task_goal_for(q)
            last = len(times) - 1
            terms["task_goal"] = [(positions([last]) - goal[None, :], np.array([last]))]
        if self.task_path is not None and self.task_path_weight > 0:
            # Every sample with weight 1/T: the time mean of the squared deviation, so the
            # term does not grow with the sampling rate.
            samples = np.arange(len(times))
            reference = self.task_path_for(q, len(times))
            terms["task_path"] = [((positions(list(samples)) - reference)
                                   / np.sqrt(len(times)), samples)]
        return terms

    def raw_terms(self, q, times, accelerations, positions, distances,
                  distance_samples=None) -> dict:
        """The unweighted, unscaled terms for one movement: sums of squares of
        :meth:`residuals` (same parameters)."""
        blocks = self.residuals(q, times, accelerations, positions, distances,
                                distance_samples)
        terms = {}
        for name, parts in blocks.items():
            total = 0.0
            for residual, _ in parts:
                total = total + _sum_squares(residual)
            terms[name] = total
        return terms

    def factors(self, scales: dict) -> dict:
        """weight / scale of each term: R = sum of factor * raw term."""
        weights = self.weights()
        return {name: weights[name] / scales[name] for name in weights if name in scales}

    def weights(self) -> dict:
        return {"acceleration": self.acceleration, "proximity": self.proximity,
                "via": self.via_weight, "task_goal": self.task_goal_weight,
                "task_path": self.task_path_weight}

    def combine(self, terms: dict, scales: dict):
        """R = sum of weight * term / scale (numpy float or CasADi expression)."""
        factors = self.factors(scales)
        total = 0.0
        for name, value in terms.items():
            total = total + factors[name] * value
        return total

    def scales(self, demo_terms: list[dict], length: float) -> dict:
        """Normalisers: the demonstrations' mean acceleration cost; ``length``^2 otherwise.

        Parameters
        ----------
        demo_terms : list of dict
            :meth:`raw_terms` of each demonstration.
        length : float
            A characteristic task-space length (the mean path length of the demonstrations).
        """
        length_scale = max(length, 1e-9) ** 2
        scales = {"proximity": self.proximity_margin**2, "via": length_scale,
                  "task_goal": length_scale, "task_path": length_scale}
        accelerations = [t["acceleration"] for t in demo_terms if "acceleration" in t]
        scales["acceleration"] = max(float(np.mean(accelerations)) if accelerations else 1.0,
                                     1e-12)
        return scales


def task_cost_terms(problem, queries, weights, starts, goals) -> list[dict]:
    """The raw task-cost terms (:meth:`tdmp.TaskCost.raw_terms`) of each movement, in numpy.

    Uses the same definition the NLP optimises, with obstacle distances (the obstacle groups
    of :meth:`tdmp.Task.constraint_rows`) at every sample.
    """
    task = problem.task
    positions, _, accelerations = problem.dmp.rollout(weights, starts, goals, problem.times,
                                                      derivatives=True)
    paths = task.to_task_space(positions)
    terms = []
    for q, position, path, acc in zip(queries, positions, paths, accelerations):
        rows = task.constraint_rows(q)
        distances = rows.values(position)[:rows.n_obstacles] if task.cost.proximity > 0 \
            else []
        terms.append(task.cost.raw_terms(q, problem.times, acc,
                                         lambda idx, path=path: path[idx], list(distances)))
    return terms


def task_cost_values(problem, scales: dict, queries, weights, starts, goals) -> np.ndarray:
    """R (eq. 18's task cost) of each movement, evaluated in numpy: shape (n,)."""
    return np.array([problem.task.cost.combine(terms, scales) for terms in
                     task_cost_terms(problem, queries, weights, starts, goals)], dtype=float)
