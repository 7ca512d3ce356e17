"""The immediate cost of the refinement step (eqs. 19, 25, 28), one definition for QP and PI2.

For one demonstration with weights w_d, query q, start and goal fixed by the demonstration,

    r(w) = alpha * ||w - w_d||^2 / s_w  +  beta * R(w)  +  pull * ||w - w_hat||^2 / s_w,

alpha = 1 - beta, Q = I / s_w with s_w the demonstrations' weight spread (mean squared
distance of their weights from the mean, as in the task-oriented NLP), R the task cost of
:class:`tdmp.TaskCost` with the task-oriented regression's normalisation, and w_hat an optional
model prediction (eq. 28). Constraint: signed distance >= clearance at every rollout sample.

Everything is evaluated through :meth:`tdmp.TaskCost.residuals`: the QP refinement linearises
the residuals with CasADi (Gauss-Newton), PI2 spreads their squares over the time steps to
get a cost-to-go. The two therefore optimise exactly the same r.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .validation import TdmpError, check_fraction, check_positive

__all__ = ["CostNormalisation", "DemoCost", "RefinementResult", "Refiner", "cost_normalisation"]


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
    """

    scales: dict
    length: float
    weight_spread: float
    demo_weights: np.ndarray


@dataclass
class RefinementResult:
    """One demonstration's refinement.

    Attributes
    ----------
    weights : ndarray, shape (d, n_basis)
    cost : float
        r(weights) (regulariser + beta R), without any constraint penalty.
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
    history : list of (rollouts, cost, min_clearance)
        After every accepted step (QP) or update (PI2): the learning curve.
    """

    weights: np.ndarray
    cost: float
    min_clearance: float
    feasible: bool
    rollouts: int
    seconds: float
    iterations: int
    status: str
    history: list = field(default_factory=list)


