"""Task-oriented regression (eq. 18), checked on a dense grid of queries and certified by a
branch-and-bound bound over the whole query box where the certificate applies.

:class:`TaskOrientedRegression` starts from RBF-LWR (which also chooses N by leave-one-out),
then solves the NLP of :mod:`tdmp.task.nlp` over centers, spreads and output weights with
obstacle constraints along the rollouts of the training queries and of collocation queries
spread over ``query_bounds``. After each solve it checks the movements of a dense grid of
queries over the whole domain along their whole length (the straight segments between samples
too, :meth:`tdmp.Task.constraint_profile`); violating queries become new collocation queries
(and violating samples of constrained queries new constraint points, the point of a segment
where it dipped included), and the NLP is solved again, until the grid is clean or
``max_rounds`` is reached. The grid check samples the query domain, not time. Then
:mod:`tdmp.task.certificate` bounds the clearance from below over the whole query box and in
continuous time: ``certified_clearance_`` where that bound holds, and ``certificate_.reason``
says why not where it does not (an arm, query functions without a declared bound, a bound that
stays below the clearance).

Deviations from the paper, on purpose and each optional: by default eq. 18 is minimised over
the output weights with LWR's kernels fixed (``parameters="kernels"`` minimises it over the
kernels, eta following from the data, as the paper writes theta), and its imitation part is
measured on the model's own predictions at the training queries, not their leave-one-out
estimates (leave-one-out already chose N in the LWR step; ``parameters="kernels"`` measures
leave-one-out). docs/equations.md lists every deviation with its measurement.
"""

from __future__ import annotations

import functools
import time
import warnings
from dataclasses import dataclass

import numpy as np

from ..problem.cost import (
    FIT_END_VELOCITY_WEIGHT,
    FIT_END_WEIGHT,
    Arrival,
    dmp_path_length,
    mean_path_length,
    task_cost_terms,
)
from ..problem.feasibility import check_feasible
from ..problem.goal_reach import reach_linearisation
from ..regression.rbf import OUTPUT_WEIGHTS, RBFNetwork, RBFRegression, most_kernels
from ..robots.serial_arm import InverseKinematicsGoal
from ..util.choices import rounded
from ..util.grid import check_batch_memory, query_grid, verification_resolution
from ..util.progress import Progress
from ..util.validation import (
    ClearanceWarning,
    TdmpError,
    as_float_array,
    check_choice,
    check_flag,
    check_fraction,
    check_positive,
    check_steps,
    format_point,
)
from .constrained_query import ConstrainedQuery
from .nlp import LIFT_MODES, LOG_PRECISION_LOWER, NLPSettings, NLPSolution
from .strategy import SOLVING_STEPS, TASK_FIT_STEPS, FitContext, TaskFitStrategy

__all__ = ["TaskOrientedRegression", "closest_approaches", "verification_profile"]

#: Smallest singular value of the demonstrations' weights (relative to the largest) whose
#: direction joins the NLP's weight basis (see TaskOrientedRegression._target_basis).
_BASIS_CUTOFF = 1e-6


def _checked_steps(steps, optimize_kernels) -> tuple:
    """``steps`` as a tuple of known step names, in the order they run (``optimize_kernels``
    already checked)."""
    steps = check_steps(steps, TASK_FIT_STEPS, "TaskOrientedRegression steps")
    if not any(step in SOLVING_STEPS for step in steps):
        raise TdmpError(f"TaskOrientedRegression steps: needs at least one of "
                        f"{', '.join(SOLVING_STEPS)}, got {steps!r}")
    if optimize_kernels is False and "feasibility" not in steps:
        raise TdmpError("TaskOrientedRegression steps: optimize_kernels=False runs only the "
                        "feasibility step, which steps leaves out")
    return tuple(step for step in TASK_FIT_STEPS if step in steps)


def _optional_count(value, name: str) -> int | None:
    """None, or a positive integer setting of TaskOrientedRegression."""
    return None if value is None else check_positive(value, f"TaskOrientedRegression {name}",
                                                     integer=True)


def closest_approaches(profile: np.ndarray, threshold: float, width: int = 2) -> np.ndarray:
    """Samples around each local minimum of a clearance profile that lies below ``threshold``.

    Constraining these few points (and ``width`` neighbours on either side) instead of every
    sample keeps the NLP small; the verification pass adds any point the optimiser then
    pushes below the clearance.
    """
    n = profile.size
    interior = np.ones(n, dtype=bool)
    interior[1:] &= profile[1:] <= profile[:-1]
    interior[:-1] &= profile[:-1] <= profile[1:]
    minima = np.flatnonzero(interior & (profile < threshold))
    if minima.size == 0:
        return minima
    around = (minima[:, None] + np.arange(-width, width + 1)[None, :]).ravel()
    return np.unique(np.clip(around, 0, n - 1))


@dataclass
class _FitFrame:
    """One fit's fixed frame: predictions are ``mean + coordinates @ basis.T``, queries are
    normalised by ``offset`` and ``scale``, constraints hold ``clearance`` (the task's plus the
    safety margin) and closest approaches within ``near`` are constrained."""

    task: object
    offset: np.ndarray
    scale: np.ndarray
    mean: np.ndarray
    basis: np.ndarray
    length: float
    clearance: float
    band: float
    max_log_precision: float
    #: What the grid check requires (the task's clearance, or more: room for the certificate).
    grid_clearance: float = 0.0
    initial: tuple = ()
    imitation_scale: float = 1.0
    #: Whether a network was set and checked on the grid in this fit.
    checked: bool = False
    #: query -> the reference movement block (d, n_basis + 2) of relative effort, or None.
    reference: object = None
    #: query -> the reach's linearisation (:attr:`ConstrainedQuery.reach`), or None.
    reach: object = None

    @property
    def near(self) -> float:
        return self.clearance + self.band

    def normalise(self, q) -> np.ndarray:
        return (np.asarray(q) - self.offset) / self.scale

    def coordinates(self, values) -> np.ndarray:
        return np.linalg.lstsq(self.basis, (np.atleast_2d(values) - self.mean).T,
                               rcond=None)[0].T

    def constrained(self, query, target, indices, where=None) -> ConstrainedQuery:
        """A constrained query at samples ``indices``, and at the points between samples
        where the movement was least near them (``where``: the profile's positions, T)."""
        indices = np.asarray(indices, dtype=int)
        query = np.asarray(query, dtype=float)
        return ConstrainedQuery(query=query, z=self.normalise(query),
                                indices=indices, start=self.task.start_for(query),
                                goal=self.task.goal_for(query), target=target,
                                between=_between(indices, where),
                                reference=None if self.reference is None
                                else self.reference(query),
                                reach=None if self.reach is None else self.reach(query))


def _between(indices: np.ndarray, where) -> np.ndarray:
    """The positions ``where[indices]`` that lie between samples (a dip of the path)."""
    if where is None or not indices.size:
        return np.zeros(0)
    found = np.asarray(where)[indices]
    return np.unique(found[found != indices])


def verification_profile(task, queries, rollouts) -> tuple[np.ndarray, np.ndarray]:
    """What the task fit verifies per sample (n, T) of rollouts, and where each value is
    attained (fractional sample positions, :meth:`tdmp.Task.constraint_points`).

    The constraint profile (:meth:`tdmp.Task.constraint_profile`: the clearance between
    samples too, the joint limits), and with a ``TaskCost(task_goal_tolerance=tol)`` at the
    last sample also clearance + (tol^2 - e^2) / (2 tol), e the distance of the task-space
    end from ``task_goal(q)``: below the clearance exactly where the movement ends farther
    than the tolerance from its target (as a joint limit enters the profile), and about
    clearance + tol - e near the tolerance. The NLP's task-goal rows are the same value.
    """
    profile, where = task.constraint_points(queries, rollouts)
    tolerance = task.cost.task_goal_tolerance
    if tolerance is None:
        return profile, where
    slack = task.clearance + (tolerance**2 - task.task_goal_error(queries, rollouts)**2) / (
        2.0 * tolerance)
    profile, where = np.array(profile, dtype=float), np.array(where, dtype=float)
    last = slack < profile[:, -1]
    profile[last, -1] = slack[last]
    where[last, -1] = profile.shape[1] - 1
    return profile, where


