"""RBF-LWR in CasADi: the features and output weights of eq. 8 as symbols (the task NLP's,
pinned to the numpy ones of :mod:`tdmp.regression.rbf` by a test), and the leave-one-out
objective of the kernel search with its exact Newton finish."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..util.validation import check_choice

__all__ = ["OUTPUT_WEIGHTS", "LooObjective", "casadi_features", "casadi_output_weights",
           "loo_function", "newton_finish"]

#: How the network's output weights are fitted (``RBFRegression(output_weights=...)``).
OUTPUT_WEIGHTS = ("least-squares", "average")


def casadi_features(queries, centers, log_precisions):
    """:func:`tdmp.regression.rbf.rbf_features` on CasADi expressions: normalised
    activations (m x N) of the rows of ``queries`` (m x k) for kernels ``centers`` and
    ``log_precisions`` (N x k)."""
    import casadi as ca

    m, n = queries.shape[0], centers.shape[0]
    logits = 0
    for j in range(queries.shape[1]):
        diff = ca.repmat(queries[:, j], 1, n) - ca.repmat(centers[:, j].T, m, 1)
        logits = logits - 0.5 * diff * diff * ca.repmat(ca.exp(log_precisions[:, j]).T, m, 1)
    shift = ca.vertcat(*[ca.mmax(logits[i, :]) for i in range(m)])
    activations = ca.exp(logits - ca.repmat(shift, 1, n))
    return activations / ca.repmat(ca.sum2(activations), 1, n)


def casadi_output_weights(queries, centers, log_precisions, targets, output_weights: str,
                          ridge: float):
    """eta and the exact leave-one-out residuals of the network on the training data, as
    CasADi expressions of the kernels: :func:`tdmp.regression.rbf.leave_one_out_residuals` on
    :func:`tdmp.regression.rbf.rbf_features` (``"least-squares"``) or
    :func:`tdmp.regression.rbf.averaged_output_weights` (``"average"``, eqs. 8-10). A test pins both
    to the numpy functions.

    Returns
    -------
    output_weights : casadi.MX, shape (N, p)
    loo_residuals : casadi.MX, shape (M, p)
    """
    import casadi as ca

    m, n, p = queries.shape[0], centers.shape[0], targets.shape[1]
    features = casadi_features(queries, centers, log_precisions)
    if output_weights == "least-squares":
        gram = ca.mtimes(features.T, features) + ridge * ca.DM.eye(n)
        solved = ca.solve(gram, features.T)
        hat_diagonal = ca.sum2(features * solved.T)
        eta = ca.mtimes(solved, targets)
        residuals = targets - ca.mtimes(features, eta)
        return eta, residuals / ca.repmat(ca.fmax(1.0 - hat_diagonal, 1e-12), 1, p)
    check_choice(output_weights, OUTPUT_WEIGHTS, "output_weights")
    # kernel i's logits over the samples (N x M), each row's average shifted by its largest
    logits = 0
    for j in range(queries.shape[1]):
        diff = ca.repmat(centers[:, j], 1, m) - ca.repmat(queries[:, j].T, n, 1)
        logits = logits - 0.5 * diff * diff * ca.repmat(ca.exp(log_precisions[:, j]), 1, m)

    def average(columns):
        part = logits[:, columns]
        shift = ca.vertcat(*[ca.mmax(part[i, :]) for i in range(n)])
        kept = ca.exp(part - ca.repmat(shift, 1, len(columns)))
        return ca.mtimes(kept, targets[columns, :]) / ca.repmat(ca.sum2(kept), 1, p)

    eta = average(list(range(m)))
    residuals = ca.vertcat(*[
        targets[j, :] - ca.mtimes(features[j, :], average([i for i in range(m) if i != j]))
        for j in range(m)])
    return eta, residuals


@lru_cache(maxsize=32)
def loo_function(m: int, n: int, k: int, p: int, ridge: float):
    """The LOO objective's CasADi function for these sizes (bounded cache: each holds a
    compiled graph)."""
    return LooObjective._build(m, n, k, p, ridge)


class LooObjective:
    """Relative weight-space LOO error and its gradient in (centers, log-precisions), CasADi.

    Mirrors :func:`tdmp.regression.rbf.rbf_features` +
    :func:`tdmp.regression.rbf.leave_one_out_residuals`; a test pins the two.
    """

    def __init__(self, m: int, n: int, k: int, p: int, ridge: float):
        self.function = loo_function(m, n, k, p, ridge)

    @staticmethod
    def _build(m, n, k, p, ridge):
        import casadi as ca

        x = ca.MX.sym("x", 2 * n * k)
        queries = ca.MX.sym("q", m, k)
        targets = ca.MX.sym("y", m, p)
        centers = ca.reshape(x[:n * k], n, k)
        log_precisions = ca.reshape(x[n * k:], n, k)
        _, residuals = casadi_output_weights(queries, centers, log_precisions, targets,
                                             "least-squares", ridge)
        centered = targets - ca.repmat(ca.sum1(targets) / m, m, 1)
        value = ca.sumsqr(residuals) / ca.fmax(ca.sumsqr(centered), 1e-300)
        hessian, gradient = ca.hessian(value, x)
        return (ca.Function("loo", [x, queries, targets], [value, gradient]),
                ca.Function("loo_hessian", [x, queries, targets], [value, gradient, hessian]))

    def __call__(self, x, queries, targets):
        value, gradient = self.function[0](x, queries, targets)
        return float(value), np.asarray(gradient).ravel()

    def with_hessian(self, x, queries, targets):
        """Value, gradient and Hessian (exact, by automatic differentiation) at ``x``."""
        value, gradient, hessian = self.function[1](x, queries, targets)
        return float(value), np.asarray(gradient).ravel(), np.asarray(hessian)


def newton_finish(x: np.ndarray, evaluate, bounds: np.ndarray, steps: int = 30) -> np.ndarray:
    """Newton steps with the exact Hessian from a quasi-Newton end point ``x``.

    L-BFGS-B stops on this ill-conditioned objective with gradients of 1e-5 to 1e-7, at a
    point that depends on its path; Newton converges quadratically to the minimum itself, so
    two searches that end in the same basin end at the same point, to rounding. Variables at
    a bound whose gradient pushes outwards stay there. A step is taken only while the free
    Hessian is positive definite and the objective does not increase; otherwise ``x`` is
    returned as it is.
    """
    lower, upper = bounds[:, 0], bounds[:, 1]
    value, gradient, hessian = evaluate(x)
    for _ in range(steps):
        free = ~(((x <= lower) & (gradient > 0)) | ((x >= upper) & (gradient < 0)))
        if not np.any(free):
            break
        eigenvalues, vectors = np.linalg.eigh(hessian[np.ix_(free, free)])
        if not np.all(np.isfinite(eigenvalues)) or eigenvalues.min() <= 0:
            break
        step = np.zeros_like(x)
        step[free] = -vectors @ ((vectors.T @ gradient[free]) / eigenvalues)
        candidate = np.clip(x + step, lower, upper)
        new_value, new_gradient, new_hessian = evaluate(candidate)
        if not np.isfinite(new_value) or new_value > value + 1e-12 * abs(value):
            break
        small = np.max(np.abs(candidate - x)) <= 1e-14 * (1.0 + np.max(np.abs(x)))
        x, value, gradient, hessian = candidate, new_value, new_gradient, new_hessian
        if small:
            break
    return x
