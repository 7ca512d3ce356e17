"""A certified lower bound on a fitted model's clearance over the whole query box and in
continuous time, by branch and bound.

What is bounded. An RBF network's movement for query q is affine in its regression targets
t(q) = sum_i psi_i(q) eta_i (normalised Gaussian features, eqs. 6-7), and in the task's start
s(q) and goal g(q): :meth:`tdmp.DMP.arrive` and the rollout map are linear in (t, s, g) (without
``goal_scaling``). So every position, velocity and arrived weight of the movement is

    O(q) = sum_i psi_i(q) (C_t eta_i) + C_s s(q) + C_g g(q)

with fixed matrices C. Over a box of queries (center c, half-widths h), two enclosures of
every such row, intersected:

- **The Taylor form** (what decides small boxes). The derivatives of a normalised average
  are joint cumulants of the kernel values and the logits' gradients under psi(q): the
  gradient and the Hessian at c are exact, and the third-order remainder is bounded over the
  box by the moment expansion of the fourth-order cumulants
  (:func:`tdmp.task.enclosures.taylor_network`). The linear and quadratic parts keep the
  cancellation of large kernel values of opposite sign (an ill-conditioned network), and
  the error shrinks with the cube of the box.
- **The exact range of the average** (wide boxes only). Each kernel's activation has an
  exact range over the box (it is separable); with positive weights in [lo_i, hi_i] the
  extreme of sum w_i z_i / sum w_i sets w_i = hi_i for the largest z_i and lo_i for the
  rest, at one of N + 1 thresholds (a linear-fractional program).
- **Start and goal.** Constant, or :class:`tdmp.AffineMap` (exact: in the linear part), or
  :class:`tdmp.Lipschitz` (|row of C_s| L |h| added to the error). Plain functions of the
  query are traced into one of these (:func:`tdmp.problem.tracing.declared_task`), and so
  are plain obstacle functions.

The clearance. A convex obstacle's signed distance lies above its tangent planes: with P the
center's position at a sample and n the distance's gradient there, sd(y(q)) >= sd(P) +
n . (y(q) - P), and n . y(q) is a combination of rows with its own Taylor form (its
gradient and Hessian again exact). A :class:`tdmp.AffineObstacle`'s distance is jointly
convex in the point and the query, so its tangent planes have an exact query part; a
:class:`tdmp.Lipschitz` obstacle loses L |h|.

Between samples the DMP is what tdmp integrates: the spring-damper exactly with the forcing
term held on each sub-interval, tau^2 y'' = K (g - y) - D tau y' + f_m. The path is within
dt^2 / 8 max|y''| of the chord between its two samples (linear interpolation's error), and
along the chord the larger of the tangent planes at both ends bounds a convex distance (each
plane applied to both samples through the Taylor form). On the interval
y'' = a0 - (K (y - y_j) + D tau (y' - y'_j)) / tau^2, where a0 = (K (g - y_j) - D tau y'_j
+ f_m) / tau^2 is linear in the model like the positions (so it has its own enclosure); with
|y - y_j| <= dt (V + dt A), |y' - y'_j| <= dt A (Gronwall),
A <= (|a0| + K dt V / tau^2) / (1 - (K dt^2 + D tau dt) / tau^2), V the speed at t_j.
So the bound holds at every instant. (Wide boxes also use the chord of the boxes' middles
within the samples' box half-diagonals, with the tangents at its ends.)

A box whose bound is below the clearance is split in two along the axis whose share of what
the tightest tangent bound loses is largest (or its widest side, relative to the query
bounds, if that is four times as wide); the worst boxes go first. The certificate holds up to
floating-point rounding: a margin of 1e-9 times the movement's scale is taken off.

What is not certified (``reason`` says which): arms (their rows are not positions of the
movement), ``goal_scaling``, starts, goals or obstacles that are plain functions of the query
which cannot be traced (declare them: :class:`tdmp.AffineMap`, :class:`tdmp.Lipschitz`,
:class:`tdmp.AffineObstacle`), models that are not one RBF network (model switching's cells).
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass

import numpy as np

from ..problem.tracing import declared_task
from ..util.validation import TdmpError
from .enclosures import BoxEvaluator

__all__ = ["ClearanceCertificate", "certificate_unsupported", "certify_clearance"]

#: Boxes evaluated together (one batch of the enclosure's arrays), at most; fewer where a
#: batch's (boxes, rows, kernels) arrays would pass ``BATCH_VALUES`` numbers.
BATCH = 64
BATCH_VALUES = 4_000_000


@dataclass
class ClearanceCertificate:
    """What :func:`certify_clearance` established.

    Attributes
    ----------
    certified : bool
        Every query of the box and every instant keep at least ``required``.
    bound : float
        The certified lower bound on the clearance over the whole query box and continuous
        time (the smallest bound of the final boxes); ``-inf`` when not certified (the
        ``reason`` may quote the worst bound reached: it is not a bound on the whole box).
    required : float
        The task's clearance.
    sampled_min : float
        The smallest clearance at the sample times of the movements of the box centers
        evaluated (not of the fit's grid: the centers are where the branch and bound looked;
        an upper bound on the true minimum, so the bound's tightness is at most their
        difference).
    boxes : int
        Boxes evaluated.
    seconds : float
    counterexample : ndarray or None
        A query whose movement comes within the clearance at a sample time (found at a box's
        center), when there is one.
    reason : str
        Why there is no certificate, in one line ("" when certified).
    """

    certified: bool
    bound: float
    required: float
    sampled_min: float = np.inf
    boxes: int = 0
    seconds: float = 0.0
    counterexample: np.ndarray | None = None
    reason: str = ""
    #: The query of the (narrow) box where the bound stayed below the clearance, if that
    #: is why there is no certificate: between its samples the movement may come nearer.
    where: np.ndarray | None = None
    #: Whether the time or box budget ran out (nothing found against the clearance).
    exhausted: bool = False
    #: What was read from the task's plain functions of the query
    #: (:func:`tdmp.problem.tracing.declared_task`: "goal: affine", ...); empty where the
    #: task declared everything.
    traced: tuple = ()

    def describe(self) -> str:
        """One line for the command line."""
        if self.certified:
            traced = (f"; traced from the task's functions: {', '.join(self.traced)}"
                      if self.traced else "")
            return (f"certified minimum clearance {self.bound:.6g} over the whole query box "
                    f"and continuous time ({self.boxes} boxes, {self.seconds:.2f} s{traced})")
        return f"no clearance certificate: {self.reason}"

    def to_json(self) -> dict:
        return {"certified": self.certified, "bound": self.bound, "required": self.required,
                "sampled_min": self.sampled_min, "boxes": self.boxes,
                "seconds": self.seconds, "reason": self.reason, "traced": list(self.traced),
                "counterexample": (None if self.counterexample is None
                                   else self.counterexample.tolist())}


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}es" if noun.endswith("x") else \
        f"{n} {noun}s"


def _refused(required: float, reason: str) -> ClearanceCertificate:
    return ClearanceCertificate(False, -np.inf, required, reason=reason)


def _sparse_sampling(evaluator) -> str:
    """Why the sample times are too far apart for the bound between them ("" if they are
    not): Gronwall over a sample interval needs K dt^2 + D tau dt < tau^2, and no box of any
    size can hold without it."""
    dt, tau = evaluator.dt, evaluator.tau
    k, d = evaluator.stiffness, evaluator.damping
    if not np.any(k * dt**2 + d * tau * dt >= tau**2):
        return ""
    largest = (-d * tau + np.sqrt((d * tau) ** 2 + 4 * k * tau**2)) / (2 * k)
    return (f"the sample times are too far apart for the bound between them (a step of "
            f"{dt.max():.3g} s; it needs less than {largest:.3g} s with this DMP's stiffness "
            f"and damping): sample the movement more densely")


def certificate_unsupported(problem, *, trace: bool = True) -> str:
    """Why a problem's movements cannot be certified ("" when they can): see the module
    docstring. ``trace=False``: only what does not depend on the task's functions (an arm,
    ``goal_scaling``)."""
    return _declared_or_reason(problem, trace)[1]


def _declared_or_reason(problem, trace: bool = True):
    """(the task's declared or traced structure, "") or (None, why it cannot be
    certified)."""
    position = problem.position_problem
    task = position.task
    if task.task_space is not None:
        return None, "an arm's movement is checked on its rows (the grid check), not certified"
    if problem.dmp.goal_scaling:
        return None, "goal_scaling makes the movement bilinear in the goal; not certified"
    if not trace:
        return None, ""
    declared = declared_task(task, position.demos.dim)
    return (None, declared.reason) if declared.reason else (declared, "")


def _evaluator_or_refusal(model, problem):
    """The box evaluator of ``model`` on ``problem``, or the certificate that needs none (no
    obstacles) or cannot be had (why, in one line)."""
    required = problem.task.clearance
    if not hasattr(model, "centers_"):
        return _refused(required, "the model is not one RBF network")
    # without obstacles the task's functions do not matter: nothing to trace
    declared, unsupported = _declared_or_reason(problem, trace=problem.task.has_obstacles)
    if unsupported:
        return _refused(required, unsupported)
    if not problem.task.has_obstacles:
        return ClearanceCertificate(True, np.inf, required, seconds=0.0)
    evaluator = BoxEvaluator(model, problem, declared)
    sparse = _sparse_sampling(evaluator)
    return _refused(required, sparse) if sparse else evaluator


def _budget_reason(heap, pending: int, boxes: int, budget: str, required: float,
                   sampled_min: float) -> str:
    """Why the branch and bound stopped without a certificate when its budget ran out."""
    if not boxes:
        return f"no box evaluated within the {budget} budget"
    worst, _, _, _, _, between = min(heap) if heap else (-np.inf,) + (0.0,) * 5
    # where the interpolation term alone keeps the worst box below the clearance, smaller
    # boxes cannot help: it does not shrink with them
    floor = (f"; the bound between samples takes {between:.3g} off it, more than the model "
             f"keeps beyond the clearance: more sample times would tighten it"
             if np.isfinite(worst) and worst + between >= required
             and sampled_min - between < required else "")
    return (f"the bound stayed below the clearance {required:g} on "
            f"{_count(len(heap) + pending, 'box')} after {_count(boxes, 'box')} ({budget} "
            f"budget; worst bound {worst:.3g}, smallest clearance at a box center's samples "
            f"{sampled_min:.4g}{floor})")


def certify_clearance(model, problem=None, *, max_boxes: int = 200_000,
                      seconds: float | None = 60.0,
                      min_width: float = 1e-6) -> ClearanceCertificate:
    """A certified lower bound on the clearance of ``model``'s movements over the whole query
    box (the task's ``query_bounds``) and in continuous time (see the module docstring).

    Parameters
    ----------
    model : RBFNetwork
        A fitted RBF network (task-oriented regression or RBF-LWR).
    problem : Problem, optional
        Default the one the model was fitted on.
    max_boxes : int
        Boxes to evaluate at most.
    seconds : float, optional
        Time budget.
    min_width : float
        Boxes narrower than this (relative to the query bounds) are not split further: a
        bound still below the clearance there is reported as not certified.

    Returns
    -------
    ClearanceCertificate
    """
    started = time.perf_counter()
    if problem is None and not hasattr(model, "problem_"):
        raise TdmpError(f"certify_clearance: the {type(model).__name__} has no problem (a "
                        f"loaded model file holds none); pass the problem it was fitted on")
    problem = model.problem_ if problem is None else problem.position_problem
    task = problem.task
    evaluator = _evaluator_or_refusal(model, problem)
    if isinstance(evaluator, ClearanceCertificate):
        return evaluator
    found = _branch_and_bound(evaluator, task, started, max_boxes, seconds, min_width)
    found.traced = evaluator.declared.traced
    return found


def _branch_and_bound(evaluator, task, started: float, max_boxes: int,
                      seconds: float | None, min_width: float) -> ClearanceCertificate:
    """:func:`certify_clearance`'s search over boxes of queries, the worst first."""
    required = task.clearance
    bounds = task.query_bounds
    span = bounds[:, 1] - bounds[:, 0]
    batch_size = int(np.clip(BATCH_VALUES // evaluator.linear.kernels.size, 1, BATCH))
    heap, counter = [], 0
    boxes, sampled_min = 0, np.inf
    pending = [(bounds[:, 0].copy(), bounds[:, 1].copy())]
    certified_leaves = []
    while pending:
        if boxes >= max_boxes or (seconds is not None
                                  and time.perf_counter() - started > seconds):
            reason = _budget_reason(heap, len(pending), boxes,
                                    "time" if boxes < max_boxes else "box", required,
                                    sampled_min)
            return ClearanceCertificate(
                False, -np.inf, required, sampled_min, boxes, time.perf_counter() - started,
                reason=reason, exhausted=True)
        batch, pending = pending[:batch_size], pending[batch_size:]
        low = np.stack([b[0] for b in batch])
        high = np.stack([b[1] for b in batch])
        lower, sampled, axes, between = evaluator.bounds(low, high)
        boxes += len(batch)
        sampled_min = min(sampled_min, float(sampled.min()))
        for b in range(len(batch)):
            if sampled[b] < required:
                return ClearanceCertificate(
                    False, -np.inf, required, sampled_min, boxes,
                    time.perf_counter() - started, counterexample=0.5 * (low[b] + high[b]),
                    reason=f"the movement for query "
                           f"{np.array2string(0.5 * (low[b] + high[b]), precision=4)} comes "
                           f"within {sampled[b]:.4g} of an obstacle at a sample time (clearance "
                           f"{required:g})")
            if lower[b] >= required:
                certified_leaves.append(lower[b])
                continue
            width = (high[b] - low[b]) / np.where(span > 0, span, 1.0)
            if width.max() < min_width:
                centre = 0.5 * (low[b] + high[b])
                return ClearanceCertificate(
                    False, -np.inf, required, sampled_min, boxes,
                    time.perf_counter() - started, where=centre,
                    reason=f"at query {np.array2string(centre, precision=6)} the movement "
                           f"keeps {sampled[b]:.4g} at its samples, but between them only "
                           f"{lower[b]:.4g} is certain (clearance {required:g}): check "
                           f"it with more sample times")
            counter += 1
            heapq.heappush(heap, (float(lower[b]), counter, low[b], high[b], int(axes[b]),
                                  float(between[b])))
        # split the worst boxes first, along the axis that costs their bound most, unless
        # another side is four times as wide (relative to the query bounds): what the
        # third-order and between-sample terms lose shrinks with every side
        while heap and len(pending) < batch_size:
            _, _, lo, hi, axis, _ = heapq.heappop(heap)
            relative = (hi - lo) / np.where(span > 0, span, 1.0)
            if relative.max() > 4.0 * relative[axis]:
                axis = int(np.argmax(relative))
            mid = 0.5 * (lo[axis] + hi[axis])
            left_hi, right_lo = hi.copy(), lo.copy()
            left_hi[axis], right_lo[axis] = mid, mid
            pending += [(lo, left_hi), (right_lo, hi)]
    return ClearanceCertificate(True, float(min(certified_leaves)), required, sampled_min,
                                boxes, time.perf_counter() - started)
