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
  box by the moment expansion of the fourth-order cumulants (:func:`_taylor_network`). The
  linear and quadratic parts keep the cancellation of large kernel values of opposite sign
  (an ill-conditioned network), and the error shrinks with the cube of the box.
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

from ..geometry.shapes import EPS, Box, Circle, Sphere
from ..problem.definition import AffineMap, AffineObstacleList, ConstantMap
from ..problem.tracing import declared_task
from ..util.validation import TdmpError

__all__ = ["ClearanceCertificate", "certificate_unsupported", "certify_clearance"]

#: Boxes evaluated together (one batch of the enclosure's arrays), at most; fewer where a
#: batch's (boxes, rows, kernels) arrays would pass ``BATCH_VALUES`` numbers.
BATCH = 64
BATCH_VALUES = 4_000_000
#: Relative margin taken off every bound for floating-point rounding.
ROUNDING = 1e-9
#: Boxes at least this wide on some side (relative to the query bounds) are also enclosed by
#: the exact range of the normalised average (besides the Taylor form).
RANGE_WIDTH = 0.25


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


def _query_map(function, dim: int, k: int):
    """How a start or goal (declared, or traced by :func:`tdmp.problem.tracing.declared_task`)
    moves with the query: ("affine", its matrix) or ("lipschitz", its constant)."""
    if function is None or isinstance(function, ConstantMap):
        return ("affine", np.zeros((dim, k)))
    if isinstance(function, AffineMap):
        return ("affine", function.matrix)
    return ("lipschitz", function.constant)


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
        tau, stiffness, damping = dmp.tau_for(times), dmp.stiffness, dmp.resolved_damping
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
    kernel-first, so that the running sums step along the first axis.)"""
    order = linear.order.T                                 # (N, O), descending values
    z = linear.sorted.T[:, None, :]                        # (N, 1, O)
    lo_s = np.ascontiguousarray(np.swapaxes(lo.T[order], 1, 2))      # (N, B, O)
    hi_s = np.ascontiguousarray(np.swapaxes(hi.T[order], 1, 2))

    def best(high_first, low_rest, values):
        # threshold k: the first k (largest values) at their high weight, the rest low. From
        # k to k + 1 kernel k moves from its low weight to its high one, so the numerator and
        # the denominator are running sums, and only the best ratio so far is kept (N is
        # small and every slice large: whole-slice operations, no (N + 1, B, O) arrays)
        numerator = (low_rest * values).sum(axis=0)
        denominator = low_rest.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            found = numerator / denominator
            for k in range(high_first.shape[0]):
                step = high_first[k] - low_rest[k]
                numerator += step * values[k]
                denominator += step
                np.fmax(found, numerator / denominator, out=found)
        return found

    upper = best(hi_s, lo_s, z)
    # the lowest: the same with the order reversed (largest weights on the smallest values)
    lower = -best(hi_s[::-1], lo_s[::-1], -z[::-1])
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

    def __init__(self, model, problem, declared):
        task, dmp = problem.task, problem.dmp
        self.model, self.problem, self.task = model, problem, task
        self.declared = declared
        self.linear = _Linearised(model, problem)
        k = task.query_dim
        d = self.linear.d
        self.start = _query_map(declared.start, d, k)
        self.goal = _query_map(declared.goal, d, k)
        # the exact gradient of the affine start's and goal's part of every output row
        self.shift_gradient = np.zeros((len(self.linear.kernels), k))
        for (kind, data), rows in ((self.start, self.linear.start_map),
                                   (self.goal, self.linear.goal_map)):
            if kind == "affine":
                self.shift_gradient += rows @ data
        times = problem.times
        self.dt = np.diff(times)
        self.tau = dmp.tau_for(times)
        self.stiffness, self.damping = dmp.stiffness, dmp.resolved_damping
        self.phase = dmp.phase(times)
        if callable(declared.obstacles):
            self.obstacle_lipschitz = declared.obstacles.constant
        else:
            self.obstacle_lipschitz = 0.0
        self.scale = max(1.0, float(np.abs(problem.demos.trajectories).max()))
        bounds = task.query_bounds
        self.span = bounds[:, 1] - bounds[:, 0]

    def _deviation(self, kind_data, matrix_out, half):
        """Radius (B, O) of C x(q) - C x(q_c) over boxes of half-widths ``half`` (B, k)."""
        kind, data = kind_data
        if kind == "affine":
            return half @ np.abs(matrix_out @ data).T
        rows = np.linalg.norm(matrix_out, axis=1)                    # (O,)
        return np.outer(np.linalg.norm(half, axis=1) * data, rows)

    def _deviations(self, half):
        """How far the start's and goal's part of every row can move over the boxes (B, O):
        (from the affine ones, from the :class:`tdmp.Lipschitz` ones). The affine part is
        also in the Taylor form's linear term, exactly; the Lipschitz part is only a
        radius."""
        lin = self.linear
        affine = np.zeros((len(half), len(lin.kernels)))
        lipschitz = np.zeros_like(affine)
        for kind_data, rows in ((self.start, lin.start_map), (self.goal, lin.goal_map)):
            part = self._deviation(kind_data, rows, half)
            if kind_data[0] == "lipschitz":
                lipschitz += part
            else:
                affine += part
        return affine, lipschitz

    def _enclosures(self, low, high):
        """Every output row over the boxes: its value at the centers, the Taylor form's
        gradient there and its error bound, and the intersection of the two enclosures
        (the exact range of the average, the Taylor form) as low and high (B, O)."""
        lin, task, model = self.linear, self.task, self.model
        middle, half = 0.5 * (low + high), 0.5 * (high - low)
        act_lo, act_hi = _activation_ranges(model.centers_, model.precisions_, low, high)
        # The exact range of the average treats the activations as independent, which only
        # pays on wide boxes; on narrow ones the Taylor form is far tighter (and the range
        # costs as much again)
        span = np.where(self.span > 0, self.span, 1.0)
        is_wide = ((high - low) / span).max(axis=1) >= RANGE_WIDTH
        wide = np.flatnonzero(is_wide)
        avg_lo = np.full((len(low), len(lin.kernels)), -np.inf)
        avg_hi = np.full((len(low), len(lin.kernels)), np.inf)
        if wide.size:
            avg_lo[wide], avg_hi[wide] = _average_ranges(lin, act_lo[wide], act_hi[wide])
        starts = task.points_for(task.start, middle, "start")
        goals = (np.zeros((len(middle), lin.d)) if task.goal is None
                 else task.points_for(task.goal, middle, "goal"))
        shift = starts @ lin.start_map.T + goals @ lin.goal_map.T          # (B, O)
        affine_radius, lipschitz_radius = self._deviations(half)
        radius = affine_radius + lipschitz_radius
        values, gradient, hessian, third = _taylor_network(model, lin, middle, half, low,
                                                           high, act_lo, act_hi)
        gradient = gradient + self.shift_gradient.T[None]                  # (B, k, O)
        # beyond the linear part: what holds for any combination of rows (the third order
        # and the Lipschitz start and goal), and each row's own quadratic part
        error = third + lipschitz_radius                                   # (B, O)
        squares = half[:, :, None] * half[:, None, :]
        quadratic = 0.5 * (squares.reshape(len(half), 1, -1)
                           @ np.abs(hessian).reshape(len(half), -1, hessian.shape[-1]))[:, 0]
        center = values + shift
        spread = np.einsum("bko,bk->bo", np.abs(gradient), half) + quadratic + error
        out_lo = np.fmax(avg_lo + shift - radius, center - spread)
        out_hi = np.fmin(avg_hi + shift + radius, center + spread)
        return {"center": center, "gradient": gradient, "hessian": hessian, "error": error,
                "squares": squares, "low": out_lo, "high": out_hi, "half": half,
                "middle": middle, "wide": is_wide}

    def _positions(self, found):
        """The position rows of :meth:`_enclosures`' Taylor forms, per sample: the centers'
        points (B, T, d), gradients (B, k, T, d), Hessians (B, k, k, T, d) and third-order
        errors (B, T, d) (views), with the boxes' half-widths and their products."""
        lin = self.linear
        t, d, rows = lin.t, lin.d, lin.slices["y"]
        count, k = found["half"].shape
        return {"center": found["center"][:, rows].reshape(count, t, d),
                "gradient": found["gradient"][:, :, rows].reshape(count, k, t, d),
                "hessian": found["hessian"][..., rows].reshape(count, k, k, t, d),
                "error": found["error"][:, rows].reshape(count, t, d),
                "half": found["half"], "squares": found["squares"]}

    @staticmethod
    def _along(positions, weights, samples, extra=None):
        """Lower bound over the boxes of w . (y(q) - y(c)) + e . (q - c) for per-box weights
        w (B, M, d) of the positions at ``samples`` (a slice of M samples, into
        :meth:`_positions`) and an exact gradient e (B, M, k) (an obstacle's motion), or
        none: the Taylor form of the combination (its gradient and Hessian at the center
        exact), its third order through |w|. Also each query axis's share of the linear and
        quadratic parts (B, M, k)."""
        gradient = positions["gradient"][:, :, samples]                    # (B, k, M, d)
        hessian = positions["hessian"][..., samples, :]                     # (B, k, k, M, d)
        # d is 2 or 3: a sum of whole-array products is faster than einsum's contraction
        linear = gradient[..., 0] * weights[:, None, :, 0]
        quadratic = hessian[..., 0] * weights[:, None, None, :, 0]
        for axis in range(1, weights.shape[2]):
            linear += gradient[..., axis] * weights[:, None, :, axis]
            quadratic += hessian[..., axis] * weights[:, None, None, :, axis]
        linear = np.swapaxes(linear, 1, 2)                                  # (B, M, k)
        if extra is not None:
            linear = linear + extra
        curvature = (np.abs(quadratic) * positions["squares"][..., None]).sum(axis=2)
        shares = (np.abs(linear) * positions["half"][:, None, :]
                  + 0.5 * np.swapaxes(curvature, 1, 2))
        third = (np.abs(weights) * positions["error"][:, samples]).sum(axis=2)
        return -(shares.sum(axis=2) + third), shares

    def _tangent_interval(self, positions, distance, normal, moving):
        """Lower bounds (B, T-1) of one obstacle's signed distance along every chord between
        samples, for every query of each box, from the tangent planes of the (convex) signed
        distance at the center's samples, sd(x) >= sd(P) + n_P . (x - P) (``distance`` and
        ``normal`` there, (B, T) and (B, T, d)), each applied to both samples of the box's
        movements through the Taylor form; ``moving`` (B, T, k), the distance's exact
        gradient in the query of an :class:`tdmp.AffineObstacle` (its distance is jointly
        convex in the point and the query), or None. Also each query axis's share (B, k) of
        what the bound loses at each box's tightest sample."""
        points = positions["center"]
        every, first, last = slice(None), slice(None, -1), slice(1, None)

        def part(where):
            return None if moving is None else moving[:, where]

        # tangent at each sample, applied to the same sample and to its neighbours
        lost, shares = self._along(positions, normal, every, part(every))
        own = distance + lost
        ahead = (distance[:, :-1] + np.sum(normal[:, :-1] * (points[:, 1:] - points[:, :-1]),
                                           axis=2)
                 + self._along(positions, normal[:, :-1], last, part(first))[0])
        behind = (distance[:, 1:] + np.sum(normal[:, 1:] * (points[:, :-1] - points[:, 1:]),
                                           axis=2)
                  + self._along(positions, normal[:, 1:], first, part(last))[0])
        # along the chord: the larger of the two tangents' lines, (1-s) a0 + s a1 and
        # (1-s) b0 + s b1, whose minimum over s in [0, 1] is at an end or where they cross
        a0, a1, b0, b1 = own[:, :-1], ahead, behind, own[:, 1:]
        with np.errstate(divide="ignore", invalid="ignore"):
            cross = np.clip((b0 - a0) / ((a1 - a0) - (b1 - b0)), 0.0, 1.0)
        cross = np.where(np.isfinite(cross), cross, 0.0)

        def larger(s):
            return np.maximum((1 - s) * a0 + s * a1, (1 - s) * b0 + s * b1)

        bound = np.minimum(np.minimum(larger(0.0), larger(1.0)), larger(cross))
        tightest = np.argmin(own, axis=1)
        return bound, shares[np.arange(len(own)), tightest]

    def bounds(self, low, high):
        """Lower bounds (B,) of the clearance over boxes, the sampled clearance at their
        centers (B,), the query axis each box is best split along (B,) (the one whose share
        of what the tightest tangent bound loses is largest), and what the bound between
        samples took off at each box's tightest interval (B,)."""
        lin, task = self.linear, self.task
        found = self._enclosures(low, high)
        middle, half = found["middle"], found["half"]
        out_lo, out_hi = found["low"], found["high"]
        t, d = lin.t, lin.d
        y_lo = out_lo[:, lin.slices["y"]].reshape(-1, t, d)
        y_hi = out_hi[:, lin.slices["y"]].reshape(-1, t, d)
        positions = self._positions(found)
        y_mid = positions["center"]
        # Between samples the path is within dt^2 / 8 max|y''| of its chord (linear
        # interpolation's error). Two bounds on the chord of every query of the box, the
        # larger kept: (1) it lies within the larger half-diagonal of the two samples' boxes
        # of the chord of their middles, along which a convex obstacle's signed distance is
        # above its tangents at both ends; (2) the tangent planes at the center's samples,
        # through the Taylor form (second order in the box: what decides small boxes).
        m = 0.5 * (y_lo + y_hi)
        spread = np.linalg.norm(np.maximum(y_hi - y_lo, 0.0), axis=2) * 0.5     # (B, T)
        widest = np.maximum(spread[:, :-1], spread[:, 1:])
        count = len(middle)
        interval = np.full(widest.shape, np.inf)
        sampled = np.full(count, np.inf)
        shares = np.zeros_like(half)
        # how far the obstacles' distances move over each box (what the bounds from the
        # center's obstacles lose); an AffineObstacle's tangents account for it exactly
        motion = (self.obstacle_lipschitz * np.linalg.norm(half, axis=1))[:, None]
        affine = isinstance(self.declared.obstacles, AffineObstacleList)
        lists = task.obstacles_for_each(middle)
        # bound (1) only pays on wide boxes (as the exact range of the average it rests on)
        wide = found["wide"]
        for index in range(max(len(found_list) for found_list in lists)):
            boxes = np.array([b for b in range(count) if index < len(lists[b])])
            obstacles = [lists[b][index] for b in boxes]
            distance, normal = _distances_at(obstacles, y_mid[boxes])
            sampled[boxes] = np.minimum(sampled[boxes], distance.min(axis=1))
            boxed = np.full((len(boxes), t - 1), -np.inf)
            rows = np.flatnonzero(wide[boxes])
            if rows.size:
                at = boxes[rows]
                distance_m, gradient_m = _distances_at([obstacles[row] for row in rows], m[at])
                chord = m[at, 1:] - m[at, :-1]
                boxed[rows] = _chord_minimum(
                    distance_m[:, :-1], distance_m[:, 1:],
                    np.sum(gradient_m[:, :-1] * chord, axis=2),
                    np.sum(gradient_m[:, 1:] * chord, axis=2)) - widest[at] - motion[at]
            moving = (self.declared.obstacles.query_gradient(index, normal) if affine
                      else None)
            sub = {key: value[boxes] for key, value in positions.items()}
            tangent, tight = self._tangent_interval(sub, distance, normal, moving)
            if not affine:
                tangent = tangent - motion[boxes]
            slack = np.array([_tangent_slack(o) for o in obstacles])[:, None]
            this = np.fmax(boxed, tangent) - slack
            worse = this.min(axis=1) < interval[boxes].min(axis=1)
            shares[boxes[worse]] = tight[worse]
            interval[boxes] = np.minimum(interval[boxes], this)
        between = self._interpolation_error(out_lo, out_hi)
        interval -= between
        interval = np.nan_to_num(interval, nan=-np.inf)   # no finite bound: not certain
        worst = np.argmin(interval, axis=1)
        lower = interval[np.arange(count), worst]
        return (lower - ROUNDING * self.scale, sampled, np.argmax(shares, axis=1),
                between[np.arange(count), worst])

    def _interpolation_error(self, out_lo, out_hi):
        """dt^2 / 8 max|y''| over every sample interval (B, T-1): on the interval
        y'' = a0 - (K (y - y_j) + D tau (y' - y'_j)) / tau^2 with |y - y_j| <= dt (V + dt A)
        and |y' - y'_j| <= dt A (Gronwall), A <= (|a0| + K dt V / tau^2) / (1 - (K dt^2 +
        D tau dt) / tau^2)."""
        lin = self.linear
        t, d = lin.t, lin.d
        v_lo = out_lo[:, lin.slices["v"]].reshape(-1, t, d)
        v_hi = out_hi[:, lin.slices["v"]].reshape(-1, t, d)
        speed = np.maximum(np.abs(v_lo), np.abs(v_hi))[:, :-1]              # (B, T-1, d)
        a_lo = out_lo[:, lin.slices["a0"]].reshape(-1, t - 1, lin.sub, d)
        a_hi = out_hi[:, lin.slices["a0"]].reshape(-1, t - 1, lin.sub, d)
        start = np.maximum(np.abs(a_lo), np.abs(a_hi)).max(axis=2)          # (B, T-1, d)
        dt, tau, K, D = self.dt, self.tau, self.stiffness, self.damping
        shrink = 1.0 - (K * dt**2 + D * tau * dt) / tau**2                  # (T-1,)
        with np.errstate(divide="ignore", invalid="ignore"):
            A = np.where(shrink[None, :, None] > 0,
                         (start + K * dt[None, :, None] * speed / tau**2)
                         / shrink[None, :, None], np.inf)
        return np.linalg.norm(dt[None, :, None] ** 2 / 8.0 * A, axis=2)


