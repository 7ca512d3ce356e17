"""Kernel regression with the tricube kernel: the baseline of the paper's ref. [5] (eqs. 3-5)."""

from __future__ import annotations

import numpy as np

from ..util.validation import TdmpError, as_float_array, check_choice, check_positive, format_point
from .base import Generaliser

__all__ = ["KernelRegression", "tricube"]


def tricube(distance: np.ndarray) -> np.ndarray:
    """Eq. 4: K(d) = (1 - |d|^3)^3 for |d| < 1, else 0."""
    d = np.abs(distance)
    return np.where(d < 1.0, (1.0 - d**3) ** 3, 0.0)


class KernelRegression(Generaliser):
    """w(q) = sum_k K(d(q, q_k)) w_k / sum_k K(d(q, q_k)) (eq. 5), K the tricube kernel.

    The distance is scaled per query dimension: d(q, q_k) = ||(q - q_k) / h||.

    Parameters
    ----------
    bandwidth : float or array_like of shape (k,), optional
        h, per query dimension. Default: ``bandwidth_factor`` times the largest gap between
        neighbouring distinct training values in each dimension (1 where a dimension has a
        single value), so every query inside the training range has a sample within reach.
    bandwidth_factor : float
        Multiplier of the default rule.
    outside : {"nearest", "error"}
        What to do for a query with no training query within the bandwidth (all kernel
        weights zero): fall back to the nearest training sample in scaled distance, or raise.

    Attributes
    ----------
    bandwidth_ : ndarray, shape (k,)
    queries_ : ndarray, shape (M, k)
    targets_ : ndarray, shape (M, p)
    """

    method = "kr"

    def __init__(self, bandwidth=None, *, bandwidth_factor: float = 2.0,
                 outside: str = "nearest"):
        if bandwidth is not None:
            bandwidth = as_float_array(bandwidth, "KernelRegression bandwidth", ndim=(0, 1))
            if np.any(bandwidth <= 0):
                raise TdmpError(f"KernelRegression bandwidth: must be > 0, got {bandwidth}")
        self.bandwidth = bandwidth
        self.bandwidth_factor = check_positive(bandwidth_factor,
                                               "KernelRegression bandwidth_factor")
        self.outside = check_choice(outside, ("nearest", "error"), "KernelRegression outside")

    def get_params(self) -> dict:
        params = super().get_params()
        if params["bandwidth"] is not None:  # a list: the model file's meta is JSON
            params["bandwidth"] = np.atleast_1d(params["bandwidth"]).tolist()
        return params

    def summary(self) -> str:
        self._check_fitted()
        return f"tricube kernel regression, bandwidth {format_point(self.bandwidth_)}"

    @staticmethod
    def default_bandwidth(queries: np.ndarray, factor: float) -> np.ndarray:
        """The default rule: ``factor`` x the largest gap between distinct values, per dim."""
        bandwidth = np.ones(queries.shape[1])
        for j in range(queries.shape[1]):
            values = np.unique(queries[:, j])
            if values.size > 1:
                bandwidth[j] = factor * np.max(np.diff(values))
        return bandwidth

    def fit_targets(self, queries, targets) -> None:
        self.queries_ = queries
        self.targets_ = targets
        if self.bandwidth is None:
            self.bandwidth_ = self.default_bandwidth(queries, self.bandwidth_factor)
        else:
            bandwidth = np.atleast_1d(self.bandwidth)
            if bandwidth.size not in (1, queries.shape[1]):
                raise TdmpError(f"KernelRegression bandwidth: {bandwidth.size} values for "
                                f"{queries.shape[1]}-D queries (give one, or one per "
                                f"dimension)")
            self.bandwidth_ = np.broadcast_to(bandwidth, (queries.shape[1],)).astype(float)

    def kernel_weights(self, queries, *, exclude: np.ndarray | None = None) -> np.ndarray:
        """Normalised kernel weights of every training sample for each query: (n, M).

        Parameters
        ----------
        queries : ndarray, shape (n, k)
        exclude : ndarray of int, shape (n,), optional
            For each query, a training sample to leave out (leave-one-out).
        """
        with np.errstate(over="ignore"):   # a query of 1e300: its distance is inf, and far
            scaled = (queries[:, None, :] - self.queries_[None]) / self.bandwidth_
        # np.linalg.norm(scaled, axis=2) without its dispatch, scaled by the largest entry
        # so that the squares of a far query (1e200) do not overflow to a tie at inf
        largest = np.max(np.abs(scaled), axis=2, keepdims=True)
        unit = np.divide(scaled, largest, out=np.zeros_like(scaled), where=largest > 0)
        distance = largest[..., 0] * np.sqrt(np.add.reduce(unit * unit, axis=2))
        weights = tricube(distance)
        if exclude is not None:
            rows = np.arange(len(queries))
            weights[rows, exclude] = 0.0
            distance[rows, exclude] = np.inf
        total = weights.sum(axis=1)
        empty = total <= 0.0
        if np.any(empty):
            if self.outside == "error":
                q = queries[np.argmax(empty)]
                raise TdmpError(f"kernel regression: no training query within the bandwidth "
                                f"{format_point(self.bandwidth_)} of query {format_point(q)}")
            nearest = np.argmin(distance[empty], axis=1)
            weights[empty] = 0.0
            weights[np.flatnonzero(empty), nearest] = 1.0
            total[empty] = 1.0
        return weights / total[:, None]

    def covered(self, queries) -> np.ndarray:
        """Whether each query has a training query within the bandwidth."""
        queries = self.checked_queries(queries)
        scaled = (queries[:, None, :] - self.queries_[None]) / self.bandwidth_
        return np.any(np.linalg.norm(scaled, axis=2) < 1.0, axis=1)

    def predict_targets(self, queries):
        return self.kernel_weights(queries) @ self.targets_

    def leave_one_out(self) -> np.ndarray:
        """Each training sample predicted from all the others (eq. 14): shape (M, p)."""
        self._check_fitted()
        m = len(self.queries_)
        return self.kernel_weights(self.queries_, exclude=np.arange(m)) @ self.targets_

    def _orientation_estimator(self):
        return KernelRegression(**self.get_params())

    def fitted_arrays(self) -> dict:
        return {"queries": self.queries_, "targets": self.targets_, "bandwidth": self.bandwidth_}

    def restore_fitted(self, arrays, info) -> None:
        self.queries_ = as_float_array(arrays["queries"], "queries", ndim=2)
        self.targets_ = as_float_array(arrays["targets"], "targets", ndim=2)
        self.bandwidth_ = as_float_array(arrays["bandwidth"], "bandwidth", ndim=1)
        if np.any(self.bandwidth_ <= 0):
            raise TdmpError(f"bandwidth must be > 0, got {self.bandwidth_.tolist()}")
        if (len(self.queries_) != len(self.targets_)
                or self.bandwidth_.size not in (1, self.queries_.shape[1])):
            raise TdmpError(f"queries {self.queries_.shape}, targets {self.targets_.shape} "
                            f"and bandwidth {self.bandwidth_.shape} do not fit together")
