"""Refinement of one demonstration's weights as a sequence of QPs in OSQP (Algorithm 1, step 1).

Each iteration builds a convex model of the refinement cost r of
:mod:`tdmp.refine.cost` at the current weights w_k: the regulariser exactly (it is
quadratic), the task cost R by Gauss-Newton on its residuals, and the obstacle-distance
constraints linearised at the ``constraint_rows`` samples closest to each obstacle (every
sample is still checked exactly when a step is judged). The QP, in the step u = (w - w_k) / sigma
(sigma: the demonstrations' RMS weight spread per coordinate),

    min  1/2 u' P u + g' u
    s.t. d_j(w_k) + sigma J_j u >= clearance       (chosen samples j, every obstacle)
         -Delta <= u_i <= Delta                    (trust region)

is set up once per demonstration and then only ``update``-d (fixed sparsity, warm started)
across its iterations, never across demonstrations (a demonstration's result must not depend
on what was refined before it). A QP whose unconstrained minimiser meets every row and
the box is not sent to OSQP (that minimiser is its exact solution); otherwise it is solved
first without the box and only with it when that step leaves the box (see
:class:`_FixedPatternQP`). The refinement runs with one BLAS thread
(:func:`_one_blas_thread`). The model comes from :class:`tdmp.refine.cost.Linearisation`:
constant rollout Jacobians chained with the distance gradients, the arm's kinematics and a
CasADi Jacobian of the residuals.
Steps are accepted on the exact merit r + rho * max violation; the trust region grows after
good steps, shrinks after bad ones, and widens when the linearised constraints cannot be met
inside it (a movement through an obstacle needs a long first step). For a circle or an
ellipse (scaled-space bound) the distance is convex in the task-space position, so on planar
problems a step that meets the linearised constraints meets the true ones.

Also the paper's 1-D line search w <- w + lambda (w_hat - w) (:func:`line_search`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

# osqp is imported with this module, not at first use: its import (~35 ms, jinja2 for code
# generation) would otherwise be charged to the first refinement of a process.
import osqp as _osqp_module

from ..util.validation import (
    TdmpError,
    check_choice,
    check_fraction,
    check_positive,
    exception_line,
    format_point,
)
from .cost import (
    END_VELOCITY_WEIGHT,
    END_WEIGHT,
    CostNormalisation,
    DemoCost,
    Linearisation,
    RefinementResult,
    Refiner,
    cost_normalisation,
    initial_weights,
    movement_clearance,
    penetration_rows,
)

#: The OSQP settings of every refinement QP (``QPRefinement(osqp=...)`` overrides them).
#: Polishing off: OSQP 1.x prints "Polishing not needed" on every solve without active
#: constraints, verbose or not (osqp/osqp#785); steps are judged on the exact merit.
OSQP_DEFAULTS = {"verbose": False, "eps_abs": 1e-4, "eps_rel": 1e-4, "polishing": False,
                 "max_iter": 20000, "warm_starting": True}

__all__ = ["QPRefinement", "line_search"]


# The trust-region rules, after Nocedal and Wright's Algorithm 4.1 (its factors 2 and 1/4 and
# its 3/4 threshold; eta = 0.1, and only rejected steps shrink the region): a step is accepted
# when the merit falls by at least ACCEPT_RATIO of the model's prediction, the region grows by
# GROW_FACTOR after a step that met more than GROW_RATIO of it at the region's edge, and
# shrinks by SHRINK_FACTOR after a rejected one.
ACCEPT_RATIO = 0.1
GROW_RATIO = 0.75
GROW_FACTOR = 2.0
SHRINK_FACTOR = 0.25
#: When the linearised constraints cannot be met inside the region, it widens by this much (a
#: movement through an obstacle may need a long first step), up to MAX_TRUST_REGION_GROWTH
#: times its initial radius; below MIN_TRUST_REGION times that radius the refinement stops.
INFEASIBLE_WIDENING = 4.0
MAX_TRUST_REGION_GROWTH = 1e3
MIN_TRUST_REGION = 1e-8
#: Points between samples (where the movement dipped nearer than at its samples) that a
#: refinement constrains besides its samples, at most.
MAX_BETWEEN = 64


@dataclass
class _Context:
    """What every SCP step of one demonstration's refinement shares."""

    cost: DemoCost
    linearisation: Linearisation
    p: int
    sigma: float
    clearance: float
    n_t: int
    per_obstacle: int
    n_rows: int


