"""The refinement cost's rows linearised: the residuals and constraint rows of eq. 19 and their
Jacobians at a batch of weights, from CasADi functions built once per problem (what the QP
refinement and the fixed-kernel SCP step on).
"""

from __future__ import annotations

import numpy as np

__all__ = ["BufferedFunction", "Linearisation", "ResidualJacobian", "segment_points"]


class ResidualJacobian:
    """A sparse CasADi Jacobian evaluated into a scipy matrix with a fixed pattern."""

    def __init__(self, function):
        import scipy.sparse as sp

        self.function = BufferedFunction(function, sparse_outputs=(0,))
        sparsity = function.sparsity_out(0)
        self.matrix = sp.csc_matrix((np.zeros(sparsity.nnz()), np.array(sparsity.row()),
                                     np.array(sparsity.colind())), shape=sparsity.shape)

    def __call__(self, accelerations, path, distances):
        """The Jacobian at this movement (the same matrix object, updated in place)."""
        (self.matrix.data[:],) = self.function(accelerations, path, distances)
        return self.matrix


class Linearisation:
    """One demonstration's residuals, distances and their Jacobians in the flat weights w.

    The rollout is affine in the weights (:class:`tdmp.RolloutMap`), so positions and
    accelerations have constant Jacobians. What depends on the point is chained on in
    numpy: the arm's forward kinematics (:meth:`tdmp.PlanarArm.jacobian`,
    :meth:`tdmp.SerialArm.jacobian`), the constraint rows' gradients
    (:meth:`tdmp.problem.constraints.ConstraintRows.values_and_gradients`; both pinned to CasADi
    and to finite differences by tests) and the residuals' own Jacobian
    (:class:`ResidualJacobian`).
    Differentiating the whole symbolic rollout instead cost more than the refinement itself
    (docs/benchmarks-history.md).

    Parameters
    ----------
    cost : tdmp.refine.demo_cost.DemoCost
    residual_jacobian : ResidualJacobian
        :meth:`tdmp.refine.demo_cost.DemoCost.residual_jacobian` of a cost with the same signature.
    """

    def __init__(self, cost, residual_jacobian: ResidualJacobian):
        self.cost = cost
        problem = cost.problem
        self.rollout_map = problem.dmp.rollout_map(problem.times)
        self.arm = problem.task.task_space
        self.residual_jacobian = residual_jacobian
        d, n_basis = cost.shape
        n_t = problem.times.size
        self.n_t, self.p = n_t, d * n_basis
        scale = (cost.goal - cost.start) if self.rollout_map.goal_scaling else np.ones(d)
        basis = self.rollout_map.basis
        # Rows t + T j (column-major, as CasADi's vec), columns j * n_basis + i (ravel).
        jacobians = []
        for order in (0, 2):
            jacobian = np.zeros((d * n_t, self.p))
            for j in range(d):
                jacobian[j * n_t:(j + 1) * n_t, j * n_basis:(j + 1) * n_basis] = (
                    scale[j] * basis[order])
            jacobians.append(jacobian)
        self.position_jacobian, self.acceleration_jacobian = jacobians
        # The nonzero blocks of the position Jacobian, (T, d, n_basis): d(q_j at t)/dw of
        # dimension j's own weights. A gradient chained on (distance, kinematics) is one
        # broadcast product with them, not a sum over d products with the zero blocks.
        self.position_blocks = scale[None, :, None] * basis[0][:, None, :]
        # The arrival residuals are affine in w: a constant Jacobian (rows as
        # DemoCost.arrival_residuals: end point, then final velocity, per dimension).
        self.arrival_jacobian = np.zeros((2 * d if cost.arrival.active else 0, self.p))
        if cost.arrival.active:
            for j in range(d):
                columns = slice(j * n_basis, (j + 1) * n_basis)
                for part, (order, factor) in enumerate(zip((0, 1), cost.arrival.factors)):
                    self.arrival_jacobian[part * d + j, columns] = (
                        factor * scale[j] * basis[order][-1])
        # The movement at w = 0 (start and goal responses): with the Jacobians above, the
        # rollout at any w is one matrix-vector product.
        zero = np.zeros((1,) + cost.shape)
        start, goal = cost.start[None], cost.goal[None]
        self.position_offset, velocity_offset, self.acceleration_offset = (
            self.rollout_map.evaluate(zero, start, goal, order)[0] for order in (0, 1, 2))
        if cost.reference is not None:
            # relative effort: the residuals see what the movement accelerates, misses its
            # goal by and still moves at the end beyond its reference
            matrix = self.rollout_map.matrix
            self.acceleration_offset = self.acceleration_offset - matrix[2] @ cost.reference.T
        self.arrival_offset = cost.arrival_residuals(self.position_offset, velocity_offset)
        if cost.reference is not None and cost.arrival.active:
            self.arrival_offset = self.arrival_offset - cost.arrival.residuals(
                matrix[0][-1] @ cost.reference.T, matrix[1][-1] @ cost.reference.T,
                cost.reference[:, -1])
        # Without an arm, and with no residual reading the distances (no proximity term), J_e
        # depends on the point only through de/dz: unchanged when de/dz is, as for residuals
        # affine in the movement; then J_e and its Gram matrix are reused.
        self.path_columns = problem.task.workspace_dim if self.arm is not None else d
        first_distance_column = (d + self.path_columns) * n_t
        matrix = residual_jacobian.matrix
        reads_distances = matrix.indptr[first_distance_column] != matrix.nnz
        self._reusable = self.arm is None and not reads_distances
        self._last = None
        # dz/dw, z = [vec(accelerations); vec(path); vec(distances)] as de/dz's columns:
        # its constant parts written once, the rest at every point (in place); the
        # distances' rows stay zero when de/dz has no entry in their columns.
        n_distances = cost.rows.n_obstacles * n_t if reads_distances else 0
        self._dz = np.zeros((matrix.shape[1], self.p))
        self._dz[:d * n_t] = self.acceleration_jacobian
        if self.arm is None:
            self._dz[d * n_t:first_distance_column] = self.position_jacobian
        self._dz_distances = n_distances

    def evaluate(self, w: np.ndarray, row_gradients: bool = False, between=()) -> dict:
        """Cost, residuals and distances at flat weights ``w`` (no weight Jacobians).

        With ``row_gradients`` the rows' gradients with respect to the positions are kept
        in the result (``row_gradients``) for :meth:`jacobians`, which otherwise computes
        the distances again (for an ellipse, its Newton steps).

        ``between``: fractional sample positions (P,) whose points on the straight segment
        between their two samples are constrained too (where a movement dipped below its
        samples' distances: :meth:`dips`). A convex obstacle's distance at a fixed point of
        the segment is convex in the samples, so its linearisation, like a sample's, is a
        conservative restriction.

        Returns
        -------
        dict
            ``w``; ``positions`` and ``accelerations`` (T, d) in DMP space; ``path`` (T, 2
            or 3); ``distances`` (G * T,), group-major (:mod:`tdmp.problem.constraints`);
            ``between_distances`` (G * P,), the same at the points ``between``;
            ``between_segments``, (first sample (P,), fraction along the segment (P,)) of
            those points, or None without them; ``e`` (||e||^2 = beta R + A: the task-cost
            residuals, then the arrival residuals);
            ``cost`` = regulariser + ||e||^2; ``min_clearance`` (the smallest group value of
            the samples and the points between).
        """
        cost = self.cost
        weights = w.reshape((1,) + cost.shape)
        d = cost.shape[0]
        positions = (self.position_jacobian @ w).reshape(d, self.n_t).T + self.position_offset
        accelerations = ((self.acceleration_jacobian @ w).reshape(d, self.n_t).T
                         + self.acceleration_offset)
        path = positions if self.arm is None else self.arm.forward(positions)
        between = np.asarray(between, dtype=float)
        n_t = self.n_t
        segments = None
        if between.size:   # the samples and the points between them in one evaluation
            segments = low, fraction = segment_points(between, n_t)
            points = (1.0 - fraction)[:, None] * positions[low] + fraction[:, None] * positions[
                np.minimum(low + 1, n_t - 1)]
            both, both_gradients = cost.rows.values_and_gradients(
                np.vstack([positions, points]), gradients=row_gradients)
            groups, extra = both[:, :n_t], both[:, n_t:]
            gradients, extra_gradients = ((both_gradients[:, :n_t], both_gradients[:, n_t:])
                                          if row_gradients else (None, None))
        else:
            groups, gradients = cost.rows.values_and_gradients(positions,       # (G, T)
                                                               gradients=row_gradients)
            extra, extra_gradients = np.zeros((len(cost.rows), 0)), None
        by_sample = groups[:cost.rows.n_obstacles].T
        e = np.concatenate([cost.weighted_residuals(accelerations, path, by_sample),
                            self.arrival_jacobian @ w + self.arrival_offset])
        smallest = min(float(groups.min(initial=np.inf)), float(extra.min(initial=np.inf)))
        return {"w": w, "positions": positions, "accelerations": accelerations, "path": path,
                "by_sample": by_sample, "distances": groups.ravel(), "e": e,
                "row_gradients": gradients, "between": between, "between_segments": segments,
                "between_distances": extra.ravel(), "between_gradients": extra_gradients,
                "cost": float(cost.regulariser(weights)[0] + e @ e),
                "min_clearance": smallest if len(cost.rows) else np.inf}

    def dips(self, point: dict, below: float) -> np.ndarray:
        """Where the movement at an :meth:`evaluate` result comes below ``below`` between two
        samples, nearer than at either sample (the least point of each such segment, as
        fractional sample positions), among the points not in ``point["between"]``: what
        :meth:`evaluate` should constrain too (for an arm, the configuration on the
        joint-space segment where its swept bound is attained)."""
        task = self.cost.problem.task
        if not len(self.cost.rows.obstacles):
            return np.zeros(0)
        values, where = task.clearance_points(self.cost.query[None], point["positions"][None])
        where = where[0][values[0] < below]
        found = where[where != np.round(where)]
        known = point["between"]
        return np.array([x for x in found if not np.any(np.abs(known - x) < 1e-9)])

    def jacobians(self, point: dict) -> dict:
        """Weight Jacobians at an :meth:`evaluate` result.

        Returns
        -------
        dict
            ``residuals`` J_e (len(e), p) and ``gram`` J_e' J_e; ``distances``
            (G * T, p), group-major; ``between_distances`` (G * P, p), the points between
            samples; ``path`` (cT, p): x at every sample, then y (then z).
        """
        n_t, p, blocks = self.n_t, self.p, self.position_blocks
        if self.arm is None:
            path = self.position_jacobian
        else:
            # d(path_c at t)/dw = sum_j dFK_c/dq_j (t) * d(q_j at t)/dw.
            kinematics = self.arm.jacobian(point["positions"])  # (T, c, d)
            path = (kinematics[..., None] * blocks[:, None]).reshape(n_t, -1, p)
            path = path.transpose(1, 0, 2).reshape(-1, p)
        rows = self.cost.rows
        between = point["between"]
        extra = np.zeros((0, p))
        if len(rows):
            gradients = point.get("row_gradients")                            # (G, T, d)
            if gradients is None:
                _, gradients = rows.values_and_gradients(point["positions"])
            distances = (gradients[..., None] * blocks[None]).reshape(-1, p)
            if between.size:
                extra_gradients = point.get("between_gradients")              # (G, P, d)
                low, fraction = (point.get("between_segments")
                                 or segment_points(between, n_t))
                if extra_gradients is None:
                    positions = point["positions"]
                    points = ((1.0 - fraction)[:, None] * positions[low]
                              + fraction[:, None] * positions[np.minimum(low + 1, n_t - 1)])
                    _, extra_gradients = rows.values_and_gradients(points)
                # a point of a segment moves with both its samples
                blended = ((1.0 - fraction)[:, None, None] * blocks[low]
                           + fraction[:, None, None] * blocks[np.minimum(low + 1, n_t - 1)])
                extra = (extra_gradients[..., None] * blended[None]).reshape(-1, p)
        else:
            distances = np.zeros((0, p))
        values = self.residual_jacobian(point["accelerations"], point["path"],
                                        point["by_sample"])
        last = self._last
        if last is not None and np.array_equal(values.data, last[0]):
            residuals, gram = last[1], last[2]
        else:
            dz, start = self._dz, self.cost.shape[0] * n_t
            if self.arm is not None:
                dz[start:start + path.shape[0]] = path
            if self._dz_distances:
                dz[-self._dz_distances:] = distances[:self._dz_distances]
            residuals = np.vstack([values @ dz, self.arrival_jacobian])
            gram = residuals.T @ residuals
            if self._reusable:
                self._last = (values.data.copy(), residuals, gram)
        return {"residuals": residuals, "gram": gram, "distances": distances,
                "between_distances": extra, "path": path}


