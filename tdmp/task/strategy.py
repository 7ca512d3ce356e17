"""How the task-oriented fit (eq. 18) is solved: feasibility first, kernels only where needed.

:class:`TaskFitStrategy` runs named phases and records each in ``phases``:

``sides``
    Demonstrations that stay clear of an obstacle but pass it different ways (neighbours
    whose blend runs through it, :mod:`tdmp.problem.passing`, in any dimension): no single
    continuous model over a connected query domain can keep every movement clear and imitate
    both groups (a path cannot jump from one side to the other without crossing), so the fit
    stops at once and names the sides (use model switching).
``feasibility``
    LWR's kernels fixed (:class:`tdmp.task.fixed_kernel_scp.FixedKernelSCP`). Then the predictions
    are linear in the output weights and the rollouts affine in them, so eq. 18 becomes a sequence
    of small dense convex QPs (quadprog): Gauss-Newton on the task-cost residuals
    (:meth:`tdmp.TaskCost.residuals`, linearised by
    :class:`tdmp.refine.linearisation.Linearisation`, the refinement's own model), the imitation
    term exactly, and the obstacle-distance constraints linearised at each constrained query's
    closest approaches, inside a trust region. Samples inside an obstacle are pushed towards the
    side the clear demonstrations take. A QP that is inconsistent inside the trust region is solved
    *elastically* instead (a slack per row, least total violation first by an LP in HiGHS, then the
    objective), so a step exists even from LWR's colliding start. Steps are accepted on the exact
    merit (objective plus penalty times violation). The signed distance of a circle or an ellipse is
    convex in the position, so on planar tasks a linearised row of a sample outside the obstacle is
    a conservative restriction. After each SCP the dense verification grid is checked; violating
    queries become constrained queries and the SCP continues from where it stopped; once the grid is
    clean, one tighter SCP polishes the model (kept only if the grid stays clean). The phase ends
    early when the grid's worst clearance stops improving for ``_STALL_ROUNDS`` rounds.
``feasibility, weak arrival``
    If that did not verify and the fit has an arrival term (:class:`tdmp.problem.cost.Arrival`),
    the same phase once more from LWR's start with :data:`ARRIVAL_RETRY_FACTOR` of its
    weights: a strong arrival term can keep the fixed kernels from any feasible model. Not
    with ``optimise_kernels=False`` (model switching's EM fits: bounded time).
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
    eta following from the data (:attr:`tdmp.task.nlp_settings.NLPSettings.eta_from_data`), from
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

from ..problem.passing import demonstration_sides, passing_graph
from ..util.progress import Progress
from ..util.validation import TdmpError
from .fit_frame import FitContext
from .fixed_kernel_scp import SCP_TOLERANCE, FixedKernelSCP
from .nlp import TaskNLP

__all__ = ["TASK_FIT_STEPS", "TaskFitStrategy"]

#: The optional steps of the fit, in the order they run (``TaskOrientedRegression(steps=...)``
#: names the ones to run): the side check (and the side that samples inside an obstacle are
#: pushed to), the fixed-kernel feasibility phase, its retry with a weak arrival term, IPOPT
#: with free kernels from the feasibility phase's model, and IPOPT from LWR's start.
TASK_FIT_STEPS = ("sides", "feasibility", "weak-arrival", "free", "restart")
#: The steps that solve: at least one must run.
SOLVING_STEPS = ("feasibility", "free", "restart")

#: Fixed-kernel rounds without progress of the grid's worst clearance before IPOPT takes over.
_STALL_ROUNDS = 3
#: The arrival term's weights, relative to the fit's, in the second feasibility phase
#: (after the first did not verify): feasibility first, landing second.
ARRIVAL_RETRY_FACTOR = 0.01
#: The SCP stops when the merit changes by less than this fraction: loosely in the
#: verification rounds (only feasibility matters until the grid is clean), tightly in the
#: final polish (:data:`tdmp.task.fixed_kernel_scp.SCP_TOLERANCE`).
_ROUND_TOLERANCE = 1e-3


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


class TaskFitStrategy:
    """Runs the phases of the task-oriented fit (see the module docstring).

    Parameters
    ----------
    context : FitContext
    optimise_kernels : {"auto", True, False}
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

    def __init__(self, context: FitContext, *, optimise_kernels, feasibility_rounds: int,
                 max_rounds: int, steps: tuple = TASK_FIT_STEPS,
                 progress: Progress | None = None):
        self.context = context
        self.progress = progress if progress is not None else Progress(False, "task fit")
        self.steps = tuple(steps)
        self.optimise_kernels = optimise_kernels
        self.feasibility_rounds = feasibility_rounds
        self.max_rounds = max_rounds
        self.phases: list[dict] = []
        self.rounds: list[dict] = []
        self.sides: dict[int, str] = {}

    # ------------------------------------------------------------------ phases
    def check_sides(self) -> None:
        """Phase ``sides``: refuse at once when the demonstrations pass an obstacle different
        ways (:func:`tdmp.problem.passing.passing_graph`: neighbours whose blend runs through it, in
        any dimension and for an arm); demonstrations closer than the clearance are not counted. In
        the plane, the side most demonstrations take is kept for pushing samples inside an obstacle
        out (:func:`tdmp.problem.passing.demonstration_sides`)."""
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
                    eta, SCP_TOLERANCE, f"{name}, polish")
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
                          dataclasses.replace(context.settings, optimise_kernels=free))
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

        ``optimise_kernels="auto"`` returns the fixed-kernel model when it verifies;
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
        if self.optimise_kernels is False or (outcome is not None and outcome.verified and
                                              self.optimise_kernels == "auto"):
            return outcome
        if "free" in self.steps:
            start = (outcome.solution if outcome is not None and outcome.solution is not None
                     else context.initial)
            items = outcome.items if outcome is not None else context.items
            free_rounds = self.max_rounds if self.optimise_kernels is True else max(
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
        be freed (``optimise_kernels`` is not False)."""
        context = self.context
        if context.problem.task.goal is None:
            return self.ipopt("fixed", context.items, context.initial, False,
                              self.max_rounds if self.optimise_kernels is False
                              else self.feasibility_rounds)
        outcome = self.feasibility(context.items)
        if (not outcome.verified and context.settings.arrival.active
                and self.optimise_kernels is not False and "weak-arrival" in self.steps):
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