class _Infeasible(Exception):
    """OSQP found the QP primal infeasible."""


class _SolverFailure(Exception):
    """OSQP stopped without a solution (the message says why)."""


class _Unbounded(_SolverFailure):
    """OSQP found the QP dual infeasible (unbounded below)."""


class _CSC:
    """A column-compressed matrix as OSQP's extension reads it (no scipy on the way: its
    constructors' checks cost more than the QP's setup here). OSQP keeps pointers into
    these arrays, so the instance that set up a solver holds them."""

    def __init__(self, shape, data, indices, indptr):
        self.shape, self.data = shape, data
        self.indices = np.ascontiguousarray(indices, dtype=_INDEX)
        self.indptr = np.ascontiguousarray(indptr, dtype=_INDEX)
        self.nnz = data.size


#: OSQP's index type (32-bit unless built with OSQP_USE_LONG) and its "infinity".
_INDEX = np.int64 if _osqp_module.ext_builtin.OSQP_USE_LONG else np.int32
_OSQP_INFINITY = float(_osqp_module.ext_builtin.OSQP_INFTY)


def _osqp_settings(settings: dict):
    """OSQP's settings struct: its defaults, then ``settings`` (as ``osqp.OSQP.setup`` sets
    them, with its two names that are not fields: ``solver_type``, ``cg_preconditioner``)."""
    ext = _osqp_module.ext_builtin
    struct = ext.OSQPSettings()
    ext.osqp_set_default_settings(struct)
    for name, value in settings.items():
        if name == "solver_type":
            struct.linsys_solver = (ext.osqp_linsys_solver_type.OSQP_DIRECT_SOLVER
                                    if value == "direct"
                                    else ext.osqp_linsys_solver_type.OSQP_INDIRECT_SOLVER)
        elif name == "cg_preconditioner":
            struct.cg_precond = (ext.OSQP_DIAGONAL_PRECONDITIONER if value == "diagonal"
                                 else ext.OSQP_NO_PRECONDITIONER)
        else:
            setattr(struct, name, value)
    return struct


