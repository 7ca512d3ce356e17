"""Model switching: Algorithm 1 in full (refinement, EM over local models, task models).

:class:`ModelSwitching` (``tdmp fit --method switching``):

1. **Refinement** (step 1): every demonstration's weights are refined for the task cost under
   the clearance constraints (:class:`tdmp.QPRefinement` by default, PI2, PI^BB or
   PI^BB-CMA as options), once before the EM loop or, with ``refine_in_loop``, again after
   every EM round with eq. 28's pull towards the sample's current model prediction.
2. **Passing graph** (:meth:`tdmp.switching.fitting.SwitchingFit.initial_labels`): training
   queries are linked to their nearest neighbours (in queries normalised by
   ``query_bounds``) where the two samples' movements pass the obstacles the same way
   (:func:`tdmp.problem.passing.passing_graph`: their blend stays out of every obstacle's
   core, in any dimension and for an arm); a movement through an obstacle is linked to
   nothing. ``init="single"``: EM starts with one model holding every sample (Algorithm 1);
   ``init="sides"`` (default): with the graph's connected components (components smaller
   than ``num_min`` start in D).
3. **EM** (step 2, :func:`tdmp.switching.em.run_em`): the M-step fits each model (``m_step="task"``,
   the default: a :class:`tdmp.TaskOrientedRegression`, eq. 18, over the box of the model's
   samples (:func:`tdmp.switching.cells.member_box`; a model alone: its cell, the whole domain)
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
   (:meth:`tdmp.switching.scoring.SampleCosts.neighbourhood_violation`), L the mean path
   length and kappa = 100
   (a violation of 1 % of the path costs as much as an error the size of the demonstrations'
   spread). Then c = 1 is "as bad as using another demonstration", and sigma = 0.5 in eq. 22
   (exp(-c / 2 sigma), the paper's form) puts p at 0.37 there. A group without a feasible
   task model is scored by eq. 26's leave-one-out prediction, its task cost and violation
   (the soft form of eq. 18, as Algorithm 1 writes the E-step). New models are made only of
   unsorted samples linked in step 2's graph that predict each other (a group smaller than
   ``num_min`` first takes its nearest linked samples), and linked models whose union
   explains each of its samples merge (:meth:`tdmp.switching.fitting.SwitchingFit.union_scores`).
4. **Task models**: each final model is a :class:`tdmp.TaskOrientedRegression` (eq. 18) on its
   samples over its cell (:func:`tdmp.switching.cells.model_cells`: the box of the grid
   queries whose nearest training query, in the movements' own query metric, belongs to the
   model, widened by one grid step), the last EM round's fit where that box is its cell;
   models are fitted again with the whole task strategy only where the domain-wide check
   needs it
   (:meth:`tdmp.switching.fitting.SwitchingFit.final_models`).

Prediction (``model_index``), ``selection="checked"``: among the models the prior of eq. 24
allows at the query, the one whose own prediction keeps the clearance with the lowest task
cost R; if none allowed does, any model that does; otherwise the one with the largest
clearance. The whole domain is checked on a dense grid after fitting with this rule
(``verified_min_clearance_``). ``selection="query"`` (default): from the query alone, among
the models the prior allows, the one owning the nearest training query in the query metric
of the cells (no rollout: what a single query in a control loop can afford); the fit
reports how often, and where, the two rules agree on the grid (``selection_agreement_``,
``query_selection_min_clearance_``).

The estimator here holds the settings and the fitted model; the work is in modules of their
own: :mod:`~tdmp.switching.fitting` (one fit, its state living as long as the fit),
:mod:`~tdmp.switching.local_fits` (each group's LWR and task model, fitted once),
:mod:`~tdmp.switching.scoring` (eq. 23), :mod:`~tdmp.switching.cells` (the query boxes),
:mod:`~tdmp.switching.em` (the loop), :mod:`~tdmp.switching.selection` (the two rules),
:mod:`~tdmp.switching.verification` (the grid check and the certificates),
:mod:`~tdmp.switching.local_settings` and :mod:`~tdmp.switching.model_file`.
"""

