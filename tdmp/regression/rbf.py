"""RBF-based locally weighted regression with leave-one-out hyperparameters (eqs. 6-17).

The model (eqs. 6, 7, 13, read as docs/equations.md explains) is a normalised RBF network

    w(q) = sum_i psi_i(q) eta_i / sum_i psi_i(q),
    psi_i(q) = exp(-1/2 (q - c_i)^T Sigma_i (q - c_i)),   Sigma_i diagonal precisions,

whose output weights eta solve a (ridge-regularised) linear least-squares problem once the
centers and spreads are fixed. With N < M kernels it smooths; with N = M it would interpolate.

Hyperparameters theta = ({c_i, Sigma_i}, N) minimise the leave-one-out error: eq. 16 in weight
space, or eq. 17 in trajectory space (DTW between the rolled-out movements, dtaidistance). For
a linear smoother with fixed features, leaving sample i out changes its residual to
r_i / (1 - H_ii) with H the hat matrix, so the weight-space criterion is exact in closed form.

The search is built to reach the same answer from the same data, on any CPU: rounding-level
changes of the demonstrations (another BLAS kernel, a 1e-12 perturbation) must not change N or
move the model by more than rounding. For each candidate N it is

1. a deterministic global stage: centers by farthest-point sampling of the training queries,
   one precision shared by every kernel, the best of a lattice of ``_LATTICE_SIZE`` values;
   every argmin breaks ties (values within ``TIE_TOLERANCE``) by position, not by rounding;
2. optionally (``optimise=True``) a local polish of one log-precision per query axis, to the
   minimum itself (L-BFGS-B, then Newton with the exact Hessian from CasADi).

The smallest N within ``tolerance`` of the lowest error wins. A free search over every center
and spread (the 2Nk parameters, by L-BFGS-B) reaches lower errors on some problems, but its
landscape has flat directions and many minima, and which one it reaches changes with the
last bits of the input (docs/regression.md has the numbers).
"""

from __future__ import annotations

import numpy as np

from ..util.choices import TIE_TOLERANCE, first_within, rounded, spans
from ..util.validation import TdmpError, as_float_array, check_choice, check_positive
from .base import Generaliser
from .rbf_casadi import OUTPUT_WEIGHTS, LooObjective, newton_finish

__all__ = ["RBFNetwork", "RBFRegression", "averaged_output_weights", "leave_one_out_residuals",
           "most_kernels", "rbf_features"]


# Bounds of the search in queries normalised to [0, 1] over the training range.
_CENTER_MARGIN = 0.25
_LOG_PRECISION_BOUNDS = (np.log(0.1), np.log(1e5))
# The global stage: one precision shared by every kernel, from this many values spread evenly
# over the log-precision bounds.
_LATTICE_SIZE = 25


def rbf_features(queries: np.ndarray, centers: np.ndarray, precisions: np.ndarray) -> np.ndarray:
    """Normalised RBF activations psi_i(q) / sum_j psi_j(q): shape (n, N).

    Computed as a softmax of the logits -1/2 (q - c_i)^T Sigma_i (q - c_i), shifted by their
    maximum, so that queries far from every center neither overflow nor divide 0 by 0.
    """
    diff = queries[:, None, :] - centers[None, :, :]
    with np.errstate(over="ignore", invalid="ignore"):
        logits = -0.5 * np.einsum("nik,ik->ni", diff * diff, precisions)
        stuck = ~np.isfinite(logits.max(axis=1))
        if np.any(stuck):
            # So far from every center that each squared distance overflows (-inf - -inf
            # would be NaN): the kernel nearest in log-distance takes all the weight.
            scaled = np.abs(diff[stuck]) * np.sqrt(precisions)
            nearest = np.argmin(np.sum(np.log1p(scaled), axis=2), axis=1)
            logits[stuck] = -np.inf
            logits[np.flatnonzero(stuck), nearest] = 0.0
    logits -= logits.max(axis=1, keepdims=True)
    activations = np.exp(logits)
    return activations / activations.sum(axis=1, keepdims=True)


