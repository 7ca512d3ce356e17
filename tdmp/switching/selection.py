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

__all__ = ["NearestTrainingQuery", "checked_choice", "gather_targets"]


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