def cost_normalisation(problem, weights: np.ndarray | None = None) -> CostNormalisation:
    """The scales of :class:`DemoCost`, from the (imitated) demonstrations of ``problem``."""
    from .task_regression import task_cost_terms

    demos = problem.demos
    if weights is None:
        weights = problem.demo_weights()
    paths = problem.task.to_task_space(demos.trajectories)
    length = float(np.mean(np.linalg.norm(np.diff(paths, axis=1), axis=2).sum(axis=1)))
    scales = problem.task.cost.scales(
        task_cost_terms(problem, demos.queries, weights, demos.trajectories[:, 0],
                        demos.trajectories[:, -1]), length)
    flat = weights.reshape(len(weights), -1)
    spread = float(np.mean(np.sum((flat - flat.mean(axis=0)) ** 2, axis=1)))
    if spread <= 1e-12 * max(float(np.mean(flat**2)), 1e-300):
        # One demonstration (or identical ones): measure deviations relative to the weights.
        spread = max(float(np.mean(np.sum(flat**2, axis=1))), 1e-12)
    return CostNormalisation(scales=scales, length=length, weight_spread=spread,
                             demo_weights=np.asarray(weights, dtype=float))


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
    """

    def __init__(self, problem, index: int, normalisation: CostNormalisation, *,
                 beta: float, pull_target=None, pull: float = 0.0, demo_weights=None):
        demos = problem.demos
        if not 0 <= index < demos.n_demos:
            raise TdmpError(f"demonstration index {index} out of range (M = {demos.n_demos})")
        beta = check_fraction(beta, "refinement beta")
        self.problem = problem
        self.index = index
        self.query = demos.queries[index]
        self.start = demos.trajectories[index, 0]
        self.goal = demos.trajectories[index, -1]
        self.normalisation = normalisation
        self.beta = beta
        self.alpha = 1.0 - beta
        self.shape = (demos.dim, problem.dmp.n_basis)
        self.demo_weights = (normalisation.demo_weights[index] if demo_weights is None
                             else np.asarray(demo_weights, dtype=float).reshape(self.shape))
        self.pull = check_positive(pull, "refinement pull", allow_zero=True)
        self.pull_target = (None if pull_target is None else
                            np.asarray(pull_target, dtype=float).reshape(self.shape))
        if self.pull > 0 and self.pull_target is None:
            raise TdmpError("refinement pull > 0 needs a pull_target (w_hat of eq. 28)")
        self.obstacles = problem.task.obstacles_for(self.query)
        self.factors = problem.task.cost.factors(normalisation.scales)

    # ------------------------------------------------------------------ numpy
    def regulariser(self, weights: np.ndarray) -> np.ndarray:
        """alpha ||w - w_d||^2 / s_w (+ the pull term), for weights (K, d, n): shape (K,)."""
        flat = weights.reshape(len(weights), -1)
        spread = self.normalisation.weight_spread
        value = self.alpha * np.sum((flat - self.demo_weights.ravel()) ** 2, axis=1) / spread
        if self.pull > 0:
            value = value + self.pull * np.sum((flat - self.pull_target.ravel()) ** 2,
                                               axis=1) / spread
        return value

    def evaluate(self, weights: np.ndarray) -> dict:
        """Cost parts of a batch of weights (K, d, n_basis).

        Returns
        -------
        dict
            ``cost`` (K,) = regulariser + beta R; ``task`` (K,) R; ``regulariser`` (K,);
            ``steps`` (K, T) beta times R spread over the samples its residuals belong to;
            ``distances`` (K, n_obstacles, T) task-space signed distances; ``min_clearance``
            (K,); ``paths`` (K, T, 2).
        """
        weights = np.asarray(weights, dtype=float).reshape((-1,) + self.shape)
        problem = self.problem
        times = problem.times
        positions, _, accelerations = problem.dmp.rollout(weights, self.start, self.goal, times,
                                                          derivatives=True)
        paths = problem.task.to_task_space(positions)
        distances = (np.stack([[o.signed_distance(path) for o in self.obstacles]
                               for path in paths]) if self.obstacles
                     else np.full((len(weights), 0, times.size), np.inf))
        steps = np.zeros((len(weights), times.size))
        for k in range(len(weights)):
            blocks = problem.task.cost.residuals(
                self.query, times, accelerations[k], lambda idx, k=k: paths[k][idx],
                list(distances[k]))
            for name, parts in blocks.items():
                for residual, samples in parts:
                    squares = np.square(residual).reshape(len(samples), -1).sum(axis=1)
                    np.add.at(steps[k], samples, self.factors[name] * squares)
        task = steps.sum(axis=1)
        regulariser = self.regulariser(weights)
        min_clearance = (distances.min(axis=(1, 2)) if self.obstacles
                         else np.full(len(weights), np.inf))
        return {"cost": regulariser + self.beta * task, "task": task,
                "regulariser": regulariser, "steps": self.beta * steps,
                "distances": distances, "min_clearance": min_clearance, "paths": paths}

    # ------------------------------------------------------------------ casadi
    def signature(self) -> tuple:
        """What :meth:`linearisation` depends on besides start and goal (a cache key)."""
        cost = self.problem.task.cost
        vias = tuple((t, tuple(point)) for t, point in cost.via_points_for(self.query))
        goal = None if cost.task_goal is None else tuple(np.ravel(cost.task_goal(self.query)))
        return (tuple(repr(o) for o in self.obstacles), vias, goal, self.beta)

    def linearisation(self):
        """CasADi functions of (w, start, goal) for the QP's Gauss-Newton model.

        Returns ``(main, path)``: ``main`` -> (e, J_e, d, J_d), where ``w`` is the flattened
        weights (p,), ``e`` stacks sqrt(beta * factor) times the task-cost residuals (so
        ||e||^2 = beta R) and ``d`` the signed distances at every sample to every obstacle
        (obstacle-major); ``path`` -> (task-space x then y at every sample (2T,), their
        Jacobian (2T, p)). Demonstrations with the same :meth:`signature` share them.
        """
        import casadi as ca

        problem = self.problem
        times = problem.times
        d, n_basis = self.shape
        w = ca.MX.sym("w", d * n_basis)
        start, goal = ca.MX.sym("start", d), ca.MX.sym("goal", d)
        weights = ca.reshape(w, n_basis, d).T  # rows = DMP dimensions, like ndarray.ravel()
        dmp = problem.dmp
        positions = dmp.rollout_casadi(weights, start, goal, times, order=0)
        accelerations = dmp.rollout_casadi(weights, start, goal, times, order=2)
        arm = problem.task.task_space
        if arm is None:
            px, py = positions[:, 0], positions[:, 1]
        else:
            px, py = arm.forward_casadi(positions)
        plane = ca.horzcat(px, py)
        distances = [o.signed_distance_casadi(px, py) for o in self.obstacles]
        blocks = problem.task.cost.residuals(self.query, times, accelerations,
                                             lambda idx: plane[idx, :], distances)
        residuals = [ca.vec(residual) * np.sqrt(self.beta * self.factors[name])
                     for name, parts in blocks.items() for residual, _ in parts]
        e = ca.vertcat(*residuals) if residuals else ca.MX(0, 1)
        dist = ca.vertcat(*distances) if distances else ca.MX(0, 1)
        outputs = [e, ca.jacobian(e, w), dist, ca.jacobian(dist, w)]
        main = _BufferedFunction(ca.Function(
            "refinement_linearisation", [w, start, goal], [ca.densify(o) for o in outputs]))
        flat = ca.vertcat(px, py)
        path = _BufferedFunction(ca.Function(
            "refinement_path", [w, start, goal], [ca.densify(flat),
                                                  ca.densify(ca.jacobian(flat, w))]))
        return main, path


class _BufferedFunction:
    """A CasADi function called through numpy buffers (no DM conversions).

    Converting DM outputs to numpy element by element cost more than evaluating the
    function itself here; :meth:`casadi.Function.buffer` writes straight into arrays.
    """

    def __init__(self, function):
        self.function = function
        self.buffer, self.evaluate = function.buffer()
        self.inputs = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self.outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self.shapes = [function.size_out(i) for i in range(function.n_out())]
        for i, array in enumerate(self.inputs):
            self.buffer.set_arg(i, memoryview(array))
        for i, array in enumerate(self.outputs):
            self.buffer.set_res(i, memoryview(array))

    def __call__(self, *args):
        for array, value in zip(self.inputs, args):
            array[:] = np.ravel(value)
        self.evaluate()
        # CasADi stores column-major; squeeze column vectors.
        results = []
        for array, (rows, cols) in zip(self.outputs, self.shapes):
            value = array.reshape((rows, cols), order="F").copy()
            results.append(value[:, 0] if cols == 1 else value)
        return results


class Refiner:
    """What the refiners share: ``beta`` and ``pull`` attributes and the cost they minimise."""

    beta: float
    pull: float

    def cost(self, problem, index: int, normalisation: CostNormalisation | None = None,
             pull_target=None) -> DemoCost:
        """The refinement cost r for demonstration ``index`` (without any penalty)."""
        normalisation = normalisation or cost_normalisation(problem)
        return DemoCost(problem, index, normalisation, beta=self.beta,
                        pull_target=pull_target,
                        pull=self.pull if pull_target is not None else 0.0)
