"""Eq. 23's cost of a sample under a model, as model switching's E-step scores it.

    c = alpha ||w - w_hat||^2 / s_w + beta max(0, R(w_gen) - R(w)) + kappa v / L

with s_w the demonstrations' weight spread, R the task cost normalised to the demonstrations
(R = 1 on average), v the clearance violation of the movement the model generates at q_j or
between q_j and its neighbours (:meth:`SampleCosts.neighbourhood_violation`), L the mean path
length and kappa = :data:`VIOLATION_WEIGHT` (the module docstring of
:mod:`tdmp.switching.model_switching` says why these scales).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..problem.cost import task_cost_values
from ..problem.definition import Problem
from ..problem.passing import neighbour_links
from ..refine.demo_cost import cost_normalisation
from .cells import normalised

__all__ = ["VIOLATION_WEIGHT", "SampleCosts", "movement_task_costs"]

#: Weight of the clearance violation (per unit of mean path length) in the E-step cost.
VIOLATION_WEIGHT = 100.0


def movement_task_costs(estimator, problem: Problem, cost_scales: dict, queries: np.ndarray,
                        targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, clearance) of the movements that ``estimator``'s regression ``targets`` describe
    at ``queries`` on ``problem``: the normalised task cost and the clearance along the
    whole movement, each of shape (n,)."""
    weights, starts, goals = estimator.movement_parameters(problem, queries, targets)
    costs = task_cost_values(problem, cost_scales, queries, weights, starts, goals)
    paths = problem.dmp.rollout(weights, starts, goals, problem.times)
    return costs, problem.task.min_clearance(queries, paths)


@dataclasses.dataclass(frozen=True)
class SampleCosts:
    """Eq. 23 on one problem, with the scales of its demonstrations.

    Parameters
    ----------
    estimator : tdmp.regression.base.Generaliser
        The fitted switching estimator: what its targets mean
        (:meth:`~tdmp.regression.base.Generaliser.movement_parameters`).
    problem : Problem
    beta : float
        The task cost's weight (alpha = 1 - beta).
    neighbours : int
        Links per sample for the violation between neighbours.
    """

    estimator: object
    problem: Problem
    beta: float
    neighbours: int
    cost_scales: dict = dataclasses.field(init=False)
    weight_spread: float = dataclasses.field(init=False)
    path_length: float = dataclasses.field(init=False)

    def __post_init__(self):
        norm = cost_normalisation(self.problem)
        object.__setattr__(self, "cost_scales", norm.scales)
        object.__setattr__(self, "weight_spread", norm.weight_spread)
        object.__setattr__(self, "path_length", norm.length)

    def task_costs(self, queries, targets) -> tuple[np.ndarray, np.ndarray]:
        """(R, clearance) of ``targets``' movements at ``queries`` (:func:`movement_task_costs`)."""
        return movement_task_costs(self.estimator, self.problem, self.cost_scales, queries,
                                   targets)

    def sample_costs(self, targets, predictions, queries, task_predictions=None,
                     neighbourhood_violation=None) -> np.ndarray:
        """Eq. 23 per sample: shape (n,).

        ``predictions`` give the imitation error; ``task_predictions`` (default the same) the
        task cost and the clearance violation; ``neighbourhood_violation`` (n,), if given,
        the violation counted where it is larger than the sample's own.
        """
        if task_predictions is None:
            task_predictions = predictions
        estimator = self.estimator
        n_w = estimator.dim_ * estimator.dmp_.n_basis
        error = np.sum((targets[:, :n_w] - predictions[:, :n_w]) ** 2,
                       axis=1) / self.weight_spread
        if estimator.goal_regressed_:
            goal_error = np.sum((targets[:, n_w:] - predictions[:, n_w:]) ** 2, axis=1)
            error = error + goal_error / self.path_length**2
        r_pred, clearance = self.task_costs(queries, task_predictions)
        r_own, _ = self.task_costs(queries, targets)
        violation = np.maximum(self.problem.task.clearance - clearance, 0.0)
        if neighbourhood_violation is not None:
            violation = np.maximum(violation, neighbourhood_violation)
        return ((1 - self.beta) * error + self.beta * np.maximum(r_pred - r_own, 0.0)
                + VIOLATION_WEIGHT * violation / self.path_length)

    def neighbourhood_violation(self, generator, members, queries) -> np.ndarray:
        """Per sample j, the clearance violation of ``generator``'s movements halfway between
        q_j and its neighbours in the model: shape (M,).

        A member's neighbours are its links among the members (nearest neighbours and the
        minimum spanning tree, :func:`tdmp.problem.passing.neighbour_links`, in normalised
        queries); another sample's, its nearest members. Eq. 18 holds its model to the
        clearance between the training queries too (its collocation queries); scoring only
        at the samples' own queries missed the one place where a model holding both sides of
        a singular point fails: between them. (An LWR with leave-one-out kernels steps from
        one side to the other between two samples, and predicts each of them, left out or
        not, on its own side.) A violation between two members is charged to both, the
        samples a model serving them would bend.
        """
        m = len(queries)
        violation = np.zeros(m)
        task = self.problem.task
        if not task.has_obstacles or members.size == 0:
            return violation
        z = normalised(queries, task.query_bounds)
        own = members[neighbour_links(z[members], self.neighbours)]
        others = np.setdiff1d(np.arange(m), members)
        nearest_members = np.argsort(
            np.linalg.norm(z[others][:, None] - z[members][None], axis=2), axis=1,
            kind="stable")[:, :self.neighbours]
        outside = np.stack([np.repeat(others, nearest_members.shape[1]),
                            members[nearest_members].ravel()], axis=1)
        links = np.concatenate([own, outside]).astype(int)
        if links.size == 0:
            return violation
        midpoints = 0.5 * (queries[links[:, 0]] + queries[links[:, 1]])
        _, clearance = self.task_costs(midpoints, generator.predict_targets(midpoints))
        shortfall = np.maximum(task.clearance - clearance, 0.0)
        np.maximum.at(violation, links[:, 0], shortfall)
        np.maximum.at(violation, links[:len(own), 1], shortfall[:len(own)])
        return violation