def leave_one_out_residuals(features: np.ndarray, targets: np.ndarray, ridge: float):
    """Output weights and exact leave-one-out residuals of the ridge fit on ``features``.

    Returns
    -------
    output_weights : ndarray, shape (N, p)
    loo_residuals : ndarray, shape (M, p)
        ``targets[i]`` minus its prediction by the model refitted without sample i.
    """
    n = features.shape[1]
    gram = features.T @ features + ridge * np.eye(n)
    solved = np.linalg.solve(gram, features.T)
    hat_diagonal = np.einsum("mn,nm->m", features, solved)
    output_weights = solved @ targets
    residuals = targets - features @ output_weights
    leverage = np.maximum(1.0 - hat_diagonal, 1e-12)
    return output_weights, residuals / leverage[:, None]


def averaged_output_weights(queries: np.ndarray, centers: np.ndarray,
                            precisions: np.ndarray, targets: np.ndarray):
    """Eqs. 8-9: each kernel's output weights the average of the targets weighted by its
    (unnormalised) Gaussian at the training queries, eta_i = sum_k psi_i(q_k) w_k / sum_k
    psi_i(q_k), and the exact leave-one-out residuals of that model.

    Each kernel's weights over the samples are a softmax of its logits, shifted by their
    largest, so a kernel far from every sample still averages (its nearest ones) instead of
    dividing 0 by 0.

    Returns
    -------
    output_weights : ndarray, shape (N, p)
    loo_residuals : ndarray, shape (M, p)
    """
    diff = queries[:, None, :] - centers[None, :, :]
    logits = -0.5 * np.einsum("mik,ik->im", diff * diff, precisions)        # (N, M)
    weights = np.exp(logits - logits.max(axis=1, keepdims=True))
    output_weights = (weights @ targets) / weights.sum(axis=1, keepdims=True)
    features = rbf_features(queries, centers, precisions)                    # (M, N)
    m = len(queries)
    residuals = np.empty_like(targets)
    for j in range(m):   # sample j left out: every kernel's average over the others
        others = np.delete(np.arange(m), j)
        shifted = logits[:, others]
        kept = np.exp(shifted - shifted.max(axis=1, keepdims=True))
        eta = (kept @ targets[others]) / kept.sum(axis=1, keepdims=True)
        residuals[j] = targets[j] - features[j] @ eta
    return output_weights, residuals


