"""Refinement of one demonstration's weights as a sequence of QPs in OSQP (Algorithm 1, step 1).

Each iteration builds a convex model of the refinement cost r of
:mod:`tdmp.refine.demo_cost` at the current weights w_k: the regulariser exactly (it is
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
:class:`FixedPatternQP`). The refinement runs with one BLAS thread
(:func:`one_blas_thread`). The model comes from :class:`tdmp.refine.linearisation.Linearisation`:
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

import numpy as np

# osqp is imported with this module, not at first use: its import (~35 ms, jinja2 for code
# generation) would otherwise be charged to the first refinement of a process.
import osqp as _osqp_module

from ..problem.cost import END_VELOCITY_WEIGHT, END_WEIGHT
from ..util.validation import (
    TdmpError,
    check_choice,
    check_fraction,
    check_positive,
    format_point,
)
from .demo_cost import (
    CostNormalisation,
    DemoCost,
    RefinementResult,
    Refiner,
    cost_normalisation,
    penetration_rows,
)
from .linearisation import Linearisation
from .osqp_qp import (
    OSQP_DEFAULTS,
    FixedPatternQP,
    OSQPFailure,
    OSQPInfeasible,
    one_blas_thread,
)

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
        The arrival term's weights (:mod:`tdmp.refine.demo_cost`).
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
             else cost.starting_weights(weights)).ravel()
        model = self._step_model(context, context.linearisation.evaluate(w, row_gradients=True),
                                 self.trust_region if delta is None else delta)
        qp = FixedPatternQP(context.p, context.n_rows, settings=self.osqp_settings)
        model["u"] = qp.solve(model["hessian"], model["gradient"], model["rows"],
                              model["row_lower"], model["delta"])
        model["dual"] = qp.dual
        return model

    def refine(self, problem, index: int, normalisation: CostNormalisation | None = None,
               pull_target=None, initial=None) -> RefinementResult:
        """Refine demonstration ``index`` of ``problem``; see the module docstring.

        Runs with one BLAS thread (:func:`one_blas_thread`).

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
        with one_blas_thread():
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
             else cost.starting_weights(initial)).ravel().copy()
        # The rows' gradients with every point: most points are linearised next (their
        # distances would otherwise be computed twice; for an ellipse, its Newton steps).
        between = np.zeros(0)   # points between samples constrained too (where it dipped)
        current = linearisation.evaluate(w, row_gradients=True)
        rollouts = 1
        history = [(rollouts, current["cost"], current["min_clearance"],
                    time.perf_counter() - started)]
        # A fresh OSQP per demonstration: warm starts (and OSQP's adapted rho) carried over
        # from another demonstration would make its result depend on what was refined before.
        qp = FixedPatternQP(p, context.n_rows, settings=self.osqp_settings)
        max_delta = MAX_TRUST_REGION_GROWTH * self.trust_region
        delta, status, iterations = self.trust_region, "max_iterations", 0
        for iterations in range(1, self.max_iterations + 1):  # noqa: B007
            model = self._step_model(context, current, delta)
            gradient, hessian, rows, row_lower = (model[k] for k in
                                                  ("gradient", "hessian", "rows", "row_lower"))
            all_dist = model["distances"]
            try:
                u = qp.solve(hessian, gradient, rows, row_lower, delta)
            except OSQPInfeasible:
                # The linearised constraints cannot be met inside the trust region: widen it
                # (a movement through an obstacle may need a long first step).
                if delta >= max_delta:
                    raise TdmpError(self._infeasible_message(
                        problem, index, cost, all_dist, model["jacobian"], clearance,
                        problem.times.size + between.size)) from None
                delta = min(INFEASIBLE_WIDENING * delta, max_delta)
                continue
            except OSQPFailure as exc:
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
        min_clearance = min(current["min_clearance"], cost.movement_clearance(w))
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
    target = cost.starting_weights(target)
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
                        cost.movement_clearance(candidates[best]))
    return RefinementResult(weights=candidates[best], cost=float(values["cost"][best]),
                            min_clearance=min_clearance,
                            feasible=min_clearance >= problem.task.clearance,
                            rollouts=len(lambdas), seconds=time.perf_counter() - started,
                            iterations=1, status=f"lambda = {lambdas[best]:.3g}",
                            initial_cost=history[0][1], initial_min_clearance=history[0][2],
                            history=history)