class _PatternedOSQP:
    """One OSQP instance with a fixed sparsity pattern: set up once, then updated.

    Variables: the step u (p). Rows: the linearised distance rows (dense), then, if ``box``,
    the trust-region box (the identity). P is stored as its dense upper triangle.

    OSQP's extension (``osqp.ext_builtin``, the builtin algebra) is called directly: the
    ``osqp.OSQP`` wrapper's setup converts and checks its scipy matrices and copies them
    (tril, triu, astype: about as long as OSQP's own setup on these QPs), and its ``solve``
    builds a namespace of every info field. The data it hands over are the same (bounds
    clipped at OSQP's infinity, P's upper triangle, float64), so are the solutions.
    ``seconds`` collects OSQP's own time (setup, update and solve) of every solve.
    """

    def __init__(self, p: int, n_rows: int, box: bool, settings: dict):
        self.p, self.n_rows, self.box = p, n_rows, box
        self.settings = settings
        self.solver = None
        # csc storage order of the upper triangle: column by column, rows 0..j.
        self.upper_rows, self.upper_cols = _upper_triangle(p)
        self.column_height = n_rows + int(box)
        self.seconds = []

    def _p_values(self, hessian):
        return hessian[self.upper_rows, self.upper_cols]

    def _a_values(self, rows):
        if not self.box:
            return rows.ravel(order="F")
        # Column j holds the n_rows distance entries, then the box row n_rows + j.
        return np.vstack([rows, np.ones((1, self.p))]).ravel(order="F")

    def _setup(self, hessian, gradient, rows, lower, upper):
        p, n_rows = self.p, self.n_rows
        ext = _osqp_module.ext_builtin
        p_pointers, a_rows, a_pointers = _patterns(p, n_rows, self.box)
        self.P = _CSC((p, p), self._p_values(hessian), self.upper_rows, p_pointers)
        m = n_rows + p * self.box
        self.A = _CSC((m, p), self._a_values(rows), a_rows, a_pointers)
        try:
            # The builtin algebra by name: it gives the same results on every machine
            # (osqp.OSQP would pick MKL where installed).
            self.solver = ext.OSQPSolver(ext.CSC(self.P), gradient, ext.CSC(self.A),
                                         lower, upper, m, p, _osqp_settings(self.settings))
            if "rho" in self.settings:   # as osqp.OSQP.setup does
                self.solver.update_rho(self.settings["rho"])
        except Exception as exc:  # OSQP's setup refuses data it cannot scale or bound
            self.solver = None
            raise _SolverFailure(f"setup failed ({exception_line(exc)})") from None

    def solve(self, hessian, gradient, rows, lower, upper):
        """(u, y); raises _Infeasible or _SolverFailure."""
        gradient = np.ascontiguousarray(gradient, dtype=float)
        lower = np.maximum(lower, -_OSQP_INFINITY)
        upper = np.minimum(upper, _OSQP_INFINITY)
        if self.solver is None:
            self._setup(hessian, gradient, rows, lower, upper)
        else:
            # Vectors and matrices together: updating l or u alone after a matrix update
            # can leave stale bounds in OSQP 1.x (a solve then reports on the old bounds).
            self.solver.update_data_vec(q=gradient, l=lower, u=upper)
            self.solver.update_data_mat(P_x=self._p_values(hessian), P_i=None,
                                        A_x=self._a_values(rows), A_i=None)
        try:
            self.solver.solve()
        except Exception as exc:
            raise _SolverFailure(f"solve failed ({exception_line(exc)})") from None
        info = self.solver.info
        self.seconds.append(info.setup_time + info.update_time + info.solve_time)
        status = info.status
        if status in ("primal infeasible", "primal infeasible inaccurate"):
            raise _Infeasible(status)
        if status in ("dual infeasible", "dual infeasible inaccurate"):
            raise _Unbounded(status)
        if status not in ("solved", "solved inaccurate"):
            raise _SolverFailure(status)
        solution = self.solver.solution
        u = np.array(solution.x)
        # OSQP can report "solved" on stale data (seen with 1.x updates): check against our
        # own matrices.
        values = np.concatenate([rows @ u, u]) if self.box else rows @ u
        # A gross-error check: steps are judged on the exact merit, not on QP accuracy.
        scale = 1.0 + np.abs(np.where(np.abs(lower) < _OSQP_INFINITY, lower, 0.0))
        tolerance = (1e-3 + 10.0 * self.settings["eps_rel"]) * scale + 10.0 * self.settings[
            "eps_abs"]
        if np.any(values < lower - tolerance) or np.any(values > upper + tolerance):
            raise _SolverFailure(f"reported '{status}' for a point that violates the QP's "
                                 f"constraints")
        return u, np.array(solution.y)


@lru_cache(maxsize=1)
def _thread_controller():
    """threadpoolctl's view of the BLAS libraries loaded (found once: it walks them)."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def _one_blas_thread():
    """A context with one BLAS/OpenMP thread, for the refinement's small matrix products.

    Its products are of a few hundred rows by a few dozen columns; OpenBLAS splits them
    over threads all the same, and on a loaded machine the threads' hand-offs cost more than
    the products (docs/benchmarks.md has the measurement). One thread also keeps the sums in
    one order whatever ``OPENBLAS_NUM_THREADS`` says.
    """
    return _thread_controller().limit(limits=1)


@lru_cache(maxsize=16)
def _patterns(p: int, n_rows: int, box: bool) -> tuple:
    """Index arrays (OSQP's integers) of the QP's fixed patterns: P's column pointers (its
    dense upper triangle), A's row indices and column pointers (column j: the distance rows
    0..n_rows-1, then with the box row n_rows + j). Read-only: shared by every instance."""
    height = n_rows + int(box)
    a_rows = np.tile(np.arange(height), p)
    if box:
        a_rows[n_rows::height] = n_rows + np.arange(p)
    arrays = (np.concatenate([[0], np.cumsum(np.arange(1, p + 1))]), a_rows,
              height * np.arange(p + 1))
    arrays = tuple(np.ascontiguousarray(a, dtype=_INDEX) for a in arrays)
    for array in arrays:
        array.setflags(write=False)
    return arrays


@lru_cache(maxsize=16)
def _upper_triangle(p: int) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of a p x p upper triangle in csc storage order: column by column,
    rows 0..j."""
    columns, rows = np.triu_indices(p)[::-1]
    order = np.lexsort((rows, columns))
    return rows[order], columns[order]


