"""One task-oriented fit (eq. 18) from LWR's start to the certificate.

:class:`TaskFit` runs :class:`tdmp.TaskOrientedRegression`'s fit for one N: the frame of
:mod:`tdmp.task.fit_frame`, the strategy's solves (:mod:`tdmp.task.strategy`) checked on the
verification grid, the certificate (:mod:`tdmp.task.certificate`) with its rounds on a
counterexample and with room for it (``certify_margin``), and the dense grid where no
certificate holds. What it finds it writes to the model as its fitted attributes; the rest
(the frame, the grid, the progress) ends with the fit. :func:`fit_over_kernel_counts` is
``parameters="kernels"``'s search over N.
"""

from __future__ import annotations

import functools
import time
import warnings

import numpy as np

from ..problem.cost import Arrival, dmp_path_length, mean_path_length, task_cost_terms
from ..problem.feasibility import check_feasible
from ..problem.goal_reach import reach_linearisation
from ..regression.rbf import RBFRegression
from ..robots.serial_arm import InverseKinematicsGoal
from ..util.choices import rounded
from ..util.grid import check_batch_memory, query_grid, verification_resolution
from ..util.progress import Progress
from ..util.validation import ClearanceWarning, TdmpError, format_point
from .fit_frame import (
    FitContext,
    FitFrame,
    between_samples,
    closest_approaches,
    smooth_directions,
    target_basis,
    verification_profile,
)
from .nlp import LOG_PRECISION_LOWER
from .nlp_settings import NLPSettings
from .strategy import TaskFitStrategy
from .summary import KERNELS_HINT, described_search

__all__ = ["CERTIFY_ROUNDS", "TaskFit", "check_grid_memory", "clearance_without_goal",
           "fit_over_kernel_counts", "grid_resolutions", "kernels_refusal_hint", "movements",
           "solve_grid_goals", "task_goal_error_on"]

#: Fits again with a counterexample of the certificate on the verification grid, at most.
CERTIFY_ROUNDS = 3


def _default_count(k: int, one_d: int, two_d: int, more: int) -> int:
    return one_d if k == 1 else two_d if k == 2 else more


def kernels_refusal_hint(problem) -> str:
    """What to do where eq. 18 over the kernels fails: its predictions are combinations
    of the demonstrations, so demonstrations within the clearance are named."""
    task = problem.task
    named = ""
    if task.has_obstacles:
        clearance = task.min_clearance(problem.demos.queries, problem.demos.trajectories)
        bad = np.flatnonzero(clearance < task.clearance)
        if bad.size:
            listed = ", ".join(str(i) for i in bad[:5]) + (" ..." if bad.size > 5 else "")
            named = (f"demonstration(s) {listed} come within the clearance "
                     f"({task.clearance:g}): refine them first (tdmp refine, eq. 19), or ")
    return (f"{KERNELS_HINT} only the kernels, every prediction a combination of the "
            f"demonstrations: {named}use parameters='weights' (the default)")


