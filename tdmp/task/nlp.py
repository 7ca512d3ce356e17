"""Eq. 18 as a CasADi NLP over RBF centers, spreads and output weights, solved by IPOPT.

Decision variables (all scaled to order one):

* ``c`` (N x k): kernel centers in queries normalised to [0, 1] over the training range;
* ``l`` (N x k): log-precisions of the kernels (bounded);
* ``eta`` (N x r): output weights, as coordinates in a basis of the target space around the
  training targets' mean (the full space scaled by the targets' spread, or the span of the
  demonstrations: see ``weight_basis`` of :class:`tdmp.TaskOrientedRegression`); or, with
  ``NLPSettings(eta_from_data=...)`` (eq. 18 over the kernels, as the paper writes it), no
  variables but a function of the kernels and the training targets;
* lifted variables for every constrained query j (training and collocation queries), tied to
  the network by equality constraints. ``lift="weights"`` (default) lifts the prediction
  ``W_j = softmax(logits_j(c, l)) @ eta`` itself (p values), so that the rollout constraints
  and the task cost of query j depend on ``W_j`` alone; ``lift="features"`` lifts the
  normalised kernel activations ``phi_j`` (N values) and keeps ``W_j = phi_j @ eta``
  bilinear; ``lift="none"`` substitutes everything.

* for a serial arm, its configurations at every sample of each query with constrained samples
  (T x d each), tied to the query's rollout by linear equality constraints: the arm's
  kinematics (its collision spheres in the rows, its tip in the task cost) then read d
  variables per configuration instead of the query's p, so IPOPT's exact Hessian of them is
  a sum of d x d blocks, not of p x p ones (CasADi's colouring of the Hessian needs as many
  sweeps as the widest block, and each sweep evaluates the kinematics of every
  configuration).

``"weights"`` is the default because it was the fastest by far on the 2-D ellipse scenario
(``"features"``: the bilinear form is harder for IPOPT; ``"none"``: its MX Hessian
evaluation dominates); the measurements are in docs/benchmarks-history.md.

Cost: alpha * mean_i ||W_i - W_i^demo||^2 (W_i the leave-one-out prediction of eq. 14 where
eta follows from the data), relative to the demonstrations' own spread, plus
beta * mean_j (R(W_j) + A(W_j)) over all constrained queries (R from :class:`tdmp.TaskCost`,
A the arrival term of :class:`tdmp.problem.cost.Arrival`, not in the paper), alpha = 1 - beta.
Where a constrained query carries a ``reference`` movement (``effort="relative"`` of
:class:`tdmp.TaskOrientedRegression`), R's acceleration term and A are those of the difference
between the movement and its reference (what it accelerates, misses its goal by and still
moves at the end beyond the reference).
Constraints: the rows of :mod:`tdmp.problem.constraints` (obstacle distances of the task space's
collision geometry, joint limits) >= clearance at the chosen rollout points of each
constrained query.

Rollouts are the DMP's :class:`tdmp.RolloutMap` matrices as constant ``DM`` blocks times the
lifted variables, in MX graphs (fast to build; SX graphs of the same NLP took several
times as long to build).
"""

from __future__ import annotations

import time

import numpy as np

from ..regression.rbf_casadi import casadi_output_weights
from ..util.interrupts import recording_interrupts
from ..util.validation import TdmpError, format_point
from .constrained_query import ConstrainedQuery
from .nlp_settings import NLPSettings, NLPSolution, ipopt_options

__all__ = ["ConstrainedQuery", "TaskNLP"]

CENTER_BOUNDS = (-0.25, 1.25)
LOG_PRECISION_LOWER = np.log(0.1)


#: How much weaker the pull towards LWR's kernels is on log-precisions than on centers: a
#: change of 1 in a log-precision (a factor e in sharpness) moves a kernel's reach about as
#: much as a shift of its center by 1/sqrt(10) of the normalised domain.
LOG_PRECISION_PULL_RATIO = 10.0


#: The group index of a task-goal row in :attr:`TaskNLP.inequality_owner`.
TASK_GOAL_ROW = -1
#: The share of ``TaskCost.task_goal_tolerance`` the NLP's task-goal rows ask for (the grid
#: check asks for the whole tolerance).
TASK_GOAL_BAND = 0.8


