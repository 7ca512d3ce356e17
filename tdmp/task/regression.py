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

The estimator here holds the settings and the fitted model; :mod:`tdmp.task.fitting` runs a
fit (its frame in :mod:`tdmp.task.fit_frame`), :mod:`tdmp.task.summary` and
:mod:`tdmp.task.model_file` say and store what it found.
"""

from __future__ import annotations

import time

from ..regression.rbf import RBFNetwork, most_kernels
from ..util.progress import Progress
from ..util.validation import TdmpError
from .fit_frame import closest_approaches, verification_profile
from .fitting import CERTIFY_ROUNDS, TaskFit, fit_over_kernel_counts, kernels_refusal_hint
from .model_file import restore_task_fitted, task_fitted_info
from .settings import DEFAULTS, TaskFitSettings
from .summary import KERNELS_HINT, task_model_summary

__all__ = ["CERTIFY_ROUNDS", "KERNELS_HINT", "TaskOrientedRegression", "closest_approaches",
           "verification_profile"]


class TaskOrientedRegression(RBFNetwork):
    """RBF network fitted by eq. 18: imitation plus task cost, under obstacle constraints.

    Parameters
    ----------
    n_kernels : int, optional
        N. Default: chosen by RBF-LWR's leave-one-out search.
    beta : float
        Weight of the task cost R in [0, 1); alpha = 1 - beta weights imitation.
    optimise_kernels : {"auto", True, False}
        How the fit is solved (phases of :class:`tdmp.task.strategy.TaskFitStrategy`).
        ``"auto"`` (default): LWR's kernels fixed, eq. 18 as a sequence of convex QPs over
        the output weights (feasibility first); IPOPT frees the centers and spreads only if
        that model does not verify within ``fixed_rounds`` rounds, starting from it (at most
        ``max_rounds // 2`` solves), then once more with everything free from LWR's start.
        ``True``: always the IPOPT phase over every parameter (from the fixed-kernel model).
        ``False``: fixed kernels only. ``kernels_optimised_`` records what the returned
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
        feasibility, free and restart; ``optimise_kernels=False`` needs feasibility.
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
        ``optimise_kernels`` frees them too; the imitation term measures the model's own
        predictions at the training queries. ``"kernels"``: eq. 18 as the paper writes it,
        over theta = ({c_i, Sigma_i}, N): IPOPT moves the centers and spreads, eta follows
        from the data (``output_weights``), so the regression's weights stay combinations of
        the training weights, and the imitation term is the leave-one-out error of eq. 14
        (as eq. 16 reads the same symbol). N: ``n_kernels`` if given, otherwise each of the
        ``kernel_candidates`` N with the lowest leave-one-out errors of LWR's search is
        fitted and the verified fit with the lowest final objective is kept
        (``kernel_search_``). ``optimise_kernels=False`` and ``steps`` other than the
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
    kernels_optimised_ : bool
        Whether the final model's centers and spreads were optimised (see
        ``optimise_kernels``).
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

    Notes
    -----
    The settings are checked in one place, :class:`tdmp.task.settings.TaskFitSettings`,
    which also groups them by what they control; ``.settings`` returns them as one.
    """

    method = "task"
    settings_class = TaskFitSettings
    #: Old (US) spellings still accepted, with a FutureWarning.
    renamed = {"optimize_kernels": "optimise_kernels", "kernels_optimized_": "kernels_optimised_"}

    def __init__(self, n_kernels: int | None = DEFAULTS.n_kernels, *, beta: float = DEFAULTS.beta,
                 optimise_kernels: bool | str = DEFAULTS.optimise_kernels,
                 fixed_rounds: int = DEFAULTS.fixed_rounds,
                 collocation: int | None = DEFAULTS.collocation,
                 verify_resolution: int | None = DEFAULTS.verify_resolution,
                 max_rounds: int = DEFAULTS.max_rounds,
                 max_new_queries: int = DEFAULTS.max_new_queries,
                 constraint_stride: int | None = DEFAULTS.constraint_stride,
                 constraint_band: float = DEFAULTS.constraint_band,
                 safety_margin: float = DEFAULTS.safety_margin,
                 require_verified: bool = DEFAULTS.require_verified,
                 max_iterations: int = DEFAULTS.max_iterations,
                 kernel_proximity: float = DEFAULTS.kernel_proximity, lift: str = DEFAULTS.lift,
                 weight_basis: str | int = DEFAULTS.weight_basis,
                 smooth_directions: int = DEFAULTS.smooth_directions,
                 max_sharpness: float = DEFAULTS.max_sharpness, effort: str = DEFAULTS.effort,
                 end_weight: float = DEFAULTS.end_weight,
                 end_velocity_weight: float = DEFAULTS.end_velocity_weight,
                 steps: tuple = DEFAULTS.steps, progress: bool = DEFAULTS.progress,
                 certify: bool = DEFAULTS.certify, certify_boxes: int = DEFAULTS.certify_boxes,
                 certify_seconds: float | None = DEFAULTS.certify_seconds,
                 certify_margin: float = DEFAULTS.certify_margin,
                 parameters: str = DEFAULTS.parameters,
                 output_weights: str = DEFAULTS.output_weights,
                 kernel_candidates: int = DEFAULTS.kernel_candidates,
                 end_configuration: str = DEFAULTS.end_configuration):
        self.store_settings(locals())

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
        return task_model_summary(self)

    def reaches_task_goal(self, problem) -> bool:
        """With ``end_configuration="reach"`` on an arm task that regresses its goal
        towards a ``task_goal``: the movements end at it (:meth:`tdmp.regression.base.
        Generaliser.reaches_task_goal`)."""
        return self.end_configuration == "reach" and problem.task.reaches_task_goal

    # ------------------------------------------------------------------ fitting
    def fit_targets(self, queries, targets) -> None:
        """Eq. 18 for one N (:class:`tdmp.task.fitting.TaskFit`), or over N with
        ``parameters="kernels"`` and no ``n_kernels``
        (:func:`tdmp.task.fitting.fit_over_kernel_counts`)."""
        m = len(queries)
        most = most_kernels(m, self.output_weights)
        if self.n_kernels is not None and self.n_kernels > most:
            raise TdmpError(f"TaskOrientedRegression n_kernels: {self.n_kernels} kernels for "
                            f"{m} demonstrations; at most {most} with output_weights="
                            f"{self.output_weights!r}")
        started = time.perf_counter()
        # A fit inside another (model switching's) reports through the outer one's progress.
        report = self.__dict__.pop("_outer_progress", None) or Progress(self.progress,
                                                                        "task fit")
        self.kernel_search_ = {}
        try:
            if self.parameters == "kernels" and self.n_kernels is None:
                fit_over_kernel_counts(self, report, started)
            else:
                TaskFit(self, report, started).run(queries, targets)
        except TdmpError as exc:
            if self.parameters != "kernels":
                raise
            raise TdmpError(f"{exc}{kernels_refusal_hint(self.problem_)}") from None

    # ------------------------------------------------------------------ model files
    def fitted_arrays(self) -> dict:
        return super().fitted_arrays() | {"collocation_queries": self.collocation_queries_,
                                           "verification_grid": self.verification_grid_}

    def restore_fitted(self, arrays, info) -> None:
        super().restore_fitted(arrays, info)
        restore_task_fitted(self, arrays, info)

    def fitted_info(self) -> dict:
        return task_fitted_info(self)
