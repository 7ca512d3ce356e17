"""Regression of a pose task's orientation weights (docs/pose.md, "Pose tasks").

A pose task's movement is a 3-D position and an orientation (:class:`tdmp.QuaternionDMP`,
three weight rows per basis function). Every method regresses the position weights as it
would for a 3-D point task. The orientation weights are regressed beside them, from the same
queries:

- kernel regression (tricube, eq. 9) by kernel regression with the model's own settings;
- RBF-based LWR (eqs. 10-16) by RBF-based LWR with the model's own settings, with the weight
  criterion (eq. 16: the trajectory criterion's DTW is defined on positions);
- the task-oriented fit and model switching by RBF-based LWR (the task fit's ``n_kernels``
  where it sets one). Eq. 18 adds to LWR's data term the task cost and the clearance rows,
  and neither concerns the orientation: the obstacles act on the position of a point, and
  R is written on positions. What eq. 18 leaves of the orientation rows is LWR's own fit.

The regression is one model over the whole query domain also for model switching: an
orientation has no side of an obstacle to take.
"""

from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_limits

from ..problem.definition import Problem
from ..util.validation import TdmpError, check_choice

__all__ = ["OrientationRegression"]


def _prepare(estimator, problem_like: dict) -> None:
    # The attributes a regressor's own fit would set from a problem, for three rows of
    # weights and no regressed goal (the goal orientation is the task's).
    estimator.dmp_ = problem_like["dmp"]
    estimator.times_ = problem_like["times"]
    estimator.query_dim_ = problem_like["query_dim"]
    estimator.dim_ = 3
    estimator.goal_regressed_ = False


class OrientationRegression:
    """Queries -> orientation weights (n, 3, n_basis) of a pose task.

    Build it with :meth:`fit` (from the model whose orientation it regresses) or
    :meth:`restore` (from a model file).

    Attributes
    ----------
    estimator : Generaliser
        The fitted regressor (:class:`tdmp.KernelRegression` or :class:`tdmp.RBFRegression`)
        of the flattened orientation weights.
    """

    def __init__(self, estimator):
        self.estimator = estimator

    @classmethod
    def fit(cls, estimator, problem: Problem) -> OrientationRegression:
        """Regress ``problem``'s orientation weights with ``estimator``, an unfitted
        regressor (what the model's ``_orientation_estimator`` gives, see the module)."""
        if not isinstance(problem, Problem) or not problem.is_pose:
            raise TdmpError("OrientationRegression: expected a tdmp.Problem of a pose task")
        _prepare(estimator, {"dmp": problem.dmp, "times": problem.times,
                             "query_dim": problem.demos.query_dim})
        weights = problem.orientation_weights()
        with threadpool_limits(limits=1):
            estimator.fit_targets(problem.demos.queries, weights.reshape(len(weights), -1))
        return cls(estimator)

    def predict(self, queries: np.ndarray) -> np.ndarray:
        """Orientation weights (n, 3, n_basis) for validated queries (n, k)."""
        targets = self.estimator.predict_targets(queries)
        return targets.reshape(len(queries), 3, self.estimator.dmp_.n_basis)

    # ------------------------------------------------------------------ model files
    def to_file(self) -> tuple[dict, dict]:
        """(JSON-serialisable description, named arrays) for a model file."""
        estimator = self.estimator
        meta = {"method": estimator.method, "params": estimator.get_params(),
                "fitted": estimator.fitted_info()}
        return meta, estimator.fitted_arrays()

    @classmethod
    def restore(cls, meta: dict, arrays: dict, model, kinds: dict) -> OrientationRegression:
        """Rebuild from what :meth:`to_file` wrote, for the position ``model`` it belongs to
        (whose DMP, times and query dimension it shares); ``kinds`` maps method names to
        the regressor classes an orientation may use."""
        if not isinstance(meta, dict):
            raise TdmpError(f"'orientation' is a {type(meta).__name__}, expected an object")
        kind = kinds[check_choice(meta.get("method"), tuple(kinds), "orientation method")]
        estimator = kind(**dict(meta["params"]))
        _prepare(estimator, {"dmp": model.dmp_, "times": model.times_,
                             "query_dim": model.query_dim_})
        info = meta.get("fitted", {})
        if not isinstance(info, dict):
            raise TdmpError(f"orientation 'fitted' is a {type(info).__name__}, expected an "
                            f"object")
        estimator.restore_fitted(arrays, info)
        estimator.check_restored()
        return cls(estimator)