def training_data(queries) -> tuple[np.ndarray, np.ndarray]:
    """The normalised queries (M, k) and scaled targets (M, r) of the training queries among
    the constrained ``queries``."""
    train = [item for item in queries if item.target is not None]
    if len(train) < 2:
        raise TdmpError(f"task-oriented NLP: eta from the data needs at least 2 training "
                        f"queries, got {len(train)}")
    return (np.stack([item.z for item in train]),
            np.stack([np.asarray(item.target, dtype=float) for item in train]))

def output_weights_from_data(queries, settings: NLPSettings, centers,
                             log_precisions) -> np.ndarray:
    """eta (N, r) of these kernels where it follows from the training data among the
    constrained ``queries`` (numpy: the functions
    :func:`tdmp.regression.rbf_casadi.casadi_output_weights` mirrors)."""
    from ..regression.rbf import (
        averaged_output_weights,
        leave_one_out_residuals,
        rbf_features,
    )

    z, targets = training_data(queries)
    precisions = np.exp(log_precisions)
    if settings.eta_from_data == "average":
        return averaged_output_weights(z, centers, precisions, targets)[0]
    return leave_one_out_residuals(rbf_features(z, centers, precisions), targets,
                                   settings.data_ridge)[0]


class TaskNLP:
    """Builds and solves the task-oriented NLP for fixed sets of queries and rollout points.

    Parameters
    ----------
    problem : tdmp.Problem
    queries : list of ConstrainedQuery
    n_kernels : int
    target_mean : ndarray, shape (p,)
    target_basis : ndarray, shape (p, r)
        Predictions live in W = target_mean + target_basis @ W_scaled; the NLP's variables
        are the r coordinates W_scaled (order one).
    settings : NLPSettings
    """

    def __init__(self, problem, queries: list[ConstrainedQuery], n_kernels: int,
                 target_mean: np.ndarray, target_basis: np.ndarray, settings: NLPSettings):
        self.problem = problem
        self.queries = queries
        self.n = n_kernels
        self.k = len(queries[0].z)
        self.p = target_basis.shape[1]
        self.target_mean = target_mean
        self.target_basis = target_basis
        self.settings = settings
        self.goal_regressed = problem.task.goal is None
        started = time.perf_counter()
        self._build()
        self.build_seconds = time.perf_counter() - started

    # ------------------------------------------------------------------ construction
    def _features(self, z, centers, log_precisions):
        """Normalised RBF activations at one query (1 x N); mirrors rbf_features."""
        import casadi as ca

        logits = 0
        for j in range(self.k):
            diff = z[j] - centers[:, j]
            logits = logits - 0.5 * ca.exp(log_precisions[:, j]) * diff * diff
        logits = logits.T
        activations = ca.exp(logits - ca.mmax(logits))
        return activations / ca.sum2(activations)

    def prediction(self, lifted_scaled):
        """The regression targets (p x 1: flattened weights, then a regressed goal) of a
        lifted prediction."""
        import casadi as ca

        return ca.DM(self.target_mean) + ca.mtimes(ca.DM(self.target_basis), lifted_scaled)

    def movement(self, values, item: ConstrainedQuery):
        """Start/goal/weight block [s*w, y0, g] (d x (n+2)) of the regression targets
        ``values`` (:meth:`prediction`)."""
        import casadi as ca

        dmp = self.problem.dmp
        d, n_basis = self.problem.demos.dim, dmp.n_basis
        weights = ca.reshape(values[:d * n_basis], n_basis, d).T
        if not self.goal_regressed:
            goal = ca.DM(item.goal)
        elif self.settings.reach_task_goal:
            if item.reach is None:
                raise TdmpError("TaskNLP: reach_task_goal needs every constrained query's "
                                "reach linearisation (ConstrainedQuery.reach)")
            at, reached, jacobian = item.reach
            goal = ca.DM(reached) + ca.mtimes(ca.DM(jacobian), values[d * n_basis:] - ca.DM(at))
        else:
            goal = values[d * n_basis:]
        start = ca.DM(item.start)
        if dmp.goal_scaling:
            weights = weights * ca.repmat(goal - start, 1, n_basis)
        return ca.horzcat(weights, start, goal)

    def _raw_terms(self, item, lifted_scaled, accelerations, positions, distances) -> dict:
        """The task cost's raw terms of one constrained query (:meth:`tdmp.TaskCost.
        raw_terms`), the task-goal term at the regressed end configuration of the lifted
        prediction with ``reach_task_goal`` (:meth:`_regressed_goal_term`)."""
        terms = self.problem.task.cost.raw_terms(item.query, self.problem.times, accelerations,
                                                 positions, distances)
        if self.settings.reach_task_goal and "task_goal" in terms:
            terms["task_goal"] = self._regressed_goal_term(self.prediction(lifted_scaled),
                                                           item)
        return terms

    def _regressed_goal_term(self, values, item):
        """With ``reach_task_goal``: the task cost's task-goal term measured at the regressed
        end configuration of the regression targets ``values`` (:meth:`prediction`), before
        the reach (the movement itself ends on the target). It keeps the regression near the
        targets, where the reach's linearisation holds: the reach takes back what the
        configuration moves towards the target, so without the term nothing but imitation
        held the regressed goal there, and on a Panda fit it drifted until the exact reach
        left the joint limits by radians."""
        import casadi as ca

        d, n_basis = self.problem.demos.dim, self.problem.dmp.n_basis
        tip = ca.horzcat(*self.task_positions(values[d * n_basis:].T))
        return ca.sumsqr(tip - ca.DM(self.problem.task.cost.task_goal_for(item.query)).T)

    def _task_goal_row(self, block, item):
        """With a ``TaskCost(task_goal_tolerance=tol)`` and a regressed goal: the row
        clearance + (tol^2 - |p(T) - task_goal(q)|^2) / (2 tol) >= clearance, p(T) the goal's
        task-space position (the movement ends at its goal), as
        :func:`tdmp.task.fit_frame.verification_profile` checks it; else None."""
        import casadi as ca

        cost = self.problem.task.cost
        tolerance = cost.task_goal_tolerance
        if tolerance is None or not self.goal_regressed:
            return None
        end = ca.horzcat(*self.task_positions(block[:, -1].T))
        error = end - ca.DM(cost.task_goal_for(item.query)).T
        # a band inside the tolerance: the grid's queries between the constrained ones end
        # a little farther than these, as their clearances come a little nearer
        tolerance = TASK_GOAL_BAND * tolerance
        return self.settings.clearance + (tolerance**2 - ca.sumsqr(error)) / (2.0 * tolerance)

    def task_positions(self, joint_or_plane):
        """Task-space columns ((x, y), or (x, y, z) for a serial arm's tip) of DMP-space
        positions (rows). A serial arm's tip is its SX function (:meth:`tdmp.SerialArm.
        tip_function`) mapped over the rows: the kinematic chain written out in the MX graph
        of every query made IPOPT's Hessian of the task cost the slowest part of a Panda
        fit."""
        import casadi as ca

        space = self.problem.task.task_space
        if hasattr(space, "tip_function") and isinstance(joint_or_plane, ca.MX):
            tips = space.tip_function().map(joint_or_plane.shape[0])(joint_or_plane.T)
            return tuple(tips[c, :].T for c in range(3))
        return self.problem.task.space.forward_casadi(joint_or_plane)

    def _rollout_samples(self, item, block, position_matrix, configurations,
                         lifted_configurations: list, equalities: list):
        """What a query's rollout rows are read from: (the (T x d) matrix its rows select
        and blend, the rows' map onto it, how that map enters the graph). With lifted
        configurations (:attr:`lifts_configurations`) the matrix is the query's columns of
        ``configurations``, tied to the rollout of ``block`` by equalities (appended to
        ``equalities``; the rollout's values to ``lifted_configurations``), and the map is
        the identity's rows, sparse; otherwise the block and the rollout map."""
        import casadi as ca

        if not self._lifted(item):
            return block.T, position_matrix, lambda matrix: matrix
        n_t = position_matrix.shape[0]
        first = n_t * len(lifted_configurations)
        at_samples = configurations[:, first:first + n_t].T
        rollout = ca.mtimes(ca.DM(position_matrix), block.T)
        equalities.append(ca.vec(at_samples - rollout))
        lifted_configurations.append(ca.vec(rollout.T))
        return at_samples, np.eye(n_t), ca.sparsify

    def _build(self) -> None:
        import casadi as ca

        problem, n, k, p = self.problem, self.n, self.k, self.p
        rollout_map = problem.dmp.rollout_map(problem.times)
        position_matrix = rollout_map.matrix[0]
        end_position, end_velocity = (ca.DM(rollout_map.matrix[order][-1:])
                                      for order in (0, 1))
        arrival = self.settings.arrival
        arrival = arrival if arrival is not None and arrival.active else None
        # ||A x||^2 == ||R x||^2 for A = QR: the acceleration cost through the small
        # triangular factor instead of all T rows of the acceleration map.
        acceleration_matrix = ca.DM(np.linalg.qr(rollout_map.matrix[2], mode="r"))
        cost = problem.task.cost
        n_q = len(self.queries)

        centers = ca.MX.sym("c", n, k)
        log_precisions = ca.MX.sym("l", n, k)
        lifted = ca.MX.sym("lifted", *self.lifted_shape())
        from_data = self.settings.eta_from_data
        eta, loo_residuals = self._output_weights(centers, log_precisions)
        configurations = ca.MX.sym("configurations", *self.configurations_shape())
        self.variables = [centers, log_precisions] + ([eta] if from_data is None else []) + [
            lifted, configurations]
        x = ca.vertcat(*[ca.vec(v) for v in self.variables])
        lifted_configurations = []

        equalities, inequalities = [], []
        self.constraint_rows = []
        self.inequality_owner = []  # (query index, group index, sample index) per row
        imitation, task_cost = 0, 0
        n_train = 0
        for qi, item in enumerate(self.queries):
            features = self._features(item.z, centers, log_precisions)
            if self.settings.lift == "features":
                equalities.append(lifted[qi, :].T - features.T)
                w = ca.mtimes(lifted[qi, :], eta).T
            elif self.settings.lift == "weights":
                w = lifted[qi, :].T
                equalities.append(w - ca.mtimes(features, eta).T)
            else:
                w = ca.mtimes(features, eta).T
            block = self.movement(self.prediction(w), item)
            at_samples, sample_rows, as_matrix = self._rollout_samples(
                item, block, position_matrix, configurations, lifted_configurations,
                equalities)
            constraint_rows = problem.task.constraint_rows(item.query)
            self.constraint_rows.append(constraint_rows)
            distances = []
            if len(constraint_rows) and item.indices.size:
                sel = ca.mtimes(as_matrix(ca.DM(item.constrained_rows(sample_rows))),
                                at_samples)
                groups = constraint_rows.casadi(sel)
                # the task cost's proximity term reads the samples' distances
                distances = [row[:item.indices.size] for row in
                             groups[:constraint_rows.n_obstacles]]
                for gi, row in enumerate(groups):
                    inequalities.append(row)
                    self.inequality_owner += [(qi, gi, float(t)) for t in item.points]
            reach = self._task_goal_row(block, item)
            if reach is not None:
                inequalities.append(reach)
                self.inequality_owner.append((qi, TASK_GOAL_ROW, float(problem.times.size - 1)))
            if self.settings.beta > 0:
                def positions(indices, at_samples=at_samples, sample_rows=sample_rows,
                              as_matrix=as_matrix):
                    rows = ca.mtimes(as_matrix(ca.DM(sample_rows[indices])), at_samples)
                    return ca.horzcat(*self.task_positions(rows))

                # relative effort: what the movement accelerates beyond its reference's
                moved = block if item.reference is None else block - ca.DM(item.reference)
                accelerations = ca.mtimes(acceleration_matrix, moved.T)
                terms = self._raw_terms(item, w, accelerations, positions, distances)
                task_cost = task_cost + cost.combine(terms, self.settings.cost_scales)
                if arrival is not None:
                    # relative: the end's error and velocity beyond the reference's
                    task_cost = task_cost + ca.sumsqr(arrival.residuals(
                        ca.mtimes(end_position, moved.T).T,
                        ca.mtimes(end_velocity, moved.T).T, moved[:, -1]))
            if item.target is not None:
                if from_data is None:
                    imitation = imitation + ca.sumsqr(w - ca.DM(item.target))
                n_train += 1
        if from_data is not None:
            # eq. 14's leave-one-out predictions, as eq. 16 measures them
            imitation = ca.sumsqr(loo_residuals)
        imitation = self.settings.imitation_scale * imitation / max(n_train, 1)
        objective = (1.0 - self.settings.beta) * imitation + self.settings.beta * task_cost / n_q
        if from_data is None:
            objective = objective + self.settings.ridge * ca.sumsqr(eta) / (max(n_train, 1) * p)
        if self.settings.kernel_proximity > 0 and self.settings.kernel_anchor is not None:
            anchor_c, anchor_l = self.settings.kernel_anchor
            objective = objective + self.settings.kernel_proximity * (
                ca.sumsqr(centers - ca.DM(anchor_c)) + ca.sumsqr(log_precisions
                                                                - ca.DM(anchor_l))
                / LOG_PRECISION_PULL_RATIO)
        self._make_solver(x, objective, equalities, inequalities, lifted_configurations)

    def _make_solver(self, x, objective, equalities, inequalities,
                     lifted_configurations) -> None:
        """The NLP, its IPOPT solver and constraint bounds (equalities first), and the
        function that gives the lifted configurations of a start."""
        import casadi as ca

        g = ca.vertcat(*equalities, *inequalities)
        self.n_equalities = int(sum(e.shape[0] for e in equalities))
        self.n_inequalities = g.shape[0] - self.n_equalities
        self.nlp = {"x": x, "f": objective, "g": g}
        self._rollout_configurations = ca.Function(
            "rollout_configurations", self.variables[:-1],
            [ca.vertcat(*lifted_configurations) if lifted_configurations
             else ca.DM.zeros(0, 1)])
        self.solver = ca.nlpsol("task_nlp", "ipopt", self.nlp, ipopt_options(self.settings))
        self.lbg = np.concatenate([np.zeros(self.n_equalities),
                                   np.full(self.n_inequalities, self.settings.clearance)])
        self.ubg = np.concatenate([np.zeros(self.n_equalities),
                                   np.full(self.n_inequalities, np.inf)])

    def _output_weights(self, centers, log_precisions):
        """eta (N x r) and, where it follows from the data (eq. 18 over the kernels), the
        leave-one-out residuals of the training targets (else None); eta free otherwise: a
        variable."""
        import casadi as ca

        if self.settings.eta_from_data is None:
            return ca.MX.sym("eta", self.n, self.p), None
        z_train, targets = training_data(self.queries)
        return casadi_output_weights(ca.DM(z_train), centers, log_precisions, ca.DM(targets),
                                     self.settings.eta_from_data, self.settings.data_ridge)

    def bounds(self, centers0, log_precisions0):
        """Simple bounds (lbx, ubx); fixed kernels get equal bounds."""
        n, k, p = self.n, self.k, self.p
        if self.settings.optimise_kernels:
            lower = [np.full(n * k, CENTER_BOUNDS[0]), np.full(n * k, LOG_PRECISION_LOWER)]
            upper = [np.full(n * k, CENTER_BOUNDS[1]),
                     np.full(n * k, self.settings.max_log_precision)]
        else:
            lower = [centers0.ravel(order="F"), log_precisions0.ravel(order="F")]
            upper = list(lower)
        n_eta = n * p if self.settings.eta_from_data is None else 0
        free = np.full(n_eta + int(np.prod(self.lifted_shape()))
                       + int(np.prod(self.configurations_shape())), np.inf)
        return np.concatenate(lower + [-free]), np.concatenate(upper + [free])

    # ------------------------------------------------------------------ solving
    @property
    def lifts_configurations(self) -> bool:
        """Whether the arm's configurations are variables (a serial arm's, of the queries
        with constrained samples: module docstring)."""
        return hasattr(self.problem.task.task_space, "tip_function")

    def configurations_shape(self) -> tuple[int, int]:
        """(d, T * Q') lifted configurations, one column per sample of each of the Q'
        queries with constrained samples, or (d, 0)."""
        lifted = sum(1 for item in self.queries if self._lifted(item))
        return (self.problem.demos.dim, self.problem.times.size * lifted)

    def _lifted(self, item: ConstrainedQuery) -> bool:
        """Whether the query's configurations are variables (it has constrained samples)."""
        return self.lifts_configurations and bool(item.indices.size)

    def lifted_shape(self) -> tuple[int, int]:
        n_q = len(self.queries)
        return {"features": (n_q, self.n), "weights": (n_q, self.p), "none": (0, self.p)}[
            self.settings.lift]

    def initial_lifted(self, centers, log_precisions, eta) -> np.ndarray:
        """The lifted variables consistent with the given network (features or weights)."""
        from ..regression.rbf import rbf_features

        if self.settings.lift == "none":
            return np.empty((0, self.p))
        z = np.stack([item.z for item in self.queries])
        features = rbf_features(z, centers, np.exp(log_precisions))
        return features if self.settings.lift == "features" else features @ eta

    def solve(self, centers0, log_precisions0, eta0) -> NLPSolution:
        """Solve from the given network; raise :class:`TdmpError` unless IPOPT succeeds."""
        from_data = self.settings.eta_from_data is not None
        if from_data:
            eta0 = output_weights_from_data(self.queries, self.settings, centers0,
                                            log_precisions0)
        lifted0 = self.initial_lifted(centers0, log_precisions0, eta0)
        parts0 = (centers0, log_precisions0) + (() if from_data else (eta0,)) + (lifted0,)
        lbx, ubx = self.bounds(centers0, log_precisions0)
        x0 = np.concatenate([np.ravel(v, order="F") for v in parts0])
        x0 = np.clip(x0, lbx[:x0.size], ubx[:x0.size])
        # the lifted configurations of the start as clipped (they follow from it exactly)
        ends = np.cumsum([np.size(v) for v in parts0])[:-1]
        clipped = [part.reshape(np.shape(v), order="F")
                   for part, v in zip(np.split(x0, ends), parts0)]
        x0 = np.concatenate([x0, np.asarray(self._rollout_configurations(*clipped)).ravel()])
        started = time.perf_counter()
        with recording_interrupts() as interrupts:
            result = self.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
        interrupts.raise_if_interrupted()
        seconds = time.perf_counter() - started
        stats = self.solver.stats()
        status = stats.get("return_status", "unknown")
        info = {"status": status, "iterations": int(stats.get("iter_count", -1)),
                "seconds": seconds, "build_seconds": self.build_seconds,
                "variables": int(x0.size), "equalities": int(self.n_equalities),
                "inequalities": int(self.n_inequalities)}
        self.stats = info
        if status == "User_Requested_Stop":
            # Nothing here asks IPOPT to stop: only CasADi's own interrupt check does.
            raise KeyboardInterrupt
        if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            worst = self._worst_violation(np.asarray(result["g"]).ravel())
            raise TdmpError(f"task-oriented NLP: IPOPT failed ({status}) after "
                            f"{info['iterations']} iterations{worst}")
        x = np.asarray(result["x"]).ravel()
        n, k, p = self.n, self.k, self.p
        sizes = np.cumsum([0, n * k, n * k, 0 if from_data else n * p,
                           int(np.prod(self.lifted_shape()))])
        parts = [x[a:b] for a, b in zip(sizes[:-1], sizes[1:])]
        centers = parts[0].reshape((n, k), order="F")
        log_precisions = parts[1].reshape((n, k), order="F")
        eta = (output_weights_from_data(self.queries, self.settings, centers, log_precisions)
               if from_data else parts[2].reshape((n, p), order="F"))
        info["objective"] = float(result["f"])
        return NLPSolution(centers=centers, log_precisions=log_precisions, eta=eta,
                           lifted=parts[3].reshape(self.lifted_shape(), order="F"),
                           objective=float(result["f"]), stats=info)

    def _worst_violation(self, g: np.ndarray) -> str:
        if self.n_inequalities == 0:
            return ""
        slack = g[self.n_equalities:] - self.settings.clearance
        row = int(np.argmin(slack))
        if slack[row] >= 0:
            return ""
        qi, gi, t = self.inequality_owner[row]
        found, needed = g[self.n_equalities + row], self.settings.clearance
        where = format_point(self.queries[qi].query)
        if gi == TASK_GOAL_ROW:
            tolerance = self.problem.task.cost.task_goal_tolerance
            band = TASK_GOAL_BAND * tolerance
            error = np.sqrt(max(band**2 - 2.0 * band * (found - needed), 0.0))
            return (f"; worst constraint: query {where}, the task_goal: the movement ends "
                    f"{error:.4g} from it (the NLP asks for {band:.4g}, {TASK_GOAL_BAND:g} of "
                    f"task_goal_tolerance {tolerance:g})")
        digits = next((d for d in range(3, 10) if f"{found:.{d}g}" != f"{needed:.{d}g}"), 10)
        return (f"; worst constraint: query {where}, "
                f"{self.constraint_rows[qi].describe(gi)}, sample {t:g}, clearance "
                f"{found:.{digits}g} < {needed:.{digits}g}")
