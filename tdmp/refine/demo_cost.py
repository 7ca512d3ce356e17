"""The immediate cost of the refinement step (eqs. 19, 25, 28), one definition for QP and PI2.

For one demonstration with weights w_d, query q, start and goal fixed by the demonstration,

    r(w) = alpha * ||w - w_d||^2 / s_w  +  beta * R(w)  +  pull * ||w - w_hat||^2 / s_w
           +  A(w),

alpha = 1 - beta, Q = I / s_w with s_w the demonstrations' weight spread (mean squared
distance of their weights from the mean, as in the task-oriented NLP), R the task cost of
:class:`tdmp.TaskCost` with the task-oriented regression's normalisation, and w_hat an optional
model prediction (eq. 28). Constraint: signed distance >= clearance at every rollout sample.

A is the *arrival* term of :class:`tdmp.problem.cost.Arrival` (not in the paper: it keeps a
reshaped late forcing term from leaving the movement short of its goal or still moving at the
last sample). It is a convex quadratic in w (the rollout is affine), so the QP's Gauss-Newton
model of it is exact; its defaults make an end error of 1 % of the path cost 0.1, against
r = 0.5 at a demonstration.

Everything is evaluated through :meth:`tdmp.TaskCost.residuals`: the QP refinement linearises the
residuals (Gauss-Newton; :class:`tdmp.refine.linearisation.Linearisation`, with CasADi
differentiating the residuals with respect to the movement), PI2 spreads their squares over the time
steps to get a cost-to-go, for a whole batch of rollouts in one call. The two therefore optimise
exactly the same r.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# casadi is imported with this module, not at first use (~25 ms, charged to the first
# refinement of a process otherwise).
import casadi as ca
import numpy as np

from ..problem.cost import (
    END_VELOCITY_WEIGHT,
    END_WEIGHT,
    Arrival,
    dmp_path_length,
    mean_path_length,
    task_cost_terms,
)
from ..util.params import Parameterised
from ..util.validation import TdmpError, as_float_array, check_fraction, check_positive
from .linearisation import Linearisation, ResidualJacobian

__all__ = ["CostNormalisation", "DemoCost", "RefinementResult", "Refiner", "cost_normalisation",
           "penetration_rows"]


@dataclass(frozen=True)
class CostNormalisation:
    """Problem-wide scales shared by every demonstration's cost.

    Attributes
    ----------
    scales : dict
        Task-cost term normalisers (:meth:`tdmp.TaskCost.scales`).
    length : float
        Mean task-space path length of the demonstrations.
    weight_spread : float
        s_w: mean squared distance of the demonstrations' weights from their mean.
    demo_weights : ndarray, shape (M, d, n_basis)
        The imitated demonstrations the scales were computed from.
    dmp_length : float
        L_q: mean path length of the demonstrations in DMP space (joint space for an arm;
        equal to ``length`` otherwise), the arrival term's scale.
    """

    scales: dict
    length: float
    weight_spread: float
    demo_weights: np.ndarray
    dmp_length: float = 1.0


@dataclass
class RefinementResult:
    """One demonstration's refinement.

    Attributes
    ----------
    weights : ndarray, shape (d, n_basis)
    cost : float
        r(weights) (regulariser + beta R + A), without any constraint penalty.
    min_clearance : float
        Smallest signed distance along the refined movement (every sample).
    feasible : bool
        ``min_clearance >= clearance``.
    rollouts : int
        Movements evaluated (rollouts of the DMP), the budget measure PI2 is compared on.
    seconds : float
    iterations : int
    status : str
        Why it stopped.
    initial_cost, initial_min_clearance : float
        r and the clearance of the starting weights.
    history : list of (rollouts, cost, min_clearance, seconds)
        The learning curve: after every accepted step (QP) or update (the sampling methods:
        the best so far), with the rollouts and the wall time spent until then.
    solver_seconds : list of float
        The QP refinement: OSQP's own time (setup, update and solve, from its ``info``) of
        each QP it solved, to set against ``seconds``; empty for the sampling methods.
    """

    weights: np.ndarray
    cost: float
    min_clearance: float
    feasible: bool
    rollouts: int
    seconds: float
    iterations: int
    status: str
    initial_cost: float
    initial_min_clearance: float
    history: list[tuple[int, float, float, float]] = field(default_factory=list)
    solver_seconds: list[float] = field(default_factory=list)


def cost_normalisation(problem, weights: np.ndarray | None = None) -> CostNormalisation:
    """The scales of :class:`DemoCost`, from the (imitated) demonstrations of ``problem``."""
    demos = problem.demos
    if weights is None:
        weights = problem.demo_weights()
    paths = problem.task.to_task_space(demos.trajectories)
    length = mean_path_length(paths)
    dmp_length = dmp_path_length(problem)
    scales = problem.task.cost.scales(
        task_cost_terms(problem, demos.queries, weights, demos.trajectories[:, 0],
                        demos.trajectories[:, -1]), length)
    flat = weights.reshape(len(weights), -1)
    spread = float(np.mean(np.sum((flat - flat.mean(axis=0)) ** 2, axis=1)))
    if spread <= 1e-12 * max(float(np.mean(flat**2)), 1e-300):
        # One demonstration (or identical ones): measure deviations relative to the weights;
        # weights that are all zero (movements that stand still) get unit spread.
        spread = float(np.mean(np.sum(flat**2, axis=1)))
        if spread <= 1e-12:
            spread = 1.0
    return CostNormalisation(scales=scales, length=length, weight_spread=spread,
                             demo_weights=np.asarray(weights, dtype=float),
                             dmp_length=max(dmp_length, 1e-12))


class DemoCost:
    """r(w) and the clearance of one demonstration's movement, for batches of weights.

    Parameters
    ----------
    problem : tdmp.Problem
    index : int
        Which demonstration.
    normalisation : CostNormalisation
    beta : float
        Task-cost weight in [0, 1]; alpha = 1 - beta.
    pull_target : ndarray, shape (d, n_basis), optional
        w_hat of eq. 28 (a model's prediction for this query).
    pull : float
        Weight of the pull towards ``pull_target``.
    demo_weights : ndarray, shape (d, n_basis), optional
        w_d (default: ``normalisation.demo_weights[index]``).
    end_weight, end_velocity_weight : float
        Weights of the arrival term A (module docstring); 0 switches a part off.
    """

    def __init__(self, problem, index: int, normalisation: CostNormalisation, *,
                 beta: float, pull_target=None, pull: float = 0.0, demo_weights=None,
                 end_weight: float = END_WEIGHT,
                 end_velocity_weight: float = END_VELOCITY_WEIGHT):
        demos = problem.demos
        if (isinstance(index, bool) or not isinstance(index, (int, np.integer))
                or not 0 <= index < demos.n_demos):
            raise TdmpError(f"demonstration index: expected an integer in 0..{demos.n_demos - 1}"
                            f", got {index!r}")
        shape = (demos.dim, problem.dmp.n_basis)
        self._setup(problem, index, demos.queries[index], demos.trajectories[index, 0],
                    demos.trajectories[index, -1], normalisation, beta,
                    normalisation.demo_weights[index] if demo_weights is None
                    else np.asarray(demo_weights, dtype=float).reshape(shape))
        self.pull = check_positive(pull, "refinement pull", allow_zero=True)
        self.pull_target = (None if pull_target is None else
                            np.asarray(pull_target, dtype=float).reshape(self.shape))
        if self.pull > 0 and self.pull_target is None:
            raise TdmpError("refinement pull > 0 needs a pull_target (w_hat of eq. 28)")
        self._set_arrival(check_positive(end_weight, "refinement end_weight", allow_zero=True),
                          check_positive(end_velocity_weight, "refinement end_velocity_weight",
                                         allow_zero=True))

    def _setup(self, problem, index, query, start, goal, normalisation, beta,
               demo_weights) -> None:
        """The fields every cost has (the pull is set by the caller)."""
        beta = check_fraction(beta, "refinement beta")
        self.problem = problem
        self.index = index
        self.query = query
        self.start = start
        self.goal = goal
        self.normalisation = normalisation
        self.beta = beta
        self.alpha = 1.0 - beta
        self.shape = (problem.demos.dim, problem.dmp.n_basis)
        self.demo_weights = demo_weights
        self.pull, self.pull_target = 0.0, None
        self.reference = None
        self.rows = problem.task.constraint_rows(query)
        self.obstacles = self.rows.obstacles
        self.factors = problem.task.cost.factors(normalisation.scales)
        self.arrival = None   # set by the caller (_set_arrival)

    def _set_arrival(self, end_weight: float, end_velocity_weight: float) -> None:
        """The arrival term with these weights, on this problem's scales (L_q from the
        normalisation, tau from the times)."""
        times = self.problem.times
        self.arrival = Arrival(end_weight, end_velocity_weight,
                               length=self.normalisation.dmp_length,
                               duration=float(times[-1] - times[0]))

    def arrival_residuals(self, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """Residuals of the arrival term A: ||result||^2 = A.

        Parameters
        ----------
        positions, velocities : ndarray, shape (..., T, d)
            DMP-space rollout; only the last sample is read.

        Returns
        -------
        ndarray, shape (..., 2 d), or (..., 0) without an arrival term
            The end-point error, then the final velocity, each times its factor.
        """
        return self.arrival.residuals(positions[..., -1, :], velocities[..., -1, :],
                                      self.goal)

    @classmethod
    def at_query(cls, problem, query, normalisation: CostNormalisation, *,
                 beta: float = 1.0, arrival: Arrival | None = None,
                 reference=None) -> DemoCost:
        """The task-cost part of r at any query (start, goal and obstacles from the task),
        with the arrival term's weights of ``arrival`` (default none).

        For the task-oriented fit's Gauss-Newton steps (:mod:`tdmp.task.strategy`): only
        :meth:`weighted_residuals`, :meth:`residual_jacobian` and :meth:`linearisation` are
        meaningful; there is no demonstration to imitate (alpha = 0, index None). The task
        must give the goal. ``reference``: a movement block [s * w, y0, g] (d, n_basis +
        2); the acceleration term and the arrival term are then measured on the movement
        less it (relative effort, :class:`tdmp.TaskOrientedRegression`).
        """
        task = problem.task
        goal = task.goal_for(query)
        if goal is None:
            raise TdmpError("DemoCost.at_query: the task regresses the goal; a query alone "
                            "does not fix the movement")
        cost = cls.__new__(cls)
        cost._setup(problem, None, np.asarray(query, dtype=float), task.start_for(query), goal,
                    normalisation, beta, np.zeros((problem.demos.dim, problem.dmp.n_basis)))
        cost.alpha = 0.0
        cost._set_arrival(*((0.0, 0.0) if arrival is None
                            else (arrival.end_weight, arrival.end_velocity_weight)))
        cost.reference = None if reference is None else np.asarray(reference, dtype=float)
        return cost

    # ------------------------------------------------------------------ numpy
    def movement_clearance(self, weights) -> float:
        """The smallest constraint value of the movement with ``weights`` along its whole
        length (:meth:`tdmp.Task.constraint_profile`: between samples too, an arm's swept
        motion, the joint limits); +inf without obstacles or limits."""
        task = self.problem.task
        if not (task.has_obstacles or task.has_limits):
            return np.inf
        weights = np.asarray(weights, dtype=float).reshape(self.shape)
        positions = self.problem.dmp.rollout(weights, self.start, self.goal, self.problem.times)
        return float(task.constraint_profile(self.query[None], positions[None]).min())

    def starting_weights(self, initial) -> np.ndarray:
        """Starting weights given to a refiner, checked against the DMP's (d, n_basis)."""
        weights = as_float_array(initial, "refinement initial weights")
        if weights.size != int(np.prod(self.shape)):
            raise TdmpError(f"refinement initial weights: expected shape {self.shape}, got "
                            f"{weights.shape}")
        return weights.reshape(self.shape)

    def regulariser(self, weights: np.ndarray) -> np.ndarray:
        """alpha ||w - w_d||^2 / s_w (+ the pull term), for weights (K, d, n): shape (K,)."""
        flat = weights.reshape(len(weights), -1)
        spread = self.normalisation.weight_spread
        value = self.alpha * np.sum((flat - self.demo_weights.ravel()) ** 2, axis=1) / spread
        if self.pull > 0:
            value = value + self.pull * np.sum((flat - self.pull_target.ravel()) ** 2,
                                               axis=1) / spread
        return value

    def evaluate(self, weights: np.ndarray, floor: float | None = None) -> dict:
        """Cost parts of a batch of weights (K, d, n_basis); with ``floor``, constraint
        values at or above it may be lower bounds, for a caller that charges only what is
        below it (:meth:`tdmp.problem.constraints.ConstraintRows.along`).

        Returns
        -------
        dict
            ``cost`` (K,) = regulariser + beta R + A; ``task`` (K,) R; ``regulariser``
            (K,); ``arrival`` (K,) A; ``steps`` (K, T) beta times R spread over the samples
            its residuals belong to, plus A at the last sample;
            ``distances`` (K, G, T) the constraint groups (:mod:`tdmp.problem.constraints`: the
            obstacles' distances, between samples too, then the joint limits);
            ``min_clearance`` (K,) their smallest value; ``paths`` (K, T, 2 or 3).
        """
        weights = np.asarray(weights, dtype=float).reshape((-1,) + self.shape)
        problem = self.problem
        times = problem.times
        positions, velocities, accelerations = problem.dmp.rollout(
            weights, self.start, self.goal, times, derivatives=True)
        paths = problem.task.to_task_space(positions)
        n_batch = len(weights)
        # the constraints between samples too; the task cost's proximity term at the samples
        distances = self.rows.along(positions, gradients=False, floor=floor)[0]
        at_samples = (self.rows.values(positions) if problem.task.cost.proximity > 0
                      else distances)
        # The whole batch at once: residual blocks then carry the batch axis first.
        blocks = problem.task.cost.residuals(
            self.query, times, accelerations, lambda idx: paths[:, idx],
            list(at_samples[:, :self.rows.n_obstacles].swapaxes(0, 1)))
        steps = np.zeros((n_batch, times.size))
        for name, parts in blocks.items():
            for residual, samples in parts:
                squares = np.square(residual).reshape(n_batch, len(samples), -1).sum(axis=2)
                np.add.at(steps, (slice(None), samples), self.factors[name] * squares)
        task = steps.sum(axis=1)
        regulariser = self.regulariser(weights)
        arrival = np.sum(np.square(self.arrival_residuals(positions, velocities)), axis=1)
        steps = self.beta * steps
        steps[:, -1] += arrival
        min_clearance = (distances.min(axis=(1, 2)) if len(self.rows)
                         else np.full(len(weights), np.inf))
        return {"cost": regulariser + self.beta * task + arrival, "task": task,
                "regulariser": regulariser, "arrival": arrival, "steps": steps,
                "distances": distances, "min_clearance": min_clearance, "paths": paths}

    # ------------------------------------------------------------------ linearisation
    def weighted_residuals(self, accelerations, path, distances) -> np.ndarray:
        """e: the task-cost residuals of one movement times sqrt(beta * factor), stacked.

        ||e||^2 = beta R. The order (each block column-major, blocks as
        :meth:`tdmp.TaskCost.residuals` returns them) is that of the rows of
        :meth:`residual_jacobian`.

        Parameters
        ----------
        accelerations : ndarray, shape (T, d)
        path : ndarray, shape (T, 2 or 3)
            Task-space positions.
        distances : ndarray, shape (T, n_obstacles)
            The obstacle groups only (the joint limits enter no residual).
        """
        blocks = self.problem.task.cost.residuals(
            self.query, self.problem.times, accelerations, lambda idx: path[idx],
            [distances[:, o] for o in range(distances.shape[1])])
        parts = [np.ravel(residual, order="F") * np.sqrt(self.beta * self.factors[name])
                 for name, block in blocks.items() for residual, _ in block]
        return np.concatenate(parts) if parts else np.zeros(0)

    def signature(self) -> tuple:
        """What :meth:`residual_jacobian` depends on: demonstrations with equal signatures
        share it (a cache key).

        The residuals are affine in the query's via-point positions, task goal and task path
        (they are targets subtracted from the path), so the Jacobian depends on where the via
        points are sampled, not on their positions.
        """
        cost = self.problem.task.cost
        times = self.problem.times
        vias = tuple(int(np.argmin(np.abs(times - times[0] - t)))
                     for t, _ in cost.via_points_for(self.query))
        factors = tuple(sorted(self.factors.items()))
        return (self.rows.n_obstacles, self.rows.n_groups, vias, cost.task_goal is not None,
                cost.task_path is not None, self.beta, factors, self.shape)

    def residual_jacobian(self) -> ResidualJacobian:
        """de/dz of :meth:`weighted_residuals`, z = [vec(accelerations); vec(path);
        vec(distances)] (column-major): sparse, every residual depends on one or two samples.

        Differentiated by CasADi from :meth:`tdmp.TaskCost.residuals` itself, on the movement
        rather than on the weights, so building it takes about a millisecond (MX: whole-matrix
        operations; SX, one node per element, took three times as long to build).
        """
        problem = self.problem
        times = problem.times
        n_t, d = times.size, self.shape[0]
        accelerations = ca.MX.sym("accelerations", n_t, d)
        # The task-space path: the arm's hand, or the movement itself without an arm (of any
        # dimension when there is nothing planar to meet).
        columns = problem.task.workspace_dim if problem.task.task_space is not None else d
        path = ca.MX.sym("path", n_t, columns)
        distances = ca.MX.sym("distances", n_t, self.rows.n_obstacles)
        blocks = problem.task.cost.residuals(
            self.query, times, accelerations, lambda idx: path[idx, :],
            [distances[:, o] for o in range(self.rows.n_obstacles)])
        residuals = [ca.vec(residual) * np.sqrt(self.beta * self.factors[name])
                     for name, parts in blocks.items() for residual, _ in parts]
        e = ca.vertcat(*residuals) if residuals else ca.MX(0, 1)
        z = ca.vertcat(ca.vec(accelerations), ca.vec(path), ca.vec(distances))
        return ResidualJacobian(ca.Function("refinement_residual_jacobian",
                                            [accelerations, path, distances],
                                            [ca.jacobian(e, z)]))

    def linearisation(self, residual_jacobian: ResidualJacobian | None = None
                      ) -> Linearisation:
        """Residuals, distances and their Jacobians in the weights (the QP's model)."""
        return Linearisation(self, residual_jacobian or self.residual_jacobian())


