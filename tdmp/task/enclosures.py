"""The enclosures :mod:`tdmp.task.certificate` bounds boxes of queries with: the model's
movement as fixed linear maps of its kernels' values (:class:`Linearised`), every output row's
Taylor form over a box with its third-order remainder (:func:`taylor_network`), the exact
range of the normalised average (:func:`average_ranges`), and the clearance's lower bounds at
and between the samples from them (:class:`BoxEvaluator`). The method is in
:mod:`tdmp.task.certificate`'s docstring.
"""

from __future__ import annotations

import numpy as np

from ..geometry.shapes import EPS, Box, Circle, Sphere
from ..problem.query_maps import AffineMap, AffineObstacleList, ConstantMap

__all__ = ["RANGE_WIDTH", "ROUNDING", "BoxEvaluator", "Linearised", "activation_ranges",
           "average_ranges", "normalised_features", "taylor_network"]

#: Relative margin taken off every bound for floating-point rounding.
ROUNDING = 1e-9
#: Boxes at least this wide on some side (relative to the query bounds) are also enclosed by
#: the exact range of the normalised average (besides the Taylor form).
RANGE_WIDTH = 0.25


def _query_map(function, dim: int, k: int):
    """How a start or goal (declared, or traced by :func:`tdmp.problem.tracing.declared_task`)
    moves with the query: ("affine", its matrix) or ("lipschitz", its constant)."""
    if function is None or isinstance(function, ConstantMap):
        return ("affine", np.zeros((dim, k)))
    if isinstance(function, AffineMap):
        return ("affine", function.matrix)
    return ("lipschitz", function.constant)


class Linearised:
    """The movement of the model as fixed linear maps (:mod:`tdmp.task.certificate`): positions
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


def activation_ranges(centers, precisions, low, high):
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


def average_ranges(linear: Linearised, lo, hi):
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


#: How far an obstacle's signed distance may lie below its tangents: a box's distance is the
#: convex one smoothed by sqrt(EPS) at its surface (tdmp.geometry.shapes), so its tangents hold
#: to 2 sqrt(EPS); the balls' and capsules' smoothing keeps them convex.
def _tangent_slack(obstacle) -> float:
    return 2.0 * np.sqrt(EPS) if isinstance(obstacle, Box) else 0.0


class BoxEvaluator:
    """Lower bounds of the clearance over batches of boxes."""

    def __init__(self, model, problem, declared):
        task, dmp = problem.task, problem.dmp
        self.model, self.problem, self.task = model, problem, task
        self.declared = declared
        self.linear = Linearised(model, problem)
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
        act_lo, act_hi = activation_ranges(model.centers_, model.precisions_, low, high)
        # The exact range of the average treats the activations as independent, which only
        # pays on wide boxes; on narrow ones the Taylor form is far tighter (and the range
        # costs as much again)
        span = np.where(self.span > 0, self.span, 1.0)
        is_wide = ((high - low) / span).max(axis=1) >= RANGE_WIDTH
        wide = np.flatnonzero(is_wide)
        avg_lo = np.full((len(low), len(lin.kernels)), -np.inf)
        avg_hi = np.full((len(low), len(lin.kernels)), np.inf)
        if wide.size:
            avg_lo[wide], avg_hi[wide] = average_ranges(lin, act_lo[wide], act_hi[wide])
        starts = task.points_for(task.start, middle, "start")
        goals = (np.zeros((len(middle), lin.d)) if task.goal is None
                 else task.points_for(task.goal, middle, "goal"))
        shift = starts @ lin.start_map.T + goals @ lin.goal_map.T          # (B, O)
        affine_radius, lipschitz_radius = self._deviations(half)
        radius = affine_radius + lipschitz_radius
        values, gradient, hessian, third = taylor_network(model, lin, middle, half, low,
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
    E[prod f] by ``moment(block)``, a bound on E[prod |f|].

    The partitions whose largest factor is the same array (``moment`` gives one object per
    moment) are summed on their other factors first, and that array multiplied once: the
    largest factors are (boxes, rows) arrays, the others one number per box."""
    from math import factorial

    by_largest: dict = {}
    for partition in _set_partitions(list(variables)):
        factors = [moment(tuple(sorted(block))) for block in partition]
        largest = max(range(len(factors)), key=lambda i: np.size(factors[i]))
        term = float(factorial(len(partition) - 1))
        for i, factor in enumerate(factors):
            if i != largest:
                term = term * factor
        entry = by_largest.setdefault(id(factors[largest]), [factors[largest], 0.0])
        entry[1] = entry[1] + term
    return sum(largest * term for largest, term in by_largest.values())


def taylor_network(model, lin: Linearised, middle, half, low, high, act_lo, act_hi):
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
    psi = normalised_features(model, middle)                                    # (B, N)
    centers, precisions = model.centers_, model.precisions_
    k, count = middle.shape[1], len(middle)
    g = -precisions[None] * (middle[:, None, :] - centers[None])         # (B, N, k)
    centred_g = g - np.einsum("bn,bnk->bk", psi, g)[:, None, :]
    centred_p = precisions[None] - np.einsum("bn,nk->bk", psi, precisions)[:, None, :]
    values = psi @ lin.kernels.T                                         # (B, O)
    gradient = np.swapaxes(psi[:, :, None] * centred_g, 1, 2) @ lin.kernels.T
    # exact Hessians: E[(z - E z) g_k g_l] - delta_kl E[(z - E z) p_k], g and p centred at
    # the center
    pairs = centred_g[:, :, :, None] * centred_g[:, :, None, :]
    factors = psi[:, :, None] * np.concatenate([pairs.reshape(count, -1, k * k), centred_p],
                                               axis=2)                    # (B, N, F)
    # E[z f] - E z E[f] = sum_i (f_i psi_i - psi_i E[f]) z_i: the centring on the small
    # factors, then one product with the kernels
    centred = factors - psi[:, :, None] * factors.sum(axis=1)[:, None, :]
    second = (np.swapaxes(centred, 1, 2).reshape(-1, factors.shape[1]) @ lin.kernels.T
              ).reshape(count, -1, values.shape[1])                      # (B, F, O)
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
    products = x @ np.stack([columns[n] for n in names], axis=2)
    with_x = {n: products[..., i] for i, n in enumerate(names)}
    without_x = {n: np.einsum("bn,bn->b", upper, columns[n])[:, None] for n in names}

    def moment(block):
        rest = tuple(v.rstrip("0123456789") for v in block if v != "x")
        key = tuple(sorted(rest))
        return with_x[key] if "x" in block else without_x[key]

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


def normalised_features(model, queries):
    from ..regression.rbf import rbf_features

    return rbf_features(queries, model.centers_, model.precisions_)