def segment_points(between: np.ndarray, n_t: int) -> tuple[np.ndarray, np.ndarray]:
    """The first sample (int) and the fraction towards the next of fractional sample
    positions."""
    # ufuncs rather than np.clip: called for every evaluation of the SCP, on a few points,
    # where np.clip's dispatch costs more than the arithmetic
    low = np.maximum(np.minimum(np.floor(between).astype(int), max(n_t - 2, 0)), 0)
    return low, np.maximum(np.minimum(between - low, 1.0), 0.0)


class BufferedFunction:
    """A CasADi function called through numpy buffers (no DM conversions).

    Converting DM outputs to numpy element by element cost more than evaluating the
    function itself here; :meth:`casadi.Function.buffer` writes straight into arrays.
    Inputs are matrices in numpy's layout (copied column-major, CasADi's); dense outputs
    come back as arrays (column vectors squeezed), ``sparse_outputs`` as their nonzero
    values in CasADi's (column-compressed) order.
    """

    def __init__(self, function, sparse_outputs=()):
        self.function = function
        self.buffer, self.evaluate = function.buffer()
        self.inputs = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self.outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self.shapes = [None if i in sparse_outputs else function.size_out(i)
                       for i in range(function.n_out())]
        for i, array in enumerate(self.inputs):
            self.buffer.set_arg(i, memoryview(array))
        for i, array in enumerate(self.outputs):
            self.buffer.set_res(i, memoryview(array))

    def __call__(self, *args):
        for array, value in zip(self.inputs, args):
            array[:] = np.ravel(value, order="F")
        self.evaluate()
        results = []
        for array, shape in zip(self.outputs, self.shapes):
            if shape is None:
                results.append(array.copy())
                continue
            value = array.reshape(shape, order="F").copy()
            results.append(value[:, 0] if shape[1] == 1 else value)
        return results