def penetration_rows(rows, path, path_jacobian, distances, jacobian, n_t: int,
                     sides: dict | None = None) -> np.ndarray:
    """Distance rows with every sample inside an obstacle pushed to one side.

    Inside an obstacle the distance gradients of a path that crosses it point in opposite
    directions on either side of the center, and a linearised step can "meet" them by
    stretching the path through the obstacle. Instead, every penetrating sample gets the
    same direction: the path's normal at its deepest sample, towards ``sides[o]`` ("left"
    or "right" of the direction of travel) where given, otherwise towards the side of the
    path away from the obstacle's center (the cheaper way round). Only groups of a planar
    point (:meth:`tdmp.problem.constraints.ConstraintRows.planar_obstacle`) are pushed: a 3-D arm's
    spheres have no path normal, and its obstacles' distance gradients point out of them.

    Parameters
    ----------
    rows : tdmp.problem.constraints.ConstraintRows
    path : ndarray, shape (T, 2)
    path_jacobian : ndarray, shape (2T, p)
        x at every sample, then y.
    distances : ndarray, shape (G * T,)
        Group-major, as ``jacobian``'s rows.
    jacobian : ndarray, shape (G * T, p)
        The distance gradients; returned unchanged (not copied) if no sample is inside.
    sides : dict, optional
        Obstacle index -> "left" or "right".
    """
    if not np.any(distances < 0):
        return jacobian
    jx, jy = path_jacobian[:n_t], path_jacobian[n_t:]
    jacobian = jacobian.copy()
    for o in range(len(rows)):
        obstacle = rows.planar_obstacle(o)
        block = distances[o * n_t:(o + 1) * n_t]
        inside = np.flatnonzero(block < 0)
        center = getattr(obstacle, "center", None)
        if inside.size == 0 or center is None:
            continue
        deepest = int(inside[np.argmin(block[inside])])
        tangent = path[min(deepest + 1, n_t - 1)] - path[max(deepest - 1, 0)]
        left = np.array([-tangent[1], tangent[0]]) / max(np.linalg.norm(tangent), 1e-12)
        side = (sides or {}).get(o)
        if side is None:
            sign = 1.0 if left @ (path[deepest] - np.asarray(center, dtype=float)) >= 0 else -1.0
        else:
            sign = 1.0 if side == "left" else -1.0
        jacobian[o * n_t + inside] = sign * (left[0] * jx[inside] + left[1] * jy[inside])
    return jacobian


class Refiner(Parameterised):
    """What the refiners share: ``beta``, ``pull``, ``end_weight`` and
    ``end_velocity_weight`` attributes and the cost they minimise."""

    beta: float
    pull: float
    end_weight: float
    end_velocity_weight: float

    def cost(self, problem, index: int, normalisation: CostNormalisation | None = None,
             pull_target=None) -> DemoCost:
        """The refinement cost r for demonstration ``index`` (without any penalty)."""
        normalisation = normalisation or cost_normalisation(problem)
        return DemoCost(problem, index, normalisation, beta=self.beta,
                        pull_target=pull_target,
                        pull=self.pull if pull_target is not None else 0.0,
                        end_weight=self.end_weight,
                        end_velocity_weight=self.end_velocity_weight)