from __future__ import annotations

import numpy as np

from ..refine.demo_cost import cost_normalisation
from ..regression.base import Generaliser
from ..regression.rbf import RBFRegression
from ..task.regression import TaskOrientedRegression
from ..util.grid import verification_resolution
from ..util.validation import TdmpError, format_point
from .fitting import SwitchingFit
from .model_file import restore_switching, switching_arrays, switching_info
from .selection import LocalModels, gather_targets
from .settings import DEFAULTS, SELECTIONS, SWITCHING_INITS, SWITCHING_STEPS, SwitchingSettings

__all__ = ["SELECTIONS", "SWITCHING_INITS", "SWITCHING_STEPS", "ModelSwitching"]

class ModelSwitching(Generaliser):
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
        always fixed; the final models honour ``optimise_kernels=True`` (every final model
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
    cost_scales_ : dict
        The task cost's scales on the problem fitted on (R = 1 on the demonstrations'
        average), which the ``"checked"`` selection scores with.
    fit_seconds_ : dict
        Wall time of refinement, EM, task models and verification.

    Notes
    -----
    The settings are checked in one place, :class:`tdmp.switching.settings.SwitchingSettings`,
    which also groups them by what they control (EM, refinement, the local models, prediction
    and its checks, the optional steps); ``.settings`` returns them as one, ``task_model``
    included.
    """

    method = "switching"
    settings_class = SwitchingSettings

    def __init__(self, *, beta: float = DEFAULTS.beta, sigma: float = DEFAULTS.sigma,
                 likelihood: str = DEFAULTS.likelihood, p_min: float = DEFAULTS.p_min,
                 num_min: int = DEFAULTS.num_min, max_em_rounds: int = DEFAULTS.max_em_rounds,
                 init: str = DEFAULTS.init, m_step: str = DEFAULTS.m_step,
                 refine: str = DEFAULTS.refine, refine_in_loop: bool = DEFAULTS.refine_in_loop,
                 neighbours: int | None = DEFAULTS.neighbours,
                 verify_resolution: int | None = DEFAULTS.verify_resolution,
                 require_verified: bool = DEFAULTS.require_verified,
                 random_state: int = DEFAULTS.random_state, task_model=DEFAULTS.task_model,
                 task_options: dict | None = DEFAULTS.task_options,
                 steps: tuple = DEFAULTS.steps, selection: str = DEFAULTS.selection,
                 certify: bool = DEFAULTS.certify, certify_boxes: int = DEFAULTS.certify_boxes,
                 progress: bool = DEFAULTS.progress):
        self._local = self.store_settings(locals()).local

    def model_params(self) -> dict:
        """:meth:`Generaliser.model_params`, the local models' estimator as its settings
        (model files are JSON)."""
        params = super().model_params()
        if params["task_model"] is not None:
            params["task_model"] = params["task_model"].model_params()
        return params

    def local_settings(self) -> dict:
        """The keyword arguments every local :class:`tdmp.TaskOrientedRegression` is built
        with (:func:`tdmp.switching.local_settings.local_model_settings`)."""
        return dict(self._local)

    # ------------------------------------------------------------------ fitting
    def _orientation_estimator(self):
        # one LWR over the whole domain: an orientation has no side of an obstacle to take
        return RBFRegression()

    def fit_targets(self, queries, targets) -> None:
        """Algorithm 1 on the demonstrations (:class:`tdmp.switching.fitting.SwitchingFit`,
        whose working state ends with the fit), then its result as fitted attributes."""
        if len(queries) < 2:
            raise TdmpError(f"model switching: needs at least 2 demonstrations, got "
                            f"{len(queries)}")
        self.bounds_ = self.problem_.task.query_bounds
        found = SwitchingFit(self, self._resolution()).run(queries, targets)
        self.cost_scales_ = found.cost_scales
        self.refined_ = found.refined
        self.initial_labels_ = found.initial_labels
        self.em_, self.em_history_ = found.em, found.history
        self.labels_, self.outliers_ = found.em.labels, found.em.outliers
        local = found.local
        self.models_, self.centers_, self.query_scale_ = (local.models, local.centers,
                                                          local.query_scale)
        self._local_models = local
        self.cells_, self.escalated_ = found.cells, found.escalated
        check = found.check
        self.verification_grid_ = check.grid
        self.selection_ = check.selection
        self.selection_agreement_ = check.agreement
        self.query_selection_min_clearance_ = check.query_min_clearance
        self.checked_selection_min_clearance_ = check.checked_min_clearance
        self.verified_min_clearance_ = check.min_clearance
        self.verified_ = check.verified
        self.task_model_fits_ = found.final_fits
        self.certified_share_ = found.certified_share
        self.fit_seconds_ = found.seconds
        if not self.verified_ and self.require_verified:
            raise TdmpError(f"model switching: with {len(self.models_)} model(s) the movement "
                            f"for query {format_point(check.grid[check.worst])} comes within "
                            f"{self.verified_min_clearance_:.3g} of an obstacle (clearance "
                            f"{self.problem_.task.clearance:g}); try a smaller p_min, or more "
                            f"demonstrations near that query")

    def _resolution(self) -> int:
        return self.verify_resolution or verification_resolution(self.query_dim_)

    # ------------------------------------------------------------------ prediction
    def __getstate__(self):
        # the selection rules' arrays are rebuilt from the fitted state where needed: a
        # pickle (or deep copy) does not carry them, nor their layout, to other code
        state = self.__dict__.copy()
        state.pop("_local_models", None)
        return state

    def local_models(self) -> LocalModels:
        """The fitted local models with their two selection rules
        (:class:`tdmp.switching.selection.LocalModels`, built again whenever a fitted array
        it reads was replaced)."""
        fitted = (self.models_, self.centers_, self.bounds_, self.query_scale_)
        cached = self.__dict__.get("_local_models")
        if cached is None or any(a is not b for a, b in zip(
                (cached.models, cached.centers, cached.bounds, cached.query_scale), fitted)):
            cached = LocalModels(*fitted)
            self._local_models = cached
        return cached

    def _checked_selection(self, queries, problem=None, *, every: bool = False):
        """(targets, model index, clearance) by the ``"checked"`` rule on ``problem``
        (default the problem fitted on); ``every``: also every model's clearance, (K, n)."""
        if problem is None:
            if not hasattr(self, "problem_"):
                raise TdmpError("model switching: a loaded model needs the problem to choose "
                                "between its models; use generate(queries, problem)")
            problem = self.problem_
        # A loaded model has no cost scales: the problem's own (what fit computes).
        cost_scales = self.__dict__.get("cost_scales_") or cost_normalisation(problem).scales
        return self.local_models().by_check(queries, self, problem, cost_scales, every=every)

    def _selection_rule(self) -> str:
        """The selection rule predictions use: ``"checked"`` where asked for (also after the
        fit, by ``set_params``), else the one the fit's grid check holds for."""
        return "checked" if self.selection == "checked" else self.selection_

    def _selected(self, queries, problem=None):
        """(targets, model index) by the rule in effect (:meth:`_selection_rule`)."""
        if self._selection_rule() == "checked":
            return self._checked_selection(queries, problem)[:2]
        choice = self.local_models().by_query(queries)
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
        return self.local_models().by_query(queries)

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
        share = self.certified_share_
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
        if not self.escalated_:
            return ""
        return (f"model(s) {', '.join(map(str, self.escalated_))} refitted with the full task "
                f"strategy for the domain-wide check; ")

    # ------------------------------------------------------------------ model files
    def fitted_arrays(self) -> dict:
        return switching_arrays(self)

    def fitted_info(self) -> dict:
        return switching_info(self)

    def restore_fitted(self, arrays, info) -> None:
        restore_switching(self, arrays, info, SELECTIONS)
