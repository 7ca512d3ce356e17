"""Model switching: Algorithm 1 in full (refinement, EM over local models, task models).

:class:`ModelSwitching` (``tdmp fit --method switching``):

1. **Refinement** (step 1): every demonstration's weights are refined for the task cost under
   the clearance constraints (:class:`tdmp.QPRefinement` by default, PI2, PI^BB or
   PI^BB-CMA as options), once before the EM loop or, with ``refine_in_loop``, again after
   every EM round with eq. 28's pull towards the sample's current model prediction.
2. **Passing graph** (:meth:`ModelSwitching._initial_labels`): training queries are linked to
   their nearest neighbours (in queries normalised by ``query_bounds``) where the two
   samples' movements pass the obstacles the same way
   (:func:`tdmp.problem.passing.passing_graph`: their blend stays out of every obstacle's
   core, in any dimension and for an arm); a movement through an obstacle is linked to
   nothing. ``init="single"``: EM starts with one model holding every sample (Algorithm 1);
   ``init="sides"`` (default): with the graph's connected components (components smaller
   than ``num_min`` start in D).
3. **EM** (step 2, :func:`tdmp.switching.em.run_em`): the M-step fits each model (``m_step="task"``,
   the default: a :class:`tdmp.TaskOrientedRegression`, eq. 18, over the box of the model's
   samples (:meth:`ModelSwitching._member_box`; a model alone: its cell, the whole domain)
   with LWR's kernels fixed; ``m_step="lwr"``: RBF-LWR, eq. 26); the E-step scores sample
   j under model m by eq. 23: the imitation
   error of the LWR of m's samples (over the whole domain), leave-one-out (closed form) if j
   is in m and inside the range of m's other queries, plain otherwise (a left-out edge sample
   would be an extrapolation), and the task cost and clearance of the movement the model
   generates at q_j, with the cost normalised as

       c = alpha ||w - w_hat||^2 / s_w + beta max(0, R(w_gen) - R(w)) + kappa v / L,

   s_w the demonstrations' weight spread, R the task cost normalised to the demonstrations
   (R = 1 on average), v the clearance violation of the generated movement at q_j or of the
   model's movements halfway to j's neighbours in the model
   (:meth:`ModelSwitching._neighbourhood_violation`), L the mean path length and kappa = 100
   (a violation of 1 % of the path costs as much as an error the size of the demonstrations'
   spread). Then c = 1 is "as bad as using another demonstration", and sigma = 0.5 in eq. 22
   (exp(-c / 2 sigma), the paper's form) puts p at 0.37 there. A group without a feasible
   task model is scored by eq. 26's leave-one-out prediction, its task cost and violation
   (the soft form of eq. 18, as Algorithm 1 writes the E-step). New models are made only of
   unsorted samples linked in step 2's graph that predict each other (a group smaller than
   ``num_min`` first takes its nearest linked samples), and linked models whose union
   explains each of its samples merge (:meth:`ModelSwitching._union_scores`).
4. **Task models**: each final model is a :class:`tdmp.TaskOrientedRegression` (eq. 18) on its
   samples over its cell (:meth:`ModelSwitching._cells`: the box of the grid queries whose
   nearest training query, in the movements' own query metric, belongs to the model, widened
   by one grid step), the last EM round's fit where that box is its cell; models are fitted
   again with the whole task strategy only where the domain-wide check needs it
   (:meth:`ModelSwitching._fit_task_models`).

Prediction (``model_index``), ``selection="checked"``: among the models the prior of eq. 24
allows at the query, the one whose own prediction keeps the clearance with the lowest task
cost R; if none allowed does, any model that does; otherwise the one with the largest
clearance. The whole domain is checked on a dense grid after fitting with this rule
(``verified_min_clearance_``). ``selection="query"`` (default): from the query alone, among
the models the prior allows, the one owning the nearest training query in the query metric
of the cells (no rollout: what a single query in a control loop can afford); the fit
reports how often, and where, the two rules agree on the grid (``selection_agreement_``,
``query_selection_min_clearance_``).
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np

from ..problem.cost import task_cost_values
from ..problem.definition import Demonstrations, Problem
from ..problem.feasibility import check_feasible
from ..problem.passing import neighbour_links, passing_graph
from ..refine.cost import cost_normalisation
from ..refine.demonstrations import REFINERS, make_refiner, refine_demonstrations
from ..regression.base import Generalizer
from ..regression.rbf import RBFRegression
from ..task.regression import TaskOrientedRegression
from ..util.choices import TIE_TOLERANCE, nearest
from ..util.grid import check_batch_memory, query_grid, verification_resolution
from ..util.progress import Progress
from ..util.validation import (
    TdmpError,
    as_float_array,
    check_choice,
    check_flag,
    check_fraction,
    check_positive,
    check_seed,
    check_steps,
    format_point,
)
from .em import LIKELIHOODS, EMResult, likelihood, local_support_prior, run_em
from .selection import NearestTrainingQuery, checked_choice, gather_targets

__all__ = ["ModelSwitching"]

#: Weight of the clearance violation (per unit of mean path length) in the E-step cost.
VIOLATION_WEIGHT = 100.0
#: The optional steps of model switching (``ModelSwitching(steps=...)`` names the ones to
#: run): final models fitted on their own cells (else on the whole domain), EM's task models
#: on their side's member box (else on the box of their own samples), cells measured in the
#: movements' query metric (else in plain normalised queries), and refitting with the whole
#: task strategy the final models the domain-wide check finds wanting.
SWITCHING_STEPS = ("cells", "member-boxes", "query-metric", "escalation")
#: How EM starts (``ModelSwitching(init=...)``): one model holding every sample (Algorithm 1),
#: or one model per connected component of the passing graph.
SWITCHING_INITS = ("single", "sides")
#: How a query's local model is chosen (``ModelSwitching(selection=...)``): from the query
#: alone (eq. 24's prior and the nearest training query, no rollout), or by rolling out every
#: model's movement and checking its clearance and task cost.
SELECTIONS = ("query", "checked")


def _fit_stats(**extra) -> dict:
    """Zeroed counters of the task fits of one EM round (or of the final models)."""
    return dict.fromkeys(("fits", "reused", "nlp_solves", "qp_solves", "ipopt_iterations"),
                         0) | {"fit_seconds": 0.0} | extra


_HISTORY_COUNTS = ("models", "nlp_solves", "qp_solves", "ipopt_iterations", "fits", "reused",
                   "lwr_fallbacks")


def _checked_history(history) -> list[dict]:
    """``em_history`` as read from a model file: a list of rounds with numeric counts."""
    if not isinstance(history, list) or not all(isinstance(r, dict) for r in history):
        raise TdmpError("em_history is not a list of rounds")
    for i, entry in enumerate(history):
        for key in _HISTORY_COUNTS:
            if key in entry and (type(entry[key]) is not int or entry[key] < 0):
                raise TdmpError(f"em_history round {i}: {key} is not a count")
        for key in ("seconds", "fit_seconds"):
            if key in entry and (isinstance(entry[key], bool)
                                 or not isinstance(entry[key], (int, float))):
                raise TdmpError(f"em_history round {i}: {key} is not a number")
    return [dict(entry) for entry in history]


class ModelSwitching(Generalizer):
    """Task-oriented local models with model switching (Algorithm 1).

    Parameters
    ----------
    beta : float
        Task-cost weight in [0, 1) for refinement, the E-step cost and the task models.
    sigma : float
        Spread of eq. 22 (0.5 in the paper), on the normalised cost (module docstring).
    likelihood : {"paper", "squared"}
        The form of eq. 22 (:func:`tdmp.switching.em.likelihood`): exp(-c / 2 sigma) as the
        paper writes it, or the Gaussian of the cost exp(-c^2 / 2 sigma^2).
    p_min : float
        Minimum posterior score for a sample to join a model.
    num_min : int
        Minimum size of a model (at least 2: a model regresses from two samples); smaller
        unsorted sets are outliers, and a model that shrinks below it is removed.
    max_em_rounds : int
        Rounds per EM run (a second run follows when the create/remove guard dropped
        samples while the models were found).
    init : {"sides", "single"}
        EM's first models. ``"single"``: one model holding every sample, as Algorithm 1
        starts (eta(i, m0) = 1); EM discovers the others. ``"sides"``: one model per
        connected component of the passing graph (samples linked when neighbours and their
        movements pass the obstacles the same way, :mod:`tdmp.problem.passing`), which saves
        EM the rounds of peeling a singular point's sides apart. docs/switching.md compares
        the two.
    m_step : {"task", "lwr"}
        How each EM round fits the models. ``"task"`` (default; the paper's M-phase): eq. 18,
        a :class:`tdmp.TaskOrientedRegression` per model over its cell, so that the E-step
        scores samples against the models that will generate movements. ``"lwr"``: RBF-LWR
        (eq. 26) per model, the faster approximation; its E-step sees LWR's collisions,
        which can split a problem that one task model serves.
    refine : {"qp", "pi2", "pibb", "pibb-cma", "none"}
        (With ``refine_in_loop`` a sampling refiner draws the same noise in every EM round:
        its seed is ``random_state`` and the demonstration's index.)
    refine_in_loop : bool
        Refine again after every EM round, pulled towards the model predictions (eq. 28).
    neighbours : int, optional
        Links per sample in the initial graph (default 2 per query dimension).
    verify_resolution : int, optional
        Grid points per query dimension for the final check (default 201 / 41 / 12).
    require_verified : bool
        Raise if some grid query gets a movement closer than the clearance.
    random_state : int
        Seed of a sampling refiner (PI2, PI^BB, PI^BB-CMA); default 0, deterministic.
    steps : tuple of str
        The optional steps of :data:`SWITCHING_STEPS` to run (default: all): ``"cells"``
        (each final model fitted and checked on its own cell, else on the whole domain),
        ``"member-boxes"`` (EM's task model of a group fitted over the queries of every
        sample on its side, else over its own samples' box), ``"query-metric"`` (cells
        measured in the movements' own query metric, else in normalised queries) and
        ``"escalation"`` (final models refitted with the whole task strategy where the
        domain-wide check fails). docs/switching.md's ablation table shows what each buys.
    task_model : tdmp.TaskOrientedRegression, optional
        The settings of every local model, as an estimator (scikit-learn's meta-estimator
        convention): ``ModelSwitching(task_model=tdmp.TaskOrientedRegression(beta=0.2))``
        fits local models with beta 0.2 (this estimator's ``beta`` weighs the E-step's
        posterior). Default: ``TaskOrientedRegression(beta=beta)``. Inside EM the kernels are
        always fixed; the final models honour ``optimize_kernels=True`` (every final model
        then runs the whole strategy). ``require_verified`` and the certificate are this
        estimator's, over the whole domain: a local model need not verify on all of its
        cell's box. A dict of its settings (``--param task_model={"beta": 0.2}``, model
        files) is taken too.
    task_options : dict, optional
        The older spelling (a ``FutureWarning``): keyword arguments of every local model,
        ``beta`` this estimator's.
    selection : {"query", "checked"}
        How ``predict``, ``generate`` and ``model_index`` choose a query's local model.
        ``"query"`` (default): from the query alone, without a rollout (about 0.05 ms): among
        the models eq. 24's prior allows, the one owning the nearest training query in the
        movements' query metric (the rule the cells are drawn by). ``"checked"``: every
        model's movement is rolled out and the one that keeps the clearance with the lowest
        task cost chosen (the module docstring; the paper states no rule for a new query,
        docs/equations.md; its cost grows with the number of models, and it needs the
        problem). The fit's domain-wide check holds for
        the rule predictions use: the query rule where it keeps the clearance on the whole
        grid, otherwise the checked one (``selection_``); it reports where the two rules
        choose differently (``selection_agreement_``).
    certify : bool
        After the fit, certify each local model's clearance over its own cell, every query
        of the cell and every instant (:mod:`tdmp.task.certificate`; each model's
        ``certificate_``), and measure on the verification grid how many queries get a model
        certified on a cell that holds them (``certified_share_``). Off by default (it costs
        up to ``certify_boxes`` boxes per model). Which model a query gets is the
        selection's, checked on the grid only: this certifies the models, not the switching.
    certify_boxes : int
        The budget of each local model's certificate, in boxes.
    progress : bool
        Write lines on stderr as the fit goes: the refinement (n of M demonstrations), each
        EM round with its number of models and task fits, the final models and the
        domain-wide check (and the lines of a final model refitted with the whole task
        strategy). Off by default; ``tdmp fit`` turns it on (``--quiet`` off). It changes
        nothing in the fit, and model files do not record it.

    Attributes
    ----------
    models_ : list of TaskOrientedRegression
    labels_ : ndarray of int, shape (M,)
        Model of each training sample (-1: outlier).
    outliers_ : ndarray of int
        Indices of the samples no model took.
    centers_ : ndarray, shape (K, k)
        Centers of the models' training queries, normalised by ``query_bounds`` (eq. 24).
    cells_ : list of ndarray, shape (k, 2)
        Query box each task model was fitted and checked on.
    escalated_ : list of int
        Models fitted again with the whole task strategy because the domain-wide check
        failed with their fixed-kernel fits (usually empty).
    task_model_fits_ : dict
        Fits run and reused for the final models (``reused``: the last EM round's task
        model, where its box was the model's cell).
    em_ : EMResult
    em_history_ : list of dict
        One entry per EM round: ``models`` (scored), ``nlp_solves`` (solves of the task
        models fitted in the round), ``qp_solves``, ``ipopt_iterations``, ``fits`` (task
        models fitted), ``reused`` (groups unchanged since an earlier round, not refitted),
        ``lwr_fallbacks`` (groups whose task fit failed or did not verify on its cell,
        scored with LWR), ``fit_seconds`` (in the task fits), ``seconds``,
        ``labels`` (assignments after the round) and the EM bookkeeping of
        :class:`tdmp.switching.em.EMResult` ``rounds``.
    refined_ : RefinedDemonstrations or None
    initial_labels_ : ndarray of int
    verified_, verified_min_clearance_, verification_grid_
        The final check over the whole domain (with the checked selection).
    query_scale_ : ndarray, shape (k,)
        The query metric of the ``"query"`` selection (per normalised query dimension).
    selection_ : {"query", "checked"}
        The rule the fit's grid check holds for, which predictions use: ``selection``,
        except that a ``"query"`` selection whose choices come within the clearance
        somewhere on the verification grid falls back to ``"checked"`` (the summary says so).
        ``verified_min_clearance_`` is that rule's. ``set_params(selection="checked")`` after
        the fit makes predictions use the checked rule whatever ``selection_`` says; its
        grid clearance is ``checked_selection_min_clearance_``.
    checked_selection_min_clearance_ : float
        The smallest clearance over the verification grid with the ``"checked"`` selection.
    selection_agreement_ : float
        Share of the verification grid's queries where the ``"query"`` selection chooses the
        model the checked one chooses.
    query_selection_min_clearance_ : float
        The smallest clearance over the verification grid with the ``"query"`` selection.
    certified_share_ : float or None
        With ``certify``: the share of the verification grid's queries whose chosen local
        model is certified (``models_[g].certificate_``) on a cell that holds the query.
        ``None`` without.
    fit_seconds_ : dict
        Wall time of refinement, EM, task models and verification.
    """

    method = "switching"

    def __init__(self, *, beta: float = 0.1, sigma: float = 0.5, likelihood: str = "paper",
                 p_min: float = 0.5,
                 num_min: int = 2, max_em_rounds: int = 8, init: str = "sides",
                 m_step: str = "task",
                 refine: str = "qp",
                 refine_in_loop: bool = False, neighbours: int | None = None,
                 verify_resolution: int | None = None, require_verified: bool = True,
                 random_state: int = 0, task_model=None, task_options: dict | None = None,
                 steps: tuple = SWITCHING_STEPS, selection: str = "query",
                 certify: bool = False, certify_boxes: int = 10_000,
                 progress: bool = False):
        self.beta = check_fraction(beta, "ModelSwitching beta", below_one=True)
        self.steps = check_steps(steps, SWITCHING_STEPS, "ModelSwitching steps")
        self.sigma = check_positive(sigma, "ModelSwitching sigma")
        self.likelihood = check_choice(likelihood, LIKELIHOODS, "ModelSwitching likelihood")
        self.p_min = check_fraction(p_min, "ModelSwitching p_min")
        self.num_min = check_positive(num_min, "ModelSwitching num_min", integer=True,
                                      allow_zero=True)
        if self.num_min < 2:
            raise TdmpError(f"ModelSwitching num_min: a model needs at least 2 samples to "
                            f"regress from, got {self.num_min}")
        self.max_em_rounds = check_positive(max_em_rounds, "ModelSwitching max_em_rounds",
                                            integer=True)
        self.init = check_choice(init, SWITCHING_INITS, "ModelSwitching init")
        self.m_step = check_choice(m_step, ("task", "lwr"), "ModelSwitching m_step")
        self.refine = check_choice(refine, (*REFINERS, "none"), "ModelSwitching refine")
        self.refine_in_loop = bool(refine_in_loop)
        if self.refine_in_loop and refine == "none":
            raise TdmpError("ModelSwitching refine_in_loop: needs a refine method")
        self.neighbours = (None if neighbours is None else
                           check_positive(neighbours, "ModelSwitching neighbours",
                                          integer=True))
        self.verify_resolution = (None if verify_resolution is None else
                                  check_positive(verify_resolution,
                                                 "ModelSwitching verify_resolution",
                                                 integer=True))
        self.require_verified = check_flag(require_verified, "ModelSwitching require_verified")
        self.random_state = check_seed(random_state, "ModelSwitching random_state",
                                       optional=False)
        self.task_model, self.task_options = task_model, task_options
        self._local = self._local_settings(task_model, task_options)
        self.selection = check_choice(selection, SELECTIONS, "ModelSwitching selection")
        self.certify = check_flag(certify, "ModelSwitching certify")
        self.certify_boxes = check_positive(certify_boxes, "ModelSwitching certify_boxes",
                                            integer=True)
        self.progress = check_flag(progress, "ModelSwitching progress")


    def _local_settings(self, task_model, task_options) -> dict:
        """The settings of every local TaskOrientedRegression, checked: those of
        ``task_model`` (an estimator, or a dict of its settings as model files and
        ``--param task_model=...`` give it), or ``beta`` and ``task_options`` (the older
        spelling); ``self.task_model`` and ``self.task_options`` are set to what was given
        (``task_model`` as an estimator, ``task_options`` as validated values)."""
        if task_model is not None and task_options is not None:
            raise TdmpError("ModelSwitching: give the local models' settings as task_model "
                            "(a tdmp.TaskOrientedRegression) or task_options, not both")
        if task_options is not None:
            warnings.warn("ModelSwitching task_options is the older spelling; give "
                          "task_model=tdmp.TaskOrientedRegression(...) instead", FutureWarning,
                          stacklevel=4)
            if not isinstance(task_options, dict):
                raise TdmpError(f"ModelSwitching task_options: expected a dict of "
                                f"TaskOrientedRegression settings, got "
                                f"{type(task_options).__name__}")
            if "progress" in task_options:
                raise TdmpError("ModelSwitching task_options progress: give it as "
                                "ModelSwitching(progress=...)")
            try:
                checked = TaskOrientedRegression(beta=self.beta, **task_options)
            except TypeError as exc:
                raise TdmpError(f"ModelSwitching task_options: {exc}") from None
        elif task_model is None:
            checked = TaskOrientedRegression(beta=self.beta)
        elif isinstance(task_model, dict):
            from ..util.params import check_setting_names

            check_setting_names(TaskOrientedRegression, task_model,
                                "ModelSwitching task_model")
            checked = TaskOrientedRegression(**task_model)
        elif isinstance(task_model, TaskOrientedRegression):
            checked = task_model
        else:
            raise TdmpError(f"ModelSwitching task_model: expected a "
                            f"tdmp.TaskOrientedRegression, got {type(task_model).__name__}")
        # The values as TaskOrientedRegression validated them (plain floats and bools, not
        # numpy scalars or Fractions): model files store them as JSON.
        settings = checked.get_params()
        if "feasibility" not in settings["steps"]:
            raise TdmpError("ModelSwitching task_model steps: EM's task models run the "
                            "feasibility step (fixed kernels, bounded time); keep it")
        if task_options is not None:
            self.task_model, self.task_options = None, {
                name: settings[name] for name in task_options}
            return {"beta": self.beta} | self.task_options
        if task_model is not None:
            self.task_model = TaskOrientedRegression(**settings)
            settings.pop("progress")
            return settings
        return {"beta": self.beta}

    def model_params(self) -> dict:
        """:meth:`Generalizer.model_params`, the local models' estimator as its settings
        (model files are JSON)."""
        params = super().model_params()
        if params["task_model"] is not None:
            params["task_model"] = params["task_model"].model_params()
        return params

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _sizes(labels, k: int) -> list[int]:
        return [int(np.sum(labels == g)) for g in range(k)]

    def _normalise(self, queries) -> np.ndarray:
        bounds = self.bounds_
        return (np.atleast_2d(queries) - bounds[:, 0]) / (bounds[:, 1] - bounds[:, 0])

    def _task_costs(self, queries, targets, problem=None, cost_scales=None):
        """(R, clearance) of the movements of ``targets`` at ``queries`` on ``problem``
        (default the problem fitted on, and its cost scales)."""
        if problem is None:
            problem, cost_scales = self.problem_, self.cost_scales_
        weights, starts, goals = self.movement_parameters(problem, queries, targets)
        costs = task_cost_values(problem, cost_scales, queries, weights, starts, goals)
        paths = problem.dmp.rollout(weights, starts, goals, problem.times)
        return costs, problem.task.min_clearance(queries, paths)

    def sample_costs(self, targets, predictions, queries, task_predictions=None,
                     neighbourhood_violation=None) -> np.ndarray:
        """Eq. 23 with the module's normalisation, per sample: shape (n,).

        ``predictions`` give the imitation error; ``task_predictions`` (default the same) the
        task cost and the clearance violation; ``neighbourhood_violation`` (n,), if given,
        the violation counted where it is larger than the sample's own (the model's
        movements between the sample and its neighbours, :meth:`_neighbourhood_violation`).
        """
        if task_predictions is None:
            task_predictions = predictions
        spread = self.weight_spread_
        n_w = self.dim_ * self.dmp_.n_basis
        error = np.sum((targets[:, :n_w] - predictions[:, :n_w]) ** 2, axis=1) / spread
        if self.goal_regressed_:
            goal_error = np.sum((targets[:, n_w:] - predictions[:, n_w:]) ** 2, axis=1)
            error = error + goal_error / self.path_length_**2
        r_pred, clearance = self._task_costs(queries, task_predictions)
        r_own, _ = self._task_costs(queries, targets)
        violation = np.maximum(self.problem_.task.clearance - clearance, 0.0)
        if neighbourhood_violation is not None:
            violation = np.maximum(violation, neighbourhood_violation)
        return ((1 - self.beta) * error + self.beta * np.maximum(r_pred - r_own, 0.0)
                + VIOLATION_WEIGHT * violation / self.path_length_)

    # ------------------------------------------------------------------ fitting
    def _orientation_estimator(self):
        # one LWR over the whole domain: an orientation has no side of an obstacle to take
        return RBFRegression()

    def fit_targets(self, queries, targets) -> None:
        if len(queries) < 2:
            raise TdmpError(f"model switching: needs at least 2 demonstrations, got "
                            f"{len(queries)}")
        try:
            self._fit_switching(queries, targets)
        finally:
            # this fit's working state (its fits shared between rounds, its counters and
            # progress) never outlives it, whether it ended or failed
            for name in ("_fits", "_em_stats", "_round_stats", "_report"):
                self.__dict__.pop(name, None)

    def _fit_switching(self, queries, targets) -> None:
        """:meth:`fit_targets`' work: refinement, EM, the final models, their checks."""
        started = time.perf_counter()
        problem = self.problem_
        task = problem.task
        self._report = report = Progress(self.progress, "switching")
        self.bounds_ = task.query_bounds
        resolution = self._resolution()
        check_batch_memory(float(resolution) ** len(self.bounds_), problem.times.size,
                           problem.demos.dim, f"model switching: the verification grid of "
                                              f"{resolution} queries per dimension "
                                              f"(verify_resolution)")
        # no EM for a task no movement can keep: one line before anything is solved
        check_feasible(problem, np.vstack([queries, query_grid(self.bounds_, resolution)]),
                       "model switching")
        norm = cost_normalisation(problem)
        self.cost_scales_ = norm.scales
        self.weight_spread_ = norm.weight_spread
        self.path_length_ = norm.length
        seconds = {}
        self.refined_ = None
        if self.refine != "none":
            targets = self._refine()
        seconds["refinement"] = time.perf_counter() - started
        self.refined_targets_ = targets

        tic = time.perf_counter()
        # Fits (task models and LWRs) are shared between rounds, and with the final models,
        # within this fit only: a group whose samples and cell did not change is not
        # fitted again.
        self._fits, self._em_stats = {}, []
        self.initial_labels_ = self._initial_labels(queries, targets)
        report.line(f"passing graph of {len(queries)} demonstrations: "
                    f"{self.initial_links_['components']} component(s); EM starts with "
                    f"{int(self.initial_labels_.max()) + 1} model(s) (init={self.init!r})")
        em, history = self._em(self.initial_labels_, queries)
        if self.refine_in_loop:
            for _ in range(self.max_em_rounds):
                pulls = self._loo_predictions(em.labels, queries, self.refined_targets_)
                previous = em.labels
                self.refined_targets_ = self._refine(pull_targets=pulls)
                self._fits = {}          # fitted on the previous refinement's targets
                em, history = self._em(previous, queries)
                if np.array_equal(em.labels, previous):
                    break
        self.em_ = em
        self.labels_ = em.labels
        self.outliers_ = em.outliers
        self.em_history_ = history
        seconds["em"] = time.perf_counter() - tic
        report.line(f"EM {em.stop_reason}: {em.n_models} model(s) of sizes "
                    f"{self._sizes(em.labels, em.n_models)}, {len(em.outliers)} outlier(s), "
                    f"{seconds['em']:.1f} s")

        tic = time.perf_counter()
        self._round_stats = _fit_stats()
        self._fit_task_models(queries)
        self._certify_cells()
        self.task_model_fits_ = self._round_stats
        seconds["task_models"] = time.perf_counter() - tic
        seconds["total"] = time.perf_counter() - started
        self.fit_seconds_ = seconds
        if not self.verified_ and self.require_verified:
            bad = self.verification_grid_[self._worst_grid_query]
            raise TdmpError(f"model switching: with {len(self.models_)} model(s) the movement "
                            f"for query {format_point(bad)} comes within "
                            f"{self.verified_min_clearance_:.3g} of an obstacle (clearance "
                            f"{task.clearance:g}); try a smaller p_min, or more "
                            f"demonstrations near that query")

    def _em(self, initial_labels, queries) -> tuple[EMResult, list[dict]]:
        """EM (:func:`tdmp.switching.em.run_em`) from ``initial_labels``: (result, the history
        of its rounds). New models are made of samples linked in the passing graph (a group
        smaller than ``num_min`` takes its nearest linked samples), and linked models whose
        union explains every one of its samples (:meth:`_union_scores`) merge."""
        z = self._normalise(queries)
        distances = np.linalg.norm(z[:, None] - z[None], axis=2)
        history, labels = [], initial_labels
        # A second run from the first's result gives the samples the create/remove guard
        # dropped for good while the models were still being found (peeling one model apart
        # makes and unmakes small ones) one more chance against the final models.
        for attempt in range(2):
            first = len(self._em_stats)
            # the second run's unsorted samples are the dropped ones: not a model by default
            em = run_em(labels, lambda current: self._e_step(current, queries),
                        p_min=self.p_min, num_min=self.num_min,
                        max_rounds=self.max_em_rounds, adjacency=self.adjacency_,
                        self_scores=self._self_scores, distances=distances,
                        merge_scores=self._union_scores, unsorted_models=attempt == 0)
            history += self._history(em, self._em_stats[first:])
            dropped = any(info.get("dropped") for info in em.rounds)
            if not (dropped and em.stop_reason.startswith("converged")):
                break
            labels = em.labels
        return em, history

    def _union_scores(self, group) -> np.ndarray:
        """Eq. 22's score of each sample of ``group`` under one model of the group, scored as
        the E-step would score it (for merging two models): the M-step's model of the group
        over its member box (:meth:`_m_step`: the task model, or the LWR where no feasible
        task model exists), its movements at the samples and between them and their
        neighbours in the group. Scored with the LWR alone instead, two pieces of one side
        stayed apart: the LWR's blend of two neighbours can cut into the obstacle where the
        task model keeps clear (docs/equations.md, "Eq. 23's task terms")."""
        group = np.asarray(group, dtype=int)
        queries = self.problem_.demos.queries
        z = self._normalise(queries)
        generated, imitated, generator = self._m_step(group, self._member_box(group), queries,
                                                      self._interior(z[group]),
                                                      label="merge check")
        costs = self.sample_costs(self.refined_targets_, imitated, queries, generated,
                                  self._neighbourhood_violation(generator, group, queries))
        return likelihood(costs[group], self.sigma, self.likelihood)

    def _history(self, em: EMResult, stats: list[dict]) -> list[dict]:
        """The M-/E-step statistics of each round of one EM run (``stats``: its E-steps)
        beside EM's bookkeeping."""
        history = [dict(step) | dict(info) for step, info in zip(stats, em.rounds)]
        if len(stats) > len(em.rounds):
            # max_em_rounds reached: EM scored (and fitted) the final groups once more.
            history.append(dict(stats[-1]) | {"models": em.n_models, "final_scoring": True,
                                              "labels": em.labels.tolist()})
        return history

    def _refine(self, pull_targets=None):
        problem = self.problem_
        refiner = make_refiner(self.refine, random_state=self.random_state, beta=self.beta)
        pulls = None
        if pull_targets is not None:
            pulls, _ = self.split_targets(pull_targets)
            refiner = make_refiner(self.refine, random_state=self.random_state, beta=self.beta,
                                   pull=1.0)
        what = (f"refining ({self.refine}"
                f"{', pulled towards the models' if pulls is not None else ''})")
        with self._report.counter(problem.demos.n_demos, what, "demo") as counter:
            refined = refine_demonstrations(problem, refiner, pull_targets=pulls,
                                            progress=lambda done, total: counter.update())
        self.refined_ = refined
        goals = problem.demos.trajectories[:, -1]
        return self.targets_from(refined.weights, goals)

    def _sub_problem(self, indices, bounds=None) -> Problem:
        problem = self.problem_
        demos = problem.demos
        weights, _ = self.split_targets(self.refined_targets_[indices])
        trajectories = demos.trajectories[indices]
        movements = problem.dmp.rollout(weights, trajectories[:, 0], trajectories[:, -1],
                                        demos.times)
        sub = Demonstrations(demos.queries[indices], np.ascontiguousarray(movements),
                             demos.times, source=f"{demos.source} (model samples)")
        task = problem.task
        if bounds is not None:
            task = dataclasses.replace(task, query_bounds=[tuple(b) for b in bounds])
        return Problem(problem.dmp, task, sub, warn=False)

    def _initial_labels(self, queries, targets) -> np.ndarray:
        """The passing graph of the samples' movements, and EM's first models from it.

        Two samples are linked when they are neighbours in query space and their movements
        pass the obstacles the same way (:func:`tdmp.problem.passing.passing_graph`: the
        blend of the two stays out of every obstacle's core), in any dimension and for an
        arm; a movement through an obstacle is linked to nothing, so that it does not cut
        its neighbours apart. EM makes new models only of linked samples.
        ``init="single"``: one model holds every sample (Algorithm 1's eta(i, m0) = 1).
        ``init="sides"``: the graph's connected components are the first models (smaller
        ones than ``num_min`` start in D).
        """
        m = len(queries)
        problem = self.problem_
        weights, goals = self.split_targets(targets)
        goals = problem.goals(queries) if goals is None else goals
        movements = problem.dmp.rollout(weights, problem.starts(queries), goals, problem.times)
        graph = passing_graph(problem.task, queries, movements, neighbours=self.neighbours)
        self.adjacency_ = graph.adjacency
        self.passing_labels_ = graph.labels
        self.initial_links_ = {"links": len(graph.links), "kept": int(np.sum(graph.crossed < 0)),
                               "components": graph.n_components}
        if self.init == "single":
            return np.zeros(m, dtype=int)
        labels = graph.labels
        sizes = np.bincount(labels[labels >= 0], minlength=graph.n_components)
        return np.where((labels >= 0) & (sizes[np.maximum(labels, 0)] >= self.num_min),
                        labels, -1)

    def _lwr(self, indices, task_model=None) -> RBFRegression:
        """RBF-LWR on the samples ``indices`` over the whole domain, fitted once per fit.
        Where ``task_model`` (eq. 18 on the same samples) started from an LWR with the same
        settings over the same domain (a model alone's cell is the whole domain), that LWR
        (its ``lwr_``) is this one."""
        key = ("lwr", tuple(int(i) for i in indices))
        if key not in self._fits:
            lwr = RBFRegression(n_kernels=None if len(indices) > 2 else 1)
            start = getattr(task_model, "lwr_", None)
            if (start is not None and start.get_params() == lwr.get_params()
                    and np.array_equal(np.asarray(task_model.problem_.task.query_bounds),
                                       self.bounds_)):
                self._fits[key] = start
            else:
                self._fits[key] = lwr.fit(self._sub_problem(indices))
        return self._fits[key]

    def _loo_predictions(self, labels, queries, targets) -> np.ndarray:
        """Each sample's prediction by its own model without it (or its targets if alone)."""
        predictions = targets.copy()
        for g in range(int(labels.max()) + 1):
            members = np.flatnonzero(labels == g)
            if members.size < 2:
                continue
            predictions[members] = self._lwr(members).leave_one_out()
        return predictions

    @staticmethod
    def _interior(z: np.ndarray) -> np.ndarray:
        """Which samples lie within the other samples' range in every query dimension."""
        inside = np.ones(len(z), dtype=bool)
        # on a sample's boundary (a regular grid, an axis that does not vary) is inside
        slack = TIE_TOLERANCE * max(1.0, float(np.abs(z).max()))
        for j in range(len(z)):
            others = np.delete(z, j, axis=0)
            inside[j] = np.all((z[j] >= others.min(axis=0) - slack)
                               & (z[j] <= others.max(axis=0) + slack))
        return inside

    def _self_scores(self, group) -> np.ndarray:
        """Eq. 22's score of each sample of a candidate new model, left out of it (LWR).

        Imitation only (the task terms are those of the sample's own movement): whether the
        group's samples predict each other, not whether LWR's blend of them collides. A
        group that is a whole connected component of the passing graph scores 1: it is a
        model ``init="sides"`` starts with (EM from one model reaches it when the model
        serves none of its samples; with few samples per side, neighbours that far apart do
        not predict each other).
        """
        group = np.asarray(group, dtype=int)
        passing = self.passing_labels_
        component = passing[group[0]]
        if component >= 0 and np.array_equal(np.sort(group),
                                              np.flatnonzero(passing == component)):
            return np.ones(group.size)
        targets = self.refined_targets_[group]
        loo = self._lwr(group).leave_one_out()
        costs = self.sample_costs(targets, loo, self.problem_.demos.queries[group], targets)
        return likelihood(costs, self.sigma, self.likelihood)

    def _task_model(self, members, cell, *, full: bool = False,
                    label: str = "task model") -> TaskOrientedRegression:
        """Eq. 18 on ``members`` over ``cell``, fitted once per (samples, cell, mode) in a fit.

        ``full=False`` (the EM M-step, and every final model first): LWR's kernels fixed,
        the SCP of :class:`tdmp.task.strategy.FixedKernelSCP` only, returned even if its
        cell's grid is not clean (``verified_`` says so): bounded time in every round.
        ``full=True``: the whole strategy with ``task_options`` (IPOPT if need be), for a
        final model the domain-wide check found wanting. Raises TdmpError (remembered
        too: the same group fails the same way again). ``label`` names the fit in the
        progress lines: every line of a full fit, a line of an EM fit only after seconds
        of silence.
        """
        bounds = np.array(cell, dtype=float)
        # A cell that is a single point along a dimension cannot be a query domain.
        flat = bounds[:, 1] <= bounds[:, 0]
        span = self.bounds_[:, 1] - self.bounds_[:, 0]
        bounds[flat, 0] -= 1e-6 * span[flat]
        bounds[flat, 1] += 1e-6 * span[flat]
        key = (tuple(int(i) for i in members), bounds.tobytes(), full)
        if key not in self._fits:
            # Two samples leave leave-one-out nothing to choose: one kernel.
            options = ({"n_kernels": 1} | self._local if len(members) < 3
                       else dict(self._local))
            options["require_verified"] = False
            if not full and options.get("parameters", "weights") == "weights":
                # bounded time per round: the fixed-kernel SCP only (eq. 18 over the
                # kernels, parameters="kernels", is an IPOPT phase every time)
                options["optimize_kernels"] = False
            # the cells are checked on their grids; one network's certificate is not
            # model switching's (tdmp.task.certificate)
            model = TaskOrientedRegression(**({"certify": False} | options))
            # the one long fit of model switching (IPOPT) says everything it does
            model.report_to(self._report.nested(f"{label} ({len(members)} samples)",
                                                quiet=not full))
            try:
                self._fits[key] = model.fit(self._sub_problem(members, bounds))
            except TdmpError as exc:
                self._fits[key] = exc
            self._round_stats["fits"] += 1
            self._round_stats["fit_seconds"] += getattr(model, "fit_seconds_", 0.0)
            for name, count in model.solve_counts().items():
                self._round_stats[name] += count
        else:
            self._round_stats["reused"] += 1
        result = self._fits[key]
        if isinstance(result, TdmpError):
            raise result
        return result

    def _m_step(self, members, cell, queries, interior, *, label: str = "task model"):
        """The group's model: (its movements' weights at ``queries``, imitation estimates,
        the model that generates them: the task model, or the LWR).

        ``m_step="task"``: eq. 18's task model on the group's cell gives the movements (the
        paper's M-phase); if that fit fails, or does not verify on the cell, the group is
        scored with LWR this round (counted as a fallback). ``m_step="lwr"``: RBF-LWR
        (eq. 26) gives them, the faster approximation. The imitation estimates are the
        LWR's on the group's samples (over the whole domain), leave-one-out (eq. 26, closed
        form) for members inside the range of the others.
        """
        model = fitted = None
        if self.m_step == "task":
            try:
                model = fitted = self._task_model(members, cell, label=label)
            except TdmpError:
                self._round_stats["lwr_fallbacks"] += 1
            else:
                if not model.verified_:
                    # Its constraints do not hold on its cell: not a model of eq. 18, and
                    # the SCP's answer to an impossible cell (one that reaches across a
                    # singular point) can be far worse than its start, driving its own
                    # samples out of the model one by one.
                    self._round_stats["lwr_fallbacks"] += 1
                    model = None
        # Over the whole domain, not the cell, as for the LWR M-step: RBF-LWR places its
        # kernels by the domain, and cells that changed shape changed which samples
        # scored as outliers.
        lwr = self._lwr(members, fitted)
        imitated = lwr.predict_targets(queries)
        imitated[members[interior]] = lwr.leave_one_out()[interior]
        # Without a feasible model of eq. 18 the group is scored as Algorithm 1 writes it:
        # eq. 26's leave-one-out prediction, its task cost and clearance (eq. 18's obstacle
        # terms as a penalty, the soft form). Scored on the plain prediction instead, each
        # member would be its own movement again (p = 1 everywhere), and one model holding
        # both sides of a singular point would never split.
        generator = lwr if model is None else model
        generated = imitated.copy() if model is None else model.predict_targets(queries)
        return generated, imitated, generator

    def _e_step(self, labels, queries) -> np.ndarray:
        """M-step per model and the posterior scores (M, K) of eqs. 21-24."""
        tic = time.perf_counter()
        self._round_stats = _fit_stats(lwr_fallbacks=0)
        targets = self.refined_targets_
        m = len(queries)
        k = int(labels.max()) + 1
        costs = np.full((m, k), np.inf)
        centers = np.zeros((k, queries.shape[1]))
        z = self._normalise(queries)
        # A model alone is fitted over its cell, the whole domain: the final model then is
        # this fit, and there is no other side for its box to reach into.
        cells = self._cells(labels, k) if k == 1 else None
        for g in range(k):
            members = np.flatnonzero(labels == g)
            centers[g] = z[members].mean(axis=0)
            # Imitation (eq. 23's first term) measures whether sample j agrees with the
            # model's other samples: leave-one-out for a sample inside their range; for a
            # sample on the edge the left-out prediction is an extrapolation, which says
            # little about whether it belongs, so its own prediction is used. It is the
            # LWR's even with the task M-step: a task model bends its fit where the
            # constraints force it, most where an outlier still in the group drags it into
            # an obstacle, and scoring imitation on that bend expels good neighbours and
            # splits one-sided problems. Task cost and clearance: of what the model will
            # generate there.
            box = cells[g] if cells is not None else self._member_box(members)
            generated, imitated, generator = self._m_step(
                members, box, queries, self._interior(z[members]),
                label=f"EM round {len(self._em_stats) + 1}, model {g}")
            costs[:, g] = self.sample_costs(
                targets, imitated, queries, generated,
                self._neighbourhood_violation(generator, members, queries))
        allowed = local_support_prior(z, centers)
        stats = self._round_stats
        stats["seconds"] = time.perf_counter() - tic
        self._em_stats.append(stats)
        fallbacks = stats["lwr_fallbacks"]
        self._report.line(
            f"EM round {len(self._em_stats)}: {k} model(s) of sizes {self._sizes(labels, k)}, "
            f"{int(np.sum(labels < 0))} unsorted; {stats['fits']} task fit(s) "
            f"({stats['reused']} reused, {stats['qp_solves']} QPs"
            f"{f', {fallbacks} LWR fallback(s)' if fallbacks else ''}), "
            f"{stats['seconds']:.1f} s")
        return likelihood(costs, self.sigma, self.likelihood) * allowed

    def _neighbourhood_violation(self, generator, members, queries) -> np.ndarray:
        """Per sample j, the clearance violation of ``generator``'s movements halfway between
        q_j and its neighbours in the model: shape (M,).

        A member's neighbours are its links among the members (nearest neighbours and the
        minimum spanning tree, :func:`tdmp.problem.passing.neighbour_links`, in normalised
        queries); another sample's, its nearest members. Eq. 18 holds its model to the
        clearance between the training queries too (its collocation queries); scoring only
        at the samples' own queries missed the one place where a model holding both sides of
        a singular point fails: between them. (An LWR with leave-one-out kernels steps from
        one side to the other between two samples, and predicts each of them, left out or
        not, on its own side.) A violation between two members is charged to both, the
        samples a model serving them would bend.
        """
        m = len(queries)
        violation = np.zeros(m)
        if not self.problem_.task.has_obstacles or members.size == 0:
            return violation
        z = self._normalise(queries)
        n_links = self.neighbours or 2 * queries.shape[1]
        own = members[neighbour_links(z[members], n_links)]
        others = np.setdiff1d(np.arange(m), members)
        nearest_members = np.argsort(
            np.linalg.norm(z[others][:, None] - z[members][None], axis=2), axis=1,
            kind="stable")[:, :n_links]
        outside = np.stack([np.repeat(others, nearest_members.shape[1]),
                            members[nearest_members].ravel()], axis=1)
        links = np.concatenate([own, outside]).astype(int)
        if links.size == 0:
            return violation
        midpoints = 0.5 * (queries[links[:, 0]] + queries[links[:, 1]])
        _, clearance = self._task_costs(midpoints, generator.predict_targets(midpoints))
        shortfall = np.maximum(self.problem_.task.clearance - clearance, 0.0)
        np.maximum.at(violation, links[:, 0], shortfall)
        np.maximum.at(violation, links[:len(own), 1], shortfall[:len(own)])
        return violation

    def _cells(self, labels, k: int):
        """Per model, the query box it is fitted and checked on.

        The box of the grid queries whose nearest training query (in the metric of
        :meth:`_query_metric`) the model owns, widened
        by one grid step on every side (within ``query_bounds``): boxes of neighbouring
        models then overlap, where the bare boxes left a strip one grid step wide between
        them that no model was checked on (a dense check found movements there 0.005
        inside the clearance).
        """
        if "cells" not in self.steps:
            return [self.bounds_.copy() for _ in range(k)]
        resolution = self._resolution()
        grid = query_grid(self.bounds_, resolution)
        scale = self._query_metric()
        z_grid = self._normalise(grid) * scale
        owned = labels >= 0
        z_train = self._normalise(self.problem_.demos.queries[owned]) * scale
        # a grid query midway between two samples goes to the first, whatever the rounding
        closest = nearest(np.linalg.norm(z_grid[:, None] - z_train[None], axis=2),
                          scale=float(np.linalg.norm(scale)))
        owner = labels[owned][closest]
        cells = []
        for g in range(k):
            points = grid[owner == g]
            cells.append(self._widened_box(points) if len(points) else self.bounds_.copy())
        return cells

    def _widened_box(self, points) -> np.ndarray:
        """The box of query ``points`` widened by one verification-grid step on every side,
        within ``query_bounds``: shape (k, 2)."""
        step = (self.bounds_[:, 1] - self.bounds_[:, 0]) / max(self._resolution() - 1, 1)
        box = np.stack([points.min(axis=0) - step, points.max(axis=0) + step], axis=1)
        return np.clip(box, self.bounds_[:, :1], self.bounds_[:, 1:])

    def _member_box(self, members) -> np.ndarray:
        """The box of the EM M-step's task model: the queries of every sample whose movement
        passes the obstacles the way its own samples do (in the same component of the
        passing graph, :meth:`_initial_labels`), widened by one verification-grid step on every side
        (within ``query_bounds``).

        Not the model's cell of :meth:`_cells`: in 2-D that box can reach across a singular
        point (the other side's samples all at one end of the second query), and a model
        held to be feasible there bends its movements at its own samples, far beyond the
        demonstrations' task cost at a corner sample, which then leaves the model and splits
        its side in two (docs/switching.md). Not its own samples' box alone either: samples
        of its side outside that box, cut off in the neighbour graph, are then scored on an
        extrapolation and stay a model of their own (a 2-D two-sided problem whose side's
        samples form two clusters gets three models for two sides).
        """
        if "member-boxes" not in self.steps:
            return self._widened_box(self.problem_.demos.queries[members])
        passing = self.passing_labels_
        own = set(passing[members].tolist()) - {-1}
        side = np.flatnonzero(np.isin(passing, sorted(own)))
        return self._widened_box(
            self.problem_.demos.queries[np.union1d(members, side).astype(int)])

    def _query_metric(self) -> np.ndarray:
        """Per normalised query dimension, how much the movements change along it.

        The norms of the columns of the least-squares linear map from normalised queries to
        the refined weights, over the largest: a query dimension the movements hardly
        depend on (an obstacle's size beside a goal position) then separates the models'
        cells little. With plain normalised distances a model's cell reached across a
        singular point wherever the second query differed more than the goal did, and the
        model had to be feasible there too (IPOPT was needed in 2 of 40 two-sided problems).
        """
        z = self._normalise(self.problem_.demos.queries)
        if "query-metric" not in self.steps:
            return np.ones(z.shape[1])
        design = np.hstack([np.ones((len(z), 1)), z])
        n_w = self.dim_ * self.dmp_.n_basis
        slopes = np.linalg.lstsq(design, self.refined_targets_[:, :n_w], rcond=None)[0][1:]
        norms = np.linalg.norm(slopes, axis=1)
        if not np.all(np.isfinite(norms)) or norms.max() <= 0:
            return np.ones(z.shape[1])
        return np.maximum(norms / norms.max(), 1e-3)

    def _fit_task_models(self, queries) -> None:
        """The final task models, then the check over the whole domain.

        Each model is first the fixed-kernel fit of the last EM round (the same samples and
        cell: not solved again). If the domain-wide check fails, the models that did not
        verify on their own cells are fitted again with the whole strategy of
        ``task_options`` (IPOPT where the fixed kernels fall short) and the domain is
        checked again. A model need not verify on all of its box (in 2-D the box of its
        cell reaches beyond the region where it is selected, at a singular point across
        the obstacle): what counts is the domain-wide check of the selection rule.
        """
        k = self.em_.n_models
        if k == 0:
            raise TdmpError("model switching: every sample ended as an outlier")
        z = self._normalise(queries)
        self.centers_ = np.stack([z[self.labels_ == g].mean(axis=0) for g in range(k)])
        self.query_scale_ = self._query_metric()
        self.cells_ = self._cells(self.labels_, k)
        groups = [np.flatnonzero(self.labels_ == g) for g in range(k)]

        def fitted(g, full):
            try:
                return self._task_model(groups[g], self.cells_[g], full=full,
                                        label=f"final model {g}")
            except TdmpError as exc:
                raise TdmpError(f"model switching: local model {g} (queries "
                                f"{', '.join(format_point(q) for q in queries[groups[g]])}): "
                                f"{exc}") from None

        # optimize_kernels=True asks for the whole strategy on every final model.
        full = self._local.get("optimize_kernels", "auto") is True
        report = self._report
        started = time.perf_counter()
        self.models_ = [fitted(g, full) for g in range(k)]
        report.line(f"{k} final task model(s) ({self._round_stats['reused']} from EM's last "
                    f"round, {self._round_stats['fits']} fitted), "
                    f"{time.perf_counter() - started:.1f} s")
        self._verify()
        self.escalated_ = []
        if not self.verified_ and not full and "escalation" in self.steps:
            self.escalated_ = [g for g, model in enumerate(self.models_)
                               if not model.verified_]
            if self.escalated_:
                report.line(f"model(s) {', '.join(map(str, self.escalated_))} did not verify "
                            f"on their cells: refitting with the whole task strategy")
            for g in self.escalated_:
                self.models_[g] = fitted(g, True)
            if self.escalated_:
                self._verify()

    def _resolution(self) -> int:
        k = self.query_dim_
        return self.verify_resolution or verification_resolution(k)

    def _verify(self) -> None:
        started = time.perf_counter()
        grid = query_grid(self.bounds_, self._resolution())
        _, choice, clearance, every = self._checked_selection(grid, every=True)
        self.verification_grid_ = grid
        needed = self.problem_.task.clearance
        by_query = self._query_selection(grid)
        self.selection_agreement_ = float(np.mean(by_query == choice))
        by_query_clearance = every[by_query, np.arange(len(grid))]
        self.query_selection_min_clearance_ = float(by_query_clearance.min())
        self.checked_selection_min_clearance_ = float(clearance.min())
        # The rule predictions use is the one the grid check holds for: the query rule
        # where it keeps the clearance on the whole grid, otherwise the checked one (which
        # the prediction then pays for with a rollout of every model).
        self.selection_ = ("query" if self.selection == "query"
                           and self.query_selection_min_clearance_ >= needed else "checked")
        used = by_query_clearance if self.selection_ == "query" else clearance
        self._worst_grid_query = int(np.argmin(used))
        self.verified_min_clearance_ = float(used.min())
        self.verified_ = bool(self.verified_min_clearance_ >= needed)
        fallback = (" (not kept by the query rule: predictions choose by checking every "
                    "model)" if self.selection != self.selection_ else "")
        self._report.line(f"checked {len(grid)} grid queries over the whole domain: worst "
                          f"clearance {float(clearance.min()):.4g} (needs {needed:g}; "
                          f"{self.query_selection_min_clearance_:.4g} choosing by the query "
                          f"alone, the same model at {100 * self.selection_agreement_:.1f} % "
                          f"of them){fallback}, {time.perf_counter() - started:.1f} s")

    # ------------------------------------------------------------------ prediction
    def _checked_selection(self, queries, problem=None, *, every: bool = False):
        """(targets, model index, clearance) by the ``"checked"`` rule
        (:func:`tdmp.switching.selection.checked_choice`), the movements scored on
        ``problem`` (default the problem fitted on); ``every``: also every model's clearance
        at each query, (K, n)."""
        if problem is None:
            if not hasattr(self, "problem_"):
                raise TdmpError("model switching: a loaded model needs the problem to choose "
                                "between its models; use generate(queries, problem)")
            problem = self.problem_
        # A loaded model has no cost scales: the problem's own (what fit computes).
        cost_scales = self.__dict__.get("cost_scales_") or cost_normalisation(problem).scales
        n, k = len(queries), len(self.models_)
        allowed = local_support_prior(self._normalise(queries), self.centers_)
        all_targets = np.stack([model.predict_targets(queries) for model in self.models_])
        costs = np.empty((k, n))
        clearance = np.empty((k, n))
        for g in range(k):
            costs[g], clearance[g] = self._task_costs(queries, all_targets[g], problem,
                                                      cost_scales)
        choice = checked_choice(costs, clearance, allowed, problem.task.clearance)
        index = np.arange(n)
        chosen = all_targets[choice, index], choice, clearance[choice, index]
        return (*chosen, clearance) if every else chosen

    def __getstate__(self):
        # the query rule's index is rebuilt from the fitted state where needed: a pickle
        # (or deep copy) does not carry it, nor its layout, to other code
        state = self.__dict__.copy()
        state.pop("_query_index", None)
        return state

    def _query_selection(self, queries) -> np.ndarray:
        """The model index of each query by the ``"query"`` rule
        (:class:`tdmp.switching.selection.NearestTrainingQuery`, built once per set of
        models)."""
        cached = self.__dict__.get("_query_index")
        if cached is None or cached[0] is not self.models_:
            index = NearestTrainingQuery([model.queries_ for model in self.models_],
                                         self.centers_, self.bounds_, self.query_scale_)
            cached = (self.models_, index)
            self._query_index = cached
        return cached[1].choose(queries)

    def _certify_cells(self) -> None:
        """With ``certify``: each local model's clearance certificate over its own cell
        (:func:`tdmp.task.certificate.certify_clearance` on the cell's problem, kept as the
        model's ``certificate_``), and ``certified_share_``, the share of the verification
        grid whose chosen model is certified on a cell that holds the query. What is
        certified is each model over its cell; which model a query gets is checked on the
        grid only (the selection's regions are not boxes)."""
        if not self.certify:
            self.certified_share_ = None
            return
        from ..task.certificate import certify_clearance

        started = time.perf_counter()
        for g, model in enumerate(self.models_):
            found = certify_clearance(model, max_boxes=self.certify_boxes, seconds=None)
            model.certificate_ = found
            model.certified_clearance_ = found.bound if found.certified else None
            self._report.line(f"local model {g} over its cell: {found.describe()}")
        grid = self.verification_grid_
        choice = self.model_index(grid)
        cells = np.stack(self.cells_)[choice]                              # (G, k, 2)
        inside = np.all((grid >= cells[:, :, 0]) & (grid <= cells[:, :, 1]), axis=1)
        certified = np.array([m.certified_clearance_ is not None for m in self.models_])
        self.certified_share_ = float(np.mean(inside & certified[choice]))
        self._report.line(f"cell certificates: {int(certified.sum())} of {len(certified)}; "
                          f"{100 * self.certified_share_:.1f} % of the grid's queries get a "
                          f"model certified on a cell that holds them, "
                          f"{time.perf_counter() - started:.1f} s")

    def _selection_rule(self) -> str:
        """The selection rule predictions use: ``"checked"`` where asked for (also after the
        fit, by ``set_params``), else the one the fit's grid check holds for."""
        return "checked" if self.selection == "checked" else self.selection_

    def _selected(self, queries, problem=None):
        """(targets, model index) by the rule in effect (:meth:`_selection_rule`)."""
        if self._selection_rule() == "checked":
            return self._checked_selection(queries, problem)[:2]
        choice = self._query_selection(queries)
        return gather_targets(self.models_, queries, choice), choice

    def local_targets(self, model_index, queries):
        return self.models_[model_index].predict_targets(queries)

    def predict_targets(self, queries):
        return self._selected(queries)[0]

    def reaches_task_goal(self, problem) -> bool:
        """As the local task models do (their ``end_configuration``): their fits verified
        the movements that end at ``task_goal(q)``."""
        return TaskOrientedRegression(**self._local).reaches_task_goal(problem)

    def predict_targets_and_models(self, queries, problem):
        return self._selected(queries, problem)

    def probe_targets(self, probe):
        # Selection needs the problem, which a model file does not hold: every local model's
        # prediction instead.
        return np.concatenate([model.predict_targets(probe) for model in self.models_])

    def model_index(self, queries) -> np.ndarray:
        queries = self.checked_queries(queries)
        if self._selection_rule() == "checked":
            return self._checked_selection(queries)[1]
        return self._query_selection(queries)

    def summary(self) -> str:
        self._check_fitted()
        sizes = [int(np.sum(self.labels_ == g)) for g in range(len(self.models_))]
        history = self.em_history_
        solves = sum(r.get("nlp_solves", 0) for r in history)
        iterations = sum(r.get("ipopt_iterations", 0) for r in history)
        qps = sum(r.get("qp_solves", 0) for r in history)
        seconds = sum(r.get("seconds", 0.0) for r in history)
        fallbacks = sum(r.get("lwr_fallbacks", 0) for r in history)
        per_round = ", ".join(str(r.get("models", "?")) for r in history)
        round_seconds = ", ".join(f"{r.get('seconds', 0.0):.2f}" for r in history)
        m_step = (f"{self.m_step} M-step: {solves} NLP solve(s) ({qps} QPs, {iterations} "
                  f"IPOPT iterations)" if self.m_step == "task" else "LWR M-step")
        return (f"model switching: {len(self.models_)} model(s) of sizes {sizes}, "
                f"{len(self.outliers_)} outlier(s) {self.outliers_.tolist()}; EM "
                f"{len(history)} round(s) ({self.em_.stop_reason}; models per round "
                f"{per_round}; {m_step}"
                f"{f', {fallbacks} LWR fallback(s)' if fallbacks else ''}, {seconds:.2f} s, "
                f"rounds of {round_seconds} s); "
                f"{self._escalation_note()}"
                f"verified minimum clearance {self.verified_min_clearance_:.4g} over "
                f"{len(self.verification_grid_)} grid queries"
                f"{self._selection_note()}{self._certificate_note()}")

    def _certificate_note(self) -> str:
        share = getattr(self, "certified_share_", None)
        if share is None:
            return ""
        bounds = [m.certified_clearance_ for m in self.models_]
        held = [f"{b:.4g}" for b in bounds if b is not None]
        return (f"; {len(held)} of {len(bounds)} local model(s) certified over their cells"
                f"{' (' + ', '.join(held) + ')' if held else ''}, {100 * share:.1f} % of the "
                f"grid's queries get one on a cell that holds them")

    def _selection_note(self) -> str:
        if self.selection == self.selection_:
            return ""
        return (" (the query rule came within the clearance on the grid: predictions check "
                "every model)")

    def _escalation_note(self) -> str:
        escalated = getattr(self, "escalated_", [])
        if not escalated:
            return ""
        return (f"model(s) {', '.join(map(str, escalated))} refitted with the full task "
                f"strategy for the domain-wide check; ")

    # ------------------------------------------------------------------ model files
    def fitted_arrays(self) -> dict:
        arrays = {"labels": self.labels_, "centers": self.centers_, "bounds": self.bounds_,
                  "verification_grid": self.verification_grid_,
                  "query_scale": self.query_scale_}
        for g, model in enumerate(self.models_):
            arrays[f"cell{g}"] = self.cells_[g]
            for key, value in model.fitted_arrays().items():
                arrays[f"model{g}_{key}"] = value
        return arrays

    def fitted_info(self) -> dict:
        return {"n_models": len(self.models_),
                "models": [{"params": m.model_params(), "fitted": m.fitted_info()}
                           for m in self.models_],
                "em_history": self.em_history_, "stop_reason": self.em_.stop_reason,
                "escalated": self.escalated_,
                "verified": self.verified_,
                "verified_min_clearance": self.verified_min_clearance_,
                "selection_in_effect": self.selection_,
                "selection_agreement": self.selection_agreement_,
                "query_selection_min_clearance": self.query_selection_min_clearance_,
                "checked_selection_min_clearance": getattr(
                    self, "checked_selection_min_clearance_", self.verified_min_clearance_),
                "certified_share": getattr(self, "certified_share_", None),
                "fit_seconds": self.fit_seconds_}

    def restore_fitted(self, arrays, info) -> None:
        labels = as_float_array(arrays["labels"], "labels", ndim=1)
        if np.any(labels != np.round(labels)) or np.any(labels < -1):
            raise TdmpError("labels: expected model indices (and -1 for outliers)")
        self.labels_ = labels.astype(int)
        self.outliers_ = np.flatnonzero(self.labels_ < 0)
        self.centers_ = as_float_array(arrays["centers"], "centers", ndim=2)
        self.bounds_ = as_float_array(arrays["bounds"], "bounds", shape=(self.query_dim_, 2))
        if np.any(self.bounds_[:, 0] >= self.bounds_[:, 1]):
            raise TdmpError("bounds: a low end is not below its high end")
        if not isinstance(info.get("models"), list) or self.centers_.shape != (
                len(info["models"]), self.query_dim_):
            raise TdmpError(f"centers have shape {self.centers_.shape}, expected one "
                            f"{self.query_dim_}-D center per model")
        self.verification_grid_ = np.asarray(arrays["verification_grid"], dtype=float)
        # a file from before the query selection: plain normalised distances
        self.query_scale_ = (as_float_array(arrays["query_scale"], "query_scale",
                                            shape=(self.query_dim_,))
                             if "query_scale" in arrays else np.ones(self.query_dim_))
        self.models_, self.cells_ = [], []
        for g, entry in enumerate(info["models"]):
            model = TaskOrientedRegression(**entry["params"])
            model.dmp_, model.times_ = self.dmp_, self.times_
            model.query_dim_, model.dim_ = self.query_dim_, self.dim_
            model.goal_regressed_ = self.goal_regressed_
            prefix = f"model{g}_"
            model.restore_fitted({key[len(prefix):]: value for key, value in arrays.items()
                            if key.startswith(prefix)}, entry["fitted"])
            self.models_.append(model)
            self.cells_.append(as_float_array(arrays[f"cell{g}"], f"cell{g}",
                                              shape=(self.query_dim_, 2)))
        if info.get("n_models", len(self.models_)) != len(self.models_) or not self.models_:
            raise TdmpError(f"n_models is {info.get('n_models')!r} but the file holds "
                            f"{len(self.models_)} model(s)")
        if self.labels_.size and self.labels_.max() >= len(self.models_):
            raise TdmpError("labels name a model the file does not hold")
        if "em_history" not in info:
            raise TdmpError("a model-switching model from an older tdmp (no EM history, "
                            "which the M-step choice added); refit it")
        self.em_history_ = _checked_history(info["em_history"])
        escalated = info.get("escalated")
        if not isinstance(escalated, list) or not all(
                type(g) is int and 0 <= g < len(info["models"]) for g in escalated):
            raise TdmpError("escalated is not a list of model indices")
        self.escalated_ = escalated
        if not isinstance(info["stop_reason"], str):
            raise TdmpError("stop_reason is not a string")
        self.em_ = EMResult(labels=self.labels_, probabilities=np.zeros((0, 0)),
                            rounds=self.em_history_, stop_reason=info["stop_reason"])
        self.verified_ = bool(info["verified"])
        self.verified_min_clearance_ = float(info["verified_min_clearance"])
        # a file from before the query rule was checked: the checked rule it was fitted with
        self.selection_ = check_choice(info.get("selection_in_effect", "checked"), SELECTIONS,
                                       "selection_in_effect")
        self.checked_selection_min_clearance_ = float(info.get(
            "checked_selection_min_clearance", self.verified_min_clearance_))
        share = info.get("certified_share")
        self.certified_share_ = None if share is None else float(share)
        self.selection_agreement_ = float(info.get("selection_agreement", np.nan))
        self.query_selection_min_clearance_ = float(
            info.get("query_selection_min_clearance", np.nan))
        self.fit_seconds_ = dict(info["fit_seconds"])
