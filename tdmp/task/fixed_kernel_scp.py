"""The fixed-kernel SCP of the task-oriented fit: eq. 18 with LWR's kernels fixed, solved by
sequential convex programming (a QP per step over the output weights, the constraint rows
linearised at the current network, an elastic QP where the linearised rows are
inconsistent).
"""

from __future__ import annotations

import numpy as np
import quadprog
import scipy.sparse as sp
from scipy.optimize import linprog

from ..refine.demo_cost import CostNormalisation, DemoCost, penetration_rows
from ..regression.rbf import rbf_features
from ..util.validation import TdmpError
from .fit_frame import FitContext

__all__ = ["FixedKernelSCP", "QueryLinearisations", "box_qp"]

#: Trust region of a step, in coordinates (order one: the demonstrations' spread).
INITIAL_RADIUS = 4.0
MAX_RADIUS = 64.0
#: Proximal weight relative to the Hessian's mean diagonal: keeps directions that no term
#: sees (a kernel inactive at every constrained query) from running off.
PROXIMAL = 1e-6
#: Weight of the constraint violation in the SCP's merit (steps are accepted on it),
#: relative to the objective's scale: large enough that less violation always wins.
SLACK_PENALTY = 1e4
#: The SCP's default stopping tolerance: the merit changes by less than this fraction.
SCP_TOLERANCE = 1e-5


def box_qp(hessian, gradient, rows, lower, radius) -> np.ndarray:
    """min 0.5 dx'H dx + g'dx with rows dx >= lower and |dx_i| <= radius, by quadprog.

    Raises ValueError (quadprog's) when the rows are inconsistent inside the box.
    """
    nx = hessian.shape[0]
    constraints = np.vstack([rows, np.eye(nx), -np.eye(nx)]).T
    bounds = np.concatenate([lower, np.full(2 * nx, -radius)])
    return np.asarray(quadprog.solve_qp(hessian, -gradient, constraints, bounds, 0)[0],
                      dtype=float)


class QueryLinearisations:
    """Task-cost Linearisations of the constrained queries, sharing Jacobians by signature."""

    def __init__(self, context: FitContext):
        self.context = context
        self.normalisation = CostNormalisation(
            scales=context.settings.cost_scales, length=context.length, weight_spread=1.0,
            demo_weights=np.zeros((1, context.problem.demos.dim,
                                   context.problem.dmp.n_basis)),
            dmp_length=context.settings.arrival.length)
        self.by_query: dict[bytes, object] = {}
        self.jacobians: dict[tuple, object] = {}

    def __call__(self, item):
        key = np.asarray(item.query, dtype=float).tobytes()
        found = self.by_query.get(key)
        if found is None:
            problem = self.context.problem
            cost = DemoCost.at_query(problem, item.query, self.normalisation,
                                     beta=1.0, arrival=self.context.settings.arrival,
                                     reference=item.reference)
            signature = cost.signature()
            jacobian = self.jacobians.get(signature)
            if jacobian is None:
                jacobian = self.jacobians[signature] = cost.residual_jacobian()
            found = self.by_query[key] = cost.linearisation(jacobian)
        return found