#: Fits again with a counterexample of the certificate on the verification grid, at most.
CERTIFY_ROUNDS = 3
#: How the task cost's acceleration term is measured (``TaskOrientedRegression(effort=)``).
EFFORTS = ("relative", "absolute")
#: What eq. 18 is minimised over (``TaskOrientedRegression(parameters=)``).
PARAMETERS = ("weights", "kernels")
#: Where an arm's regressed end configuration goes (``TaskOrientedRegression(
#: end_configuration=)``): onto ``task_goal(q)``, or where the regression puts it.
END_CONFIGURATIONS = ("reach", "regressed")
#: Where the advice on a failed ``parameters="kernels"`` fit begins in its message.
KERNELS_HINT = "; eq. 18 over the kernels moves"


def _described_search(search: dict) -> str:
    """``kernel_search_`` in a few words: each N's final objective, or why it was not kept."""
    return ", ".join(f"N = {n}: {_short_reason(v)}" if isinstance(v, str) else
                     f"N = {n}: {v:.4g}" for n, v in search.items())


def _short_reason(found) -> str:
    """A candidate N's outcome in a few words: IPOPT's status, or why it was not kept."""
    import re

    text = str(found)
    status = re.search(r"IPOPT failed \((\w+)\)", text)
    if status:
        return f"IPOPT {status.group(1)}"
    return text if len(text) <= 80 else text[:77] + "..."


