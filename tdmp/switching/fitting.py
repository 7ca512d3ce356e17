"""One model-switching fit from start to end: refinement, passing graph, EM, final models.

:class:`SwitchingFit` holds what a :class:`tdmp.ModelSwitching` fit works with and nothing
outlives it: the refined targets, the local fits shared between rounds
(:class:`tdmp.switching.local_fits.LocalFits`), the passing graph, the per-round counters and
the progress lines. :meth:`SwitchingFit.run` returns a :class:`SwitchingResult`, which the
estimator keeps as its fitted attributes. The steps are those of the module docstring of
:mod:`tdmp.switching.model_switching`.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..problem.feasibility import check_feasible
from ..problem.passing import passing_graph
from ..refine.demonstrations import make_refiner, refine_demonstrations
from ..util.grid import check_batch_memory, query_grid
from ..util.progress import Progress
from ..util.validation import TdmpError, format_point
from .cells import interior, member_box, model_cells, normalised, query_metric
from .em import EMResult, likelihood, local_support_prior, run_em
from .local_fits import LocalFits
from .scoring import SampleCosts
from .selection import LocalModels
from .verification import DomainCheck, certify_cells, check_domain

__all__ = ["SwitchingFit", "SwitchingResult"]


@dataclasses.dataclass
class SwitchingResult:
    """What one model-switching fit found (the estimator's fitted attributes say what each
    is: :class:`tdmp.ModelSwitching`)."""

    refined: object
    initial_labels: np.ndarray
    em: EMResult
    history: list
    local: LocalModels
    cells: list
    escalated: list
    check: DomainCheck
    final_fits: dict
    certified_share: float | None
    cost_scales: dict
    seconds: dict


def _sizes(labels, k: int) -> list[int]:
    return [int(np.sum(labels == g)) for g in range(k)]


class SwitchingFit:
    """The working state of one :class:`tdmp.ModelSwitching` fit.

    Parameters
    ----------
    estimator : tdmp.ModelSwitching
        Its settings, and what its targets mean (``split_targets``, ``targets_from``,
        ``movement_parameters``); it is not changed here.
    resolution : int
        Grid points per query dimension of the cells and the domain-wide check.
    """

    def __init__(self, estimator, resolution: int):
        self.estimator = estimator
        self.problem = estimator.problem_
        self.bounds = self.problem.task.query_bounds
        self.resolution = resolution
        self.report = Progress(estimator.progress, "switching")
        self.em_stats = []
        # set as the fit goes: the refinement, eq. 23's scales, the local fits shared
        # between rounds, the passing graph
        self.refined = self.costs = self.fits = None
        self.adjacency = self.passing_labels = self.links = None

    # ------------------------------------------------------------------ the whole fit
    def run(self, queries, targets) -> SwitchingResult:
        """Refinement, EM and the final models with their checks, on the demonstrations'
        ``queries`` and regression ``targets``."""
        started = time.perf_counter()
        est, problem, report = self.estimator, self.problem, self.report
        check_batch_memory(float(self.resolution) ** len(self.bounds), problem.times.size,
                           problem.demos.dim, f"model switching: the verification grid of "
                                              f"{self.resolution} queries per dimension "
                                              f"(verify_resolution)")
        # no EM for a task no movement can keep: one line before anything is solved
        check_feasible(problem, np.vstack([queries, query_grid(self.bounds, self.resolution)]),
                       "model switching")
        self.costs = SampleCosts(est, problem, est.beta,
                                 est.neighbours or 2 * queries.shape[1])
        seconds = {}
        if est.refine != "none":
            targets = self.refine()
        seconds["refinement"] = time.perf_counter() - started
        tic = time.perf_counter()
        # Fits (task models and LWRs) are shared between rounds, and with the final models,
        # within this fit only: a group whose samples and cell did not change is not
        # fitted again.
        self.fits = LocalFits(est, problem, targets, est.local_settings(), report)
        initial = self.initial_labels(queries, targets)
        report.line(f"passing graph of {len(queries)} demonstrations: "
                    f"{self.links['components']} component(s); EM starts with "
                    f"{int(initial.max()) + 1} model(s) (init={est.init!r})")
        em, history = self.em(initial, queries)
        if est.refine_in_loop:
            for _ in range(est.max_em_rounds):
                pulls = self.fits.loo_predictions(em.labels)
                previous = em.labels
                self.fits.new_targets(self.refine(pull_targets=pulls))
                em, history = self.em(previous, queries)
                if np.array_equal(em.labels, previous):
                    break
        seconds["em"] = time.perf_counter() - tic
        report.line(f"EM {em.stop_reason}: {em.n_models} model(s) of sizes "
                    f"{_sizes(em.labels, em.n_models)}, {len(em.outliers)} outlier(s), "
                    f"{seconds['em']:.1f} s")
        tic = time.perf_counter()
        final_fits = self.fits.new_round()
        local, cells, escalated, check = self.final_models(em, queries)
        share = self.certify(local, cells, check)
        seconds["task_models"] = time.perf_counter() - tic
        seconds["total"] = time.perf_counter() - started
        return SwitchingResult(refined=self.refined, initial_labels=initial, em=em,
                               history=history, local=local, cells=cells,
                               escalated=escalated, check=check, final_fits=final_fits,
                               certified_share=share, cost_scales=self.costs.cost_scales,
                               seconds=seconds)

    def refine(self, pull_targets=None) -> np.ndarray:
        """Step 1: the demonstrations' weights refined for the task cost (with
        ``pull_targets``, pulled towards them, eq. 28); their regression targets."""
        est, problem = self.estimator, self.problem
        pulls = None
        if pull_targets is None:
            refiner = make_refiner(est.refine, random_state=est.random_state, beta=est.beta)
        else:
            pulls, _ = est.split_targets(pull_targets)
            refiner = make_refiner(est.refine, random_state=est.random_state, beta=est.beta,
                                   pull=1.0)
        what = (f"refining ({est.refine}"
                f"{', pulled towards the models' if pulls is not None else ''})")
        with self.report.counter(problem.demos.n_demos, what, "demo") as counter:
            refined = refine_demonstrations(problem, refiner, pull_targets=pulls,
                                            progress=lambda done, total: counter.update())
        self.refined = refined
        return est.targets_from(refined.weights, problem.demos.trajectories[:, -1])

    # ------------------------------------------------------------------ EM
    def initial_labels(self, queries, targets) -> np.ndarray:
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
        est, problem = self.estimator, self.problem
        weights, goals = est.split_targets(targets)
        goals = problem.goals(queries) if goals is None else goals
        movements = problem.dmp.rollout(weights, problem.starts(queries), goals, problem.times)
        graph = passing_graph(problem.task, queries, movements, neighbours=est.neighbours)
        self.adjacency = graph.adjacency
        self.passing_labels = graph.labels
        self.links = {"links": len(graph.links), "kept": int(np.sum(graph.crossed < 0)),
                      "components": graph.n_components}
        if est.init == "single":
            return np.zeros(len(queries), dtype=int)
        labels = graph.labels
        sizes = np.bincount(labels[labels >= 0], minlength=graph.n_components)
        return np.where((labels >= 0) & (sizes[np.maximum(labels, 0)] >= est.num_min),
                        labels, -1)

    def em(self, initial_labels, queries) -> tuple[EMResult, list[dict]]:
        """EM (:func:`tdmp.switching.em.run_em`) from ``initial_labels``: (result, the history
        of its rounds). New models are made of samples linked in the passing graph (a group
        smaller than ``num_min`` takes its nearest linked samples), and linked models whose
        union explains every one of its samples (:meth:`union_scores`) merge."""
        est = self.estimator
        z = normalised(queries, self.bounds)
        distances = np.linalg.norm(z[:, None] - z[None], axis=2)
        history, labels = [], initial_labels
        # A second run from the first's result gives the samples the create/remove guard
        # dropped for good while the models were still being found (peeling one model apart
        # makes and unmakes small ones) one more chance against the final models.
        for attempt in range(2):
            first = len(self.em_stats)
            # the second run's unsorted samples are the dropped ones: not a model by default
            em = run_em(labels, lambda current: self.e_step(current, queries),
                        p_min=est.p_min, num_min=est.num_min,
                        max_rounds=est.max_em_rounds, adjacency=self.adjacency,
                        self_scores=self.self_scores, distances=distances,
                        merge_scores=self.union_scores, unsorted_models=attempt == 0)
            history += self._history(em, self.em_stats[first:])
            dropped = any(info.get("dropped") for info in em.rounds)
            if not (dropped and em.stop_reason.startswith("converged")):
                break
            labels = em.labels
        return em, history

    @staticmethod
    def _history(em: EMResult, stats: list[dict]) -> list[dict]:
        """The M-/E-step statistics of each round of one EM run (``stats``: its E-steps)
        beside EM's bookkeeping."""
        history = [dict(step) | dict(info) for step, info in zip(stats, em.rounds)]
        if len(stats) > len(em.rounds):
            # max_em_rounds reached: EM scored (and fitted) the final groups once more.
            history.append(dict(stats[-1]) | {"models": em.n_models, "final_scoring": True,
                                              "labels": em.labels.tolist()})
        return history

    def e_step(self, labels, queries) -> np.ndarray:
        """M-step per model and the posterior scores (M, K) of eqs. 21-24."""
        tic = time.perf_counter()
        stats = self.fits.new_round(lwr_fallbacks=0)
        targets = self.fits.targets
        k = int(labels.max()) + 1
        costs = np.full((len(queries), k), np.inf)
        centers = np.zeros((k, queries.shape[1]))
        z = normalised(queries, self.bounds)
        # A model alone is fitted over its cell, the whole domain: the final model then is
        # this fit, and there is no other side for its box to reach into.
        cells = self.cells(labels, k) if k == 1 else None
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
            box = cells[g] if cells is not None else self.member_box(members)
            generated, imitated, generator = self.m_step(
                members, box, queries, interior(z[members]),
                label=f"EM round {len(self.em_stats) + 1}, model {g}")
            costs[:, g] = self.costs.sample_costs(
                targets, imitated, queries, generated,
                self.costs.neighbourhood_violation(generator, members, queries))
        allowed = local_support_prior(z, centers)
        stats["seconds"] = time.perf_counter() - tic
        self.em_stats.append(stats)
        fallbacks = stats["lwr_fallbacks"]
        self.report.line(
            f"EM round {len(self.em_stats)}: {k} model(s) of sizes {_sizes(labels, k)}, "
            f"{int(np.sum(labels < 0))} unsorted; {stats['fits']} task fit(s) "
            f"({stats['reused']} reused, {stats['qp_solves']} QPs"
            f"{f', {fallbacks} LWR fallback(s)' if fallbacks else ''}), "
            f"{stats['seconds']:.1f} s")
        est = self.estimator
        return likelihood(costs, est.sigma, est.likelihood) * allowed

    def m_step(self, members, cell, queries, inside, *, label: str = "task model"):
        """The group's model: (its movements' weights at ``queries``, imitation estimates,
        the model that generates them: the task model, or the LWR).

        ``m_step="task"``: eq. 18's task model on the group's cell gives the movements (the
        paper's M-phase); if that fit fails, or does not verify on the cell, the group is
        scored with LWR this round (counted as a fallback). ``m_step="lwr"``: RBF-LWR
        (eq. 26) gives them, the faster approximation. The imitation estimates are the
        LWR's on the group's samples (over the whole domain), leave-one-out (eq. 26, closed
        form) for the members ``inside`` the range of the others.
        """
        model = fitted = None
        if self.estimator.m_step == "task":
            try:
                model = fitted = self.fits.task_model(members, cell, label=label)
            except TdmpError:
                self.fits.stats["lwr_fallbacks"] += 1
            else:
                if not model.verified_:
                    # Its constraints do not hold on its cell: not a model of eq. 18, and
                    # the SCP's answer to an impossible cell (one that reaches across a
                    # singular point) can be far worse than its start, driving its own
                    # samples out of the model one by one.
                    self.fits.stats["lwr_fallbacks"] += 1
                    model = None
        # Over the whole domain, not the cell, as for the LWR M-step: RBF-LWR places its
        # kernels by the domain, and cells that changed shape changed which samples
        # scored as outliers.
        lwr = self.fits.lwr(members, fitted)
        imitated = lwr.predict_targets(queries)
        imitated[members[inside]] = lwr.leave_one_out()[inside]
        # Without a feasible model of eq. 18 the group is scored as Algorithm 1 writes it:
        # eq. 26's leave-one-out prediction, its task cost and clearance (eq. 18's obstacle
        # terms as a penalty, the soft form). Scored on the plain prediction instead, each
        # member would be its own movement again (p = 1 everywhere), and one model holding
        # both sides of a singular point would never split.
        generator = lwr if model is None else model
        generated = imitated.copy() if model is None else model.predict_targets(queries)
        return generated, imitated, generator

    def union_scores(self, group) -> np.ndarray:
        """Eq. 22's score of each sample of ``group`` under one model of the group, scored as
        the E-step would score it (for merging two models): the M-step's model of the group
        over its member box (:meth:`m_step`: the task model, or the LWR where no feasible
        task model exists), its movements at the samples and between them and their
        neighbours in the group. Scored with the LWR alone instead, two pieces of one side
        stayed apart: the LWR's blend of two neighbours can cut into the obstacle where the
        task model keeps clear (docs/equations.md, "Eq. 23's task terms")."""
        group = np.asarray(group, dtype=int)
        queries = self.problem.demos.queries
        z = normalised(queries, self.bounds)
        generated, imitated, generator = self.m_step(group, self.member_box(group), queries,
                                                     interior(z[group]), label="merge check")
        costs = self.costs.sample_costs(
            self.fits.targets, imitated, queries, generated,
            self.costs.neighbourhood_violation(generator, group, queries))
        est = self.estimator
        return likelihood(costs[group], est.sigma, est.likelihood)

    def self_scores(self, group) -> np.ndarray:
        """Eq. 22's score of each sample of a candidate new model, left out of it (LWR).

        Imitation only (the task terms are those of the sample's own movement): whether the
        group's samples predict each other, not whether LWR's blend of them collides. A
        group that is a whole connected component of the passing graph scores 1: it is a
        model ``init="sides"`` starts with (EM from one model reaches it when the model
        serves none of its samples; with few samples per side, neighbours that far apart do
        not predict each other).
        """
        group = np.asarray(group, dtype=int)
        passing = self.passing_labels
        component = passing[group[0]]
        if component >= 0 and np.array_equal(np.sort(group),
                                              np.flatnonzero(passing == component)):
            return np.ones(group.size)
        targets = self.fits.targets[group]
        loo = self.fits.lwr(group).leave_one_out()
        costs = self.costs.sample_costs(targets, loo, self.problem.demos.queries[group],
                                        targets)
        est = self.estimator
        return likelihood(costs, est.sigma, est.likelihood)

    # ------------------------------------------------------------------ boxes
    def cells(self, labels, k: int) -> list[np.ndarray]:
        """Per model, its cell (:func:`tdmp.switching.cells.model_cells`; with the step
        ``"cells"`` off, the whole domain)."""
        if "cells" not in self.estimator.steps:
            return [self.bounds.copy() for _ in range(k)]
        return model_cells(labels, k, self.problem.demos.queries, self.bounds,
                           self.resolution, self.query_metric())

    def member_box(self, members) -> np.ndarray:
        """The box of an EM task model (:func:`tdmp.switching.cells.member_box`; with the
        step ``"member-boxes"`` off, its own samples' box)."""
        passing = self.passing_labels if "member-boxes" in self.estimator.steps else None
        return member_box(members, passing, self.problem.demos.queries, self.bounds,
                          self.resolution)

    def query_metric(self) -> np.ndarray:
        """The query metric of the refined weights (:func:`tdmp.switching.cells.query_metric`;
        with the step ``"query-metric"`` off, plain normalised queries)."""
        z = normalised(self.problem.demos.queries, self.bounds)
        if "query-metric" not in self.estimator.steps:
            return np.ones(z.shape[1])
        est = self.estimator
        return query_metric(z, self.fits.targets[:, :est.dim_ * est.dmp_.n_basis])

    # ------------------------------------------------------------------ final models
    def final_models(self, em: EMResult, queries):
        """The final task models, then the check over the whole domain: (local models,
        cells, escalated models, the check).

        Each model is first the fixed-kernel fit of the last EM round (the same samples and
        cell: not solved again). If the domain-wide check fails, the models that did not
        verify on their own cells are fitted again with the whole strategy of the local
        settings (IPOPT where the fixed kernels fall short) and the domain is checked again.
        A model need not verify on all of its box (in 2-D the box of its cell reaches beyond
        the region where it is selected, at a singular point across the obstacle): what
        counts is the domain-wide check of the selection rule.
        """
        est = self.estimator
        labels, k = em.labels, em.n_models
        if k == 0:
            raise TdmpError("model switching: every sample ended as an outlier")
        z = normalised(queries, self.bounds)
        centers = np.stack([z[labels == g].mean(axis=0) for g in range(k)])
        scale = self.query_metric()
        cells = self.cells(labels, k)
        groups = [np.flatnonzero(labels == g) for g in range(k)]

        def fitted(g, full):
            try:
                return self.fits.task_model(groups[g], cells[g], full=full,
                                            label=f"final model {g}")
            except TdmpError as exc:
                raise TdmpError(f"model switching: local model {g} (queries "
                                f"{', '.join(format_point(q) for q in queries[groups[g]])}): "
                                f"{exc}") from None

        # optimise_kernels=True asks for the whole strategy on every final model.
        full = est.local_settings().get("optimise_kernels", "auto") is True
        started = time.perf_counter()
        models = [fitted(g, full) for g in range(k)]
        stats = self.fits.stats
        self.report.line(f"{k} final task model(s) ({stats['reused']} from EM's last "
                         f"round, {stats['fits']} fitted), "
                         f"{time.perf_counter() - started:.1f} s")
        local = LocalModels(models, centers, self.bounds, scale)
        check = self.check(local)
        escalated = []
        if not check.verified and not full and "escalation" in est.steps:
            escalated = [g for g, model in enumerate(models) if not model.verified_]
            if escalated:
                self.report.line(f"model(s) {', '.join(map(str, escalated))} did not verify "
                                 f"on their cells: refitting with the whole task strategy")
                for g in escalated:
                    models[g] = fitted(g, True)
                local = LocalModels(models, centers, self.bounds, scale)
                check = self.check(local)
        return local, cells, escalated, check

    def check(self, local: LocalModels) -> DomainCheck:
        """The domain-wide check of ``local`` (:func:`tdmp.switching.verification.check_domain`)."""
        return check_domain(local, self.estimator, self.problem, self.costs.cost_scales,
                            self.resolution, self.estimator.selection, self.report)

    def certify(self, local: LocalModels, cells, check: DomainCheck) -> float | None:
        """With ``certify``: each local model certified over its cell, and the share of the
        grid that gets a model certified on a cell holding it
        (:func:`tdmp.switching.verification.certify_cells`); ``None`` without."""
        est = self.estimator
        if not est.certify:
            return None
        grid = check.grid
        # the rule predictions use (the checked one wherever it was asked for)
        if check.selection == "checked":
            choice = local.by_check(grid, est, self.problem, self.costs.cost_scales)[1]
        else:
            choice = local.by_query(grid)
        return certify_cells(local.models, cells, grid, choice, est.certify_boxes,
                             self.report)
