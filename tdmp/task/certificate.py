"""A certified lower bound on a fitted model's clearance over the whole query box and in
continuous time, by branch and bound (issue 30).

What is bounded. An RBF network's movement for query q is affine in its regression targets
t(q) = sum_i psi_i(q) eta_i (normalised Gaussian features, eqs. 6-7), and in the task's start
s(q) and goal g(q): :meth:`tdmp.DMP.arrive` and the rollout map are linear in (t, s, g) (without
``goal_scaling``). So every position, velocity and arrived weight of the movement is

    O(q) = sum_i psi_i(q) (C_t eta_i) + C_s s(q) + C_g g(q)

with fixed matrices C. Over a box of queries:

- **The features.** Each kernel's activation exp(-1/2 sum_k p_ik (q_k - c_ik)^2) has an exact
  range over the box (it is separable); the normalised average sum_i psi_i z_i of any numbers
  z_i then has an exact range too: with positive weights in [lo_i, hi_i], the extreme of
  sum w_i z_i / sum w_i sets w_i = hi_i for the largest z_i and lo_i for the rest, at one of
  N + 1 thresholds (a linear-fractional program).
- **Start and goal.** Constant, or :class:`tdmp.AffineMap` (exact: |C_s S| h for half-widths
  h), or :class:`tdmp.Lipschitz` (|row of C_s| L |h|).
- **Positions at the sample times** lie in a box per sample; the distance to a circle or
  sphere over a box is exact, to any other obstacle the center's distance less the box's
  half-diagonal (distances are 1-Lipschitz). Obstacles that are a :class:`tdmp.Lipschitz`
  function of the query lose L |h| more.
- **Between samples** the DMP is what tdmp integrates: the spring-damper exactly with the
  forcing term held on each sub-interval, tau^2 y'' = K (g - y) - D tau y' + f_m with f_m
  the held value of sub-interval m. The path is within dt^2 / 8 max|y''| of the chord
  between its two samples (linear interpolation's error), and the chord of every query of
  the box lies in the box spanned by the two samples' boxes. On the interval
  y'' = a0 - (K (y - y_j) + D tau (y' - y'_j)) / tau^2, where a0 = (K (g - y_j) - D tau y'_j
  + f_m) / tau^2 is linear in the model like the positions (so it has its own exact
  enclosure); with |y - y_j| <= dt (V + dt A), |y' - y'_j| <= dt A (Gronwall),
  A <= (|a0| + K dt V / tau^2) / (1 - (K dt^2 + D tau dt) / tau^2), V the speed at t_j.
  So the bound holds at every instant.

A box whose bound is below the clearance is split in two along its widest side (in units of
the query bounds); the worst boxes go first. The certificate holds up to floating-point
rounding: a margin of 1e-9 times the movement's scale is taken off.

What is not certified (``reason`` says which): arms (their rows are not positions of the
movement), ``goal_scaling``, starts, goals or obstacles that are plain functions of the query
(wrap them: :class:`tdmp.AffineMap`, :class:`tdmp.Lipschitz`), models that are not one RBF
network (model switching's cells).
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass

import numpy as np

from ..geometry.shapes import EPS, Box, Circle, Sphere
from ..problem.definition import AffineMap, Lipschitz, _Constant

__all__ = ["ClearanceCertificate", "certificate_unsupported", "certify_clearance"]

#: Boxes evaluated together (one batch of the enclosure's arrays).
BATCH = 64
#: Relative margin taken off every bound for floating-point rounding.
ROUNDING = 1e-9


@dataclass
class ClearanceCertificate:
    """What :func:`certify_clearance` established.

    Attributes
    ----------
    certified : bool
        Every query of the box and every instant keep at least ``required``.
    bound : float
        The certified lower bound on the clearance over the whole query box and continuous
        time (the smallest bound of the final boxes); ``-inf`` when not certified.
    required : float
        The task's clearance.
    sampled_min : float
        The smallest clearance at the sample times over the centers of every box evaluated
        (an upper bound on the true minimum: the bound's tightness is their difference).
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

    def describe(self) -> str:
        """One line for the command line."""
        if self.certified:
            return (f"certified minimum clearance {self.bound:.6g} over the whole query box "
                    f"and continuous time ({self.boxes} boxes, {self.seconds:.2f} s)")
        return f"no clearance certificate: {self.reason}"

    def to_json(self) -> dict:
        return {"certified": self.certified, "bound": self.bound, "required": self.required,
                "sampled_min": self.sampled_min, "boxes": self.boxes,
                "seconds": self.seconds, "reason": self.reason,
                "counterexample": (None if self.counterexample is None
                                   else self.counterexample.tolist())}


def _refused(required: float, reason: str) -> ClearanceCertificate:
    return ClearanceCertificate(False, -np.inf, required, reason=reason)


def _query_map(function, dim: int, k: int, name: str):
    """(center function, deviation radius function) of a start or goal, or a reason."""
    if isinstance(function, _Constant):
        return ("affine", np.zeros((dim, k)))
    if isinstance(function, AffineMap):
        return ("affine", function.matrix)
    if isinstance(function, Lipschitz):
        return ("lipschitz", function.constant)
    return f"the task's {name} is a plain function of the query (wrap it in tdmp.AffineMap " \
           f"or tdmp.Lipschitz to certify)"


class _Linearised:
    """The movement of the model as fixed linear maps (see the module docstring): positions
    and velocities at the samples, and the acceleration each sub-interval's held forcing gives
    at the start of its sample interval, a0 = (K (g - y_j) - D tau y'_j + f_m) / tau^2."""

    def __init__(self, model, problem):
        dmp, times = problem.dmp, problem.times
        d, n = model.dim_, dmp.n_basis
        p = model.output_weights_.shape[1]
        eye = np.eye(p + 2 * d)
        targets, starts, goals = eye[:, :p], eye[:, p:p + d], eye[:, p + d:]
        weights, regressed = model.split_targets(targets)
        used = regressed if regressed is not None else goals
        arrived = dmp.arrive(weights, starts, used, times)
        y, v, _ = dmp.rollout(arrived, starts, used, times, derivatives=True)
        t, sub = times.size, dmp.substeps
        tau, stiffness, damping = dmp._tau_for(times), dmp.stiffness, dmp.resolved_damping
        rel = times - times[0]
        steps = np.diff(rel) / sub
        middles = rel[:-1, None] + (np.arange(sub) + 0.5) * steps[:, None]     # (T-1, sub)
        held = dmp.forcing_basis(np.exp(-dmp.alpha * middles / tau))            # (T-1, sub, n)
        forcing = np.einsum("jmn,pdn->pjmd", held, arrived)
        spring = (stiffness * (used[:, None, :] - y[:, :-1]) - damping * tau * v[:, :-1])
        start_acceleration = (spring[:, :, None, :] + forcing) / tau**2          # (P, T-1, sub, d)
        rows = len(eye)
        outputs = np.concatenate([y.reshape(rows, -1), v.reshape(rows, -1),
                                  start_acceleration.reshape(rows, -1)], axis=1).T
        self.slices = {"y": slice(0, t * d), "v": slice(t * d, 2 * t * d),
                       "a0": slice(2 * t * d, 2 * t * d + (t - 1) * sub * d)}
        self.t, self.d, self.n, self.p, self.sub = t, d, n, p, sub
        self.kernels = outputs[:, :p] @ model.output_weights_.T          # (O, N)
        self.start_map = outputs[:, p:p + d]                             # (O, d)
        self.goal_map = outputs[:, p + d:]                               # (O, d)
        order = np.argsort(-self.kernels, axis=1, kind="stable")
        self.order = order
        self.sorted = np.take_along_axis(self.kernels, order, axis=1)


def _activation_ranges(centers, precisions, low, high):
    """Unnormalised kernel activations' exact ranges over boxes: (B, N) lo and hi, scaled by
    a common factor per box (the ratio is what matters)."""
    c = centers[None]
    lo_q, hi_q = low[:, None, :], high[:, None, :]
    nearest = np.clip(c, lo_q, hi_q) - c
    farthest = np.maximum(np.abs(lo_q - c), np.abs(hi_q - c))
    near = -0.5 * np.sum(precisions[None] * nearest**2, axis=2)      # the largest logit
    far = -0.5 * np.sum(precisions[None] * farthest**2, axis=2)      # the smallest
    top = near.max(axis=1, keepdims=True)
    return np.exp(far - top), np.exp(near - top)


def _average_ranges(linear: _Linearised, lo, hi):
    """Exact ranges over the boxes of sum_i w_i z_i / sum_i w_i for every output row, with
    weights w_i in [lo_i, hi_i]: (B, O) low and high.

    The largest sets the weights of the k largest values high and the rest low, for the
    best of the N + 1 thresholds k; the smallest is the same on the negated values. (Arrays
    kernel-first, so that the prefix sums run over the first axis.)"""
    order = linear.order.T                                 # (N, O), descending values
    z = linear.sorted.T[:, None, :]                        # (N, 1, O)
    lo_s = np.ascontiguousarray(np.swapaxes(lo.T[order], 1, 2))      # (N, B, O)
    hi_s = np.ascontiguousarray(np.swapaxes(hi.T[order], 1, 2))

    def best(high_first, low_rest, values):
        # threshold k: the first k (largest values) at their high weight, the rest low
        def prefix(a):
            # N is small and each slice large: a loop of whole-slice additions is much
            # faster than numpy's cumsum along the first axis
            out = np.empty((a.shape[0] + 1,) + a.shape[1:])
            out[0] = 0.0
            for k in range(a.shape[0]):
                np.add(out[k], a[k], out=out[k + 1])
            return out

        high_terms, low_terms = high_first * values, low_rest * values
        numerator = prefix(high_terms) + (low_terms.sum(axis=0) - prefix(low_terms))
        denominator = prefix(high_first) + (low_rest.sum(axis=0) - prefix(low_rest))
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = numerator / denominator
        return np.nanmax(ratio, axis=0)

    upper = best(hi_s, lo_s, z)
    # the lowest: the same with the order reversed (largest weights on the smallest values)
    lower = -best(np.ascontiguousarray(hi_s[::-1]), np.ascontiguousarray(lo_s[::-1]),
                  -z[::-1])
    return lower, upper


def _chord_minimum(d0, d1, g0, g1):
    """A lower bound on a convex function along a segment from its values d0, d1 and slopes
    g0, g1 (along the segment, per unit of the segment's parameter) at the ends: the lowest
    point of the larger of its two tangent lines."""
    with np.errstate(divide="ignore", invalid="ignore"):
        crossing = (d1 - g1 - d0) / (g0 - g1)
    inside = d0 + np.clip(crossing, 0.0, 1.0) * g0
    return np.where(g0 >= 0, d0, np.where(g1 <= 0, d1, np.minimum(inside, np.minimum(d0, d1))))


def _ball_distance(obstacle, low, high):
    """Exact smallest signed distance of a circle or sphere to points in boxes (..., dim)."""
    center = np.asarray(obstacle.center, dtype=float)
    gap = np.maximum(np.maximum(low - center, center - high), 0.0)
    return np.linalg.norm(gap, axis=-1) - obstacle.radius


#: How far an obstacle's signed distance may lie below its tangents: a box's distance is the
#: convex one smoothed by sqrt(EPS) at its surface (tdmp.geometry.shapes), so its tangents hold
#: to 2 sqrt(EPS); the balls' and capsules' smoothing keeps them convex.
def _tangent_slack(obstacle) -> float:
    return 2.0 * np.sqrt(EPS) if isinstance(obstacle, Box) else 0.0


def _box_distance(obstacle, low, high):
    """A lower bound on an obstacle's signed distance to points in boxes (..., dim)."""
    if isinstance(obstacle, (Circle, Sphere)):
        return _ball_distance(obstacle, low, high)
    middle = 0.5 * (low + high)
    half = 0.5 * np.linalg.norm(high - low, axis=-1)
    return obstacle.signed_distance(middle) - half


class _Evaluator:
    """Lower bounds of the clearance over batches of boxes."""

    def __init__(self, model, problem):
        task, dmp = problem.task, problem.dmp
        self.model, self.problem, self.task = model, problem, task
        self.linear = _Linearised(model, problem)
        k = task.query_dim
        d = self.linear.d
        self.start = _query_map(task.start, d, k, "start")
        self.goal = (("affine", np.zeros((d, k))) if task.goal is None
                     else _query_map(task.goal, d, k, "goal"))
        times = problem.times
        self.dt = np.diff(times)
        self.tau = dmp._tau_for(times)
        self.stiffness, self.damping = dmp.stiffness, dmp.resolved_damping
        self.phase = dmp.phase(times)
        if callable(task.obstacles):
            self.obstacle_lipschitz = task.obstacles.constant
        else:
            self.obstacle_lipschitz = 0.0
        self.scale = max(1.0, float(np.abs(problem.demos.trajectories).max()))

    def _deviation(self, kind_data, matrix_out, half):
        """Radius (B, O) of C x(q) - C x(q_c) over boxes of half-widths ``half`` (B, k)."""
        kind, data = kind_data
        if kind == "affine":
            return half @ np.abs(matrix_out @ data).T
        rows = np.linalg.norm(matrix_out, axis=1)                    # (O,)
        return np.outer(np.linalg.norm(half, axis=1) * data, rows)

    def bounds(self, low, high):
        """(lower bound (B,), sampled clearance at the centers (B,)) for boxes."""
        lin, task = self.linear, self.task
        model = self.model
        middle, half = 0.5 * (low + high), 0.5 * (high - low)
        act_lo, act_hi = _activation_ranges(model.centers_, model.precisions_, low, high)
        avg_lo, avg_hi = _average_ranges(lin, act_lo, act_hi)
        starts = np.stack([task.start_for(q) for q in middle])
        goals = (np.zeros((len(middle), lin.d)) if task.goal is None
                 else np.stack([task.goal_for(q) for q in middle]))
        shift = starts @ lin.start_map.T + goals @ lin.goal_map.T          # (B, O)
        radius = (self._deviation(self.start, lin.start_map, half)
                  + self._deviation(self.goal, lin.goal_map, half))
        out_lo, out_hi = avg_lo + shift - radius, avg_hi + shift + radius
        # the centers' own movements (their sampled clearance)
        features = _normalised(model, middle)
        center_out = features @ lin.kernels.T + shift
        t, d = lin.t, lin.d
        y_lo = out_lo[:, lin.slices["y"]].reshape(-1, t, d)
        y_hi = out_hi[:, lin.slices["y"]].reshape(-1, t, d)
        y_mid = center_out[:, lin.slices["y"]].reshape(-1, t, d)
        # Between samples the path is within dt^2 / 8 max|y''| of its chord (linear
        # interpolation's error); the chord of every query of the box within the larger
        # half-diagonal of the two samples' boxes of the chord of their centers; and along
        # that chord a convex obstacle's signed distance (convex) is above its tangents at
        # both ends.
        m = 0.5 * (y_lo + y_hi)
        spread = np.linalg.norm(np.maximum(y_hi - y_lo, 0.0), axis=2) * 0.5     # (B, T)
        widest = np.maximum(spread[:, :-1], spread[:, 1:])
        interval = np.full(widest.shape, np.inf)
        sampled = np.full(len(middle), np.inf)
        for b, q in enumerate(middle):
            chord = m[b, 1:] - m[b, :-1]
            for obstacle in task.obstacles_for(q):
                distance, gradient = obstacle.distance_and_gradient(m[b])
                interval[b] = np.minimum(interval[b], _chord_minimum(
                    distance[:-1], distance[1:], np.sum(gradient[:-1] * chord, axis=1),
                    np.sum(gradient[1:] * chord, axis=1)) - _tangent_slack(obstacle))
                sampled[b] = min(sampled[b],
                                 float(np.min(obstacle.signed_distance(y_mid[b]))))
        interval -= widest
        interval -= self.obstacle_lipschitz * np.linalg.norm(half, axis=1)[:, None]
        v_lo = out_lo[:, lin.slices["v"]].reshape(-1, t, d)
        v_hi = out_hi[:, lin.slices["v"]].reshape(-1, t, d)
        speed = np.maximum(np.abs(v_lo), np.abs(v_hi))[:, :-1]              # (B, T-1, d)
        a_lo = out_lo[:, lin.slices["a0"]].reshape(-1, t - 1, lin.sub, d)
        a_hi = out_hi[:, lin.slices["a0"]].reshape(-1, t - 1, lin.sub, d)
        start = np.maximum(np.abs(a_lo), np.abs(a_hi)).max(axis=2)          # (B, T-1, d)
        dt, tau, K, D = self.dt, self.tau, self.stiffness, self.damping
        # On the interval y'' = a0 - (K (y - y_j) + D tau (y' - y'_j)) / tau^2 with
        # |y - y_j| <= dt (V + dt A) and |y' - y'_j| <= dt A (Gronwall):
        # A <= (|a0| + K dt V / tau^2) / (1 - (K dt^2 + D tau dt) / tau^2)
        shrink = 1.0 - (K * dt**2 + D * tau * dt) / tau**2                  # (T-1,)
        with np.errstate(divide="ignore", invalid="ignore"):
            A = np.where(shrink[None, :, None] > 0,
                         (start + K * dt[None, :, None] * speed / tau**2)
                         / shrink[None, :, None], np.inf)
        interval -= np.linalg.norm(dt[None, :, None] ** 2 / 8.0 * A, axis=2)
        lower = interval.min(axis=1)
        return lower - ROUNDING * self.scale, sampled


def _normalised(model, queries):
    from ..regression.rbf import rbf_features

    return rbf_features(queries, model.centers_, model.precisions_)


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


def certificate_unsupported(problem) -> str:
    """Why a problem's movements cannot be certified ("" when they can): see the module
    docstring."""
    task = problem.position_problem.task
    if task.task_space is not None:
        return "an arm's movement is checked on its rows (the grid check), not certified"
    if problem.dmp.goal_scaling:
        return "goal_scaling makes the movement bilinear in the goal; not certified"
    if callable(task.obstacles) and not isinstance(task.obstacles, Lipschitz):
        return ("the obstacles are a plain function of the query (wrap it in tdmp.Lipschitz "
                "to certify)")
    for name in ("start", "goal"):
        function = getattr(task, name)
        if function is not None:
            found = _query_map(function, problem.position_problem.demos.dim, task.query_dim,
                               name)
            if isinstance(found, str):
                return found
    return ""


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
    problem = model.problem_ if problem is None else problem.position_problem
    task = problem.task
    required = task.clearance
    if not hasattr(model, "centers_"):
        return _refused(required, "the model is not one RBF network")
    unsupported = certificate_unsupported(problem)
    if unsupported:
        return _refused(required, unsupported)
    if not task.has_obstacles:
        return ClearanceCertificate(True, np.inf, required, seconds=0.0)
    evaluator = _Evaluator(model, problem)
    sparse = _sparse_sampling(evaluator)
    if sparse:
        return _refused(required, sparse)
    bounds = task.query_bounds
    span = bounds[:, 1] - bounds[:, 0]
    heap, counter = [], 0
    boxes, sampled_min = 0, np.inf
    pending = [(bounds[:, 0].copy(), bounds[:, 1].copy())]
    certified_leaves = []
    while pending:
        if boxes >= max_boxes or (seconds is not None
                                  and time.perf_counter() - started > seconds):
            worst = min(b for b, *_ in heap) if heap else -np.inf
            return ClearanceCertificate(
                False, -np.inf, required, sampled_min, boxes, time.perf_counter() - started,
                reason=f"the bound stayed below the clearance {required:g} on "
                       f"{len(heap) + len(pending)} boxes after {boxes} boxes "
                       f"({'time' if boxes < max_boxes else 'box'} budget; worst bound "
                       f"{worst:.3g}, smallest sampled clearance {sampled_min:.4g})")
        batch, pending = pending[:BATCH], pending[BATCH:]
        low = np.stack([b[0] for b in batch])
        high = np.stack([b[1] for b in batch])
        lower, sampled = evaluator.bounds(low, high)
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
            heapq.heappush(heap, (float(lower[b]), counter, low[b], high[b]))
        # split the worst boxes first
        while heap and len(pending) < BATCH:
            _, _, lo, hi = heapq.heappop(heap)
            axis = int(np.argmax((hi - lo) / np.where(span > 0, span, 1.0)))
            mid = 0.5 * (lo[axis] + hi[axis])
            left_hi, right_lo = hi.copy(), lo.copy()
            left_hi[axis], right_lo[axis] = mid, mid
            pending += [(lo, left_hi), (right_lo, hi)]
    return ClearanceCertificate(True, float(min(certified_leaves)), required, sampled_min,
                                boxes, time.perf_counter() - started)