class TaskOrientedRegression(RBFNetwork):
    """RBF network fitted by eq. 18: imitation plus task cost, under obstacle constraints.

    Parameters
    ----------
    n_kernels : int, optional
        N. Default: chosen by RBF-LWR's leave-one-out search.
    beta : float
        Weight of the task cost R in [0, 1); alpha = 1 - beta weights imitation.
    optimize_kernels : {"auto", True, False}
        How the fit is solved (phases of :class:`tdmp.task.strategy.TaskFitStrategy`).
        ``"auto"`` (default): LWR's kernels fixed, eq. 18 as a sequence of convex QPs over
        the output weights (feasibility first); IPOPT frees the centers and spreads only if
        that model does not verify within ``fixed_rounds`` rounds, starting from it (at most
        ``max_rounds // 2`` solves), then once more with everything free from LWR's start.
        ``True``: always the IPOPT phase over every parameter (from the fixed-kernel model).
        ``False``: fixed kernels only. ``kernels_optimized_`` records what the returned
        model used, ``phases_`` the phases, ``rounds_`` every solve.
    fixed_rounds : int
        Verification rounds with fixed kernels (each a converged sequence of QPs) before
        ``"auto"`` frees the kernels.
    collocation : int, optional
        Collocation queries per query dimension, on a regular grid over ``query_bounds``
        (default: 9 for 1-D queries, 5 for 2-D, 3 beyond).
    verify_resolution : int, optional
        Verification grid points per query dimension (default: 201 for 1-D, 41 for 2-D,
        12 beyond, raised to four per narrowest allowed kernel width; 9 for a query of 3-D
        or more where the certificate applies, see ``certify_margin``).
    max_rounds : int
        Solve-verify rounds before giving up.
    max_new_queries : int
        Violating grid queries added as collocation queries per round (the worst first).
    constraint_stride : int, optional
        Also constrain every ``constraint_stride``-th sample (default: none). The samples
        around each closest approach to an obstacle within ``constraint_band`` are always
        constrained, and the verification adds the closest approaches it finds violated.
    constraint_band : float
        As a fraction of the mean task-space path length.
    safety_margin : float
        Extra clearance required in the NLP, as a fraction of the mean path length, so that
        IPOPT's constraint tolerance never eats into the task's clearance.
    require_verified : bool
        Raise if the grid is still violated after ``max_rounds`` (default); otherwise return
        the model with ``verified_ = False``.
    max_iterations : int
        IPOPT iteration limit per solve.
    kernel_proximity : float
        Weight of a pull of the centers and log-precisions (normalised) towards LWR's: a
        trust region that keeps the non-convex kernel placement from wandering where the
        objective is flat (it cut IPOPT's iterations several-fold in tests).
    lift : {"weights", "features", "none"}
        What the NLP lifts into variables per constrained query (see :mod:`tdmp.task.nlp`).
    weight_basis : {"demos+smooth", "demos", "full"} or int
        The space predictions may move in. ``"demos"``: the affine span of the training
        targets (their mean plus every principal direction of their spread, down to 1e-6 of
        the largest: finer ones are rounding noise and would turn with the last bits of the
        data): the model class of KR and LWR, whose predictions are combinations of
        demonstrations, so nothing those methods can express is lost, and the NLP shrinks
        from p = d * n_basis to at most M - 1 coordinates per prediction.
        ``"demos+smooth"`` (default) adds, per DMP dimension, the ``smooth_directions``
        weight directions that bend the path the most for the least acceleration, so the
        task cost can move movements away from obstacles where no demonstration shows how.
        ``"full"``: every weight free (slowest). An int r:
        the r leading principal directions of the demonstrations only.
    smooth_directions : int
        Smooth directions per DMP dimension for ``"demos+smooth"``.
    max_sharpness : float
        No kernel may be narrower than 1 / (max_sharpness * N^(1/k)) of the query domain
        (LWR's initial kernels are max_sharpness times wider). Without this bound the NLP can
        switch sharply between two verification queries and cross an obstacle in between;
        the verification grid is made fine enough (four queries per narrowest width).
    effort : {"relative", "absolute"}
        How the task cost's acceleration term is measured. ``"relative"`` (default, not in
        the paper): on the difference between a movement and what imitation alone gives at
        its query (LWR's movement, the fit's start), so the fit departs from the
        demonstrations only where the task asks it to (an obstacle, a via-point, a goal);
        recorded demonstrations are not of minimum acceleration, and the absolute term pulls
        every movement towards a straight line, flattening the demonstrated shape.
        ``"absolute"``: eq. 18 as the paper writes it, R on the movement's own
        accelerations (docs/task.md measures both).
    end_weight, end_velocity_weight : float
        Weights of the arrival term A (:class:`tdmp.problem.cost.Arrival`, not in the paper)
        added to the task cost of every constrained query: eq. 18 alone lets a movement stop
        short of its goal or arrive still moving where the fit pulls its weights away from
        the demonstrations. 0 switches a part off (the paper's cost). The defaults
        (:data:`tdmp.problem.cost.FIT_END_WEIGHT`, ``FIT_END_VELOCITY_WEIGHT``) say why.
    steps : tuple of str
        The optional steps of the fit to run, of :data:`tdmp.task.strategy.TASK_FIT_STEPS`
        (default: all): ``"sides"`` (refuse demonstrations that pass an obstacle on
        different sides, and push samples inside an obstacle towards the demonstrations'
        side), ``"feasibility"`` (the fixed-kernel phase: the SCP, or for a regressed goal
        IPOPT with the kernels fixed), ``"weak-arrival"`` (the SCP's retry with 1 % of the
        arrival weights), ``"free"`` (IPOPT over every parameter from the
        feasibility phase's model) and ``"restart"`` (IPOPT from LWR's start). At least one of
        feasibility, free and restart; ``optimize_kernels=False`` needs feasibility.
        docs/task.md's ablation table shows what each buys.
    progress : bool
        Write a line on stderr per solve (the phase, QPs or IPOPT iterations, and the
        verification grid's worst clearance after it) and per phase. Off by default (as
        scikit-learn's ``verbose``); ``tdmp fit`` turns it on (``--quiet`` off). It changes
        nothing in the fit, and model files do not record it.
    certify : bool
        After the fit, bound the clearance over the whole query box and in continuous time
        (:mod:`tdmp.task.certificate`): ``certified_clearance_``.
    certify_boxes : int
        The certificate's budget, in boxes of its branch and bound (about 1-3 ms each for a
        movement of 150 samples); past it the fit says it is not certified and why. A count,
        not seconds, so that what the fit does next (below) is the same on every machine.
        The first fit of a query of 1-D or 2-D gets a quarter of it when a fit with
        ``certify_margin`` may follow.
    certify_seconds : float, optional
        A wall-clock limit on each certificate as well (default none). With one, whether a
        model certifies, and so the fitted model, can depend on the machine's speed.
    parameters : {"weights", "kernels"}
        What eq. 18 is minimised over. ``"weights"`` (default, not the paper's): the output
        weights eta, freely (in ``weight_basis``), with LWR's kernels fixed unless
        ``optimize_kernels`` frees them too; the imitation term measures the model's own
        predictions at the training queries. ``"kernels"``: eq. 18 as the paper writes it,
        over theta = ({c_i, Sigma_i}, N): IPOPT moves the centers and spreads, eta follows
        from the data (``output_weights``), so the regression's weights stay combinations of
        the training weights, and the imitation term is the leave-one-out error of eq. 14
        (as eq. 16 reads the same symbol). N: ``n_kernels`` if given, otherwise each of the
        ``kernel_candidates`` N with the lowest leave-one-out errors of LWR's search is
        fitted and the verified fit with the lowest final objective is kept
        (``kernel_search_``). ``optimize_kernels=False`` and ``steps`` other than the
        default (less ``"sides"``) contradict it and are refused; ``weight_basis``'s smooth
        directions and ``fixed_rounds`` do not apply. docs/task.md measures both.
    output_weights : {"least-squares", "average"}
        How eta follows from the data and the kernels, in LWR's start and, with
        ``parameters="kernels"``, throughout the fit (:class:`tdmp.RBFRegression`'s
        setting: eq. 9's least squares, or eqs. 8-10's average). In the fit the least
        squares is of the targets' deviations from their mean, so that its ridge shrinks
        towards the mean, not towards zero.
    kernel_candidates : int
        With ``parameters="kernels"`` and no ``n_kernels``: how many N are fitted.
    end_configuration : {"reach", "regressed"}
        For an arm with ``goal=None`` and a ``TaskCost(task_goal=...)``: ``"reach"``
        (default) moves the regressed end configuration onto ``task_goal(q)`` by
        Gauss-Newton steps of the arm's kinematics (:mod:`tdmp.problem.goal_reach`; the
        grid check and ``generate`` take them exactly, the NLP linearised), so every
        movement ends at its target (to micrometres where
        the target is within reach) on the side the regression chose; ``"regressed"``
        keeps it as regressed, the paper's form: the target is a term of the cost only
        (``task_goal_weight``) and the hand ends near it (``task_goal_error_`` says how
        near). Other tasks are not affected.
    certify_margin : float
        Room for the certificate, as a fraction of the mean path length: the fit keeps this
        much more clearance on its grid and in its constraints. Used from the start for a
        query of 3-D or more (fitted on a coarse grid, which only the certificate makes
        safe), and otherwise only when the certificate fails with every sample clear: its
        budget ran out (the model keeps the clearance, but by too little for the bound to
        show it), or between two sample times the movement may come too near. Then the fit
        runs once more with the margin, and the first fit stands if that one does not
        certify either. 0: never.

    Attributes
    ----------
    centers_, precisions_, output_weights_, n_kernels_
        The fitted network (as for :class:`RBFRegression`).
    lwr_ : RBFRegression
        The starting point.
    collocation_queries_ : ndarray, shape (C, k)
    verification_grid_ : ndarray, shape (G, k)
    verified_min_clearance_ : float
        Smallest signed distance along the movement of every grid query, on the straight
        segments between its samples too (:meth:`tdmp.Task.constraint_profile`; +inf: no
        obstacles): between grid queries nothing is said (the certificate says it).
    certified_clearance_ : float or None
        A lower bound on the clearance of every movement over the whole query box and at
        every instant (:mod:`tdmp.task.certificate`), at least the task's clearance; ``None``
        where there is no certificate (``certificate_.reason`` says why; then what holds is
        the grid check, ``verified_min_clearance_``).
    task_goal_error_ : ndarray or None
        How far the movements of the verification grid's queries end from the task cost's
        ``task_goal`` (None without one; not kept in model files).
    certificate_ : tdmp.task.certificate.ClearanceCertificate
    grid_margin_ : float
        The clearance the returned fit kept on its grid beyond the task's: 0, or
        ``certify_margin`` times the mean path length where it made room for the certificate.
    verified_ : bool
    kernels_optimized_ : bool
        Whether the final model's centers and spreads were optimised (see
        ``optimize_kernels``).
    rounds_ : list of dict
        Per solve: ``solver`` ("quadprog" for a fixed-kernel SCP round, "ipopt"), status,
        iterations (QPs or IPOPT iterations), seconds, problem size, grid minimum clearance,
        and ``kernels`` ("fixed" or "free").
    phases_ : list of dict
        Per phase of the solve strategy that ran (``sides``, ``feasibility`` or, for a
        regressed goal, ``fixed``, ``feasibility, weak arrival``, ``free``, ``restart``):
        name, whether it verified, rounds, seconds.
    cost_scales_ : dict
        Normalisers of the task-cost terms.
    weight_basis_rank_ : int
        Coordinates per prediction in the NLP (the size of ``weight_basis``).
    fit_seconds_ : float
        Wall time of the whole fit (LWR start, every solve and verification).
    kernel_search_ : dict
        With ``parameters="kernels"`` and no ``n_kernels``: every N fitted -> its final
        objective, or the reason it was not kept; empty otherwise.
    """

    method = "task"

    def __init__(self, n_kernels: int | None = None, *, beta: float = 0.1,
                 optimize_kernels: bool | str = "auto", fixed_rounds: int = 10,
                 collocation: int | None = None,
                 verify_resolution: int | None = None, max_rounds: int = 6,
                 max_new_queries: int = 32, constraint_stride: int | None = None,
                 constraint_band: float = 0.1, safety_margin: float = 1e-3,
                 require_verified: bool = True, max_iterations: int = 500,
                 kernel_proximity: float = 0.1, lift: str = "weights",
                 weight_basis: str | int = "demos+smooth", smooth_directions: int = 3,
                 max_sharpness: float = 4.0, effort: str = "relative",
                 end_weight: float = FIT_END_WEIGHT,
                 end_velocity_weight: float = FIT_END_VELOCITY_WEIGHT,
                 steps: tuple = TASK_FIT_STEPS, progress: bool = False,
                 certify: bool = True, certify_boxes: int = 10_000,
                 certify_seconds: float | None = None, certify_margin: float = 1e-3,
                 parameters: str = "weights", output_weights: str = "least-squares",
                 kernel_candidates: int = 3, end_configuration: str = "reach"):
        self.n_kernels = _optional_count(n_kernels, "n_kernels")
        self.beta = check_fraction(beta, "TaskOrientedRegression beta", below_one=True,
                                   why=" (alpha = 1 - beta weights imitation)")
        if not (isinstance(optimize_kernels, (bool, np.bool_))
                or (isinstance(optimize_kernels, str) and optimize_kernels == "auto")):
            raise TdmpError(f"TaskOrientedRegression optimize_kernels: expected 'auto', True "
                            f"or False, got {optimize_kernels!r}")
        self.optimize_kernels = (optimize_kernels if isinstance(optimize_kernels, str)
                                 else bool(optimize_kernels))
        self.steps = _checked_steps(steps, self.optimize_kernels)
        counts = {"fixed_rounds": fixed_rounds, "max_rounds": max_rounds,
                  "max_new_queries": max_new_queries, "max_iterations": max_iterations}
        for setting, value in counts.items():
            setattr(self, setting, check_positive(value, f"TaskOrientedRegression {setting}",
                                                  integer=True))
        weights = {"constraint_band": constraint_band, "safety_margin": safety_margin,
                   "kernel_proximity": kernel_proximity, "end_weight": end_weight,
                   "end_velocity_weight": end_velocity_weight}
        for setting, value in weights.items():
            setattr(self, setting, check_positive(value, f"TaskOrientedRegression {setting}",
                                                  allow_zero=True))
        self.collocation = (None if collocation is None else
                            check_positive(collocation, "TaskOrientedRegression collocation",
                                           integer=True, allow_zero=True))
        self.verify_resolution = _optional_count(verify_resolution, "verify_resolution")
        self.constraint_stride = _optional_count(constraint_stride, "constraint_stride")
        self.require_verified = check_flag(require_verified,
                                           "TaskOrientedRegression require_verified")
        self.lift = check_choice(lift, LIFT_MODES, "TaskOrientedRegression lift")
        if weight_basis not in ("demos+smooth", "demos", "full"):
            weight_basis = check_positive(weight_basis, "TaskOrientedRegression weight_basis "
                                          "('demos+smooth', 'demos', 'full' or a rank)",
                                          integer=True)
        self.weight_basis = weight_basis
        self.max_sharpness = check_positive(max_sharpness,
                                            "TaskOrientedRegression max_sharpness")
        self.effort = check_choice(effort, EFFORTS, "TaskOrientedRegression effort")
        self.smooth_directions = check_positive(smooth_directions,
                                                "TaskOrientedRegression smooth_directions",
                                                integer=True, allow_zero=True)
        self.progress = check_flag(progress, "TaskOrientedRegression progress")
        self.certify = check_flag(certify, "TaskOrientedRegression certify")
        self.certify_boxes = check_positive(certify_boxes,
                                            "TaskOrientedRegression certify_boxes",
                                            integer=True)
        self.certify_seconds = (None if certify_seconds is None else check_positive(
            certify_seconds, "TaskOrientedRegression certify_seconds"))
        self.certify_margin = check_positive(certify_margin,
                                             "TaskOrientedRegression certify_margin",
                                             allow_zero=True)
        self.parameters = check_choice(parameters, PARAMETERS,
                                       "TaskOrientedRegression parameters")
        if self.parameters == "kernels" and self.optimize_kernels is False:
            raise TdmpError("TaskOrientedRegression: parameters='kernels' optimises the "
                            "kernels, optimize_kernels=False keeps them fixed; choose one")
        if self.parameters == "kernels" and (set(self.steps) | {"sides"}) != set(
                TASK_FIT_STEPS):
            raise TdmpError(f"TaskOrientedRegression steps: with parameters='kernels' the "
                            f"fit is one IPOPT phase over the kernels (steps may leave out "
                            f"'sides' only), got {self.steps!r}")
        self.output_weights = check_choice(output_weights, OUTPUT_WEIGHTS,
                                           "TaskOrientedRegression output_weights")
        self.kernel_candidates = check_positive(kernel_candidates,
                                                "TaskOrientedRegression kernel_candidates",
                                                integer=True)
        self.end_configuration = check_choice(end_configuration, END_CONFIGURATIONS,
                                              "TaskOrientedRegression end_configuration")

    def report_to(self, progress: Progress) -> TaskOrientedRegression:
        """Write the next fit's progress lines through ``progress`` (an outer fit's
        :class:`tdmp.util.progress.Progress`, as model switching's for its local models)
        instead of a reporter of this model's own; for that one fit the setting ``progress``
        does not apply. Changes nothing in the fit. Returns ``self``."""
        if not isinstance(progress, Progress):
            raise TdmpError(f"TaskOrientedRegression report_to: expected a "
                            f"tdmp.util.progress.Progress, got {type(progress).__name__}")
        self._outer_progress = progress
        return self

    def solve_counts(self) -> dict:
        """``nlp_solves`` (rounds in ``rounds_``), ``qp_solves`` and ``ipopt_iterations``."""
        rounds = getattr(self, "rounds_", [])
        return {"nlp_solves": len(rounds),
                "qp_solves": int(sum(r.get("qp_solves", 0) for r in rounds)),
                "ipopt_iterations": int(sum(max(int(r["iterations"]), 0) for r in rounds
                                            if r.get("solver", "ipopt") == "ipopt"))}

    def summary(self) -> str:
        total = sum(r["seconds"] + r["build_seconds"] for r in self.rounds_)
        counts = self.solve_counts()
        qps, iterations = counts["qp_solves"], counts["ipopt_iterations"]
        phases = ", ".join(p["name"] for p in getattr(self, "phases_", []))
        return (f"task-oriented RBF with N = {self.n_kernels_} kernels, beta = {self.beta}, "
                f"{len(self.rounds_)} solve(s) ({qps} QPs, {iterations} IPOPT iterations"
                f"{'; phases ' + phases if phases else ''}), {total:.2f} s in the solvers; "
                f"minimum clearance {self.verified_min_clearance_:.4g} along the movements "
                f"of {len(self.verification_grid_)} grid queries (between their samples "
                f"too); "
                f"{self._certificate_line()}{self._task_goal_line()}"
                f"{self._kernel_search_line()}")

    def _clearance_without_goal(self, grid, worst: float) -> float:
        """The verified minimum clearance: the grid check's worst value, which with a
        ``task_goal_tolerance`` also holds the task-goal rows; then the obstacles' and the
        joint limits' part alone."""
        task = self.problem_.task
        if task.cost.task_goal_tolerance is None or not np.isfinite(worst):
            return worst
        if not (task.has_obstacles or task.has_limits):
            return np.inf
        return float(task.constraint_profile(
            grid, self._rollouts(grid, self.predict_targets(grid))).min())

    def _task_goal_error_on(self, grid) -> np.ndarray | None:
        """How far the movements of ``grid`` end from the task cost's task_goal (None
        without one)."""
        task = self.problem_.task
        if task.cost.task_goal is None or not len(grid):
            return None
        return task.task_goal_error(grid, self._rollouts(grid, self.predict_targets(grid)))

    def _task_goal_line(self) -> str:
        error = getattr(self, "task_goal_error_", None)
        if error is None:
            return ""
        # (set by a fit, which has its problem; a loaded model does not keep it)
        tolerance = self.problem_.task.cost.task_goal_tolerance
        if self.reaches_task_goal(self.problem_):
            kind = "the regressed end configuration moved onto it"
        elif tolerance is None:
            kind = "a term of the cost, not a constraint"
        else:
            kind = f"within task_goal_tolerance {tolerance:g}, a constraint of the fit"

        return (f"; the movements of the grid queries end {np.median(error):.3g} from the "
                f"task_goal at the median, {error.max():.3g} at most ({kind})")

    def _kernel_search_line(self) -> str:
        search = getattr(self, "kernel_search_", {})
        if not search:
            return ""
        return (f"; eq. 18 over the kernels, N = {self.n_kernels_} kept of "
                f"{_described_search(search)} (final "
                f"objectives), {getattr(self, 'fit_seconds_', 0.0):.1f} s in all")

    def _certificate_line(self) -> str:
        found = getattr(self, "certificate_", None)
        if found is None:
            return "no clearance certificate (a model file from before certificates)"
        return found.describe()

    # ------------------------------------------------------------------ helpers
    def _default_count(self, k: int, one_d: int, two_d: int, more: int) -> int:
        return one_d if k == 1 else two_d if k == 2 else more

    def reaches_task_goal(self, problem) -> bool:
        """With ``end_configuration="reach"`` on an arm task that regresses its goal
        towards a ``task_goal``: the movements end at it (:meth:`tdmp.regression.base.
        Generalizer.reaches_task_goal`)."""
        return self.end_configuration == "reach" and problem.task.reaches_task_goal

    def _rollouts(self, queries, targets):
        problem = self.problem_
        return problem.dmp.rollout(*self.movement_parameters(problem, queries, targets),
                                   problem.times)

    # ------------------------------------------------------------------ fitting
    def fit_targets(self, queries, targets) -> None:
        m = len(queries)
        most = most_kernels(m, self.output_weights)
        if self.n_kernels is not None and self.n_kernels > most:
            raise TdmpError(f"TaskOrientedRegression n_kernels: {self.n_kernels} kernels for "
                            f"{m} demonstrations; at most {most} with output_weights="
                            f"{self.output_weights!r}")
        if self.parameters != "kernels":
            return self._fit_network(queries, targets)
        try:
            self._fit_network(queries, targets)
        except TdmpError as exc:
            raise TdmpError(f"{exc}{self._kernels_refusal_hint()}") from None

    def _kernels_refusal_hint(self) -> str:
        """What to do where eq. 18 over the kernels fails: its predictions are combinations
        of the demonstrations, so demonstrations within the clearance are named."""
        problem = self.problem_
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

    def _fit_network(self, queries, targets) -> None:
        """:meth:`fit_targets`' work: LWR's start, the strategy's solves on the grid, the
        certificate (for one N, or the search over N of ``parameters="kernels"``)."""
        started = time.perf_counter()
        # A fit inside another (model switching's) reports through the outer one's progress.
        report = self.__dict__.pop("_outer_progress", None) or Progress(self.progress,
                                                                        "task fit")
        self.kernel_search_ = {}
        if self.parameters == "kernels" and self.n_kernels is None:
            self._fit_over_kernel_counts(report, started)
            return
        self.lwr_ = RBFRegression(n_kernels=self.n_kernels,
                                  output_weights=self.output_weights).fit(self.problem_)
        frame = self._fit_frame(queries, targets)
        k = queries.shape[1]
        n = self.lwr_.n_kernels_
        bounds = self.problem_.task.query_bounds
        n_colloc = (self.collocation if self.collocation is not None
                    else self._default_count(k, 9, 5, 3))
        collocation = query_grid(bounds, n_colloc) if n_colloc > 0 else np.empty((0, k))
        resolution, dense = self._verify_resolution(k, n)
        self._check_grid_memory(resolution)
        grid = query_grid(bounds, resolution)
        self._solve_grid_goals(grid, report)
        # no solve for a task no movement can keep (an end inside an obstacle, an enclosed
        # start): one line now, not a failure after every phase has tried
        check_feasible(self.problem_, np.vstack([queries, grid]), "task-oriented regression")
        run = functools.partial(self._solve, frame, queries, targets, collocation, n=n,
                                report=report, started=started)
        if resolution < dense and self.certify_margin > 0:
            # a coarse grid, which only the certificate makes safe: room for it from the start
            grid = self._fit_with_margin(frame, run, grid, report, first=False)
        else:
            # where a fit with a margin may follow, the first one's certificate has a
            # quarter of the budget: a model that needs more is one too tight to show
            quarter = max(1, self.certify_boxes // 4) if self.certify_margin > 0 else None
            grid = self._fit_and_certify(functools.partial(run, boxes=quarter), grid, report)
            if self.certify_margin > 0 and _room_would_help(self.certificate_):
                grid = self._fit_with_margin(frame, run, grid, report)
        if not self.certificate_.certified and resolution < dense:
            # The grid was coarse because the certificate was to check between its queries;
            # without one, the fit is checked as it would have been: on the dense grid.
            self._check_grid_memory(dense, f" (no clearance certificate: "
                                           f"{self.certificate_.reason})")
            grid = query_grid(bounds, dense)
            report.line(f"no certificate: checking on the dense grid of {len(grid)} queries "
                        f"instead")
            self._solve_grid_goals(grid, report)
            self._solve(frame, queries, targets, collocation, grid, n, report, started)
        self.task_goal_error_ = self._task_goal_error_on(self.verification_grid_)
        self.fit_seconds_ = time.perf_counter() - started
        where = self.certificate_.where
        if where is not None and not self.certificate_.certified:
            warnings.warn(f"task-oriented regression: every grid query keeps the clearance at "
                          f"its samples, but near query {format_point(where)} only less is "
                          f"certain between sample times ({self.certificate_.reason}); "
                          f"sample the movement more densely", ClearanceWarning, stacklevel=3)

    def _fit_over_kernel_counts(self, report: Progress, started: float) -> None:
        """``parameters="kernels"`` without ``n_kernels``: eq. 18 minimised over N too. The
        ``kernel_candidates`` N of LWR's leave-one-out search with the lowest errors are
        each fitted; the verified fit with the lowest final objective is kept (ties: the
        smaller N), and ``kernel_search_`` says what each gave."""
        # a pose problem's parts are this fit's (its orientation is fitted after this), not
        # the candidate's, which was fitted on the position problem alone
        set_by_fit = {"pose_problem_", "orientation_"}
        lwr = RBFRegression(output_weights=self.output_weights).fit(self.problem_)
        loo = {n: entry.get("optimised", entry["initial"]) for n, entry in lwr.search_.items()}
        candidates = sorted(loo, key=lambda n: (rounded(loo[n]), n))[:self.kernel_candidates]
        fits, search = {}, {}
        for n in sorted(candidates):
            report.line(f"eq. 18 over the kernels with N = {n} (of {sorted(candidates)})")
            sub = TaskOrientedRegression(**(self.get_params() | {"n_kernels": n}))
            sub.report_to(report)
            try:
                sub.fit(self.problem_)
            except TdmpError as exc:
                search[n] = f"not kept: {str(exc).split(KERNELS_HINT)[0]}"
                continue
            objective = float(sub.rounds_[-1].get("objective", np.inf))
            search[n] = objective if sub.verified_ else f"not verified ({objective:.6g})"
            fits[n] = (not sub.verified_, rounded(objective), n, sub)
        if not fits:
            raise TdmpError(f"task-oriented regression: eq. 18 over the kernels verified for "
                            f"no N of {sorted(search)} ({_described_search(search)})")
        chosen = min(fits.values(), key=lambda entry: entry[:3])[3]
        for key, value in vars(chosen).items():
            if key.endswith("_") and not key.startswith("_") and key not in set_by_fit:
                setattr(self, key, value)
        self.kernel_search_ = search
        self.fit_seconds_ = time.perf_counter() - started
        report.line(f"eq. 18 over the kernels: N = {self.n_kernels_} kept "
                    f"({_described_search(search)})")

    def _fit_and_certify(self, run, grid, report: Progress) -> np.ndarray:
        """The fit on ``grid`` and its certificate; where the certificate finds a query the
        grid missed whose movement comes too near at a sample, that query joins the grid
        and the fit runs again (from its own start: nothing of a solve carries over), at
        most ``CERTIFY_ROUNDS`` times. Returns the grid."""
        bounds = self.problem_.task.query_bounds
        for attempt in range(CERTIFY_ROUNDS + 1):
            run(grid=grid)
            found = self.certificate_
            if found.certified or found.counterexample is None or attempt == CERTIFY_ROUNDS:
                break
            report.line(f"the certificate found {found.reason}; fitting again with it on "
                        f"the verification grid")
            extra = np.clip(found.counterexample, bounds[:, 0], bounds[:, 1])[None]
            self._solve_grid_goals(extra, report)
            grid = np.vstack([grid, extra])
        return grid

    def _fit_with_margin(self, frame, run, grid, report: Progress, *,
                         first: bool = True) -> np.ndarray:
        """The fit with ``certify_margin`` more clearance on the grid and in the constraints
        (room for the certificate, see the parameter). After a ``first`` fit, that one
        stands if this one does not certify either."""
        from .certificate import ClearanceCertificate

        kept = ({key: value for key, value in vars(self).items()
                 if key.endswith("_") and not key.startswith("_")} if first else None)
        margin = self.certify_margin * frame.length
        why = ("no certificate within its budget" if self.certificate_.exhausted else
               "between sample times less than the clearance is certain") if first else ""
        report.line((f"{why}: fitting again" if first else "fitting")
                    + f" with {margin:.3g} more clearance on the grid, room for the "
                      f"certificate")
        plain = (frame.clearance, frame.grid_clearance)
        frame.clearance, frame.grid_clearance = plain[0] + margin, plain[1] + margin
        try:
            grid_used = self._fit_and_certify(run, grid, report)
        except TdmpError as exc:
            # not verified with the margin
            report.line(f"with the margin: {exc}")
            self.certificate_ = ClearanceCertificate(
                False, -np.inf, self.problem_.task.clearance,
                reason=f"the fit with room for the certificate was not verified ({exc})")
            grid_used = grid
        finally:
            frame.clearance, frame.grid_clearance = plain
        if self.certificate_.certified or kept is None:
            return grid_used
        report.line("not certified with the margin either: the first fit stands")
        vars(self).update(kept)
        return grid

    def _check_grid_memory(self, resolution: int, why: str = "") -> None:
        """Refuse, in one line, a verification grid whose movements would not fit the
        memory budget (before any of it is allocated)."""
        problem = self.problem_
        check_batch_memory(float(resolution) ** problem.task.query_dim, problem.times.size,
                           problem.demos.dim,
                           f"task-oriented regression: the verification grid of {resolution} "
                           f"queries per dimension (verify_resolution){why}")

    def _verify_resolution(self, k: int, n: int) -> tuple[int, int]:
        """Verification grid points per query dimension: (the one to fit with, the dense
        one). Dense: at least four queries per narrowest allowed kernel width. Where the
        certificate applies it checks between grid queries, so a 3-D or larger query (whose
        dense grid has tens of thousands to millions of queries) is fitted on 9 per axis, and
        the dense grid is used only if the certificate fails."""
        if self.verify_resolution:
            return self.verify_resolution, self.verify_resolution
        from .certificate import certificate_unsupported

        dense = max(verification_resolution(k),
                    int(np.ceil(4 * self.max_sharpness * n ** (1.0 / k))) + 1)
        if k >= 3 and self.certify and not certificate_unsupported(self.problem_):
            return min(dense, 9), dense
        return dense, dense

    def _solve(self, frame, queries, targets, collocation, grid, n, report, started,
               boxes=None):
        """One run of the fit's strategy on ``grid``; the model takes its network, is
        checked (raising if unverified and ``require_verified``) and certified."""
        items = self._initial_items(frame, queries, targets, collocation)
        report.line(f"{len(queries)} demonstrations; LWR's start with N = {n} kernels, "
                    f"{len(items)} constrained queries, {len(grid)} verification queries, "
                    f"{time.perf_counter() - started:.1f} s")
        context = FitContext(problem=self.problem_, n_train=len(queries), n_kernels=n,
                             mean=frame.mean, basis=frame.basis, length=frame.length,
                             settings=self._nlp_settings(frame), initial=frame.initial,
                             items=items, grid=grid,
                             verify=functools.partial(self._verify_network, frame, grid),
                             add_violations=functools.partial(self._add_violations, frame,
                                                              grid),
                             grid_clearance=frame.grid_clearance)
        strategy = TaskFitStrategy(context, optimize_kernels=self.optimize_kernels,
                                   feasibility_rounds=self.fixed_rounds,
                                   max_rounds=self.max_rounds, steps=self.steps,
                                   progress=report)
        outcome = strategy.run()
        self.rounds_ = strategy.rounds
        self.phases_ = strategy.phases
        if outcome.solution is not None:
            # The returned network (its grid check is outcome.grid_profile already).
            self._use_network(frame, *outcome.solution)
        elif not frame.checked:
            # No step produced a network at all (IPOPT failed at its first solve in every
            # step that ran): nothing to return, verified or not.
            raise TdmpError(f"task-oriented regression: no solve succeeded. Tried: "
                            f"{strategy.summary_of_attempts()}")
        # Otherwise the last network checked on the grid stays (an unverified model).
        self.kernels_optimized_ = outcome.kernels == "free"
        self.verified_ = outcome.verified
        self.verified_min_clearance_ = self._clearance_without_goal(grid, outcome.worst)
        self.grid_margin_ = frame.grid_clearance - self.problem_.task.clearance
        self.queries_ = queries
        self.targets_ = targets
        self.verification_grid_ = grid
        self.collocation_queries_ = np.array(
            [it.query for it in outcome.items[len(queries):]]).reshape(-1, queries.shape[1])
        if not outcome.verified and self.require_verified:
            self._raise_unverified(outcome, grid, strategy)
        self._certify(report, self.certify_boxes if boxes is None else boxes)

    def _certify(self, report: Progress, boxes: int) -> None:
        """The clearance certificate of the fitted network (:mod:`tdmp.task.certificate`):
        ``certificate_``, and ``certified_clearance_`` where it holds."""
        from .certificate import ClearanceCertificate, certify_clearance

        required = self.problem_.task.clearance
        if not self.certify:
            found = ClearanceCertificate(False, -np.inf, required,
                                         reason="not asked for (certify=False)")
        elif not self.verified_:
            found = ClearanceCertificate(False, -np.inf, required,
                                         reason="the grid check failed already")
        else:
            found = certify_clearance(self, max_boxes=boxes,
                                      seconds=self.certify_seconds)
        self.certificate_ = found
        self.certified_clearance_ = found.bound if found.certified else None
        report.line(found.describe())

    def _solve_grid_goals(self, grid, report: Progress) -> None:
        """An arm's goals on the verification grid by inverse kinematics, with progress.

        The first verification needs them all, thousands of solves that take seconds and
        would show as one silent round;
        :class:`tdmp.InverseKinematicsGoal` keeps every answer, so solving them here in
        chunks changes nothing but what the user sees. Other goals are left alone (a
        user's function may keep nothing: solving it twice would cost twice).
        """
        goal = self.problem_.task.goal
        if not report.enabled or not isinstance(goal, InverseKinematicsGoal):
            return
        chunks = np.array_split(grid, max(1, len(grid) // 50))
        with report.counter(len(grid), "goals of the verification grid (inverse "
                                       "kinematics)", "query") as counter:
            for chunk in chunks:
                self.problem_.goals(chunk)
                counter.update(len(chunk))

    def _fit_frame(self, queries, targets) -> _FitFrame:
        """What every phase of this fit shares: the query normalisation, the weight basis,
        LWR's start in those coordinates, the cost scales and the clearance bands."""
        problem = self.problem_
        task = problem.task
        m, k = queries.shape
        bounds = task.query_bounds
        offset, scale = bounds[:, 0], bounds[:, 1] - bounds[:, 0]
        mean = targets.mean(axis=0)
        basis = self._target_basis(targets, mean)
        self.weight_basis_rank_ = basis.shape[1]
        demos = problem.demos.trajectories
        length = mean_path_length(task.to_task_space(demos))
        self.cost_scales_ = task.cost.scales(
            task_cost_terms(problem, queries, self.demo_weights_, demos[:, 0], demos[:, -1]),
            length)
        n = self.lwr_.n_kernels_
        # No kernel sharper than max_sharpness x LWR's initial resolution (width 1 / N^(1/k) of
        # the domain): a smooth model cannot hide a collision between verification queries.
        # With nothing to collide with, LWR's own kernels stand (they imitate best).
        max_log_precision = 2.0 * np.log(self.max_sharpness * n ** (1.0 / k))
        if not (task.has_obstacles or task.has_limits):
            max_log_precision = max(max_log_precision, float(np.max(np.log(
                self.lwr_.precisions_ * scale**2))))
        frame = _FitFrame(task=task, offset=offset, scale=scale, mean=mean, basis=basis,
                          length=length, clearance=task.clearance + self.safety_margin * length,
                          band=self.constraint_band * length,
                          max_log_precision=max_log_precision,
                          grid_clearance=task.clearance)
        initial_logp = np.clip(np.log(self.lwr_.precisions_ * scale**2), LOG_PRECISION_LOWER,
                               max_log_precision)
        frame.initial = (frame.normalise(self.lwr_.centers_), initial_logp,
                         frame.coordinates(self.lwr_.output_weights_))
        if self.effort == "relative":
            frame.reference = self._reference_block
        if self.reaches_task_goal(problem):
            frame.reach = functools.partial(self._reach_linearisation, frame)
        # ||W - W_demo||^2 in coordinates, over the demonstrations' total variance: the
        # imitation term in the same "fraction of the spread" units as the LOO error.
        spread = max(float(np.sum((targets - mean) ** 2)) / m, 1e-300)
        frame.imitation_scale = float(np.sum(basis**2, axis=0).mean()) / spread
        return frame

    def _reach_linearisation(self, frame: _FitFrame, query) -> tuple:
        """The reach onto ``task_goal(query)`` linearised at the regressed end configuration
        there (:func:`tdmp.problem.goal_reach.reach_linearisation`), for the NLP: LWR's
        before the fit's first network, the current network's after it."""
        query = np.asarray(query, dtype=float)
        source = self if frame.checked else self.lwr_
        goal = self.split_targets(source.predict_targets(query[None]))[1][0]
        task = self.problem_.task
        reached, jacobian = reach_linearisation(task.task_space, goal,
                                                task.cost.task_goal_for(query))
        return goal, reached, jacobian

    def _reference_block(self, query) -> np.ndarray:
        """LWR's movement block [s * w, y0, g] (d, n_basis + 2) at ``query``: what relative
        effort measures accelerations against (its regression weights, as the NLP's)."""
        query = np.asarray(query, dtype=float)[None]
        weights, goals = self.split_targets(self.lwr_.predict_targets(query))
        if goals is None:
            goals = self.problem_.goals(query)
        elif self.reaches_task_goal(self.problem_):
            # the movement the fit's own would be at LWR's start: it ends at the target
            goals = self.problem_.task.reached_goals(query, goals)
        goal = goals[0]
        start = self.problem_.starts(query)[0]
        weights = weights[0]
        if self.problem_.dmp.goal_scaling:
            weights = weights * (goal - start)[:, None]
        return np.hstack([weights, start[:, None], goal[:, None]])

    def _initial_items(self, frame: _FitFrame, queries, targets, collocation) -> list:
        """The training and collocation queries, constrained at the closest approaches of
        LWR's movements (and every ``constraint_stride``-th sample)."""
        m = len(queries)
        all_queries = np.vstack([queries, collocation])
        predicted = self.lwr_.predict_targets(all_queries)
        task = frame.task
        # Obstacles or joint limits: the rows of tdmp.problem.constraints, checked on the grid.
        if task.has_obstacles or task.has_limits:
            profile, where = verification_profile(task, all_queries,
                                                  self._rollouts(all_queries, predicted))
            times = self.problem_.times
            regular = (np.arange(0, times.size, self.constraint_stride)
                       if self.constraint_stride else np.empty(0, dtype=int))
            indices = [np.union1d(regular, closest_approaches(row, frame.near)).astype(int)
                       for row in profile]
        else:
            indices = [np.empty(0, dtype=int)] * len(all_queries)
            where = [None] * len(all_queries)
        items = [frame.constrained(q, w, idx, at) for q, w, idx, at in
                 zip(queries, frame.coordinates(targets), indices[:m], where[:m])]
        return items + [frame.constrained(q, None, idx, at)
                        for q, idx, at in zip(collocation, indices[m:], where[m:])]

    def _nlp_settings(self, frame: _FitFrame) -> NLPSettings:
        problem = self.problem_
        times = problem.times
        arrival = Arrival(self.end_weight, self.end_velocity_weight,
                          length=dmp_path_length(problem), duration=float(times[-1] - times[0]))
        return NLPSettings(beta=self.beta, cost_scales=self.cost_scales_,
                           clearance=frame.clearance, arrival=arrival, lift=self.lift,
                           kernel_anchor=frame.initial[:2],
                           kernel_proximity=self.kernel_proximity,
                           max_log_precision=frame.max_log_precision,
                           imitation_scale=frame.imitation_scale,
                           max_iterations=self.max_iterations,
                           eta_from_data=(self.output_weights if self.parameters == "kernels"
                                          else None),
                           data_ridge=self.lwr_.ridge,
                           reach_task_goal=self.reaches_task_goal(problem))

    def _use_network(self, frame: _FitFrame, centers, log_precisions, eta) -> None:
        self._set_network(NLPSolution(centers, log_precisions, eta, np.empty((0, 0)), 0.0),
                          frame.offset, frame.scale, frame.mean, frame.basis)

    def _verify_network(self, frame: _FitFrame, grid, centers, log_precisions, eta):
        """The grid's clearance profile (G, T) of this network, which becomes the current."""
        self._use_network(frame, centers, log_precisions, eta)
        frame.checked = True
        task = frame.task
        reach = task.cost.task_goal_tolerance is not None
        if not (task.has_obstacles or task.has_limits or reach):
            return np.full((len(grid), 1), np.inf)
        return verification_profile(task, grid,
                                    self._rollouts(grid, self.predict_targets(grid)))[0]

    def _raise_unverified(self, outcome, grid, strategy) -> None:
        clearance = self.problem_.task.clearance
        if outcome.grid_profile is not None:
            bad = grid[int(np.argmin(outcome.grid_profile.min(axis=1)))]
            where = (f"the movement for query {format_point(bad)} still comes within "
                     f"{outcome.worst:.3g} of an obstacle (clearance {clearance:g})")
            task = self.problem_.task
            tolerance = task.cost.task_goal_tolerance
            if tolerance is not None:
                error = float(self._task_goal_error_on(bad[None])[0])
                if error > tolerance:
                    where = (f"the movement for query {format_point(bad)} still ends "
                             f"{error:.3g} from its task_goal (task_goal_tolerance "
                             f"{tolerance:g})")
        else:
            where = "no solve succeeded"
        reach = (", or end_configuration='regressed' (the end configuration is then the "
                 "fit's to move, away from the obstacles too, and the hand ends near its "
                 "target, not on it)" if self.reaches_task_goal(self.problem_) else "")
        raise TdmpError(f"task-oriented regression: not verified, {where}. Tried: "
                        f"{strategy.summary_of_attempts()}. Try more kernels "
                        f"(n_kernels), larger max_rounds/fixed_rounds, or a smaller "
                        f"clearance{reach}")

    def _add_violations(self, frame: _FitFrame, grid, items, grid_profile):
        """New constraint points and collocation queries where the grid check failed."""
        task = frame.task
        near = frame.near
        lifted = np.stack([it.query for it in items])
        profile, where = verification_profile(task, lifted, self._rollouts(
            lifted, self.predict_targets(lifted)))
        for item, row, at in zip(items, profile, where):
            found = closest_approaches(row, near)
            item.indices = np.union1d(item.indices, found).astype(int)
            item.between = np.union1d(item.between, _between(found, at))
            if frame.reach is not None:
                # linearised anew at this network: the next solve's model of the reach is
                # then off by the second order of its own step only, not of its distance
                # from LWR
                item.reach = frame.reach(item.query)
        worst_per_query = grid_profile.min(axis=1)
        order = np.argsort(worst_per_query)
        chosen = []
        for g in order:
            if worst_per_query[g] >= frame.grid_clearance or len(chosen) >= self.max_new_queries:
                break
            if np.any(np.all(np.isclose(lifted, grid[g]), axis=1)):
                continue
            chosen.append(g)
        if chosen:
            new = grid[chosen]
            _, where = verification_profile(task, new, self._rollouts(
                new, self.predict_targets(new)))
            for g, at in zip(chosen, where):
                items.append(frame.constrained(grid[g], None,
                                               closest_approaches(grid_profile[g], near), at))
        return items

    def _target_basis(self, targets, mean) -> np.ndarray:
        """Basis (p x r) of the space the NLP moves predictions in, scaled to order one."""
        m, p = targets.shape
        if self.weight_basis == "full":
            spread = targets.std(axis=0)
            return np.diag(np.where(spread > 1e-9 * max(1.0, np.abs(targets).max()), spread,
                                    1.0))
        _, singular, directions = np.linalg.svd(targets - mean, full_matrices=False)
        # Directions in which the demonstrations vary by less than _BASIS_CUTOFF of their main
        # spread are left out: a singular vector is only determined to (data change) / sigma,
        # so those would turn with rounding-level changes of the data (1e-12 turns a direction
        # of sigma = 1e-9 sigma_0 by 1e-3) and take the fitted model with them.
        rank = int(np.sum(singular > _BASIS_CUTOFF * max(singular[0], 1e-300)))
        if isinstance(self.weight_basis, int):
            rank = min(rank, self.weight_basis)
        vectors = [directions[:rank]]
        if self.weight_basis == "demos+smooth":
            vectors.append(self._smooth_directions(p))
        # Orthonormalise the union; one scale for every direction keeps coordinates order one,
        # the imitation term the Euclidean weight-space error of eq. 16, and no direction flat.
        stacked = np.vstack(vectors)
        if stacked.shape[0] == 0:
            stacked = np.eye(p)[:1]
        q, r = np.linalg.qr(stacked.T)
        q = q[:, np.abs(np.diag(r)) > 1e-9]
        scale = max(float(singular[0]) if singular.size else 1.0, 1e-12) / np.sqrt(m)
        return q * scale

    def _smooth_directions(self, p: int) -> np.ndarray:
        """The weight directions whose rollouts bend least sharply, per DMP dimension.

        Smallest generalised eigenvectors of (acceleration map)^T (acceleration map) against
        (position map)^T (position map): perturbations that move the path the most for the
        least acceleration. Regressed goal coordinates are added as they are.
        """
        from scipy.linalg import eigh

        problem = self.problem_
        rollout_map = problem.dmp.rollout_map(problem.times)
        position, acceleration = rollout_map.basis[0], rollout_map.basis[2]
        n_basis, d = problem.dmp.n_basis, problem.demos.dim
        gram_p = position.T @ position
        gram_p += 1e-9 * np.trace(gram_p) / n_basis * np.eye(n_basis)
        _, vectors = eigh(acceleration.T @ acceleration, gram_p)
        smooth = vectors[:, :self.smooth_directions]
        smooth = smooth / np.linalg.norm(smooth, axis=0)
        rows = []
        for j in range(d):
            for k in range(smooth.shape[1]):
                row = np.zeros(p)
                row[j * n_basis:(j + 1) * n_basis] = smooth[:, k]
                rows.append(row)
        for j in range(p - d * n_basis):
            row = np.zeros(p)
            row[d * n_basis + j] = 1.0
            rows.append(row)
        return np.array(rows).reshape(-1, p)

    def _set_network(self, solution, offset, scale, mean, basis) -> None:
        self.centers_ = offset + solution.centers * scale
        self.precisions_ = np.exp(solution.log_precisions) / scale**2
        self.output_weights_ = mean + solution.eta @ basis.T
        self.n_kernels_ = solution.centers.shape[0]

    # ------------------------------------------------------------------ model files
    def fitted_arrays(self) -> dict:
        return super().fitted_arrays() | {"collocation_queries": self.collocation_queries_,
                                           "verification_grid": self.verification_grid_}

    def restore_fitted(self, arrays, info) -> None:
        super().restore_fitted(arrays, info)
        self.collocation_queries_ = as_float_array(arrays["collocation_queries"],
                                                   "collocation_queries", ndim=2)
        self.verification_grid_ = as_float_array(arrays["verification_grid"],
                                                 "verification_grid", ndim=2)
        self.verified_ = bool(info["verified"])
        self.kernels_optimized_ = bool(info["kernels_optimized"])
        # null: a file that wrote non-finite numbers as null (before tdmp.util.io.to_json)
        value = info["verified_min_clearance"]
        self.verified_min_clearance_ = np.inf if value is None else float(value)
        self.rounds_ = [{key: (np.inf if v is None else v) for key, v in r.items()}
                        for r in info["rounds"]]
        self.phases_ = [{key: (-np.inf if v is None else v) for key, v in p.items()}
                        for p in info.get("phases", [])]
        self.cost_scales_ = dict(info["cost_scales"])
        saved = info.get("certificate")
        self.certificate_ = None if saved is None else _certificate_from(saved)
        self.certified_clearance_ = (self.certificate_.bound
                                     if self.certificate_ is not None
                                     and self.certificate_.certified else None)
        self.grid_margin_ = float(info.get("grid_margin", 0.0))
        if "kernel_search" not in info:
            raise TdmpError("no kernel_search entry (task models of format 3 record it)")
        search = info["kernel_search"]
        if not isinstance(search, dict):
            raise TdmpError(f"kernel_search is a {type(search).__name__}, expected an object")
        self.kernel_search_ = {}
        for n, value in search.items():
            if not (isinstance(n, str) and n.isdigit() and 0 < int(n) <= 100_000):
                raise TdmpError(f"kernel_search: {n!r} is not a kernel count")
            if isinstance(value, bool) or not isinstance(value, (int, float, str)):
                raise TdmpError(f"kernel_search[{n}]: expected a final objective or a reason, "
                                f"got {type(value).__name__}")
            self.kernel_search_[int(n)] = value if isinstance(value, str) else float(value)

    def fitted_info(self) -> dict:
        found = getattr(self, "certificate_", None)
        return {"verified": self.verified_, "kernels_optimized": self.kernels_optimized_,
                "verified_min_clearance": self.verified_min_clearance_,
                "rounds": self.rounds_, "phases": self.phases_,
                "cost_scales": self.cost_scales_,
                "certificate": None if found is None else found.to_json(),
                "grid_margin": getattr(self, "grid_margin_", 0.0),
                "kernel_search": {str(n): value for n, value in self.kernel_search_.items()}}


def _room_would_help(found) -> bool:
    """Whether a fit with more clearance may give a certificate where this one has none: the
    budget ran out, or a narrow box stayed below the clearance between sample times (both
    with every sample clear); not where a sample came too near (that query is fitted
    again instead) or the problem cannot be certified at all."""
    return (not found.certified and found.counterexample is None
            and (found.exhausted or found.where is not None))


def _certificate_from(saved: dict):
    """A ClearanceCertificate from a model file's entry (non-finite numbers as null)."""
    from .certificate import ClearanceCertificate

    def number(value, missing):
        return missing if value is None else float(value)

    if not isinstance(saved, dict):
        raise TdmpError(f"certificate is a {type(saved).__name__}, expected an object")
    example = saved.get("counterexample")
    traced = saved.get("traced", [])
    if not isinstance(traced, list) or not all(isinstance(t, str) for t in traced):
        raise TdmpError("certificate traced: expected a list of strings")
    return ClearanceCertificate(
        certified=bool(saved["certified"]), bound=number(saved["bound"], -np.inf),
        required=number(saved["required"], 0.0),
        sampled_min=number(saved.get("sampled_min"), np.inf),
        boxes=int(saved.get("boxes", 0)), seconds=number(saved.get("seconds"), 0.0),
        counterexample=None if example is None else np.asarray(example, dtype=float),
        reason=str(saved.get("reason", "")), traced=tuple(traced))