def _set_partitions(items):
    """Every partition of a list into blocks (for the joint cumulants' moment expansion)."""
    if not items:
        yield []
        return
    first, rest = items[0], items[1:]
    for partition in _set_partitions(rest):
        yield [[first]] + partition
        for i in range(len(partition)):
            yield partition[:i] + [[first] + partition[i]] + partition[i + 1:]


def _cumulant_bound(moment, variables) -> np.ndarray:
    """A bound on |kappa(variables)|, the joint cumulant, from the moment expansion
    kappa = sum over partitions pi of (-1)^(|pi|-1) (|pi|-1)! prod_blocks E[prod f]: each
    E[prod f] by ``moment(block)``, a bound on E[prod |f|]."""
    from math import factorial

    total = 0.0
    for partition in _set_partitions(list(variables)):
        term = float(factorial(len(partition) - 1))
        for block in partition:
            term = term * moment(tuple(sorted(block)))
        total = total + term
    return total


def _taylor_network(model, lin: _Linearised, middle, half, low, high, act_lo, act_hi):
    """Taylor form of the network part sum_i psi_i(q) z_i of every output row over boxes:
    its values (B, O), gradients (B, k, O) and Hessians (B, k, k, O) at the centers, and a
    bound (B, O) on the third-order remainder over each box.

    With g_ik = d logit_i / d q_k = -p_ik (q_k - c_ik) and E the average under the
    normalised activations psi, the derivatives are joint cumulants (d/dq_m of an average
    adds g_m to it): the gradient kappa(z, g_k), the Hessian
    H_kl = kappa(z, g_k, g_l) - delta_kl kappa(z, p_k), and the third derivative
    kappa(z, g_k, g_l, g_m) - delta_kl kappa(z, p_k, g_m) - delta_km kappa(z, p_k, g_l)
    - delta_lm kappa(z, g_k, p_l). The first two are exact at the center; the third is
    bounded over the box by the moment expansion of the cumulants, term by term, with psi_i
    at most its largest normalised activation there. Cumulants do not change when an
    argument is shifted by a constant, so z - O(c), g_k - gbar_k(c) and p_k - pbar_k(c)
    enter (|g_ik - gbar_k(c)| <= its value at the center plus p_ik h_k over the box).
    Unlike the exact range of the average, whose activations vary independently, the
    derivatives at the center keep the cancellation of large kernel values (an
    ill-conditioned network), and the remainder shrinks with the cube of the box. The
    remainder bound includes the rounding of the three sums."""
    psi = _normalised(model, middle)                                    # (B, N)
    centers, precisions = model.centers_, model.precisions_
    k, count = middle.shape[1], len(middle)
    g = -precisions[None] * (middle[:, None, :] - centers[None])         # (B, N, k)
    centred_g = g - np.einsum("bn,bnk->bk", psi, g)[:, None, :]
    centred_p = precisions[None] - np.einsum("bn,nk->bk", psi, precisions)[:, None, :]
    values = psi @ lin.kernels.T                                         # (B, O)
    gradient = np.swapaxes(psi[:, :, None] * centred_g, 1, 2) @ lin.kernels.T
    # exact Hessians: E[(z - E z) g_k g_l] - delta_kl E[(z - E z) p_k], g and p centred at
    # the center, as E[z f] - E z E[f] for every f at once: one product with the kernels
    pairs = centred_g[:, :, :, None] * centred_g[:, :, None, :]
    factors = psi[:, :, None] * np.concatenate([pairs.reshape(count, -1, k * k), centred_p],
                                               axis=2)                    # (B, N, F)
    second = (np.swapaxes(factors, 1, 2).reshape(-1, factors.shape[1]) @ lin.kernels.T
              ).reshape(count, -1, values.shape[1])                      # (B, F, O)
    second -= factors.sum(axis=1)[:, :, None] * values[:, None, :]
    # output rows last, as they come out of the product (no copy of the largest array)
    hessian = second[:, :k * k].reshape(count, k, k, -1)                 # (B, k, k, O)
    diagonal = np.arange(k)
    hessian[:, diagonal, diagonal] -= second[:, k * k:]
    # the third derivative along the box's half-widths h, bounded over the box: with
    # r_i = sum_k h_k |g_ik - gbar_k| and s_i = sum_k h_k^2 |p_ik - pbar_k| (their largest
    # values there), sum_klm h_k h_l h_m |T_klm| <= |kappa|(x, r, r, r) + 3 |kappa|(x, s, r)
    upper = act_hi / act_lo.sum(axis=1, keepdims=True)                  # (B, N) >= psi
    r = np.einsum("bnk,bk->bn", np.abs(centred_g) + precisions[None] * half[:, None, :],
                  half)
    s_ = np.einsum("bnk,bk->bn", np.abs(centred_p), half**2)
    columns = {(): np.ones_like(r), ("r",): r, ("r", "r"): r**2, ("r", "r", "r"): r**3,
               ("s",): s_, ("r", "s"): r * s_}
    names = list(columns)
    x = np.abs(lin.kernels[None] - values[:, :, None])                   # (B, O, N) |z - E z|
    x *= upper[:, None, :]
    with_x = x @ np.stack([columns[n] for n in names], axis=2)
    without_x = {n: np.einsum("bn,bn->b", upper, columns[n])[:, None] for n in names}

    def moment(block):
        rest = tuple(v.rstrip("0123456789") for v in block if v != "x")
        key = tuple(sorted(rest))
        if "x" in block:
            return with_x[..., names.index(key)]
        return without_x[key]

    third = (_cumulant_bound(moment, ["x", "r1", "r2", "r3"])
             + 3.0 * _cumulant_bound(moment, ["x", "s", "r"]))
    # Rounding: the value, gradient and Hessian are sums over the kernels of terms up to
    # |z_i| times their factors, and the Hessian a difference of two such sums, so their
    # floating-point error is at most a few N eps of the sums of absolute terms. An
    # ill-conditioned network's |z_i| are 1e2-1e4 times the movement: not negligible
    # against the rounding margin on a wide box, so it is added (weighted by the box).
    spread = (np.abs(centred_g) @ half[..., None])[..., 0]              # (B, N)
    quad = np.einsum("bnkl,bkl->bn", np.abs(pairs) + np.abs(centred_p)[..., None]
                     * np.eye(k), half[:, :, None] * half[:, None, :])
    # sum_i |z_i| psi_i (1 + spread_i + quad_i / 2), every box and row in one product
    rounding = 4.0 * len(psi[0]) * np.finfo(float).eps * (
        (psi * (1.0 + spread + 0.5 * quad)) @ np.abs(lin.kernels).T)
    # a box so wide that every activation's lowest value underflows has no finite bound
    return values, gradient, hessian, np.nan_to_num(third / 6.0 + rounding, nan=np.inf)


def _distances_at(obstacles, points):
    """Signed distances (B, T) and gradients (B, T, d) of obstacle b at points[b], one call
    per distinct obstacle (a static one, or a moving one at equal queries, is the same
    for many boxes; shapes are frozen dataclasses, equal when their fields are)."""
    groups: dict = {}
    balls: dict = {}
    for row, obstacle in enumerate(obstacles):
        if type(obstacle) in (Circle, Sphere):
            # moving balls differ box by box: all of a type in one call instead of B
            balls.setdefault(type(obstacle), []).append(row)
            continue
        try:
            groups.setdefault(obstacle, []).append(row)
        except TypeError:            # an unhashable user shape: on its own
            groups.setdefault(id(obstacle), []).append(row)
    distance = np.empty(points.shape[:2])
    normal = np.empty(points.shape)
    for kind, rows in balls.items():
        stacked = kind.stacked([obstacles[row] for row in rows])
        distance[rows], normal[rows] = stacked.distance_and_gradient(points[rows])
    for rows in groups.values():
        distance[rows], normal[rows] = obstacles[rows[0]].distance_and_gradient(points[rows])
    return distance, normal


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
    evaluator = _Evaluator(model, problem, declared)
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