def fit_over_kernel_counts(model, report: Progress, started: float) -> None:
    """``parameters="kernels"`` without ``n_kernels``: eq. 18 minimised over N too, for
    ``model``. The ``kernel_candidates`` N of LWR's leave-one-out search with the lowest
    errors are each fitted; the verified fit with the lowest final objective is kept (ties: the
    smaller N), and ``kernel_search_`` says what each gave."""
    # a pose problem's parts are this fit's (its orientation is fitted after this), not
    # the candidate's, which was fitted on the position problem alone
    set_by_fit = {"pose_problem_", "orientation_"}
    lwr = RBFRegression(output_weights=model.output_weights).fit(model.problem_)
    loo = {n: entry.get("optimised", entry["initial"]) for n, entry in lwr.search_.items()}
    candidates = sorted(loo, key=lambda n: (rounded(loo[n]), n))[:model.kernel_candidates]
    fits, search = {}, {}
    for n in sorted(candidates):
        report.line(f"eq. 18 over the kernels with N = {n} (of {sorted(candidates)})")
        sub = type(model)(**(model.get_params() | {"n_kernels": n}))
        sub.report_to(report)
        try:
            sub.fit(model.problem_)
        except TdmpError as exc:
            search[n] = f"not kept: {str(exc).split(KERNELS_HINT)[0]}"
            continue
        objective = float(sub.rounds_[-1].get("objective", np.inf))
        search[n] = objective if sub.verified_ else f"not verified ({objective:.6g})"
        fits[n] = (not sub.verified_, rounded(objective), n, sub)
    if not fits:
        raise TdmpError(f"task-oriented regression: eq. 18 over the kernels verified for "
                        f"no N of {sorted(search)} ({described_search(search)})")
    chosen = min(fits.values(), key=lambda entry: entry[:3])[3]
    for key, value in vars(chosen).items():
        if key.endswith("_") and not key.startswith("_") and key not in set_by_fit:
            setattr(model, key, value)
    model.kernel_search_ = search
    model.fit_seconds_ = time.perf_counter() - started
    report.line(f"eq. 18 over the kernels: N = {model.n_kernels_} kept "
                f"({described_search(search)})")


def _room_would_help(found) -> bool:
    """Whether a fit with more clearance may give a certificate where this one has none: the
    budget ran out, or a narrow box stayed below the clearance between sample times (both
    with every sample clear); not where a sample came too near (that query is fitted
    again instead) or the problem cannot be certified at all."""
    return (not found.certified and found.counterexample is None
            and (found.exhausted or found.where is not None))


def movements(model, queries, targets) -> np.ndarray:
    """The rollouts (n, T, d) of ``model``'s regression ``targets`` at ``queries`` on the
    problem it is fitted on."""
    problem = model.problem_
    return problem.dmp.rollout(*model.movement_parameters(problem, queries, targets),
                               problem.times)


def check_grid_memory(problem, resolution: int, why: str = "") -> None:
    """Refuse, in one line, a verification grid whose movements would not fit the
    memory budget (before any of it is allocated): ``problem``'s movements at
    ``resolution`` queries per dimension."""
    check_batch_memory(float(resolution) ** problem.task.query_dim, problem.times.size,
                       problem.demos.dim,
                       f"task-oriented regression: the verification grid of {resolution} "
                       f"queries per dimension (verify_resolution){why}")


def grid_resolutions(model, k: int, n: int) -> tuple[int, int]:
    """``model``'s verification grid points per query dimension for a ``k``-D query and
    ``n`` kernels: (the one to fit with, the dense one).

    Dense: at least four queries per narrowest allowed kernel width. Where the certificate
    applies it checks between grid queries, so a 3-D or larger query (whose dense grid has
    tens of thousands to millions of queries) is fitted on 9 per axis, and the dense grid is
    used only if the certificate fails."""
    if model.verify_resolution:
        return model.verify_resolution, model.verify_resolution
    from .certificate import certificate_unsupported

    dense = max(verification_resolution(k),
                int(np.ceil(4 * model.max_sharpness * n ** (1.0 / k))) + 1)
    if k >= 3 and model.certify and not certificate_unsupported(model.problem_):
        return min(dense, 9), dense
    return dense, dense


