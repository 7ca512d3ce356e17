"""Which local model answers a query: model switching's two selection rules.

The paper gives no rule for choosing a local model at a new query (docs/equations.md).
:class:`tdmp.ModelSwitching` applies one of these, among the models eq. 24's local-support
prior allows at the query (:func:`tdmp.switching.em.local_support_prior`):

``"checked"`` (:func:`checked_choice`)
    the model whose movement at the query keeps the task's clearance at the lowest task
    cost; where no allowed model keeps it, the cheapest model that does; where none does,
    the one with the most clearance. Needs every model's movement at the query.
``"query"`` (:class:`NearestTrainingQuery`)
    the model owning the nearest training query in the query metric (equal distances: the
    lower index). No rollout: what the control loop uses where the fit's grid check showed
    that it picks a clear model everywhere.
"""

from __future__ import annotations

import numpy as np

from .cells import normalised
from .em import local_support_prior
from .scoring import movement_task_costs

__all__ = ["LocalModels", "NearestTrainingQuery", "checked_choice", "gather_targets"]


def checked_choice(costs: np.ndarray, clearances: np.ndarray, allowed: np.ndarray,
                   required: float) -> np.ndarray:
    """The ``"checked"`` rule: per query, the index of the chosen model.

    Parameters
    ----------
    costs, clearances : ndarray, shape (K, n)
        Each model's task cost and clearance (along its whole movement) at each query.
    allowed : ndarray of bool, shape (n, K)
        Eq. 24's prior: which models may answer each query.
    required : float
        The task's clearance.

    Returns
    -------
    ndarray of int, shape (n,)
        Lexicographic: allowed and clear at the lowest cost; else clear at the lowest cost;
        else the largest clearance.
    """
    feasible = clearances >= required
    score = np.where(feasible & allowed.T, costs, np.inf)
    fallback = np.where(feasible, costs, np.inf)
    choice = np.argmin(score, axis=0)
    none_allowed = ~np.isfinite(score.min(axis=0))
    choice[none_allowed] = np.argmin(fallback[:, none_allowed], axis=0)
    none_feasible = ~np.isfinite(fallback.min(axis=0))
    choice[none_feasible] = np.argmax(clearances[:, none_feasible], axis=0)
    return choice


class NearestTrainingQuery:
    """The ``"query"`` rule, its arrays built once.

    Parameters
    ----------
    training_queries : list of ndarray, one (M_m, k) per model
        Each local model's training queries, in the original units.
    centers : ndarray, shape (K, k)
        The models' centers of eq. 24, in queries normalised to [0, 1] over ``bounds``.
    bounds : ndarray, shape (k, 2)
        The query domain the normalisation spans.
    query_scale : ndarray, shape (k,)
        The query metric: per normalised axis, its weight in the distances.
    """

    def __init__(self, training_queries, centers, bounds, query_scale):
        self.low = bounds[:, 0]
        self.span = bounds[:, 1] - bounds[:, 0]
        self.centers = centers
        self.query_scale = query_scale
        points = [(np.asarray(q) - self.low) / self.span * query_scale
                  for q in training_queries]
        # where each model's points begin in the stack (np.minimum.reduceat's slices)
        self.firsts = np.cumsum([0] + [len(p) for p in points[:-1]])
        self.points = np.concatenate(points)
        # c_m - c_j of eq. 24, as local_support_prior forms it
        self.towards = centers[:, None, :] - centers[None, :, :]

    def choose(self, queries: np.ndarray) -> np.ndarray:
        """Per query (n, k), the index of the chosen model (n,)."""
        if len(self.centers) == 1:
            return np.zeros(len(queries), dtype=int)
        z = (queries - self.low) / self.span
        # local_support_prior(z, centers) with c_m - c_j formed once: the same products
        products = np.einsum("ijk,mjk->imj", z[:, None, :] - self.centers[None], self.towards)
        allowed = ~(products < 0).any(axis=2)                           # (n, K)
        if len(z) == 1 and allowed.sum() == 1:
            # the control loop's query where the prior leaves one model: no distances needed
            return allowed[0].nonzero()[0]
        offsets = (z * self.query_scale)[:, None, :] - self.points[None]
        # squared distances: their order is the distances' (n, M), then each model's least
        nearest_of = np.minimum.reduceat((offsets * offsets).sum(axis=2), self.firsts, axis=1)
        # some model is always allowed: the one of the nearest center (for it every product
        # is (|q - c_j|^2 + |c_m - c_j|^2 - |q - c_m|^2) / 2 >= 0)
        return np.argmin(np.where(allowed, nearest_of, np.inf), axis=1)


def gather_targets(models, queries: np.ndarray, choice: np.ndarray) -> np.ndarray:
    """Each query's targets from its chosen model (``models[choice[i]]``), every model
    predicting its own queries at once."""
    if len(queries) == 1:   # the control loop's case
        return models[int(choice[0])].predict_targets(queries)
    groups = [(g, np.flatnonzero(choice == g)) for g in np.unique(choice)]
    parts = [(rows, models[g].predict_targets(queries[rows])) for g, rows in groups]
    targets = np.empty((len(queries), parts[0][1].shape[1]))
    for rows, values in parts:
        targets[rows] = values
    return targets


class LocalModels:
    """Fitted local models and the two rules that choose one of them at a query.

    Parameters
    ----------
    models : list of Generaliser
        The fitted local models (each with its training ``queries_``).
    centers : ndarray, shape (K, k)
        The models' centers of eq. 24, in queries normalised over ``bounds``.
    bounds : ndarray, shape (k, 2)
        The query domain the normalisation spans.
    query_scale : ndarray, shape (k,)
        The query metric of the ``"query"`` rule.
    """

    def __init__(self, models, centers, bounds, query_scale):
        self.models = models
        self.centers = centers
        self.bounds = bounds
        self.query_scale = query_scale
        self._nearest = None

    def by_query(self, queries: np.ndarray) -> np.ndarray:
        """The ``"query"`` rule: per query (n, k), the chosen model's index (n,)
        (:class:`NearestTrainingQuery`, built on first use)."""
        if self._nearest is None:
            self._nearest = NearestTrainingQuery([model.queries_ for model in self.models],
                                                 self.centers, self.bounds, self.query_scale)
        return self._nearest.choose(queries)

    def by_check(self, queries: np.ndarray, estimator, problem, cost_scales: dict, *,
                 every: bool = False):
        """The ``"checked"`` rule (:func:`checked_choice`): (targets, model index, clearance)
        per query, every model's movement scored on ``problem`` with ``cost_scales``
        (what ``estimator``'s targets mean: its ``movement_parameters``); ``every``: also
        every model's clearance at each query, (K, n)."""
        n, k = len(queries), len(self.models)
        allowed = local_support_prior(normalised(queries, self.bounds), self.centers)
        all_targets = np.stack([model.predict_targets(queries) for model in self.models])
        costs = np.empty((k, n))
        clearance = np.empty((k, n))
        for g in range(k):
            costs[g], clearance[g] = movement_task_costs(estimator, problem, cost_scales,
                                                         queries, all_targets[g])
        choice = checked_choice(costs, clearance, allowed, problem.task.clearance)
        index = np.arange(n)
        chosen = all_targets[choice, index], choice, clearance[choice, index]
        return (*chosen, clearance) if every else chosen