class _FixedPatternQP:
    """One SCP step's QP: its unconstrained minimiser if that is feasible, else OSQP without
    the trust-region box, then with it if needed.

    The QP is convex, so a minimiser of a relaxation that is feasible for the full QP is a
    minimiser of the full QP. First the relaxation without any row: with P definite (alpha
    or the pull > 0) its minimiser is one Cholesky solve, and where it meets every
    linearised row and the box (most steps of movements that pass clear of the obstacles)
    no OSQP instance is set up or called. It is the exact minimiser, where OSQP's would be
    within its tolerances. Then OSQP without the box: the box is rarely active, and its p
    identity rows make OSQP's KKT system, and so every ADMM iteration, about twice as
    expensive.
    Only if that step leaves the box is the boxed QP solved. Each OSQP variant is its own
    fixed-pattern instance, set up at its first solve.
    """

    def __init__(self, p: int, n_rows: int, *, settings: dict):
        self.p, self.n_rows = p, n_rows
        self.settings = settings
        self.relaxed = _PatternedOSQP(p, n_rows, False, settings)
        self.boxed = None    # set up when a step first needs the box
        self.solves = {"unconstrained": 0, "relaxed": 0, "boxed": 0}

    @property
    def seconds(self) -> list:
        """OSQP's own time of every solve so far (both variants)."""
        return self.relaxed.seconds + (self.boxed.seconds if self.boxed is not None else [])

    def solve(self, hessian, gradient, rows, row_lower, delta):
        """The step u; multipliers in ``self.dual`` (rows, then the box). Raises
        _Infeasible or _SolverFailure."""
        p, n_rows = self.p, self.n_rows
        u = _unconstrained_minimiser(hessian, gradient)
        if (u is not None and np.max(np.abs(u), initial=0.0) <= delta
                and np.all(rows @ u >= row_lower)):
            self.solves["unconstrained"] += 1
            self.dual = np.zeros(n_rows + p)
            return u
        no_upper = np.full(n_rows, np.inf)
        self.solves["relaxed"] += 1
        try:
            u, y = self.relaxed.solve(hessian, gradient, rows, row_lower, no_upper)
        except _Unbounded:
            # Cannot happen in exact arithmetic (P is definite, or alpha = pull = 0 and the
            # gradient lies in P's range), but the box settles it whatever the rounding.
            u = None
        if u is not None and np.max(np.abs(u), initial=0.0) <= delta:
            self.dual = np.concatenate([y, np.zeros(p)])
            return u
        self.solves["boxed"] += 1
        if self.boxed is None:
            self.boxed = _PatternedOSQP(p, n_rows, True, self.settings)
        u, self.dual = self.boxed.solve(hessian, gradient, rows,
                                        np.concatenate([row_lower, np.full(p, -delta)]),
                                        np.concatenate([no_upper, np.full(p, delta)]))
        return u


def _unconstrained_minimiser(hessian, gradient):
    """argmin 1/2 u' P u + g' u for a definite P (Cholesky), or None if P is not definite
    (alpha = pull = 0: the Gauss-Newton Gram matrix alone may be singular)."""
    try:
        factor = np.linalg.cholesky(hessian)
    except np.linalg.LinAlgError:
        return None
    # Two triangular solves through LAPACK's general solver on the factors (numpy has no
    # triangular solve; scipy.linalg's import costs a cold start ~0.25 s).
    return -np.linalg.solve(factor.T, np.linalg.solve(factor, gradient))