def solve_grid_goals(problem, grid, report: Progress) -> None:
    """An arm's goals on the verification grid by inverse kinematics, with progress.

    The first verification needs them all, thousands of solves that take seconds and
    would show as one silent round;
    :class:`tdmp.InverseKinematicsGoal` keeps every answer, so solving them here in
    chunks changes nothing but what the user sees. Other goals are left alone (a
    user's function may keep nothing: solving it twice would cost twice).
    """
    goal = problem.task.goal
    if not report.enabled or not isinstance(goal, InverseKinematicsGoal):
        return
    chunks = np.array_split(grid, max(1, len(grid) // 50))
    with report.counter(len(grid), "goals of the verification grid (inverse "
                                   "kinematics)", "query") as counter:
        for chunk in chunks:
            problem.goals(chunk)
            counter.update(len(chunk))


def clearance_without_goal(model, grid, worst: float) -> float:
    """The verified minimum clearance: the grid check's worst value, which with a
    ``task_goal_tolerance`` also holds the task-goal rows; then the obstacles' and the
    joint limits' part alone."""
    task = model.problem_.task
    if task.cost.task_goal_tolerance is None or not np.isfinite(worst):
        return worst
    if not (task.has_obstacles or task.has_limits):
        return np.inf
    return float(task.constraint_profile(
        grid, movements(model, grid, model.predict_targets(grid))).min())


def task_goal_error_on(model, grid) -> np.ndarray | None:
    """How far ``model``'s movements of ``grid`` end from the task cost's task_goal (None
    without one)."""
    task = model.problem_.task
    if task.cost.task_goal is None or not len(grid):
        return None
    return task.task_goal_error(grid, movements(model, grid, model.predict_targets(grid)))


class TaskFit:
    """The working state of one :class:`tdmp.TaskOrientedRegression` fit for one N.

    Parameters
    ----------
    model : TaskOrientedRegression
        The estimator being fitted (its settings; it takes the fitted attributes).
    report : tdmp.util.progress.Progress
        Where the fit's progress lines go.
    started : float
        ``time.perf_counter()`` when the fit began (the progress lines' and
        ``fit_seconds_``'s clock).
    """

    def __init__(self, model, report: Progress, started: float):
        self.model = model
        self.problem = model.problem_
        self.report = report
        self.started = started

    def run(self, queries, targets) -> None:
        """LWR's start, the strategy's solves on the grid, the certificate (for one N);
        the model keeps what they found."""
        model = self.model
        report, started = self.report, self.started
        model.lwr_ = RBFRegression(n_kernels=model.n_kernels,
                                   output_weights=model.output_weights).fit(self.problem)
        frame = self.fit_frame(queries, targets)
        k = queries.shape[1]
        n = model.lwr_.n_kernels_
        bounds = self.problem.task.query_bounds
        n_colloc = (model.collocation if model.collocation is not None
                    else _default_count(k, 9, 5, 3))
        collocation = query_grid(bounds, n_colloc) if n_colloc > 0 else np.empty((0, k))
        resolution, dense = grid_resolutions(model, k, n)
        check_grid_memory(self.problem, resolution)
        grid = query_grid(bounds, resolution)
        solve_grid_goals(self.problem, grid, report)
        # no solve for a task no movement can keep (an end inside an obstacle, an enclosed
        # start): one line now, not a failure after every phase has tried
        check_feasible(self.problem, np.vstack([queries, grid]), "task-oriented regression")
        run = functools.partial(self.solve, frame, queries, targets, collocation, n=n)
        if resolution < dense and model.certify_margin > 0:
            # a coarse grid, which only the certificate makes safe: room for it from the start
            grid = self.fit_with_margin(frame, run, grid, first=False)
        else:
            # where a fit with a margin may follow, the first one's certificate has a
            # quarter of the budget: a model that needs more is one too tight to show
            quarter = max(1, model.certify_boxes // 4) if model.certify_margin > 0 else None
            grid = self.fit_and_certify(functools.partial(run, boxes=quarter), grid)
            if model.certify_margin > 0 and _room_would_help(model.certificate_):
                grid = self.fit_with_margin(frame, run, grid)
        if not model.certificate_.certified and resolution < dense:
            # The grid was coarse because the certificate was to check between its queries;
            # without one, the fit is checked as it would have been: on the dense grid.
            check_grid_memory(self.problem, dense, f" (no clearance certificate: "
                                                   f"{model.certificate_.reason})")
            grid = query_grid(bounds, dense)
            report.line(f"no certificate: checking on the dense grid of {len(grid)} queries "
                        f"instead")
            solve_grid_goals(self.problem, grid, report)
            self.solve(frame, queries, targets, collocation, grid, n)
        model.task_goal_error_ = task_goal_error_on(model, model.verification_grid_)
        model.fit_seconds_ = time.perf_counter() - started
        where = model.certificate_.where
        if where is not None and not model.certificate_.certified:
            warnings.warn(f"task-oriented regression: every grid query keeps the clearance at "
                          f"its samples, but near query {format_point(where)} only less is "
                          f"certain between sample times ({model.certificate_.reason}); "
                          f"sample the movement more densely", ClearanceWarning, stacklevel=3)

    def fit_and_certify(self, run, grid) -> np.ndarray:
        """The fit on ``grid`` and its certificate; where the certificate finds a query the
        grid missed whose movement comes too near at a sample, that query joins the grid
        and the fit runs again (from its own start: nothing of a solve carries over), at
        most ``CERTIFY_ROUNDS`` times. Returns the grid."""
        report = self.report
        model = self.model
        bounds = self.problem.task.query_bounds
        for attempt in range(CERTIFY_ROUNDS + 1):
            run(grid=grid)
            found = model.certificate_
            if found.certified or found.counterexample is None or attempt == CERTIFY_ROUNDS:
                break
            report.line(f"the certificate found {found.reason}; fitting again with it on "
                        f"the verification grid")
            extra = np.clip(found.counterexample, bounds[:, 0], bounds[:, 1])[None]
            solve_grid_goals(self.problem, extra, report)
            grid = np.vstack([grid, extra])
        return grid

    def fit_with_margin(self, frame, run, grid, *, first: bool = True) -> np.ndarray:
        """The fit with ``certify_margin`` more clearance on the grid and in the constraints
        (room for the certificate, see the parameter). After a ``first`` fit, that one
        stands if this one does not certify either."""
        from .certificate import ClearanceCertificate

        model, report = self.model, self.report
        kept = ({key: value for key, value in vars(model).items()
                 if key.endswith("_") and not key.startswith("_")} if first else None)
        margin = model.certify_margin * frame.length
        why = ("no certificate within its budget" if model.certificate_.exhausted else
               "between sample times less than the clearance is certain") if first else ""
        report.line((f"{why}: fitting again" if first else "fitting")
                    + f" with {margin:.3g} more clearance on the grid, room for the "
                      f"certificate")
        plain = (frame.clearance, frame.grid_clearance)
        frame.clearance, frame.grid_clearance = plain[0] + margin, plain[1] + margin
        try:
            grid_used = self.fit_and_certify(run, grid)
        except TdmpError as exc:
            # not verified with the margin
            report.line(f"with the margin: {exc}")
            model.certificate_ = ClearanceCertificate(
                False, -np.inf, self.problem.task.clearance,
                reason=f"the fit with room for the certificate was not verified ({exc})")
            grid_used = grid
        finally:
            frame.clearance, frame.grid_clearance = plain
        if model.certificate_.certified or kept is None:
            return grid_used
        report.line("not certified with the margin either: the first fit stands")
        vars(model).update(kept)
        return grid

    def solve(self, frame, queries, targets, collocation, grid, n, boxes=None):
        """One run of the fit's strategy on ``grid``; the model takes its network, is
        checked (raising if unverified and ``require_verified``) and certified."""
        report, started = self.report, self.started
        model = self.model
        items = self.initial_items(frame, queries, targets, collocation)
        report.line(f"{len(queries)} demonstrations; LWR's start with N = {n} kernels, "
                    f"{len(items)} constrained queries, {len(grid)} verification queries, "
                    f"{time.perf_counter() - started:.1f} s")
        context = FitContext(problem=self.problem, n_train=len(queries), n_kernels=n,
                             mean=frame.mean, basis=frame.basis, length=frame.length,
                             settings=self.nlp_settings(frame), initial=frame.initial,
                             items=items, grid=grid,
                             verify=functools.partial(self.verify_network, frame, grid),
                             add_violations=functools.partial(self.add_violations, frame,
                                                              grid),
                             grid_clearance=frame.grid_clearance)
        strategy = TaskFitStrategy(context, optimise_kernels=model.optimise_kernels,
                                   feasibility_rounds=model.fixed_rounds,
                                   max_rounds=model.max_rounds, steps=model.steps,
                                   progress=report)
        outcome = strategy.run()
        model.rounds_ = strategy.rounds
        model.phases_ = strategy.phases
        if outcome.solution is not None:
            # The returned network (its grid check is outcome.grid_profile already).
            self.use_network(frame, *outcome.solution)
        elif not frame.checked:
            # No step produced a network at all (IPOPT failed at its first solve in every
            # step that ran): nothing to return, verified or not.
            raise TdmpError(f"task-oriented regression: no solve succeeded. Tried: "
                            f"{strategy.summary_of_attempts()}")
        # Otherwise the last network checked on the grid stays (an unverified model).
        model.kernels_optimised_ = outcome.kernels == "free"
        model.verified_ = outcome.verified
        model.verified_min_clearance_ = clearance_without_goal(model, grid, outcome.worst)
        model.grid_margin_ = frame.grid_clearance - self.problem.task.clearance
        model.queries_ = queries
        model.targets_ = targets
        model.verification_grid_ = grid
        model.collocation_queries_ = np.array(
            [it.query for it in outcome.items[len(queries):]]).reshape(-1, queries.shape[1])
        if not outcome.verified and model.require_verified:
            self.raise_unverified(outcome, grid, strategy)
        self.certify(model.certify_boxes if boxes is None else boxes)

    def certify(self, boxes: int) -> None:
        """The clearance certificate of the fitted network (:mod:`tdmp.task.certificate`):
        ``certificate_``, and ``certified_clearance_`` where it holds."""
        from .certificate import ClearanceCertificate, certify_clearance

        model, report = self.model, self.report
        required = self.problem.task.clearance
        if not model.certify:
            found = ClearanceCertificate(False, -np.inf, required,
                                         reason="not asked for (certify=False)")
        elif not model.verified_:
            found = ClearanceCertificate(False, -np.inf, required,
                                         reason="the grid check failed already")
        else:
            found = certify_clearance(model, max_boxes=boxes,
                                      seconds=model.certify_seconds)
        model.certificate_ = found
        model.certified_clearance_ = found.bound if found.certified else None
        report.line(found.describe())

    def fit_frame(self, queries, targets) -> FitFrame:
        """What every phase of this fit shares: the query normalisation, the weight basis,
        LWR's start in those coordinates, the cost scales and the clearance bands."""
        model = self.model
        problem = self.problem
        task = problem.task
        m, k = queries.shape
        bounds = task.query_bounds
        offset, scale = bounds[:, 0], bounds[:, 1] - bounds[:, 0]
        mean = targets.mean(axis=0)
        basis = target_basis(targets, mean, model.weight_basis, lambda: smooth_directions(
            problem, model.smooth_directions, targets.shape[1]))
        model.weight_basis_rank_ = basis.shape[1]
        demos = problem.demos.trajectories
        length = mean_path_length(task.to_task_space(demos))
        model.cost_scales_ = task.cost.scales(
            task_cost_terms(problem, queries, model.demo_weights_, demos[:, 0], demos[:, -1]),
            length)
        n = model.lwr_.n_kernels_
        # No kernel sharper than max_sharpness x LWR's initial resolution (width 1 / N^(1/k) of
        # the domain): a smooth model cannot hide a collision between verification queries.
        # With nothing to collide with, LWR's own kernels stand (they imitate best).
        max_log_precision = 2.0 * np.log(model.max_sharpness * n ** (1.0 / k))
        if not (task.has_obstacles or task.has_limits):
            max_log_precision = max(max_log_precision, float(np.max(np.log(
                model.lwr_.precisions_ * scale**2))))
        frame = FitFrame(task=task, offset=offset, scale=scale, mean=mean, basis=basis,
                         length=length, clearance=task.clearance + model.safety_margin * length,
                         band=model.constraint_band * length,
                         max_log_precision=max_log_precision,
                         grid_clearance=task.clearance)
        initial_logp = np.clip(np.log(model.lwr_.precisions_ * scale**2), LOG_PRECISION_LOWER,
                               max_log_precision)
        frame.initial = (frame.normalise(model.lwr_.centers_), initial_logp,
                         frame.coordinates(model.lwr_.output_weights_))
        if model.effort == "relative":
            frame.reference = self.reference_block
        if model.reaches_task_goal(problem):
            frame.reach = functools.partial(self.reach_at, frame)
        # ||W - W_demo||^2 in coordinates, over the demonstrations' total variance: the
        # imitation term in the same "fraction of the spread" units as the LOO error.
        spread = max(float(np.sum((targets - mean) ** 2)) / m, 1e-300)
        frame.imitation_scale = float(np.sum(basis**2, axis=0).mean()) / spread
        return frame

    def reach_at(self, frame: FitFrame, query) -> tuple:
        """The reach onto ``task_goal(query)`` linearised at the regressed end configuration
        there (:func:`tdmp.problem.goal_reach.reach_linearisation`), for the NLP: LWR's
        before the fit's first network, the current network's after it."""
        model = self.model
        query = np.asarray(query, dtype=float)
        source = model if frame.checked else model.lwr_
        goal = model.split_targets(source.predict_targets(query[None]))[1][0]
        task = self.problem.task
        reached, jacobian = reach_linearisation(task.task_space, goal,
                                                task.cost.task_goal_for(query))
        return goal, reached, jacobian

    def reference_block(self, query) -> np.ndarray:
        """LWR's movement block [s * w, y0, g] (d, n_basis + 2) at ``query``: what relative
        effort measures accelerations against (its regression weights, as the NLP's)."""
        model = self.model
        query = np.asarray(query, dtype=float)[None]
        weights, goals = model.split_targets(model.lwr_.predict_targets(query))
        if goals is None:
            goals = self.problem.goals(query)
        elif model.reaches_task_goal(self.problem):
            # the movement the fit's own would be at LWR's start: it ends at the target
            goals = self.problem.task.reached_goals(query, goals)
        goal = goals[0]
        start = self.problem.starts(query)[0]
        weights = weights[0]
        if self.problem.dmp.goal_scaling:
            weights = weights * (goal - start)[:, None]
        return np.hstack([weights, start[:, None], goal[:, None]])

    def initial_items(self, frame: FitFrame, queries, targets, collocation) -> list:
        """The training and collocation queries, constrained at the closest approaches of
        LWR's movements (and every ``constraint_stride``-th sample)."""
        model = self.model
        m = len(queries)
        all_queries = np.vstack([queries, collocation])
        predicted = model.lwr_.predict_targets(all_queries)
        task = frame.task
        # Obstacles or joint limits: the rows of tdmp.problem.constraints, checked on the grid.
        if task.has_obstacles or task.has_limits:
            profile, where = verification_profile(task, all_queries,
                                                  movements(model, all_queries, predicted))
            times = self.problem.times
            regular = (np.arange(0, times.size, model.constraint_stride)
                       if model.constraint_stride else np.empty(0, dtype=int))
            indices = [np.union1d(regular, closest_approaches(row, frame.near)).astype(int)
                       for row in profile]
        else:
            indices = [np.empty(0, dtype=int)] * len(all_queries)
            where = [None] * len(all_queries)
        items = [frame.constrained(q, w, idx, at) for q, w, idx, at in
                 zip(queries, frame.coordinates(targets), indices[:m], where[:m])]
        return items + [frame.constrained(q, None, idx, at)
                        for q, idx, at in zip(collocation, indices[m:], where[m:])]

    def nlp_settings(self, frame: FitFrame) -> NLPSettings:
        model = self.model
        problem = self.problem
        times = problem.times
        arrival = Arrival(model.end_weight, model.end_velocity_weight,
                          length=dmp_path_length(problem), duration=float(times[-1] - times[0]))
        return NLPSettings(beta=model.beta, cost_scales=model.cost_scales_,
                           clearance=frame.clearance, arrival=arrival, lift=model.lift,
                           kernel_anchor=frame.initial[:2],
                           kernel_proximity=model.kernel_proximity,
                           max_log_precision=frame.max_log_precision,
                           imitation_scale=frame.imitation_scale,
                           max_iterations=model.max_iterations,
                           eta_from_data=(model.output_weights if model.parameters == "kernels"
                                          else None),
                           data_ridge=model.lwr_.ridge,
                           reach_task_goal=model.reaches_task_goal(problem))

    def use_network(self, frame: FitFrame, centers, log_precisions, eta) -> None:
        """The model's network from the NLP's variables (normalised queries, coordinates
        of the weight basis)."""
        model = self.model
        model.centers_ = frame.offset + centers * frame.scale
        model.precisions_ = np.exp(log_precisions) / frame.scale**2
        model.output_weights_ = frame.mean + eta @ frame.basis.T
        model.n_kernels_ = centers.shape[0]

    def verify_network(self, frame: FitFrame, grid, centers, log_precisions, eta):
        """The grid's clearance profile (G, T) of this network, which becomes the current."""
        model = self.model
        self.use_network(frame, centers, log_precisions, eta)
        frame.checked = True
        task = frame.task
        reach = task.cost.task_goal_tolerance is not None
        if not (task.has_obstacles or task.has_limits or reach):
            return np.full((len(grid), 1), np.inf)
        return verification_profile(task, grid,
                                    movements(model, grid, model.predict_targets(grid)))[0]

    def raise_unverified(self, outcome, grid, strategy) -> None:
        model = self.model
        clearance = self.problem.task.clearance
        if outcome.grid_profile is not None:
            bad = grid[int(np.argmin(outcome.grid_profile.min(axis=1)))]
            where = (f"the movement for query {format_point(bad)} still comes within "
                     f"{outcome.worst:.3g} of an obstacle (clearance {clearance:g})")
            task = self.problem.task
            tolerance = task.cost.task_goal_tolerance
            if tolerance is not None:
                error = float(task_goal_error_on(model, bad[None])[0])
                if error > tolerance:
                    where = (f"the movement for query {format_point(bad)} still ends "
                             f"{error:.3g} from its task_goal (task_goal_tolerance "
                             f"{tolerance:g})")
        else:
            where = "no solve succeeded"
        reach = (", or end_configuration='regressed' (the end configuration is then the "
                 "fit's to move, away from the obstacles too, and the hand ends near its "
                 "target, not on it)" if model.reaches_task_goal(self.problem) else "")
        raise TdmpError(f"task-oriented regression: not verified, {where}. Tried: "
                        f"{strategy.summary_of_attempts()}. Try more kernels "
                        f"(n_kernels), larger max_rounds/fixed_rounds, or a smaller "
                        f"clearance{reach}")

    def add_violations(self, frame: FitFrame, grid, items, grid_profile):
        """New constraint points and collocation queries where the grid check failed."""
        model = self.model
        task = frame.task
        near = frame.near
        lifted = np.stack([it.query for it in items])
        profile, where = verification_profile(task, lifted, movements(
            model, lifted, model.predict_targets(lifted)))
        for item, row, at in zip(items, profile, where):
            found = closest_approaches(row, near)
            item.indices = np.union1d(item.indices, found).astype(int)
            item.between = np.union1d(item.between, between_samples(found, at))
            if frame.reach is not None:
                # linearised anew at this network: the next solve's model of the reach is
                # then off by the second order of its own step only, not of its distance
                # from LWR
                item.reach = frame.reach(item.query)
        worst_per_query = grid_profile.min(axis=1)
        order = np.argsort(worst_per_query)
        chosen = []
        for g in order:
            if (worst_per_query[g] >= frame.grid_clearance
                    or len(chosen) >= model.max_new_queries):
                break
            if np.any(np.all(np.isclose(lifted, grid[g]), axis=1)):
                continue
            chosen.append(g)
        if chosen:
            new = grid[chosen]
            _, where = verification_profile(task, new, movements(
                model, new, model.predict_targets(new)))
            for g, at in zip(chosen, where):
                items.append(frame.constrained(grid[g], None,
                                               closest_approaches(grid_profile[g], near), at))
        return items