class FixedKernelSCP:
    """Eq. 18 with fixed kernels as a sequence of elastic convex QPs over the coordinates.

    The variable is x = vec(eta) (N x r, row-major). The objective is the NLP's:
    a * sum_i ||eta' phi_i - t_i||^2 + s * sum_j ||e_j||^2 + rho * ||eta||^2, with
    a = (1 - beta) imitation_scale / M, s = beta / (number of constrained queries), e_j the
    weighted task-cost residuals of query j and its arrival residuals (||e_j||^2 = R_j + A_j)
    and rho the NLP's ridge.
    """

    def __init__(self, context: FitContext, centers: np.ndarray, log_precisions: np.ndarray,
                 sides: dict | None = None):
        self.context = context
        self.sides = sides or {}
        self.centers = centers
        self.log_precisions = log_precisions
        self.linearisations = QueryLinearisations(context)
        self.r = context.basis.shape[1]
        self.n = centers.shape[0]
        self.qp_solves = 0

    def features(self, items) -> np.ndarray:
        z = np.stack([item.z for item in items])
        return rbf_features(z, self.centers, np.exp(self.log_precisions))

    def _terms(self, eta: np.ndarray, items, features, want_jacobians: bool) -> dict:
        """Objective, constraint values and (optionally) the QP's model at ``eta``."""
        context = self.context
        r, n = self.r, self.n
        nx = n * r
        m = context.n_train
        settings = context.settings
        coefficient_imitation = (1.0 - settings.beta) * settings.imitation_scale / max(m, 1)
        coefficient_task = settings.beta / len(items)
        coefficient_ridge = settings.ridge / (max(m, 1) * r)
        coordinates = features @ eta  # (Q, r)
        weights = context.mean + coordinates @ context.basis.T  # (Q, p)
        value = coefficient_ridge * float(np.sum(eta**2))
        train = np.array([item.target is not None for item in items])
        residuals = np.zeros_like(coordinates)
        if np.any(train):
            residuals[train] = coordinates[train] - np.stack(
                [item.target for item in items if item.target is not None])
        value += coefficient_imitation * float(np.sum(residuals**2))
        row_values, rows = [], []
        reduced_grams = np.zeros((len(items), r, r)) if want_jacobians else None
        reduced_gradients = np.zeros((len(items), r)) if want_jacobians else None
        basis = context.basis
        for j, item in enumerate(items):
            linearisation = self.linearisations(item)
            point = linearisation.evaluate(weights[j], row_gradients=want_jacobians,
                                           between=item.between)
            value += coefficient_task * float(point["e"] @ point["e"])
            n_t, n_between = linearisation.n_t, item.between.size
            n_obstacles = len(linearisation.cost.rows) if item.indices.size else 0
            for o in range(n_obstacles):
                row_values.append(point["distances"][o * n_t + item.indices])
                row_values.append(point["between_distances"][o * n_between:
                                                             (o + 1) * n_between])
            if not want_jacobians:
                continue
            jac = linearisation.jacobians(point)
            if point["e"].size:
                reduced_grams[j] = basis.T @ jac["gram"] @ basis
                reduced_gradients[j] = basis.T @ (jac["residuals"].T @ point["e"])
            if n_obstacles:
                # Samples inside an obstacle pushed towards the clear demonstrations' side.
                distance_rows = penetration_rows(
                    linearisation.cost.rows, point["path"], jac["path"],
                    point["distances"], jac["distances"], n_t, self.sides)
                phi = features[j]
                between_rows = jac["between_distances"]
                for o in range(n_obstacles):
                    block = np.vstack([distance_rows[o * n_t + item.indices],
                                       between_rows[o * n_between:(o + 1) * n_between]]
                                      ) @ basis                             # (rows, r)
                    rows.append((phi[None, :, None] * block[:, None, :]).reshape(-1, nx))
        distances = np.concatenate(row_values) if row_values else np.zeros(0)
        hessian = gradient = None
        if want_jacobians:
            # x = vec(eta) row-major: d(eta' phi_j)/dx = kron(phi_j, I_r); the sums over
            # queries of kron(phi phi', A_j) are assembled in one contraction.
            outer = np.einsum("jn,jm->jnm", features, features)
            hessian = 2.0 * coefficient_task * np.einsum(
                "jnm,jab->namb", outer, reduced_grams).reshape(nx, nx)
            hessian += 2.0 * coefficient_imitation * np.kron(
                outer[train].sum(axis=0), np.eye(r))
            hessian += 2.0 * coefficient_ridge * np.eye(nx)
            gradient = (2.0 * coefficient_task * np.einsum("jn,ja->na", features,
                                                           reduced_gradients).ravel()
                        + 2.0 * coefficient_imitation * np.einsum(
                            "jn,ja->na", features, residuals).ravel()
                        + 2.0 * coefficient_ridge * eta.ravel())
        return {"value": value, "distances": distances,
                "hessian": hessian, "gradient": gradient,
                "rows": np.vstack(rows) if rows else np.zeros((0, nx))}

    def merit(self, terms: dict, penalty: float) -> float:
        violation = np.maximum(self.context.settings.clearance - terms["distances"], 0.0)
        return terms["value"] + penalty * float(violation.sum())

    def _solve_qp(self, terms: dict, radius: float) -> np.ndarray:
        """The QP's step in x, inside the box |dx_i| <= radius.

        First with hard linearised constraints by quadprog (a dense dual active-set method:
        these QPs are small and dense, with nearly parallel rows of neighbouring samples;
        OSQP's ADMM needed thousands of iterations on them, an interior-point method 0.1-0.2
        s each). If they are inconsistent inside the trust region (new queries deep inside
        an obstacle), the elastic QP of :meth:`_solve_elastic_qp`.
        """
        hessian, gradient, rows = terms["hessian"], terms["gradient"], terms["rows"]
        nx = hessian.shape[0]
        lower = self.context.settings.clearance - terms["distances"]
        hessian = 0.5 * (hessian + hessian.T)
        hessian = hessian + PROXIMAL * max(float(np.mean(np.diag(hessian))), 1e-12) * np.eye(nx)
        self.qp_solves += 1
        # Rows that cannot become active inside the box (the linearised distance moves at
        # most ||row||_1 * radius) change nothing and are left out: the rows accumulate over
        # the verification rounds, and both solvers slow down with them.
        active = lower > -np.abs(rows).sum(axis=1) * radius
        rows, lower = rows[active], lower[active]
        try:
            step = box_qp(hessian, gradient, rows, lower, radius)
        except ValueError:  # "constraints are inconsistent, no solution"
            step = self._solve_elastic_qp(hessian, gradient, rows, lower, radius)
        step = np.asarray(step, dtype=float)
        if not np.all(np.isfinite(step)):
            raise TdmpError("task-oriented fit: the feasibility QP returned a non-finite step")
        return step

    @staticmethod
    def _solve_elastic_qp(hessian, gradient, rows, lower, radius) -> np.ndarray:
        """The step when the linearised rows cannot all be met: least violation first.

        Stage 1, an LP (HiGHS): the slacks s >= 0 of least total (L1, as in the merit) with
        which every row a_i dx + s_i >= lower_i holds inside the box. Stage 2, a QP
        (quadprog, hard rows): the objective's best step among those that violate no row
        by more than its stage-1 slack (plus 1e-9 relative), so a step that gets out of
        the obstacle is never traded for objective. Every row may give way in stage 1, met
        ones too: trading a little violation of one row for a large reduction of another is
        what lets a movement leave an obstacle when the rows disagree (slacks on the
        violated rows alone leave the SCP stalled). One QP with a slack variable per row
        and a huge slack cost instead loses the objective below the solver's tolerances
        and is far slower (docs/benchmarks-history.md compares them).
        """
        nx, n_rows = hessian.shape[0], rows.shape[0]
        cost = np.concatenate([np.zeros(nx), np.ones(n_rows)])
        # a_i dx + s_i >= lower_i as -a_i dx - s_i <= -lower_i.
        a_ub = sp.hstack([-sp.csr_matrix(rows), -sp.identity(n_rows, format="csr")],
                         format="csr")
        bounds = [(-radius, radius)] * nx + [(0.0, None)] * n_rows
        result = linprog(cost, A_ub=a_ub, b_ub=-lower, bounds=bounds, method="highs")
        if result.status != 0 or result.x is None:
            raise TdmpError(f"task-oriented fit: the least-violation LP failed (HiGHS: "
                            f"{result.message})")
        first = np.clip(result.x[:nx], -radius, radius)
        slack = np.maximum(result.x[nx:], 0.0)
        relaxed = lower - slack - 1e-9 * max(1.0, float(np.abs(lower).max()))
        try:
            return box_qp(hessian, gradient, rows, relaxed, radius)
        except ValueError:
            # Degenerate to quadprog within the last bits: the LP's step meets the same
            # relaxation, if not with the best objective.
            return first

    def run(self, eta: np.ndarray, items, max_iterations: int = 100,
            tolerance: float = SCP_TOLERANCE) -> tuple[np.ndarray, dict]:
        """SCP from ``eta`` on ``items``: (eta, info with iterations and the worst row)."""
        features = self.features(items)
        terms = self._terms(eta, items, features, True)
        penalty = SLACK_PENALTY * max(1.0, abs(terms["value"]))
        merit = self.merit(terms, penalty)
        iterations = 0
        radius = INITIAL_RADIUS
        for iterations in range(1, max_iterations + 1):  # noqa: B007 (reported below)
            accepted = False
            predicted = None
            while radius > 1e-6:
                flat = self._solve_qp(terms, radius)
                if predicted is None:     # the model's decrease for the widest step tried
                    predicted = -float(terms["gradient"] @ flat
                                       + 0.5 * flat @ terms["hessian"] @ flat)
                step = flat.reshape(eta.shape)
                candidate = eta + step
                trial = self._terms(candidate, items, features, False)
                trial_merit = self.merit(trial, penalty)
                if trial_merit <= merit:
                    accepted = True
                    if np.max(np.abs(step)) >= 0.9 * radius:
                        radius = min(2.0 * radius, MAX_RADIUS)
                    break
                radius = 0.25 * min(radius, float(np.max(np.abs(step))) or radius)
            if not accepted:
                # At a feasible point whose quadratic model promises less than the tolerance
                # the point is stationary, and whether the tiny steps left descend is a
                # matter of rounding (it differs between BLAS kernels): converged.
                clear = (not terms["distances"].size or float(terms["distances"].min())
                         >= self.context.settings.clearance)
                if clear and predicted is not None and predicted <= tolerance * max(
                        1.0, abs(merit)):
                    status = "SCP converged"
                else:
                    status = "SCP stopped: no descent inside the smallest trust region"
                break
            change = merit - trial_merit
            eta, merit = candidate, trial_merit
            if change <= tolerance * max(1.0, abs(merit)):
                terms = trial
                status = "SCP converged"
                break
            terms = self._terms(eta, items, features, True)
        else:
            status = f"SCP stopped: {max_iterations} iterations"
        worst = (float(terms["distances"].min() - self.context.settings.clearance)
                 if terms["distances"].size else np.inf)
        return eta, {"status": status, "iterations": iterations, "objective": terms["value"],
                     "worst_margin": worst, "rows": int(terms["distances"].size)}