class QPRefinement(Refiner):
    """Sequential convex refinement of demonstrations with OSQP.

    Parameters
    ----------
    beta : float
        Task-cost weight in [0, 1]; alpha = 1 - beta weights the regulariser.
    pull : float
        Weight of eq. 28's pull towards a model prediction (used when a ``pull_target`` is
        given to :meth:`refine`).
    max_iterations : int
        QP solves per demonstration.
    trust_region : float
        Initial trust-region radius, in units of the demonstrations' RMS weight spread.
    tolerance : float
        Stop when the predicted merit decrease falls below ``tolerance * (1 + |merit|)`` at a
        feasible point.
    safety_margin : float
        Extra clearance required by the QP, as a fraction of the mean path length, so that
        linearisation and solver tolerances never eat into the task's clearance.
    penalty : float
        rho, per unit of violated distance relative to the mean path length.
    constraint_rows : int
        Linearised distance constraints per obstacle and QP: the samples closest to it.
    model_accuracy : float
        Also stop after a feasible step that stayed inside half the trust region, with no
        linearised constraint active, when the
        actual merit decrease was within this fraction of the QP model's prediction (the
        model is exact there, so the next QP would predict no further decrease).
    end_weight, end_velocity_weight : float
        The arrival term's weights (:mod:`tdmp.refine.cost`).
    osqp : dict, optional
        OSQP settings over :data:`OSQP_DEFAULTS` (``eps_abs``/``eps_rel`` 1e-4, no polishing);
        stored as given (:attr:`osqp_settings` is what the QPs use).
    """

    method = "qp"

    def __init__(self, *, beta: float = 0.5, pull: float = 0.0, max_iterations: int = 50,
                 trust_region: float = 4.0, tolerance: float = 1e-3,
                 safety_margin: float = 1e-3, penalty: float = 1e3, constraint_rows: int = 16,
                 model_accuracy: float = 0.01, end_weight: float = END_WEIGHT,
                 end_velocity_weight: float = END_VELOCITY_WEIGHT, osqp: dict | None = None):
        self.beta = check_fraction(beta, "QPRefinement beta")
        self.pull = check_positive(pull, "QPRefinement pull", allow_zero=True)
        self.max_iterations = check_positive(max_iterations, "QPRefinement max_iterations",
                                             integer=True)
        self.trust_region = check_positive(trust_region, "QPRefinement trust_region")
        self.tolerance = check_positive(tolerance, "QPRefinement tolerance")
        self.safety_margin = check_positive(safety_margin, "QPRefinement safety_margin",
                                            allow_zero=True)
        self.penalty = check_positive(penalty, "QPRefinement penalty")
        if osqp is not None and not isinstance(osqp, dict):
            raise TdmpError(f"QPRefinement osqp: expected a dict of OSQP settings, got "
                            f"{type(osqp).__name__}")
        if osqp is not None:
            known = {name for name in vars(_osqp_module.ext_builtin.OSQPSettings)
                     if not name.startswith("_")} | {"solver_type", "cg_preconditioner"}
            unknown = sorted(set(osqp) - known)
            if unknown:
                raise TdmpError(f"QPRefinement osqp: unknown OSQP setting(s) {unknown}")
            for name, value in osqp.items():
                if name in ("solver_type", "cg_preconditioner"):
                    continue
                if isinstance(value, bool) or name == "verbose":
                    continue
                check_positive(value, f"QPRefinement osqp {name}", allow_zero=True,
                               integer=isinstance(getattr(
                                   _osqp_module.ext_builtin.OSQPSettings(), name, 0.0), int)
                               and not isinstance(getattr(
                                   _osqp_module.ext_builtin.OSQPSettings(), name, 0.0), bool))
            check_choice(osqp.get("solver_type", "direct"), ("direct", "indirect"),
                         "QPRefinement osqp solver_type")
        self.osqp = None if osqp is None else dict(osqp)
        self.constraint_rows = check_positive(constraint_rows, "QPRefinement constraint_rows",
                                              integer=True)
        self.model_accuracy = check_positive(model_accuracy, "QPRefinement model_accuracy",
                                             allow_zero=True)
        self.end_weight = check_positive(end_weight, "QPRefinement end_weight", allow_zero=True)
        self.end_velocity_weight = check_positive(end_velocity_weight,
                                                  "QPRefinement end_velocity_weight",
                                                  allow_zero=True)
        # Pure functions of the problem (no solver state): shared across refine() calls.
        self._residual_jacobians = {}



    @property
    def osqp_settings(self) -> dict:
        """OSQP's settings: :data:`OSQP_DEFAULTS` with ``osqp``'s on top."""
        return OSQP_DEFAULTS | (self.osqp or {})
    def _context(self, problem, index, normalisation, pull_target) -> _Context:
        cost = self.cost(problem, index, normalisation, pull_target)
        norm = cost.normalisation
        p = int(np.prod(cost.shape))
        key = (id(problem), cost.signature())
        cached = self._residual_jacobians.get(key)
        if cached is None or cached[0] is not problem:
            if len(self._residual_jacobians) >= 64:   # bounded: it holds the problems
                self._residual_jacobians.clear()
            cached = self._residual_jacobians[key] = (problem, cost.residual_jacobian())
        n_t = problem.times.size
        per_obstacle = min(self.constraint_rows, n_t)
        return _Context(cost=cost, linearisation=cost.linearisation(cached[1]), p=p,
                        sigma=float(np.sqrt(norm.weight_spread / p)),
                        clearance=problem.task.clearance + self.safety_margin * norm.length,
                        n_t=n_t, per_obstacle=per_obstacle,
                        n_rows=len(cost.rows) * per_obstacle)

    def _step_model(self, context: _Context, point: dict, delta: float) -> dict:
        """The QP of one SCP step at ``point`` (:meth:`Linearisation.evaluate`)."""
        cost, sigma, n_t = context.cost, context.sigma, context.n_t
        spread = cost.normalisation.weight_spread
        w, e, all_dist = point["w"], point["e"], point["distances"]
        if "jacobians" not in point:  # kept for the same point after a rejected step
            point["jacobians"] = context.linearisation.jacobians(point)
        je, all_jd = point["jacobians"]["residuals"], point["jacobians"]["distances"]
        all_jd = penetration_rows(cost.rows, point["path"], point["jacobians"]["path"],
                                  all_dist, all_jd, n_t)
        # The points between samples where the movement dipped (``between``) are candidates
        # too: per group, the samples and then those points.
        groups, n_between = len(cost.rows), point["between"].size
        if n_between:
            all_dist = np.hstack([all_dist.reshape(groups, n_t),
                                  point["between_distances"].reshape(groups, n_between)]
                                 ).ravel()
            all_jd = np.hstack([all_jd.reshape(groups, n_t, -1),
                                point["jacobians"]["between_distances"].reshape(
                                    groups, n_between, -1)]).reshape(groups * (n_t + n_between),
                                                                     -1)
        n_points = n_t + n_between
        # The closest points to each obstacle carry the linearised constraints; the rest
        # are checked exactly by the merit of the step.
        # In time order, so that a row keeps roughly its meaning from one QP to the next
        # (OSQP warm-starts the multipliers by row).
        chosen = np.sort(np.argpartition(all_dist.reshape(-1, n_points),
                                         context.per_obstacle - 1,
                                         axis=1)[:, :context.per_obstacle], axis=1)
        chosen = (chosen + n_points * np.arange(len(cost.rows))[:, None]).ravel()
        dist, jd = all_dist[chosen], all_jd[chosen]
        gradient = 2.0 * cost.alpha * (w - cost.demo_weights.ravel()) / spread
        if cost.pull > 0:
            gradient = gradient + 2.0 * cost.pull * (w - cost.pull_target.ravel()) / spread
        quad = 2.0 * (cost.alpha + cost.pull) / spread
        rows = sigma * jd
        # Rows that cannot become active inside the trust region are switched off (the
        # linearised distance moves at most ||sigma J_j||_1 Delta): fewer near-duplicate
        # rows, which is what slows ADMM down here.
        reach = np.abs(rows).sum(axis=1) * delta
        hessian = 2.0 * sigma**2 * point["jacobians"]["gram"]
        hessian.flat[::context.p + 1] += sigma**2 * quad
        return {"gradient": sigma * (gradient + 2.0 * je.T @ e), "hessian": hessian,
                "rows": rows,
                "row_lower": np.where(dist - context.clearance > reach, -np.inf,
                                      context.clearance - dist),
                "delta": delta, "sigma": sigma, "samples": chosen, "residuals": e,
                "residual_jacobian": je, "distances": all_dist, "jacobian": all_jd}

    def step_qp(self, problem, index: int, weights=None, delta: float | None = None,
                normalisation: CostNormalisation | None = None) -> dict:
        """Build and solve one SCP step's QP (for inspection and tests).

        Returns the QP in the step u = (w - weights) / sigma (``hessian`` P, ``gradient`` g,
        distance ``rows`` with lower bounds ``row_lower``, box ``delta``), its solution ``u``
        and OSQP's multipliers ``dual`` (rows first, then the box).
        """
        context = self._context(problem, index, normalisation, None)
        cost = context.cost
        w = (cost.demo_weights if weights is None
             else initial_weights(weights, cost.shape)).ravel()
        model = self._step_model(context, context.linearisation.evaluate(w, row_gradients=True),
                                 self.trust_region if delta is None else delta)
        qp = _FixedPatternQP(context.p, context.n_rows, settings=self.osqp_settings)
        model["u"] = qp.solve(model["hessian"], model["gradient"], model["rows"],
                              model["row_lower"], model["delta"])
        model["dual"] = qp.dual
        return model

    def refine(self, problem, index: int, normalisation: CostNormalisation | None = None,
               pull_target=None, initial=None) -> RefinementResult:
        """Refine demonstration ``index`` of ``problem``; see the module docstring.

        Runs with one BLAS thread (:func:`_one_blas_thread`).

        Parameters
        ----------
        problem : tdmp.Problem
        index : int
        normalisation : CostNormalisation, optional
            Shared scales (computed from the problem when omitted).
        pull_target : ndarray, shape (d, n_basis), optional
            w_hat of eq. 28.
        initial : ndarray, shape (d, n_basis), optional
            Starting weights (default: the demonstration's).
        """
        with _one_blas_thread():
            return self._refine(problem, index, normalisation, pull_target, initial)

    def _refine(self, problem, index, normalisation, pull_target, initial
                ) -> RefinementResult:
        started = time.perf_counter()
        context = self._context(problem, index, normalisation, pull_target)
        cost, norm, p, sigma = context.cost, context.cost.normalisation, context.p, context.sigma
        clearance = context.clearance
        rho = self.penalty / max(norm.length, 1e-12)

        def merit(point):
            return point["cost"] + rho * max(clearance - point["min_clearance"], 0.0)

        linearisation = context.linearisation
        w = (cost.demo_weights if initial is None
             else initial_weights(initial, cost.shape)).ravel().copy()
        # The rows' gradients with every point: most points are linearised next (their
        # distances would otherwise be computed twice; for an ellipse, its Newton steps).
        between = np.zeros(0)   # points between samples constrained too (where it dipped)
        current = linearisation.evaluate(w, row_gradients=True)
        rollouts = 1
        history = [(rollouts, current["cost"], current["min_clearance"],
                    time.perf_counter() - started)]
        # A fresh OSQP per demonstration: warm starts (and OSQP's adapted rho) carried over
        # from another demonstration would make its result depend on what was refined before.
        qp = _FixedPatternQP(p, context.n_rows, settings=self.osqp_settings)
        max_delta = MAX_TRUST_REGION_GROWTH * self.trust_region
        delta, status, iterations = self.trust_region, "max_iterations", 0
        for iterations in range(1, self.max_iterations + 1):  # noqa: B007
            model = self._step_model(context, current, delta)
            gradient, hessian, rows, row_lower = (model[k] for k in
                                                  ("gradient", "hessian", "rows", "row_lower"))
            all_dist = model["distances"]
            try:
                u = qp.solve(hessian, gradient, rows, row_lower, delta)
            except _Infeasible:
                # The linearised constraints cannot be met inside the trust region: widen it
                # (a movement through an obstacle may need a long first step).
                if delta >= max_delta:
                    raise TdmpError(self._infeasible_message(
                        problem, index, cost, all_dist, model["jacobian"], clearance,
                        problem.times.size + between.size)) from None
                delta = min(INFEASIBLE_WIDENING * delta, max_delta)
                continue
            except _SolverFailure as exc:
                raise TdmpError(f"QP refinement of demonstration {index}: OSQP {exc} at "
                                f"iteration {iterations}") from None
            violation_now = max(float(np.max(clearance - all_dist, initial=0.0)), 0.0)
            model_decrease = rho * violation_now - (gradient @ u + 0.5 * u @ hessian @ u)
            merit_now = merit(current)
            if model_decrease <= self.tolerance * (1.0 + abs(merit_now)):
                current, between, more = self._with_dips(linearisation, current, between,
                                                         clearance)
                if more:
                    continue
                feasible = current["min_clearance"] >= problem.task.clearance
                status = "converged" if feasible else "stalled"
                break
            trial_w = w + sigma * u
            trial = linearisation.evaluate(trial_w, row_gradients=True, between=between)
            rollouts += 1
            ratio = (merit_now - merit(trial)) / model_decrease
            if ratio >= ACCEPT_RATIO:
                w, current = trial_w, trial
                history.append((rollouts, current["cost"], current["min_clearance"],
                                time.perf_counter() - started))
                interior = np.max(np.abs(u)) < 0.5 * delta
                unconstrained = np.all(rows @ u > row_lower + 1e-6 * norm.length)
                if (abs(ratio - 1.0) < self.model_accuracy and interior and unconstrained
                        and current["min_clearance"] >= clearance):
                    # The convex model predicted this step's merit decrease exactly and its
                    # minimiser lies inside the trust region, away from every linearised
                    # constraint: another QP would only confirm it.
                    current, between, more = self._with_dips(linearisation, current,
                                                             between, clearance)
                    if more:
                        continue
                    status = "converged"
                    break
                if ratio > GROW_RATIO and not interior:
                    delta = min(GROW_FACTOR * delta, max_delta)
            else:
                delta *= SHRINK_FACTOR
                if delta < MIN_TRUST_REGION * self.trust_region:
                    status = "trust region collapsed"
                    break
        # the whole movement's: between samples too (an arm's swept motion included)
        min_clearance = min(current["min_clearance"], movement_clearance(cost, w))
        return RefinementResult(
            weights=w.reshape(cost.shape), cost=current["cost"],
            min_clearance=min_clearance, feasible=min_clearance >= problem.task.clearance,
            rollouts=rollouts, seconds=time.perf_counter() - started, iterations=iterations,
            status=status, initial_cost=history[0][1], initial_min_clearance=history[0][2],
            history=history, solver_seconds=qp.seconds)

    @staticmethod
    def _with_dips(linearisation, current: dict, between: np.ndarray, clearance: float):
        """Where the movement at ``current`` dips below ``clearance`` between samples at
        points not yet constrained: (current evaluated with them, the points, whether any
        were added). Up to :data:`MAX_BETWEEN` points in all."""
        found = linearisation.dips(current, clearance)
        if not found.size or between.size >= MAX_BETWEEN:
            return current, between, False
        between = np.union1d(between, found[:MAX_BETWEEN - between.size])
        return (linearisation.evaluate(current["w"], row_gradients=True, between=between),
                between, True)

    @staticmethod
    def _infeasible_message(problem, index, cost, dist, rows, clearance,
                            n_points: int | None = None) -> str:
        """Why no step can meet the clearance: usually a fixed start or goal too close."""
        n_t = problem.times.size
        n_points = n_t if n_points is None else n_points
        stuck = np.flatnonzero((dist < clearance) & (np.abs(rows).sum(axis=1) < 1e-9))
        where = ""
        if stuck.size:
            obstacle, sample = divmod(int(stuck[0]), n_points)
            which = ("start" if sample == 0 else "goal" if sample == n_t - 1
                     else f"sample {sample}" if sample < n_t else "a point between samples")
            where = (f": its {which} is within the clearance of obstacle {obstacle} and no "
                     f"weight change can move it")
        return (f"QP refinement of demonstration {index} (query "
                f"{format_point(cost.query)}): no step meets the clearance "
                f"{problem.task.clearance:g}{where}")


