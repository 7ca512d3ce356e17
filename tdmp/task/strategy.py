"""How the task-oriented fit (eq. 18) is solved: feasibility first, kernels only where needed.

:class:`TaskFitStrategy` runs named phases and records each in ``phases``:

``sides``
    Demonstrations that stay clear of an obstacle but pass it different ways (neighbours
    whose blend runs through it, :mod:`tdmp.problem.passing`, in any dimension): no single
    continuous model over a connected query domain can keep every movement clear and imitate
    both groups (a path cannot jump from one side to the other without crossing), so the fit
    stops at once and names the sides (use model switching).
``feasibility``
    LWR's kernels fixed. Then the predictions are linear in the output weights and the
    rollouts affine in them, so eq. 18 becomes a sequence of small dense convex QPs
    (quadprog): Gauss-Newton on the task-cost residuals (:meth:`tdmp.TaskCost.residuals`,
    linearised by :class:`tdmp.refine.cost.Linearisation`, the refinement's own model),
    the imitation term exactly, and the obstacle-distance constraints linearised at each
    constrained query's closest approaches, inside a trust region. Samples inside an obstacle
    are pushed towards the side the clear demonstrations take. A QP that is inconsistent
    inside the trust region is solved *elastically* instead (a slack per row, least total
    violation first by an LP in HiGHS, then the objective), so a step exists even from LWR's
    colliding start. Steps are
    accepted on the exact merit (objective plus penalty times violation). The signed distance
    of a circle or an ellipse is convex in the position, so on planar tasks a linearised row
    of a sample outside the obstacle is a conservative restriction. After each SCP the dense
    verification grid is checked; violating queries become constrained queries and the SCP
    continues from where it stopped; once the grid is clean, one tighter SCP polishes the
    model (kept only if the grid stays clean). The phase ends early when the grid's worst
    clearance stops improving for ``_STALL_ROUNDS`` rounds.
``feasibility, weak arrival``
    If that did not verify and the fit has an arrival term (:class:`tdmp.problem.cost.Arrival`),
    the same phase once more from LWR's start with :data:`ARRIVAL_RETRY_FACTOR` of its
    weights: a strong arrival term can keep the fixed kernels from any feasible model. Not
    with ``optimize_kernels=False`` (model switching's EM fits: bounded time).
``free``
    If the fixed kernels cannot verify within ``feasibility_rounds`` rounds, IPOPT solves the
    CasADi NLP (:class:`tdmp.task.nlp.TaskNLP`) over centers, spreads and output weights,
    starting from the feasibility phase's model and constrained queries, with verification
    rounds as before.
``restart``
    If that does not verify either: IPOPT with every parameter free from LWR's start (the
    kernels and output weights free, from its natural start).
``kernels``
    ``TaskOrientedRegression(parameters="kernels")``, eq. 18 as the paper writes its
    parameters: the only phase after ``sides``. IPOPT over the centers and spreads alone,
    eta following from the data (:attr:`tdmp.task.nlp.NLPSettings.eta_from_data`), from
    LWR's start, with verification rounds as before.

Tasks whose goal is regressed (no ``goal`` function) skip ``feasibility`` and start with a
fixed-kernel IPOPT solve: a query alone does not fix their movement's goal.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
import quadprog
import scipy.sparse as sp
from scipy.optimize import linprog

from ..problem.passing import passing_graph
from ..refine.cost import CostNormalisation, DemoCost, penetration_rows
from ..regression.rbf import rbf_features
from ..util.progress import Progress
from ..util.validation import TdmpError
from .nlp import TaskNLP
from .nlp_settings import NLPSettings

__all__ = ["TASK_FIT_STEPS", "TaskFitStrategy", "demonstration_sides", "passing_sides"]

#: The optional steps of the fit, in the order they run (``TaskOrientedRegression(steps=...)``
#: names the ones to run): the side check (and the side that samples inside an obstacle are
#: pushed to), the fixed-kernel feasibility phase, its retry with a weak arrival term, IPOPT
#: with free kernels from the feasibility phase's model, and IPOPT from LWR's start.
TASK_FIT_STEPS = ("sides", "feasibility", "weak-arrival", "free", "restart")
#: The steps that solve: at least one must run.
SOLVING_STEPS = ("feasibility", "free", "restart")

#: Trust region of a step, in coordinates (order one: the demonstrations' spread).
_INITIAL_RADIUS = 4.0
_MAX_RADIUS = 64.0
#: Fixed-kernel rounds without progress of the grid's worst clearance before IPOPT takes over.
_STALL_ROUNDS = 3
#: The arrival term's weights, relative to the fit's, in the second feasibility phase
#: (after the first did not verify): feasibility first, landing second.
ARRIVAL_RETRY_FACTOR = 0.01
#: Proximal weight relative to the Hessian's mean diagonal: keeps directions that no term
#: sees (a kernel inactive at every constrained query) from running off.
_PROXIMAL = 1e-6
#: Weight of the constraint violation in the SCP's merit (steps are accepted on it),
#: relative to the objective's scale: large enough that less violation always wins.
_SLACK_PENALTY = 1e4
#: SCP stops when the merit changes by less than this fraction: loosely in the verification
#: rounds (only feasibility matters until the grid is clean), tightly in the final polish.
_ROUND_TOLERANCE = 1e-3
_SCP_TOLERANCE = 1e-5


def _box_qp(hessian, gradient, rows, lower, radius) -> np.ndarray:
    """min 0.5 dx'H dx + g'dx with rows dx >= lower and |dx_i| <= radius, by quadprog.

    Raises ValueError (quadprog's) when the rows are inconsistent inside the box.
    """
    nx = hessian.shape[0]
    constraints = np.vstack([rows, np.eye(nx), -np.eye(nx)]).T
    bounds = np.concatenate([lower, np.full(2 * nx, -radius)])
    return np.asarray(quadprog.solve_qp(hessian, -gradient, constraints, bounds, 0)[0],
                      dtype=float)


def passing_sides(task, queries, paths, clearance: float = 0.0) -> list[tuple]:
    """On which side each task-space path passes each obstacle.

    The side is the sign of the cross product of the path's direction and the vector to the
    obstacle's center at the closest approach: ``"right"`` when the obstacle is on the left
    of the direction of travel (the movement passes on the obstacle's right); ``"through"``
    where the path comes closer than ``clearance`` (on neither side); ``None`` where the
    closest approach is the path's first or last sample (the obstacle lies behind its start
    or beyond its goal: no side to take) and for obstacles without a ``center``. In a 3-D
    workspace (a serial arm) a path has no left and right of an obstacle: every entry is
    ``None``.

    Returns
    -------
    list of tuple
        Per path, one entry per obstacle of its query.
    """
    signatures = []
    for q, path in zip(queries, paths):
        sides = []
        if task.workspace_dim != 2:
            signatures.append((None,) * len(task.obstacles_for(q)))
            continue
        for obstacle in task.obstacles_for(q):
            center = getattr(obstacle, "center", None)
            distance = obstacle.signed_distance(path)
            t = int(np.argmin(distance))
            if distance[t] < clearance:
                sides.append("through")
                continue
            if center is None or t in (0, len(path) - 1):
                sides.append(None)
                continue
            sides.append("right" if _passes_right(path, t, center) else "left")
        signatures.append(tuple(sides))
    return signatures


def _passes_right(path: np.ndarray, t: int, center) -> bool:
    """Whether the obstacle's center is on the left of the path's direction at sample t."""
    direction = path[min(t + 1, len(path) - 1)] - path[max(t - 1, 0)]
    to_center = np.asarray(center, dtype=float) - path[t]
    return bool(direction[0] * to_center[1] - direction[1] * to_center[0] > 0)


def demonstration_sides(problem, clearance: float = 0.0) -> dict[int, dict]:
    """The queries of the demonstrations passing each obstacle on its left and its right.

    Demonstrations closer than ``clearance`` to an obstacle are not counted (see
    :func:`passing_sides`).

    Returns
    -------
    dict
        obstacle index -> ``{"left": [queries], "right": [queries]}``.
    """
    task = problem.task
    queries = problem.demos.queries
    paths = task.to_task_space(problem.demos.trajectories)
    found: dict[int, dict] = {}
    for q, sides in zip(queries, passing_sides(task, queries, paths, clearance)):
        for oi, side in enumerate(sides):
            if side in ("left", "right"):
                found.setdefault(oi, {"left": [], "right": []})[side].append(
                    np.asarray(q, dtype=float))
    return found


@dataclass
class FitContext:
    """What every phase of one fit shares (built by :class:`tdmp.TaskOrientedRegression`).

    Attributes
    ----------
    problem : tdmp.Problem
    n_train : int
    n_kernels : int
    mean, basis : ndarray
        Predictions are ``mean + basis @ coordinates``.
    length : float
        Mean task-space path length of the demonstrations.
    settings : tdmp.task.nlp.NLPSettings
        The NLP's objective weights, clearance (the task's plus the safety margin) and
        arrival term (here always a :class:`tdmp.problem.cost.Arrival`, possibly inactive),
        shared by the fixed-kernel SCP and IPOPT.
    initial : tuple
        LWR's (centers, log-precisions, coordinates), normalised.
    items : list of ConstrainedQuery
        Training queries first, then the collocation queries.
    grid : ndarray, shape (G, k)
        Verification queries.
    verify : callable
        ``verify(centers, log_precisions, coordinates)`` -> clearance profile of the grid
        (G, T) of that network (it also becomes the estimator's current network).
    add_violations : callable
        ``add_violations(items, grid_profile)`` -> items with new constraint points and
        queries.
    grid_clearance : float
        What every grid query must keep: the task's clearance, or more where the fit keeps
        room for the clearance certificate.
    """

    problem: object
    n_train: int
    n_kernels: int
    mean: np.ndarray
    basis: np.ndarray
    length: float
    settings: NLPSettings
    initial: tuple
    items: list
    grid: np.ndarray
    verify: object
    add_violations: object
    grid_clearance: float


@dataclass
class PhaseOutcome:
    verified: bool
    worst: float
    grid_profile: np.ndarray | None
    items: list
    solution: tuple | None
    kernels: str
    message: str = ""
    rounds: list = field(default_factory=list)


class _QueryLinearisations:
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
        self.linearisations = _QueryLinearisations(context)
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
        hessian = hessian + _PROXIMAL * max(float(np.mean(np.diag(hessian))), 1e-12) * np.eye(nx)
        self.qp_solves += 1
        # Rows that cannot become active inside the box (the linearised distance moves at
        # most ||row||_1 * radius) change nothing and are left out: the rows accumulate over
        # the verification rounds, and both solvers slow down with them.
        active = lower > -np.abs(rows).sum(axis=1) * radius
        rows, lower = rows[active], lower[active]
        try:
            step = _box_qp(hessian, gradient, rows, lower, radius)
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
        and is far slower (docs/benchmarks.md compares them).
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
            return _box_qp(hessian, gradient, rows, relaxed, radius)
        except ValueError:
            # Degenerate to quadprog within the last bits: the LP's step meets the same
            # relaxation, if not with the best objective.
            return first

    def run(self, eta: np.ndarray, items, max_iterations: int = 100,
            tolerance: float = _SCP_TOLERANCE) -> tuple[np.ndarray, dict]:
        """SCP from ``eta`` on ``items``: (eta, info with iterations and the worst row)."""
        features = self.features(items)
        terms = self._terms(eta, items, features, True)
        penalty = _SLACK_PENALTY * max(1.0, abs(terms["value"]))
        merit = self.merit(terms, penalty)
        iterations = 0
        radius = _INITIAL_RADIUS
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
                        radius = min(2.0 * radius, _MAX_RADIUS)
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


class TaskFitStrategy:
    """Runs the phases of the task-oriented fit (see the module docstring).

    Parameters
    ----------
    context : FitContext
    optimize_kernels : {"auto", True, False}
    feasibility_rounds : int
        Verification rounds with fixed kernels before the kernels are freed.
    max_rounds : int
        IPOPT solve-verify rounds per IPOPT phase.
    steps : tuple of str
        The steps of :data:`TASK_FIT_STEPS` to run (default: all).
    progress : tdmp.util.progress.Progress, optional
        Where each solve's line goes (its phase, solver, iterations and the grid's worst
        clearance after it); default none.

    Attributes
    ----------
    phases : list of dict
        Per phase: ``name``, ``verified``, ``rounds``, ``seconds`` and what it found.
    rounds : list of dict
        Every solve (QP rounds and IPOPT solves), as ``rounds_`` of the estimator.
    """

    def __init__(self, context: FitContext, *, optimize_kernels, feasibility_rounds: int,
                 max_rounds: int, steps: tuple = TASK_FIT_STEPS,
                 progress: Progress | None = None):
        self.context = context
        self.progress = progress if progress is not None else Progress(False, "task fit")
        self.steps = tuple(steps)
        self.optimize_kernels = optimize_kernels
        self.feasibility_rounds = feasibility_rounds
        self.max_rounds = max_rounds
        self.phases: list[dict] = []
        self.rounds: list[dict] = []
        self.sides: dict[int, str] = {}

    # ------------------------------------------------------------------ phases
    def check_sides(self) -> None:
        """Phase ``sides``: refuse at once when the demonstrations pass an obstacle different
        ways (:func:`tdmp.problem.passing.passing_graph`: neighbours whose blend runs
        through it, in any dimension and for an arm); demonstrations closer than the
        clearance are not counted. In the plane, the side most demonstrations take is kept
        for pushing samples inside an obstacle out (:func:`demonstration_sides`)."""
        started = time.perf_counter()
        problem = self.context.problem
        clearance = problem.task.clearance
        graph = passing_graph(problem.task, problem.demos.queries, problem.demos.trajectories,
                              clearance=clearance)
        split = graph.n_components > 1
        sides = demonstration_sides(problem, clearance)
        self.sides = {oi: "right" if len(entry["right"]) >= len(entry["left"]) else "left"
                      for oi, entry in sides.items()}
        self.phases.append({"name": "sides", "verified": not split, "rounds": 0,
                            "seconds": time.perf_counter() - started})
        if split:
            raise TdmpError(
                f"task-oriented regression: {graph.describe_split(problem.demos.queries)}; "
                f"one continuous model cannot follow both without crossing it: use --method "
                f"switching (model switching)")

    def feasibility(self, items, context=None, name: str = "feasibility") -> PhaseOutcome:
        """Phase ``feasibility``: elastic SCP with LWR's kernels, verify, add, repeat (on
        ``context``, default the fit's)."""
        context = context or self.context
        started = time.perf_counter()
        centers, log_precisions, eta = context.initial
        scp = FixedKernelSCP(context, centers, log_precisions, sides=self.sides)
        worst, grid_profile, verified = -np.inf, None, False
        rounds, best = 0, []
        clearance = context.grid_clearance

        def scp_round(eta, tolerance, label):
            round_started = time.perf_counter()
            solves_before = scp.qp_solves
            eta, info = scp.run(eta, items, tolerance=tolerance)
            grid_profile = context.verify(centers, log_precisions, eta)
            worst = float(grid_profile.min())
            self.rounds.append({"status": info["status"], "kernels": "fixed",
                                "solver": "quadprog", "iterations": info["iterations"],
                                "qp_solves": scp.qp_solves - solves_before,
                                "seconds": time.perf_counter() - round_started,
                                "build_seconds": 0.0, "queries": len(items),
                                "variables": int(eta.size), "inequalities": info["rows"],
                                "objective": info["objective"],
                                "grid_min_clearance": worst})
            self.progress.line(
                f"{label}: {scp.qp_solves - solves_before} QPs ({info['status']}), "
                f"{len(items)} constrained queries, worst clearance on the grid "
                f"{worst:.4g} (needs {clearance:g}), {time.perf_counter() - round_started:.1f} s")
            return eta, grid_profile, worst

        for rounds in range(1, self.feasibility_rounds + 1):  # noqa: B007
            eta, grid_profile, worst = scp_round(eta, _ROUND_TOLERANCE,
                                                 f"{name}, round {rounds}")
            if worst >= clearance:
                verified = True
                # Polish: the same constrained queries to a tight tolerance; kept only if
                # the grid is still clean (otherwise the looser verified model is returned).
                polished, polished_profile, polished_worst = scp_round(
                    eta, _SCP_TOLERANCE, f"{name}, polish")
                if polished_worst >= clearance:
                    eta, grid_profile, worst = polished, polished_profile, polished_worst
                break
            best.append(worst)
            if len(best) > _STALL_ROUNDS and max(best[-_STALL_ROUNDS:]) <= max(
                    best[:-_STALL_ROUNDS]) + 1e-3 * context.length:
                # No progress on the grid for several rounds: the fixed kernels are not
                # flexible enough here, and IPOPT should move them now rather than later.
                break
            items = context.add_violations(items, grid_profile)
        self._record({"name": name, "verified": verified, "rounds": rounds,
                      "qp_solves": scp.qp_solves, "grid_min_clearance": worst,
                      "seconds": time.perf_counter() - started})
        return PhaseOutcome(verified, worst, grid_profile, items,
                            (centers, log_precisions, eta), "fixed")

    def ipopt(self, name: str, items, start, free: bool, max_rounds: int) -> PhaseOutcome:
        """An IPOPT phase: solve the NLP, verify, add violations, repeat."""
        context = self.context
        started = time.perf_counter()
        guess = start
        worst, grid_profile, verified, message = -np.inf, None, False, ""
        solves = 0
        kernels = "free" if free else "fixed"
        clearance = context.grid_clearance
        for solves in range(1, max_rounds + 1):  # noqa: B007
            solve_started = time.perf_counter()
            label = f"{name}, IPOPT solve {solves} (kernels {kernels})"
            # before the solve too: building and solving one NLP can take many seconds
            self.progress.line(f"{label}: {len(items)} constrained queries ...")
            nlp = TaskNLP(context.problem, items, context.n_kernels, context.mean,
                          context.basis,
                          dataclasses.replace(context.settings, optimize_kernels=free))
            try:
                solution = nlp.solve(*guess)
            except TdmpError as exc:
                message = str(exc)
                self.rounds.append(dict(nlp.stats, queries=len(items), solver="ipopt",
                                        kernels=kernels, error=message))
                self.progress.line(f"{label}: {message}")
                break
            guess = (solution.centers, solution.log_precisions, solution.eta)
            grid_profile = context.verify(*guess)
            worst = float(grid_profile.min())
            self.rounds.append(dict(solution.stats, queries=len(items), solver="ipopt",
                                    grid_min_clearance=worst, kernels=kernels))
            self.progress.line(
                f"{label}: {solution.stats['iterations']} iterations "
                f"({solution.stats['status']}), worst clearance on the grid {worst:.4g} "
                f"(needs {clearance:g}), {time.perf_counter() - solve_started:.1f} s")
            if worst >= clearance:
                verified = True
                break
            items = context.add_violations(items, grid_profile)
        self._record({"name": name, "verified": verified, "rounds": solves,
                      "grid_min_clearance": worst, "error": message,
                      "seconds": time.perf_counter() - started})
        return PhaseOutcome(verified, worst, grid_profile, items,
                            guess if verified or grid_profile is not None else None,
                            kernels, message)

    def _record(self, phase: dict) -> None:
        """Keep a phase in ``phases`` and say how it ended."""
        self.phases.append(phase)
        if phase["verified"]:
            how = "verified"
        elif phase.get("error") and not np.isfinite(phase["grid_min_clearance"]):
            how = f"no solve succeeded ({phase['error']})"
        else:
            how = f"not verified (worst clearance {phase['grid_min_clearance']:.4g})"
        self.progress.line(f"{phase['name']}: {how} after {phase['rounds']} round(s), "
                           f"{phase['seconds']:.1f} s")

    # ------------------------------------------------------------------ driver
    def run(self) -> PhaseOutcome:
        """The phases in order until one verifies; the last outcome otherwise.

        ``optimize_kernels="auto"`` returns the fixed-kernel model when it verifies;
        ``True`` uses it only as IPOPT's (feasible) start; ``False`` stops after it. Steps
        left out of ``steps`` are skipped: ``free`` then starts from LWR's model when the
        fixed-kernel phase did not run; ``restart`` always starts from LWR's model and the
        initial constrained queries.
        """
        context = self.context
        if context.problem.task.has_obstacles and "sides" in self.steps:
            self.check_sides()
        if context.settings.eta_from_data is not None:
            # eq. 18 over the kernels (eta from the data): IPOPT is the only phase
            return self.ipopt("kernels", context.items, context.initial, True,
                              self.max_rounds)
        fresh = [copy.copy(item) for item in context.items]
        outcome = None
        if "feasibility" in self.steps:
            outcome = self._fixed_kernels(fresh)
        if self.optimize_kernels is False or (outcome is not None and outcome.verified and
                                              self.optimize_kernels == "auto"):
            return outcome
        if "free" in self.steps:
            start = (outcome.solution if outcome is not None and outcome.solution is not None
                     else context.initial)
            items = outcome.items if outcome is not None else context.items
            free_rounds = self.max_rounds if self.optimize_kernels is True else max(
                1, self.max_rounds // 2)
            outcome = self.ipopt("free", items, start, True, free_rounds)
            if outcome.verified:
                return outcome
        if "restart" in self.steps:
            outcome = self.ipopt("restart", fresh, context.initial, True, self.max_rounds)
        if outcome is None:
            raise TdmpError(f"task-oriented regression: steps {self.steps} ran no solve")
        return outcome

    def _fixed_kernels(self, fresh) -> PhaseOutcome:
        """The fixed-kernel phase: the SCP (a goal function), or IPOPT with the kernels fixed
        (a regressed goal: the phase ``fixed``). The SCP runs once more from LWR's start with
        a weak arrival term (the phase ``feasibility, weak arrival``) when it did not verify,
        the step ``weak-arrival`` is on, the fit has an arrival term and the kernels may
        be freed (``optimize_kernels`` is not False)."""
        context = self.context
        if context.problem.task.goal is None:
            return self.ipopt("fixed", context.items, context.initial, False,
                              self.max_rounds if self.optimize_kernels is False
                              else self.feasibility_rounds)
        outcome = self.feasibility(context.items)
        if (not outcome.verified and context.settings.arrival.active
                and self.optimize_kernels is not False and "weak-arrival" in self.steps):
            # A strong arrival term can keep the fixed kernels from every feasible model
            # (where the demonstrations bend hard round an obstacle, landing exactly pulls
            # against the bend): from the start once more with ARRIVAL_RETRY_FACTOR of the
            # weights, before IPOPT frees the kernels (not with fixed kernels only, as model
            # switching's EM fits are: bounded time per round).
            weak = dataclasses.replace(context, settings=dataclasses.replace(
                context.settings,
                arrival=context.settings.arrival.scaled(ARRIVAL_RETRY_FACTOR)))
            retry = self.feasibility([copy.copy(item) for item in fresh], weak,
                                     "feasibility, weak arrival")
            if retry.verified:
                outcome = retry
        return outcome

    def summary_of_attempts(self) -> str:
        """What was tried, for a failure message."""
        parts = []
        for phase in self.phases:
            if phase["name"] == "sides":
                continue
            worst = phase.get("grid_min_clearance", -np.inf)
            detail = (f"IPOPT failed: {phase['error']}" if phase.get("error") else
                      f"grid minimum clearance {worst:.3g}")
            parts.append(f"{phase['name']} ({phase['rounds']} round(s), {detail})")
        return "; ".join(parts)