def _farthest_point_centers(points: np.ndarray, n: int) -> np.ndarray:
    """n training points spread out: start nearest the mean, then always the farthest.

    Ties (regular grids of queries have many) go to the first point in the given order, also
    when rounding makes the tied distances differ in their last bits.
    """
    # distances in the normalised queries' unit box: ties to 1e-9 of its size
    chosen = [first_within(np.linalg.norm(points - points.mean(axis=0), axis=1), scale=1.0)]
    distance = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(n - 1):
        chosen.append(first_within(-distance, TIE_TOLERANCE, scale=1.0))
        distance = np.minimum(distance, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return points[chosen].copy()


def _sum_dtw(paths: np.ndarray, references: np.ndarray) -> float:
    """Sum of squared DTW distances between corresponding (T, d) paths (dtaidistance, C)."""
    from dtaidistance import dtw_ndim

    return float(sum(dtw_ndim.distance_fast(np.ascontiguousarray(a), np.ascontiguousarray(b))
                     ** 2 for a, b in zip(paths, references)))


def most_kernels(n_samples: int, output_weights: str) -> int:
    """The most kernels a network of ``n_samples`` training samples takes: M - 1 for the
    least squares (with N >= M it interpolates every sample), M for the average (which does
    not interpolate: up to one kernel per sample)."""
    return n_samples if output_weights == "average" else n_samples - 1


class RBFNetwork(Generaliser):
    """A fitted normalised RBF network (eqs. 6, 7, 13): prediction and model-file storage.

    Base of :class:`RBFRegression` and the task-oriented regression, which differ only in
    how they choose centers, spreads and output weights.
    """

    def features(self, queries) -> np.ndarray:
        """Normalised kernel activations for ``queries``: shape (n, N)."""
        queries = self.checked_queries(queries)
        return rbf_features(queries, self.centers_, self.precisions_)

    def predict_targets(self, queries):
        return rbf_features(queries, self.centers_, self.precisions_) @ self.output_weights_

    def _orientation_estimator(self):
        # eq. 18 without constraints or task cost on the orientation is LWR's fit
        n_kernels = getattr(self, "n_kernels", None)
        return RBFRegression(n_kernels=n_kernels if isinstance(n_kernels, int) else None)

    def fitted_arrays(self) -> dict:
        return {"centers": self.centers_, "precisions": self.precisions_,
                "output_weights": self.output_weights_, "queries": self.queries_,
                "targets": self.targets_}

    def restore_fitted(self, arrays, info) -> None:
        for key in ("centers", "precisions", "output_weights", "queries", "targets"):
            setattr(self, f"{key}_", as_float_array(arrays[key], key, ndim=2))
        self.n_kernels_ = self.centers_.shape[0]
        if self.output_weights_.shape[0] != self.n_kernels_:
            raise TdmpError("output_weights and centers disagree on the number of kernels")
        if self.precisions_.shape != self.centers_.shape or np.any(self.precisions_ <= 0):
            raise TdmpError(f"precisions must be > 0 and shaped as the centers "
                            f"{self.centers_.shape}, got shape {self.precisions_.shape}")
        if len(self.queries_) != len(self.targets_):
            raise TdmpError(f"{len(self.queries_)} training queries but {len(self.targets_)} "
                            f"targets")
        if self.targets_.shape[1] != self.output_weights_.shape[1]:
            raise TdmpError(f"targets of width {self.targets_.shape[1]} for output weights of "
                            f"width {self.output_weights_.shape[1]}")


class RBFRegression(RBFNetwork):
    """RBF-based locally weighted regression (eqs. 6-13), hyperparameters by leave-one-out.

    Parameters
    ----------
    n_kernels : int, optional
        N. Default: chosen by leave-one-out among 1 .. min(M - 1, ``max_kernels``).
    criterion : {"weights", "trajectory"}
        Leave-one-out error in weight space (eq. 16) or in trajectory space (eq. 17, DTW
        between the rollouts of the left-out prediction and of the demonstration's DMP).
    ridge : float
        Ridge term of the output-weight least squares (features lie in [0, 1]).
    optimise : bool
        After the global stage (farthest-point centers, the best shared precision of a
        lattice), polish the precisions continuously: one per query axis to the exact
        minimum for ``"weights"`` (L-BFGS-B then Newton), Powell on every center and spread
        for ``"trajectory"``. Off by default: on generated families the polish lowers the
        weight-space error by under 1 % (median), and where the features are
        ill-conditioned it lets a 1e-12 change of the data move the output weights by 1e-6.
    max_kernels : int, optional
        Largest N tried.
    n_refine : int
        How many of the best-screened N are polished (``optimise=True``).
    max_iterations : int
        Iteration limit of each polish.
    tolerance : float
        Choose the smallest N whose leave-one-out error is within ``tolerance`` of the
        lowest found (both criteria are relative errors, see ``loo_error_``); 0 takes the
        lowest.
    output_weights : {"least-squares", "average"}
        How eta is fitted once the kernels are placed. ``"least-squares"`` (default, not the
        paper's): the network's least-squares fit of the targets (a normalised RBF network;
        N < M, or it would interpolate every sample). ``"average"``: eqs. 8-10 as the paper
        writes them, each kernel's eta the average of the targets weighted by its Gaussian
        at the training queries (every prediction a combination of the demonstrations; N up
        to M). docs/regression.md measures both.

    Attributes
    ----------
    centers_ : ndarray, shape (N, k)
    precisions_ : ndarray, shape (N, k)
        Diagonals of Sigma_i, in query units^-2.
    output_weights_ : ndarray, shape (N, p)
        eta.
    n_kernels_ : int
    loo_error_ : float
        Leave-one-out error of the chosen theta, relative: the sum of squared LOO errors over
        the same sum for predicting every sample by the mean. In weight space the errors are
        the residuals (eq. 16); in trajectory space they are DTW distances between rollouts
        (eq. 17), the mean predictor being the rollout of the mean target.
    search_ : dict
        Every N screened -> its leave-one-out error before and (where refined) after
        optimisation.
    """

    method = "lwr"
    #: Old (US) spelling still accepted, with a FutureWarning.
    renamed = {"optimize": "optimise"}

    def __init__(self, n_kernels: int | None = None, *, criterion: str = "weights",
                 ridge: float = 1e-8, optimise: bool = False, max_kernels: int | None = None,
                 n_refine: int = 3, max_iterations: int = 200, tolerance: float = 0.005,
                 output_weights: str = "least-squares"):
        self.n_kernels = (None if n_kernels is None
                          else check_positive(n_kernels, "RBFRegression n_kernels", integer=True))
        self.criterion = check_choice(criterion, ("weights", "trajectory"),
                                      "RBFRegression criterion")
        # > 0: with no ridge a kernel that covers one sample alone has leverage exactly 1,
        # and its 0/0 leave-one-out residual would look perfect.
        self.ridge = check_positive(ridge, "RBFRegression ridge")
        if not isinstance(optimise, (bool, np.bool_)):
            raise TdmpError(f"RBFRegression optimise: expected True or False, got {optimise!r}")
        self.optimise = bool(optimise)
        self.max_kernels = (None if max_kernels is None else
                            check_positive(max_kernels, "RBFRegression max_kernels",
                                           integer=True))
        self.n_refine = check_positive(n_refine, "RBFRegression n_refine", integer=True)
        self.max_iterations = check_positive(max_iterations, "RBFRegression max_iterations",
                                             integer=True)
        self.tolerance = check_positive(tolerance, "RBFRegression tolerance", allow_zero=True)
        self.output_weights = check_choice(output_weights, OUTPUT_WEIGHTS,
                                           "RBFRegression output_weights")
        if self.output_weights == "average" and self.optimise:
            raise TdmpError("RBFRegression optimise: the polish is of the least-squares "
                            "network; with output_weights='average' keep optimise=False")


    def _orientation_estimator(self):
        # the trajectory criterion's DTW is defined on positions
        return RBFRegression(**(self.get_params() | {"criterion": "weights"}))

    def summary(self) -> str:
        self._check_fitted()
        return (f"RBF-LWR with N = {self.n_kernels_} kernels, leave-one-out error "
                f"{self.loo_error_:.3g} ({self.criterion} criterion)")

    # ------------------------------------------------------------------ parameterisation
    def _normalise(self, queries):
        return (queries - self.query_offset_) / self.query_scale_

    @staticmethod
    def _pack(centers, log_precisions) -> np.ndarray:
        # column-major, as the CasADi objective slices it
        return np.concatenate([centers.ravel(order="F"), log_precisions.ravel(order="F")])

    @staticmethod
    def _unpack(x, n, k):
        return (x[:n * k].reshape((n, k), order="F"), x[n * k:].reshape((n, k), order="F"))

    def _initial(self, z: np.ndarray, n: int, targets: np.ndarray) -> tuple[np.ndarray, float]:
        """The global stage for ``n`` kernels: farthest-point centers and the best of a
        lattice of shared precisions, with the criterion's value there."""
        centers = _farthest_point_centers(z, n)
        criterion = self._criterion_function()
        lattice = np.linspace(*_LOG_PRECISION_BOUNDS, _LATTICE_SIZE)
        candidates = [self._pack(centers, np.full_like(centers, value)) for value in lattice]
        values = [criterion(x, z, targets, n) for x in candidates]
        values = [value if np.isfinite(value) else np.inf for value in values]
        best = first_within(values)
        return candidates[best], values[best]

    def _bounds(self, n, k):
        centers = [(-_CENTER_MARGIN, 1.0 + _CENTER_MARGIN)] * (n * k)
        return centers + [_LOG_PRECISION_BOUNDS] * (n * k)

    def _network(self, x, z, targets, n):
        """Output weights and leave-one-out residuals of the network ``x`` (packed centers
        and log-precisions, normalised queries): eta as ``output_weights`` says."""
        centers, log_precisions = self._unpack(x, n, z.shape[1])
        if self.output_weights == "average":
            return averaged_output_weights(z, centers, np.exp(log_precisions), targets)
        features = rbf_features(z, centers, np.exp(log_precisions))
        return leave_one_out_residuals(features, targets, self.ridge)

    def _weight_loo(self, x, z, targets, n) -> float:
        _, loo = self._network(x, z, targets, n)
        centered = targets - targets.mean(axis=0)
        return float(np.sum(loo**2) / max(np.sum(centered**2), 1e-300))

    # ------------------------------------------------------------------ trajectory criterion
    def _trajectory_loo(self, x, z, targets, n) -> float:
        """Relative DTW error between LOO-predicted and demonstrated DMP rollouts (eq. 17)."""
        _, loo = self._network(x, z, targets, n)
        return _sum_dtw(self._rollout_targets(targets - loo),
                        self._reference_rollouts_) / self._reference_spread_

    def _rollout_targets(self, targets) -> np.ndarray:
        weights, goals = self.split_targets(targets)
        problem = self.problem_
        starts = problem.demos.trajectories[:, 0]
        if goals is None:
            goals = problem.demos.trajectories[:, -1]
        return problem.task.to_task_space(self.dmp_.rollout(weights, starts, goals, self.times_))

    # ------------------------------------------------------------------ fitting
    def fit_targets(self, queries, targets) -> None:
        m, k = queries.shape
        if m < 2:
            raise TdmpError(f"RBFRegression: needs at least 2 demonstrations (N < M kernels), "
                            f"got {m}")
        self.query_offset_ = queries.min(axis=0)
        # a query axis that does not vary (to rounding) is not stretched over [0, 1]
        extent = spans(queries)
        self.query_scale_ = np.where(extent > 0, extent, 1.0)
        z = self._normalise(queries)
        most = most_kernels(m, self.output_weights)
        largest = most if self.max_kernels is None else min(most, self.max_kernels)
        if self.n_kernels is not None:
            if self.n_kernels > most:
                raise TdmpError(
                    f"RBFRegression n_kernels: must be < the number of demonstrations ({m}), "
                    f"got {self.n_kernels}; N >= M interpolates every sample"
                    if self.output_weights == "least-squares" else
                    f"RBFRegression n_kernels: at most one per demonstration ({m}), got "
                    f"{self.n_kernels}")
            candidates = [self.n_kernels]
        else:
            candidates = list(range(1, largest + 1))
        if self.criterion == "trajectory":
            self._reference_rollouts_ = self._rollout_targets(targets)
            mean = self._rollout_targets(np.repeat(targets.mean(axis=0, keepdims=True), m, 0))
            self._reference_spread_ = max(_sum_dtw(mean, self._reference_rollouts_), 1e-300)
        screened = {n: self._initial(z, n, targets) for n in candidates}
        self.search_ = {int(n): {"initial": value} for n, (_, value) in screened.items()}
        order = sorted(candidates, key=lambda n: (rounded(screened[n][1]), n))
        refine = order[:self.n_refine]
        results = {}
        for n in candidates:
            x, value = screened[n]
            if self.optimise and n in refine:
                x, value = self._optimise(x, z, targets, n)
                self.search_[int(n)]["optimised"] = value
            results[n] = (x, value)
        # Parsimony: with centers and spreads free, more kernels can always shave the LOO error
        # a little while generalising worse; take the fewest within `tolerance` of the best.
        lowest = min(value for _, value in results.values())
        n = min(n for n, (_, value) in results.items() if value <= lowest + self.tolerance)
        best = (n, *results[n])
        n, x, value = best
        centers, log_precisions = self._unpack(x, n, k)
        self.output_weights_, _ = self._network(x, z, targets, n)
        self.centers_ = self.query_offset_ + centers * self.query_scale_
        self.precisions_ = np.exp(log_precisions) / self.query_scale_**2
        self.n_kernels_ = int(n)
        self.loo_error_ = float(value)
        self.targets_ = targets
        self.queries_ = queries

    def _optimise(self, x0, z, targets, n):
        """The local polish from the global stage's ``x0``, for the weight criterion: see
        :meth:`_polish_shared_precisions`; Powell on the DTW error for the trajectory criterion (no
        gradient). Never worse than ``x0``."""
        if self.criterion == "weights":
            x = self._polish_shared_precisions(x0, z, targets, n)
        else:
            from scipy.optimize import minimize

            x = np.asarray(minimize(self._trajectory_loo, x0, args=(z, targets, n),
                                    method="Powell", bounds=self._bounds(n, z.shape[1]),
                                    options={"maxfev": self.max_iterations * 5,
                                             "xtol": 1e-3}).x)
        criterion = self._criterion_function()
        value, start_value = criterion(x, z, targets, n), criterion(x0, z, targets, n)
        # An optimiser that stops early (or fails) never makes the fit worse than its start.
        return (x, value) if np.isfinite(value) and value <= start_value else (x0, start_value)

    def _polish_shared_precisions(self, x0, z, targets, n) -> np.ndarray:
        """The polish of the weight criterion: one log-precision per query axis, shared by
        every kernel, from the global stage's ``x0`` (its centers kept).

        A low-dimensional, smooth search: L-BFGS-B, then Newton with the exact Hessian
        (:func:`tdmp.regression.rbf_casadi.newton_finish`) to the minimum itself, so that
        rounding-level changes of the data move the result by rounding-level amounts only. (Moving
        every center and spread separately, a free search over all 2Nk parameters, finds lower
        leave-one-out errors on some problems but not reproducibly: that landscape has flat
        directions and many minima, and which one L-BFGS-B reaches depends on rounding;
        docs/regression.md.)
        """
        k = z.shape[1]
        objective = LooObjective(len(z), n, k, targets.shape[1], self.ridge)
        centers, log_precisions = self._unpack(x0, n, k)
        # x = base + expand @ s: axis j's log-precision s_j shared by the n kernels
        expand = np.zeros((2 * n * k, k))
        for j in range(k):
            expand[n * k + j * n:n * k + (j + 1) * n, j] = 1.0
        base = self._pack(centers, np.zeros_like(log_precisions))

        def first_order(s):
            value, gradient = objective(base + expand @ s, z, targets)
            return value, expand.T @ gradient

        def second_order(s):
            value, gradient, hessian = objective.with_hessian(base + expand @ s, z, targets)
            return value, expand.T @ gradient, expand.T @ hessian @ expand

        # here, not at the top: predicting with a fitted or loaded model needs no scipy
        from scipy.optimize import minimize

        bounds = np.array([_LOG_PRECISION_BOUNDS] * k)
        result = minimize(first_order, log_precisions[0].copy(), jac=True, method="L-BFGS-B",
                          bounds=bounds, options={"maxiter": self.max_iterations,
                                                  "ftol": 1e-15, "gtol": 1e-12})
        return base + expand @ newton_finish(np.asarray(result.x), second_order, bounds)

    def _criterion_function(self):
        return self._weight_loo if self.criterion == "weights" else self._trajectory_loo

    def leave_one_out(self) -> np.ndarray:
        """Each training sample predicted by the model refitted without it: shape (M, p)."""
        self._check_fitted()
        if self.output_weights == "average":
            _, loo = averaged_output_weights(self.queries_, self.centers_, self.precisions_,
                                             self.targets_)
        else:
            features = rbf_features(self.queries_, self.centers_, self.precisions_)
            _, loo = leave_one_out_residuals(features, self.targets_, self.ridge)
        return self.targets_ - loo