def line_search(problem, index: int, target, *, beta: float = 0.5,
                normalisation: CostNormalisation | None = None, samples: int = 41,
                safety_margin: float = 1e-3) -> RefinementResult:
    """The paper's 1-D refinement w <- w + lambda (w_hat - w), lambda in [0, 1].

    Evaluates ``samples`` values of lambda in one batched rollout and keeps the one with the
    lowest cost among those that meet the clearance (the lowest violation if none does).
    """
    started = time.perf_counter()
    normalisation = normalisation or cost_normalisation(problem)
    cost = DemoCost(problem, index, normalisation, beta=beta)
    target = initial_weights(target, cost.shape)
    samples = check_positive(samples, "line_search samples", integer=True)
    if samples < 2:
        raise TdmpError(f"line_search samples: need at least 2 (lambda 0 and 1), got {samples}")
    lambdas = np.linspace(0.0, 1.0, samples)
    candidates = cost.demo_weights[None] + lambdas[:, None, None] * (target - cost.demo_weights)
    values = cost.evaluate(candidates)
    clearance = problem.task.clearance + safety_margin * normalisation.length
    feasible = values["min_clearance"] >= clearance
    best = (int(np.argmin(np.where(feasible, values["cost"], np.inf))) if feasible.any()
            else int(np.argmax(values["min_clearance"])))
    seconds = time.perf_counter() - started
    history = [(i + 1, float(c), float(m), seconds) for i, (c, m) in
               enumerate(zip(values["cost"], values["min_clearance"]))]
    min_clearance = min(float(values["min_clearance"][best]),
                        movement_clearance(cost, candidates[best]))
    return RefinementResult(weights=candidates[best], cost=float(values["cost"][best]),
                            min_clearance=min_clearance,
                            feasible=min_clearance >= problem.task.clearance,
                            rollouts=len(lambdas), seconds=time.perf_counter() - started,
                            iterations=1, status=f"lambda = {lambdas[best]:.3g}",
                            initial_cost=history[0][1], initial_min_clearance=history[0][2],
                            history=history)
